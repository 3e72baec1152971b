//! Derivatives on a shared graph: every sub-expression is one node,
//! however many times the rules of differentiation use it.
//!
//! A [`Dag`] hash-conses its nodes (two equal sub-expressions are one
//! node), differentiates by visiting each node of an expression once
//! (children first, without recursion), and compiles an expression to a
//! [`Program`] that computes each node it reaches once. The product and
//! chain rules copy their operands; here a copy is a node id, so the
//! derivative of a formula of `n` nodes has `O(n)` nodes, and a second
//! derivative `O(n)` again: 500 nested `sin(` or a product of 200
//! factors differentiate twice in a few thousand nodes, where copying
//! trees took gigabytes.
//!
//! The rules, their constant folding and the order of every operation
//! are those of a tree: the program computes bit for bit what the
//! expression tree it stands for computes.

use std::collections::{HashMap, HashSet};

use super::{Expr, Func, Instr, Op, Program, TooLarge, SLOT, TIME};

/// A node of a [`Dag`], by number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Id(u32);

/// One node: an operation on nodes made before it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Node {
    /// A number, by its bits (so a node is `Eq` and hashable).
    Const(u64),
    Var(usize),
    Neg(Id),
    Add(Id, Id),
    Sub(Id, Id),
    Mul(Id, Id),
    Div(Id, Id),
    Pow(Id, Id),
    Call(Func, Id),
    Min(Id, Id),
    Max(Id, Id),
}

impl Node {
    /// The operands, left first.
    fn children(self) -> [Option<Id>; 2] {
        match self {
            Node::Const(_) | Node::Var(_) => [None, None],
            Node::Neg(a) | Node::Call(_, a) => [Some(a), None],
            Node::Add(a, b)
            | Node::Sub(a, b)
            | Node::Mul(a, b)
            | Node::Div(a, b)
            | Node::Pow(a, b)
            | Node::Min(a, b)
            | Node::Max(a, b) => [Some(a), Some(b)],
        }
    }
}

/// Expressions as a graph of shared nodes, with a budget: it refuses
/// ([`TooLarge`]) to hold more than `budget` nodes and compiled
/// instructions together, so its memory is bounded whatever it is given.
#[derive(Debug)]
pub struct Dag {
    nodes: Vec<Node>,
    index: HashMap<Node, Id>,
    budget: usize,
}

impl Dag {
    /// An empty graph that may hold `budget` nodes and instructions.
    pub fn new(budget: usize) -> Dag {
        Dag {
            nodes: Vec::new(),
            index: HashMap::new(),
            budget,
        }
    }

    /// How many nodes it holds.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether it holds no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    fn pay(&mut self, n: usize) -> Result<(), TooLarge> {
        self.budget = self.budget.checked_sub(n).ok_or(TooLarge)?;
        Ok(())
    }

    /// The node `n`, made unless an equal one exists.
    fn node(&mut self, n: Node) -> Result<Id, TooLarge> {
        if let Some(&id) = self.index.get(&n) {
            return Ok(id);
        }
        self.pay(1)?;
        let id = Id(u32::try_from(self.nodes.len()).map_err(|_| TooLarge)?);
        self.nodes.push(n);
        self.index.insert(n, id);
        Ok(id)
    }

    fn get(&self, id: Id) -> Node {
        self.nodes[id.0 as usize]
    }

    /// The value of `id`, if it is a number.
    pub fn constant(&self, id: Id) -> Option<f64> {
        match self.get(id) {
            Node::Const(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    /// Whether `id` is a number equal to `v` (as a float pattern matches:
    /// `-0.0` is zero).
    fn is(&self, id: Id, v: f64) -> bool {
        self.constant(id) == Some(v)
    }

    /// Adds an expression tree, node for node (no folding).
    pub fn insert(&mut self, e: &Expr) -> Result<Id, TooLarge> {
        let two = |g: &mut Dag, a: &Expr, b: &Expr| -> Result<(Id, Id), TooLarge> {
            Ok((g.insert(a)?, g.insert(b)?))
        };
        let n = match e {
            Expr::Const(v) => Node::Const(v.to_bits()),
            Expr::Var(i) => Node::Var(*i),
            Expr::Neg(a) => Node::Neg(self.insert(a)?),
            Expr::Call(f, a) => Node::Call(*f, self.insert(a)?),
            Expr::Add(a, b) => two(self, a, b).map(|(a, b)| Node::Add(a, b))?,
            Expr::Sub(a, b) => two(self, a, b).map(|(a, b)| Node::Sub(a, b))?,
            Expr::Mul(a, b) => two(self, a, b).map(|(a, b)| Node::Mul(a, b))?,
            Expr::Div(a, b) => two(self, a, b).map(|(a, b)| Node::Div(a, b))?,
            Expr::Pow(a, b) => two(self, a, b).map(|(a, b)| Node::Pow(a, b))?,
            Expr::Min(a, b) => two(self, a, b).map(|(a, b)| Node::Min(a, b))?,
            Expr::Max(a, b) => two(self, a, b).map(|(a, b)| Node::Max(a, b))?,
        };
        self.node(n)
    }

    /// The variable `i`.
    pub fn var(&mut self, i: usize) -> Result<Id, TooLarge> {
        self.node(Node::Var(i))
    }

    // The constructors that fold constants, the same rules as the tree's
    // (`formula::add` and the rest), so derivatives stay small.

    pub(crate) fn c(&mut self, v: f64) -> Result<Id, TooLarge> {
        self.node(Node::Const(v.to_bits()))
    }

    pub(crate) fn add(&mut self, x: Id, y: Id) -> Result<Id, TooLarge> {
        match (self.constant(x), self.constant(y)) {
            (Some(a), Some(b)) => self.c(a + b),
            (Some(0.0), _) => Ok(y),
            (_, Some(0.0)) => Ok(x),
            _ => self.node(Node::Add(x, y)),
        }
    }

    fn sub(&mut self, x: Id, y: Id) -> Result<Id, TooLarge> {
        match (self.constant(x), self.constant(y)) {
            (Some(a), Some(b)) => self.c(a - b),
            (_, Some(0.0)) => Ok(x),
            (Some(0.0), _) => self.neg(y),
            _ => self.node(Node::Sub(x, y)),
        }
    }

    pub(crate) fn mul(&mut self, x: Id, y: Id) -> Result<Id, TooLarge> {
        match (self.constant(x), self.constant(y)) {
            (Some(a), Some(b)) => return self.c(a * b),
            (Some(0.0), _) | (_, Some(0.0)) => return self.c(0.0),
            (Some(1.0), _) => return Ok(y),
            (_, Some(1.0)) => return Ok(x),
            _ => {}
        }
        // a (b e) = (a b) e: one multiplication fewer per evaluation.
        let fold = |g: &Dag, k: Id, m: Id| match (g.constant(k), g.get(m)) {
            (Some(a), Node::Mul(l, r)) => g.constant(l).map(|l| (a * l, r)),
            _ => None,
        };
        if let Some((a, r)) = fold(self, x, y).or_else(|| fold(self, y, x)) {
            let a = self.c(a)?;
            return self.mul(a, r);
        }
        self.node(Node::Mul(x, y))
    }

    fn div(&mut self, x: Id, y: Id) -> Result<Id, TooLarge> {
        match (self.constant(x), self.constant(y)) {
            (Some(a), Some(b)) => self.c(a / b),
            (Some(0.0), _) => self.c(0.0),
            (_, Some(1.0)) => Ok(x),
            _ => self.node(Node::Div(x, y)),
        }
    }

    fn neg(&mut self, x: Id) -> Result<Id, TooLarge> {
        match self.get(x) {
            Node::Const(bits) => self.c(-f64::from_bits(bits)),
            Node::Neg(e) => Ok(e),
            _ => self.node(Node::Neg(x)),
        }
    }

    fn call(&mut self, f: Func, x: Id) -> Result<Id, TooLarge> {
        match self.constant(x) {
            Some(a) => self.c(f.apply(a)),
            None => self.node(Node::Call(f, x)),
        }
    }

    /// `a ^ e`, folded as the tree's `simplified` folds it.
    fn pow(&mut self, a: Id, e: Id) -> Result<Id, TooLarge> {
        match (self.constant(a), self.constant(e)) {
            (Some(x), Some(y)) => self.c(x.powf(y)),
            (_, Some(0.0)) => self.c(1.0),
            (_, Some(1.0)) => Ok(a),
            _ => self.node(Node::Pow(a, e)),
        }
    }

    /// The nodes `root` reaches through `kids` (a node's operands, or
    /// fewer where a pass does not look further), each once, children
    /// before parents (left before right), without recursion.
    fn postorder(&self, root: Id, kids: impl Fn(Id) -> [Option<Id>; 2]) -> Vec<Id> {
        let mut order = Vec::new();
        let mut seen = HashSet::new();
        let mut stack = vec![(root, false)];
        while let Some((id, expanded)) = stack.pop() {
            if expanded {
                order.push(id);
                continue;
            }
            if !seen.insert(id) {
                continue;
            }
            stack.push((id, true));
            let [a, b] = kids(id);
            for k in [b, a].into_iter().flatten() {
                if !seen.contains(&k) {
                    stack.push((k, false));
                }
            }
        }
        order
    }

    /// Whether `root` reads variable `v`.
    pub fn reads(&self, root: Id, v: usize) -> bool {
        self.postorder(root, |id| self.get(id).children())
            .into_iter()
            .any(|id| self.get(id) == Node::Var(v))
    }

    /// The derivative of `root` with respect to variable `v`: each node's
    /// derivative made once, from its operands' ([`TIME`] for `t`).
    pub fn diff(&mut self, root: Id, v: usize) -> Result<Id, TooLarge> {
        let mut d: HashMap<Id, Id> = HashMap::new();
        for id in self.postorder(root, |id| self.get(id).children()) {
            let of = |k: Id| d[&k];
            let di = match self.get(id) {
                Node::Const(_) => self.c(0.0)?,
                Node::Var(i) => self.c(if i == v { 1.0 } else { 0.0 })?,
                Node::Neg(a) => self.neg(of(a))?,
                Node::Add(a, b) => self.add(of(a), of(b))?,
                Node::Sub(a, b) => self.sub(of(a), of(b))?,
                Node::Mul(a, b) => {
                    let (da, db) = (of(a), of(b));
                    let left = if self.is(da, 0.0) {
                        self.c(0.0)?
                    } else {
                        self.mul(da, b)?
                    };
                    let right = if self.is(db, 0.0) {
                        self.c(0.0)?
                    } else {
                        self.mul(a, db)?
                    };
                    self.add(left, right)?
                }
                Node::Div(a, b) => {
                    let (da, db) = (of(a), of(b));
                    let l = self.mul(da, b)?;
                    let r = self.mul(a, db)?;
                    let top = self.sub(l, r)?;
                    let bottom = self.mul(b, b)?;
                    self.div(top, bottom)?
                }
                Node::Pow(a, e) => match self.constant(e) {
                    // d(a^n) = n a^(n-1) da
                    Some(n) => {
                        let (k, m) = (self.c(n)?, self.c(n - 1.0)?);
                        let p = self.pow(a, m)?;
                        let kp = self.mul(k, p)?;
                        self.mul(kp, of(a))?
                    }
                    // a^e = exp(e ln a)
                    None => {
                        let ln = self.call(Func::Ln, a)?;
                        let l = self.mul(of(e), ln)?;
                        let ea = self.mul(e, of(a))?;
                        let r = self.div(ea, a)?;
                        let s = self.add(l, r)?;
                        self.mul(id, s)?
                    }
                },
                Node::Call(f, a) => {
                    let outer = self.outer(f, a)?;
                    self.mul(outer, of(a))?
                }
                // The derivative of the branch selected.
                Node::Min(a, b) => self.select(a, b, of(a), of(b), true)?,
                Node::Max(a, b) => self.select(a, b, of(a), of(b), false)?,
            };
            d.insert(id, di);
        }
        Ok(d[&root])
    }

    /// `f'(a)`.
    fn outer(&mut self, f: Func, a: Id) -> Result<Id, TooLarge> {
        match f {
            Func::Sin => self.call(Func::Cos, a),
            Func::Cos => {
                let s = self.call(Func::Sin, a)?;
                self.neg(s)
            }
            Func::Tan => {
                let (one, cs) = (self.c(1.0)?, self.call(Func::Cos, a)?);
                let cs2 = self.mul(cs, cs)?;
                self.div(one, cs2)
            }
            Func::Exp => self.call(Func::Exp, a),
            Func::Ln => {
                let one = self.c(1.0)?;
                self.div(one, a)
            }
            Func::Sqrt => {
                let (half, s) = (self.c(0.5)?, self.call(Func::Sqrt, a)?);
                self.div(half, s)
            }
            Func::Abs => self.call(Func::Signum, a),
            Func::Tanh => {
                let (one, th) = (self.c(1.0)?, self.call(Func::Tanh, a)?);
                let th2 = self.mul(th, th)?;
                self.sub(one, th2)
            }
            Func::Signum => self.c(0.0),
        }
    }

    /// `da` where `a` is selected by min (or max) and `db` elsewhere,
    /// written with `signum` so the program needs no branch:
    /// `w = (1 + signum(b - a)) / 2` selects `a` for min when `a < b`.
    fn select(&mut self, a: Id, b: Id, da: Id, db: Id, min: bool) -> Result<Id, TooLarge> {
        if da == db {
            return Ok(da);
        }
        let gap = if min {
            self.sub(b, a)?
        } else {
            self.sub(a, b)?
        };
        // At a tie the weight is 1/2: the mean of the two subgradients.
        let (half, one) = (self.c(0.5)?, self.c(1.0)?);
        let sign = self.call(Func::Signum, gap)?;
        let plus = self.add(one, sign)?;
        let w = self.mul(half, plus)?;
        let wa = self.mul(w, da)?;
        let rest = self.sub(one, w)?;
        let wb = self.mul(rest, db)?;
        self.add(wa, wb)
    }

    /// `root` with every constant sub-expression folded (`g1/2` with a
    /// parameter `g1` becomes one number), so that second derivatives of
    /// a quadratic cost come out as constants.
    pub fn folded(&mut self, root: Id) -> Result<Id, TooLarge> {
        let mut f: HashMap<Id, Id> = HashMap::new();
        for id in self.postorder(root, |id| self.get(id).children()) {
            let of = |k: Id| f[&k];
            let fi = match self.get(id) {
                Node::Const(_) | Node::Var(_) => id,
                Node::Neg(a) => self.neg(of(a))?,
                Node::Add(a, b) => self.add(of(a), of(b))?,
                Node::Sub(a, b) => self.sub(of(a), of(b))?,
                Node::Mul(a, b) => self.mul(of(a), of(b))?,
                Node::Div(a, b) => self.div(of(a), of(b))?,
                Node::Pow(a, b) => self.pow(of(a), of(b))?,
                Node::Call(g, a) => self.call(g, of(a))?,
                Node::Min(a, b) => match (self.constant(of(a)), self.constant(of(b))) {
                    (Some(x), Some(y)) => self.c(x.min(y))?,
                    _ => self.node(Node::Min(of(a), of(b)))?,
                },
                Node::Max(a, b) => match (self.constant(of(a)), self.constant(of(b))) {
                    (Some(x), Some(y)) => self.c(x.max(y))?,
                    _ => self.node(Node::Max(of(a), of(b)))?,
                },
            };
            f.insert(id, fi);
        }
        Ok(f[&root])
    }

    /// Which nodes under `root` read only `t` (and numbers), and read it.
    fn time_only(&self, root: Id) -> HashMap<Id, bool> {
        let mut only: HashMap<Id, bool> = HashMap::new();
        for id in self.postorder(root, |id| self.get(id).children()) {
            let n = self.get(id);
            let o = match (n, n.children()) {
                (Node::Const(_), _) => false,
                (Node::Var(v), _) => v == TIME,
                (_, [Some(a), None]) => only[&a],
                (_, [Some(a), Some(b)]) => {
                    // Each side reads only t or is a number, and one reads t.
                    let (x, y) = (only[&a], only[&b]);
                    let left = x || self.constant(a).is_some();
                    let right = y || self.constant(b).is_some();
                    left && right && (x || y)
                }
                _ => false,
            };
            only.insert(id, o);
        }
        only
    }

    /// Replaces every function call on time alone (`cos(t/20)`) by a slot
    /// variable ([`SLOT`] + its place in `slots`), adding it to `slots`
    /// unless it is there: it is then computed once per instant, however
    /// many derivatives use it. Slots are numbered in the order a reader
    /// meets them, left to right.
    pub fn hoist_time(&mut self, root: Id, slots: &mut Vec<Id>) -> Result<Id, TooLarge> {
        let only = self.time_only(root);
        let hoisted = |g: &Dag, id: Id| matches!(g.get(id), Node::Call(..)) && only[&id];
        let mut h: HashMap<Id, Id> = HashMap::new();
        let kids = |id| match hoisted(self, id) {
            true => [None, None],
            false => self.get(id).children(),
        };
        for id in self.postorder(root, kids) {
            let of = |k: Id| h[&k];
            let hi = if hoisted(self, id) {
                let k = match slots.iter().position(|&s| s == id) {
                    Some(k) => k,
                    None => {
                        slots.push(id);
                        slots.len() - 1
                    }
                };
                self.var(SLOT + k)?
            } else {
                let n = match self.get(id) {
                    n @ (Node::Const(_) | Node::Var(_)) => n,
                    Node::Neg(a) => Node::Neg(of(a)),
                    Node::Call(f, a) => Node::Call(f, of(a)),
                    Node::Add(a, b) => Node::Add(of(a), of(b)),
                    Node::Sub(a, b) => Node::Sub(of(a), of(b)),
                    Node::Mul(a, b) => Node::Mul(of(a), of(b)),
                    Node::Div(a, b) => Node::Div(of(a), of(b)),
                    Node::Pow(a, b) => Node::Pow(of(a), of(b)),
                    Node::Min(a, b) => Node::Min(of(a), of(b)),
                    Node::Max(a, b) => Node::Max(of(a), of(b)),
                };
                self.node(n)?
            };
            h.insert(id, hi);
        }
        Ok(h[&root])
    }

    /// The integer power `a ^ n` is computed by `powi` when `n` is a
    /// small whole number (its exponent node is then not computed).
    fn small_power(&self, e: Id) -> Option<i32> {
        self.constant(e)
            .filter(|n| n.fract() == 0.0 && n.abs() < 64.0)
            .map(|n| n as i32)
    }

    /// `root` as a program computing each node it reaches once, paid
    /// from the budget (an instruction per node).
    pub fn compile(&mut self, root: Id) -> Result<Program, TooLarge> {
        let order = self.postorder(root, |id| match self.get(id) {
            Node::Pow(a, e) if self.small_power(e).is_some() => [Some(a), None],
            n => n.children(),
        });
        self.pay(order.len())?;
        let mut at: HashMap<Id, u32> = HashMap::with_capacity(order.len());
        let mut code = Vec::with_capacity(order.len());
        for (r, &id) in order.iter().enumerate() {
            let reg = |k: Id| at[&k];
            let (op, a, b) = match self.get(id) {
                Node::Const(bits) => (Op::Const(f64::from_bits(bits)), 0, 0),
                Node::Var(TIME) => (Op::Time, 0, 0),
                Node::Var(i) if i >= SLOT => (Op::Slot(i - SLOT), 0, 0),
                Node::Var(i) => (Op::Var(i), 0, 0),
                Node::Neg(a) => (Op::Neg, reg(a), 0),
                Node::Call(f, a) => (Op::Call(f), reg(a), 0),
                Node::Pow(a, e) => match self.small_power(e) {
                    Some(n) => (Op::PowI(n), reg(a), 0),
                    None => (Op::Pow, reg(a), reg(e)),
                },
                Node::Add(a, b) => (Op::Add, reg(a), reg(b)),
                Node::Sub(a, b) => (Op::Sub, reg(a), reg(b)),
                Node::Mul(a, b) => (Op::Mul, reg(a), reg(b)),
                Node::Div(a, b) => (Op::Div, reg(a), reg(b)),
                Node::Min(a, b) => (Op::Min, reg(a), reg(b)),
                Node::Max(a, b) => (Op::Max, reg(a), reg(b)),
            };
            code.push(Instr { op, a, b });
            at.insert(id, r as u32);
        }
        Ok(Program { code })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vars(name: &str) -> Option<usize> {
        match name {
            "t" => Some(TIME),
            "x" => Some(0),
            "y" => Some(1),
            _ => None,
        }
    }

    fn parsed(text: &str) -> Expr {
        super::super::parse(text, &vars, &|_| None).unwrap()
    }

    /// The tree's value, by recursion over the tree: what a program must
    /// compute bit for bit.
    fn by_tree(e: &Expr, t: f64, x: &[f64]) -> f64 {
        let r = |e: &Expr| by_tree(e, t, x);
        match e {
            Expr::Const(v) => *v,
            Expr::Var(TIME) => t,
            Expr::Var(i) => x[*i],
            Expr::Neg(a) => -r(a),
            Expr::Call(f, a) => f.apply(r(a)),
            Expr::Add(a, b) => r(a) + r(b),
            Expr::Sub(a, b) => r(a) - r(b),
            Expr::Mul(a, b) => r(a) * r(b),
            Expr::Div(a, b) => r(a) / r(b),
            Expr::Pow(a, b) => match b.constant() {
                Some(n) if n.fract() == 0.0 && n.abs() < 64.0 => r(a).powi(n as i32),
                _ => r(a).powf(r(b)),
            },
            Expr::Min(a, b) => r(a).min(r(b)),
            Expr::Max(a, b) => r(a).max(r(b)),
        }
    }

    fn run(p: &Program, t: f64, x: &[f64]) -> f64 {
        let mut regs = vec![0.0; p.depth()];
        p.eval(t, x, &mut regs)
    }

    #[test]
    fn a_shared_sub_expression_is_one_node_and_computed_once() {
        let mut g = Dag::new(usize::MAX);
        let e = g.insert(&parsed("sin(x*y) * sin(x*y) + sin(x*y)")).unwrap();
        // x, y, x*y, sin, the product, the sum.
        assert_eq!(g.len(), 6);
        let p = g.compile(e).unwrap();
        assert_eq!(p.depth(), 6);
        let want = (0.3f64 * 0.7).sin() * (0.3f64 * 0.7).sin() + (0.3f64 * 0.7).sin();
        assert_eq!(run(&p, 0.0, &[0.3, 0.7]).to_bits(), want.to_bits());
    }

    #[test]
    fn programs_compute_what_the_tree_computes_bit_for_bit() {
        let texts = [
            "0.5*(x - 2*sin(0.5*t))^2 + 0.2*x*y + 0.3*log(1 + exp(x))",
            "sqrt(1 + x^2) * tanh(y) / (2 + cos(x*t)) - x^y",
            "abs(x - y) + max(x, 2*y) - min(x^2, y) + (x*y)^-3",
            "x*x*x*y*(x*y)*(x*y) / (x*y + t)",
        ];
        for text in texts {
            let e = parsed(text);
            let mut g = Dag::new(usize::MAX);
            let id = g.insert(&e).unwrap();
            let p = g.compile(id).unwrap();
            for (t, x) in [(0.1, [0.7, 1.3]), (2.5, [-0.4, 0.9]), (0.0, [1e-3, 3.0])] {
                let (got, want) = (run(&p, t, &x), by_tree(&e, t, &x));
                assert_eq!(got.to_bits(), want.to_bits(), "{text}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn many_points_at_once_are_each_what_one_point_gives_bit_for_bit() {
        use crate::formula::{Column, LaneScratch, LANES};
        let texts = [
            "0.5*(x - 2*sin(0.5*t))^2 + 0.2*x*y + 0.3*log(1 + exp(x))",
            "sqrt(1 + x^2) * tanh(y) / (2 + cos(x*t)) - x^y",
            "abs(x - y) + max(x, 2*y) - min(x^2, y) + (x*y)^-3 + sin(t)^2",
            "3 + cos(t/2)",
            "x",
        ];
        let mut w = LaneScratch::default();
        for text in texts {
            let mut g = Dag::new(usize::MAX);
            let id = g.insert(&parsed(text)).unwrap();
            let p = g.compile(id).unwrap();
            for n in [1, 7, LANES] {
                let xs: Vec<f64> = (0..n).map(|l| -1.5 + 0.37 * l as f64).collect();
                let ys: Vec<f64> = (0..n).map(|l| 0.2 + (l as f64 * 1.3).sin()).collect();
                let t = 0.7 * n as f64;
                let lanes = p
                    .eval_lanes(t, |v| Column::Points([&xs, &ys][v]), &[], n, &mut w)
                    .to_vec();
                for l in 0..n {
                    let one = run(&p, t, &[xs[l], ys[l]]);
                    assert_eq!(
                        lanes[l].to_bits(),
                        one.to_bits(),
                        "{text} at point {l} of {n}"
                    );
                }
                // A uniform column is the same value at every point.
                let y = Column::Uniform(0.37);
                let lanes = p
                    .eval_lanes(t, |v| [Column::Points(&xs), y][v], &[], n, &mut w)
                    .to_vec();
                for l in 0..n {
                    let one = run(&p, t, &[xs[l], 0.37]);
                    assert_eq!(lanes[l].to_bits(), one.to_bits(), "{text}, uniform y, {l}");
                }
            }
        }
    }

    #[test]
    fn nested_calls_and_long_products_differentiate_twice_in_linear_size() {
        for (n, text) in [
            (500, format!("{}x{}", "sin(".repeat(500), ")".repeat(500))),
            (200, format!("x{}", " * sin(x + y)".repeat(200))),
        ] {
            let mut g = Dag::new(usize::MAX);
            let e = g.insert(&parsed(&text)).unwrap();
            let dx = g.diff(e, 0).unwrap();
            let dxx = g.diff(dx, 0).unwrap();
            let dxy = g.diff(dx, 1).unwrap();
            let dxt = g.diff(dx, TIME).unwrap();
            assert!(g.len() < 40 * n, "{} nodes for n = {n}", g.len());
            for (d, name) in [(dx, "dx"), (dxx, "dxx")] {
                assert!(g.reads(d, 0), "{name} of n = {n} does not read x");
            }
            // The nested sines read x alone; the product reads y too.
            assert_eq!(g.reads(dxy, 0), n == 200, "dxy of n = {n}");
            assert_eq!(g.constant(dxt), Some(0.0));
            // The first derivative against central differences.
            let p = g.compile(e).unwrap();
            let dp = g.compile(dx).unwrap();
            let (x, h) = (0.3, 1e-6);
            let fd = (run(&p, 0.0, &[x + h, 0.2]) - run(&p, 0.0, &[x - h, 0.2])) / (2.0 * h);
            let exact = run(&dp, 0.0, &[x, 0.2]);
            assert!(
                (exact - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                "n = {n}: {exact} vs {fd}"
            );
        }
    }

    #[test]
    fn the_budget_bounds_nodes_and_instructions() {
        let e = parsed(&format!("x{}", " * sin(x + y)".repeat(200)));
        let mut g = Dag::new(300);
        let r = g.insert(&e).and_then(|e| g.diff(e, 0));
        assert_eq!(r, Err(TooLarge));
        assert!(g.len() <= 300);
        let mut g = Dag::new(3);
        let x = g.insert(&parsed("x*y")).unwrap();
        assert_eq!(g.compile(x), Err(TooLarge));
    }

    #[test]
    fn hoisting_numbers_slots_as_a_reader_meets_them() {
        let mut g = Dag::new(usize::MAX);
        let e = g
            .insert(&parsed("x*cos(t/2) + sin(t) + y*cos(t/2) + cos(sin(t))"))
            .unwrap();
        let mut slots = Vec::new();
        let h = g.hoist_time(e, &mut slots).unwrap();
        // cos(t/2), sin(t), cos(sin(t)): the inner sin(t) of the last is
        // inside a slot already, not a slot of its own.
        assert_eq!(slots.len(), 3);
        let p = g.compile(h).unwrap();
        let values: Vec<f64> = slots
            .iter()
            .map(|&s| run(&g.compile(s).unwrap(), 0.4, &[]))
            .collect();
        let mut regs = vec![0.0; p.depth()];
        let got = p.eval_with(0.4, &[1.5, -2.0], &values, &mut regs);
        let want = by_tree(
            &parsed("x*cos(t/2) + sin(t) + y*cos(t/2) + cos(sin(t))"),
            0.4,
            &[1.5, -2.0],
        );
        assert_eq!(got.to_bits(), want.to_bits());
    }
}
