//! A formula's text to an [`Expr`]: bounded before `evalexpr` parses it
//! (length, nesting), its operator tree converted to ours, and an error
//! that names the column where it can.

use evalexpr::{Node, Operator, Value};

use super::{c, Expr, FormulaError, Func, FUNCTIONS, MAX_DEPTH, MAX_FORMULA_BYTES};

/// The 1-based column of the first whole-word occurrence of `word`.
fn column_of(text: &str, word: &str) -> Option<usize> {
    let is_ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut from = 0;
    while let Some(i) = text[from..].find(word).map(|i| i + from) {
        let before = text[..i].chars().next_back();
        let after = text[i + word.len()..].chars().next();
        if !before.is_some_and(is_ident) && !after.is_some_and(is_ident) {
            return Some(text[..i].chars().count() + 1);
        }
        from = i + word.len();
    }
    None
}

/// Where a formula that `evalexpr` refuses goes wrong: an unmatched
/// parenthesis, else the first token after which no completion of the
/// text parses (found by asking `evalexpr` about prefixes, not by parsing
/// here).
fn syntax_column(text: &str) -> Option<usize> {
    let chars: Vec<(usize, char)> = text.char_indices().collect();
    let mut depth: Vec<usize> = Vec::new();
    for (n, &(_, c)) in chars.iter().enumerate() {
        match c {
            '(' => depth.push(n),
            ')' if depth.pop().is_none() => return Some(n + 1),
            _ => {}
        }
    }
    if let Some(&open) = depth.last() {
        return Some(open + 1);
    }
    // The search below parses every prefix: quadratic, so only for
    // formulas of a few lines.
    if text.len() > 4096 {
        return None;
    }
    // Token starts: where the character class changes.
    let class = |c: char| match c {
        c if c.is_alphanumeric() || c == '_' || c == '.' => 0,
        c if c.is_whitespace() => 1,
        '(' | ')' | ',' => 2,
        _ => 3,
    };
    let mut starts = Vec::new();
    for n in 0..chars.len() {
        let c = chars[n].1;
        if class(c) == 1 {
            continue;
        }
        if n == 0 || class(chars[n - 1].1) != class(c) || class(c) == 2 {
            starts.push(n);
        }
    }
    for (k, &s) in starts.iter().enumerate() {
        let end = starts.get(k + 1).map_or(text.len(), |&e| chars[e].0);
        let prefix = &text[..end];
        let open = prefix.matches('(').count() - prefix.matches(')').count();
        let closers = ")".repeat(open);
        let ok = ["", " 1", " * 1", "1"]
            .iter()
            .any(|tail| well_formed(&format!("{prefix}{tail}{closers}")));
        if !ok {
            return Some(s + 1);
        }
    }
    None
}

/// Whether `text` parses into an expression of ours, whatever its names.
fn well_formed(text: &str) -> bool {
    let Ok(tree) = evalexpr::build_operator_tree::<evalexpr::DefaultNumericTypes>(text) else {
        return false;
    };
    if tree_depth(&tree) > MAX_DEPTH {
        return false;
    }
    let cx = Convert {
        text,
        var: &|_| Some(0),
        constant: &|_| None,
        functions_known: false,
    };
    cx.node(&tree).is_ok()
}

/// Parses `text`; `var` names the variables (returning their index) and
/// `constant` the named constants.
pub fn parse(
    text: &str,
    var: &dyn Fn(&str) -> Option<usize>,
    constant: &dyn Fn(&str) -> Option<f64>,
) -> Result<Expr, FormulaError> {
    if text.len() > MAX_FORMULA_BYTES {
        return Err(FormulaError {
            column: None,
            message: format!(
                "the formula is {} bytes long, over the limit of {MAX_FORMULA_BYTES}",
                text.len()
            ),
        });
    }
    nesting(text)?;
    let tree =
        evalexpr::build_operator_tree::<evalexpr::DefaultNumericTypes>(text).map_err(|e| {
            FormulaError {
                column: syntax_column(text),
                message: format!("syntax error: {e}"),
            }
        })?;
    let depth = tree_depth(&tree);
    if depth > MAX_DEPTH {
        return Err(FormulaError {
            column: None,
            message: format!(
                "the formula nests {depth} levels deep, over the limit of {MAX_DEPTH} (a sum or product of n terms nests n deep)"
            ),
        });
    }
    let cx = Convert {
        text,
        var,
        constant,
        functions_known: true,
    };
    cx.node(&tree).map(Expr::folded).map_err(|mut e| {
        if e.column.is_none() {
            e.column = syntax_column(text);
        }
        e
    })
}

/// Refuses, before the parser sees it, a text nesting deeper than
/// [`MAX_DEPTH`]: parentheses, or signs and operators in a row (each a
/// level of the tree; a parser given 10^5 of them takes quadratic time).
fn nesting(text: &str) -> Result<(), FormulaError> {
    let (mut parens, mut run) = (0usize, 0usize);
    for (n, ch) in text.chars().enumerate() {
        match ch {
            '(' => parens += 1,
            ')' => parens = parens.saturating_sub(1),
            _ => {}
        }
        match ch {
            '+' | '-' | '*' | '/' | '^' | '!' => run += 1,
            c if c.is_whitespace() => {}
            _ => run = 0,
        }
        if parens > MAX_DEPTH || run > MAX_DEPTH {
            return Err(FormulaError {
                column: Some(n + 1),
                message: format!(
                    "the formula nests deeper than {MAX_DEPTH} levels here (parentheses, or signs in a row), the limit"
                ),
            });
        }
    }
    Ok(())
}

/// The depth of an operator tree, without recursion.
fn tree_depth(root: &Node) -> usize {
    let mut deepest = 0;
    let mut stack = vec![(root, 1usize)];
    while let Some((n, d)) = stack.pop() {
        deepest = deepest.max(d);
        // A call's argument list is a level of evalexpr's tree, not of
        // the formula's.
        let step = usize::from(!matches!(n.operator(), Operator::RootNode));
        stack.extend(n.children().iter().map(|c| (c, d + step)));
    }
    deepest
}

struct Convert<'a> {
    text: &'a str,
    var: &'a dyn Fn(&str) -> Option<usize>,
    constant: &'a dyn Fn(&str) -> Option<f64>,
    /// Refuse unknown functions (off when only the shape is checked).
    functions_known: bool,
}

impl Convert<'_> {
    fn error(&self, word: Option<&str>, message: String) -> FormulaError {
        FormulaError {
            column: word.and_then(|w| column_of(self.text, w)),
            message,
        }
    }

    /// The arguments of a call: one expression, or a tuple of them.
    fn args<'n>(&self, n: &'n Node) -> Vec<&'n Node> {
        match (n.operator(), n.children()) {
            (Operator::RootNode, [one]) => self.args(one),
            (Operator::Tuple, cs) => cs.iter().collect(),
            _ => vec![n],
        }
    }

    fn node(&self, n: &Node) -> Result<Expr, FormulaError> {
        let kids = n.children();
        let two = |f: fn(Box<Expr>, Box<Expr>) -> Expr| -> Result<Expr, FormulaError> {
            match kids {
                [a, b] => Ok(f(Box::new(self.node(a)?), Box::new(self.node(b)?))),
                _ => Err(self.error(None, "an operator is missing an operand".into())),
            }
        };
        match n.operator() {
            Operator::RootNode => match kids {
                [one] => self.node(one),
                [] => Err(self.error(None, "empty expression".into())),
                _ => Err(self.error(None, "unexpected list of values".into())),
            },
            Operator::Add => two(Expr::Add),
            Operator::Sub => two(Expr::Sub),
            Operator::Mul => two(Expr::Mul),
            Operator::Div => two(Expr::Div),
            Operator::Exp => two(Expr::Pow),
            Operator::Neg => match kids {
                [a] => Ok(Expr::Neg(Box::new(self.node(a)?))),
                _ => Err(self.error(None, "a minus sign is missing its operand".into())),
            },
            Operator::Const { value } => match value {
                Value::Int(i) => Ok(Expr::Const(*i as f64)),
                Value::Float(f) => Ok(Expr::Const(*f)),
                other => Err(self.error(None, format!("not a number: {other}"))),
            },
            Operator::VariableIdentifierRead { identifier } => {
                if let Some(i) = (self.var)(identifier) {
                    Ok(Expr::Var(i))
                } else if let Some(c) = (self.constant)(identifier) {
                    Ok(Expr::Const(c))
                } else {
                    Err(self.error(Some(identifier), format!("unknown variable `{identifier}`")))
                }
            }
            Operator::FunctionIdentifier { identifier } => {
                let args = kids.first().map(|k| self.args(k)).unwrap_or_default();
                let arity = |want: usize| {
                    if args.len() == want {
                        Ok(())
                    } else {
                        Err(self.error(
                            Some(identifier),
                            format!(
                                "`{identifier}` takes {want} argument(s), got {}",
                                args.len()
                            ),
                        ))
                    }
                };
                match identifier.as_str() {
                    "min" | "max" => {
                        arity(2)?;
                        let a = Box::new(self.node(args[0])?);
                        let b = Box::new(self.node(args[1])?);
                        Ok(match identifier.as_str() {
                            "min" => Expr::Min(a, b),
                            _ => Expr::Max(a, b),
                        })
                    }
                    name => match Func::parse(name) {
                        Some(f) => {
                            arity(1)?;
                            Ok(Expr::Call(f, Box::new(self.node(args[0])?)))
                        }
                        None if !self.functions_known => Ok(c(0.0)),
                        None => Err(self.error(
                            Some(identifier),
                            format!("unknown function `{identifier}` (known: {FUNCTIONS})"),
                        )),
                    },
                }
            }
            other => Err(self.error(
                None,
                format!("`{other}` is not allowed in a cost (use + - * / ^ and functions)"),
            )),
        }
    }
}
