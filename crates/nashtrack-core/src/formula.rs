//! Cost formulas: parsed by `evalexpr` (its operator tree only; we
//! evaluate it ourselves), differentiated symbolically on a graph of
//! shared sub-expressions ([`dag`]), and compiled to a small program for
//! the correction step's inner loop.
//!
//! A formula may use `+ - * / ^`, parentheses, numbers, named constants,
//! the variables the caller names (`t` and the strategy variables), and the
//! functions `sin cos tan exp log (= ln) sqrt abs tanh min max`. Every
//! derivative is exact where it exists: `abs`, `min` and `max` take the
//! derivative of the branch they select (the subgradient at a tie).

use std::fmt;

pub mod dag;
mod parser;
pub mod trig;

pub use dag::{Dag, Id};
pub use parser::parse;

/// A unary function a formula may call.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Func {
    /// `sin`.
    Sin,
    /// `cos`.
    Cos,
    /// `tan`.
    Tan,
    /// `exp`.
    Exp,
    /// The natural logarithm (`log` or `ln`).
    Ln,
    /// `sqrt`.
    Sqrt,
    /// `abs`.
    Abs,
    /// `tanh`.
    Tanh,
    /// The derivative of `abs`: -1, 0 or 1.
    Signum,
}

impl Func {
    fn parse(name: &str) -> Option<Func> {
        Some(match name {
            "sin" => Func::Sin,
            "cos" => Func::Cos,
            "tan" => Func::Tan,
            "exp" => Func::Exp,
            "log" | "ln" => Func::Ln,
            "sqrt" => Func::Sqrt,
            "abs" => Func::Abs,
            "tanh" => Func::Tanh,
            _ => return None,
        })
    }

    fn apply(self, x: f64) -> f64 {
        match self {
            Func::Sin => trig::sin(x),
            Func::Cos => trig::cos(x),
            Func::Tan => x.tan(),
            Func::Exp => x.exp(),
            Func::Ln => x.ln(),
            Func::Sqrt => x.sqrt(),
            Func::Abs => x.abs(),
            Func::Tanh => x.tanh(),
            Func::Signum => {
                if x > 0.0 {
                    1.0
                } else if x < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
        }
    }
}

/// The variable number of time `t`; every other number indexes the
/// strategy profile `x` given to [`Program::eval`].
pub const TIME: usize = usize::MAX;

/// Variable numbers from here on stand for hoisted sub-expressions of
/// time alone ([`dag::Dag::hoist_time`]): `SLOT + k` is slot `k`.
pub const SLOT: usize = usize::MAX / 2;

/// The longest formula accepted, in bytes.
pub const MAX_FORMULA_BYTES: usize = 16 * 1024;

/// The deepest a formula may nest: parentheses inside each other, signs
/// in a row, and the depth of its operator tree (a sum or product of `n`
/// terms nests `n` deep). Every pass over a formula is recursive, so this
/// bounds the stack they take (well inside a 2 MiB thread stack).
pub const MAX_DEPTH: usize = 1000;

/// The most nodes and instructions the derivatives of one player's cost
/// may take ([`Dag`]'s budget: the graph's nodes, each sub-expression
/// once, and the instructions of the compiled programs): past it the
/// cost is refused, in bounded time and memory. Sharing keeps a
/// derivative's graph within a small multiple of its formula's, so only
/// a game with many large programs (a Jacobian of many entries, each a
/// long formula) comes near it.
pub const MAX_DERIVATIVE_NODES: usize = 2_000_000;

/// The functions a formula may call, for error messages.
pub const FUNCTIONS: &str = "sin cos tan exp log ln sqrt abs tanh min max";

/// An expression over numbered variables.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// A number.
    Const(f64),
    /// Variable number `i` ([`TIME`] for `t`, [`SLOT`] and above for hoisted slots).
    Var(usize),
    /// `-a`.
    Neg(Box<Expr>),
    /// `a + b`.
    Add(Box<Expr>, Box<Expr>),
    /// `a - b`.
    Sub(Box<Expr>, Box<Expr>),
    /// `a * b`.
    Mul(Box<Expr>, Box<Expr>),
    /// `a / b`.
    Div(Box<Expr>, Box<Expr>),
    /// `a ^ b`.
    Pow(Box<Expr>, Box<Expr>),
    /// A unary function applied to `a`.
    Call(Func, Box<Expr>),
    /// `min(a, b)`.
    Min(Box<Expr>, Box<Expr>),
    /// `max(a, b)`.
    Max(Box<Expr>, Box<Expr>),
}

/// Why a formula was refused, and where (1-based column, when known).
#[derive(Clone, Debug, PartialEq)]
pub struct FormulaError {
    /// The 1-based column of the problem, when it is known.
    pub column: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for FormulaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.column {
            Some(c) => write!(f, "column {c}: {}", self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

// Smart constructors that fold constants, so derivatives stay small.
fn c(v: f64) -> Expr {
    Expr::Const(v)
}
fn b(e: Expr) -> Box<Expr> {
    Box::new(e)
}

fn add(x: Expr, y: Expr) -> Expr {
    match (x, y) {
        (Expr::Const(a), Expr::Const(b2)) => c(a + b2),
        (Expr::Const(0.0), e) | (e, Expr::Const(0.0)) => e,
        (x, y) => Expr::Add(b(x), b(y)),
    }
}
fn sub(x: Expr, y: Expr) -> Expr {
    match (x, y) {
        (Expr::Const(a), Expr::Const(b2)) => c(a - b2),
        (e, Expr::Const(0.0)) => e,
        (Expr::Const(0.0), e) => neg(e),
        (x, y) => Expr::Sub(b(x), b(y)),
    }
}
fn mul(x: Expr, y: Expr) -> Expr {
    match (x, y) {
        (Expr::Const(a), Expr::Const(b2)) => c(a * b2),
        (Expr::Const(0.0), _) | (_, Expr::Const(0.0)) => c(0.0),
        (Expr::Const(1.0), e) | (e, Expr::Const(1.0)) => e,
        // a (b e) = (a b) e: one multiplication fewer per evaluation.
        (Expr::Const(a), Expr::Mul(l, r)) | (Expr::Mul(l, r), Expr::Const(a))
            if l.constant().is_some() =>
        {
            mul(c(a * l.constant().unwrap_or(1.0)), *r)
        }
        (x, y) => Expr::Mul(b(x), b(y)),
    }
}
fn div(x: Expr, y: Expr) -> Expr {
    match (x, y) {
        (Expr::Const(a), Expr::Const(b2)) => c(a / b2),
        (Expr::Const(0.0), _) => c(0.0),
        (e, Expr::Const(1.0)) => e,
        (x, y) => Expr::Div(b(x), b(y)),
    }
}
fn neg(x: Expr) -> Expr {
    match x {
        Expr::Const(a) => c(-a),
        Expr::Neg(e) => *e,
        e => Expr::Neg(b(e)),
    }
}
fn call(f: Func, x: Expr) -> Expr {
    match x {
        Expr::Const(a) => c(f.apply(a)),
        e => Expr::Call(f, b(e)),
    }
}

impl Expr {
    /// Whether the expression reads variable `v`.
    pub fn reads(&self, v: usize) -> bool {
        match self {
            Expr::Const(_) => false,
            Expr::Var(i) => *i == v,
            Expr::Neg(a) | Expr::Call(_, a) => a.reads(v),
            Expr::Add(a, b2)
            | Expr::Sub(a, b2)
            | Expr::Mul(a, b2)
            | Expr::Div(a, b2)
            | Expr::Pow(a, b2)
            | Expr::Min(a, b2)
            | Expr::Max(a, b2) => a.reads(v) || b2.reads(v),
        }
    }

    /// The constant value, if the expression is one.
    pub fn constant(&self) -> Option<f64> {
        match self {
            Expr::Const(v) => Some(*v),
            _ => None,
        }
    }

    /// The same expression with every constant sub-expression folded
    /// (`g1/2` with a parameter `g1` becomes one number), so that second
    /// derivatives of a quadratic cost come out as constants.
    pub fn folded(self) -> Expr {
        match self {
            Expr::Const(_) | Expr::Var(_) => self,
            Expr::Neg(a) => neg(a.folded()),
            Expr::Add(a, b2) => add(a.folded(), b2.folded()),
            Expr::Sub(a, b2) => sub(a.folded(), b2.folded()),
            Expr::Mul(a, b2) => mul(a.folded(), b2.folded()),
            Expr::Div(a, b2) => div(a.folded(), b2.folded()),
            Expr::Pow(a, b2) => Expr::Pow(b(a.folded()), b(b2.folded())).simplified(),
            Expr::Call(f, a) => call(f, a.folded()),
            Expr::Min(a, b2) => match (a.folded(), b2.folded()) {
                (Expr::Const(x), Expr::Const(y)) => c(x.min(y)),
                (x, y) => Expr::Min(b(x), b(y)),
            },
            Expr::Max(a, b2) => match (a.folded(), b2.folded()) {
                (Expr::Const(x), Expr::Const(y)) => c(x.max(y)),
                (x, y) => Expr::Max(b(x), b(y)),
            },
        }
    }

    /// Constant folding of a freshly built node.
    fn simplified(self) -> Expr {
        match self {
            Expr::Pow(a, e) => match (a.constant(), e.constant()) {
                (Some(x), Some(y)) => c(x.powf(y)),
                (_, Some(0.0)) => c(1.0),
                (_, Some(1.0)) => *a,
                _ => Expr::Pow(a, e),
            },
            e => e,
        }
    }

    /// The expression as a program (each distinct sub-expression
    /// computed once).
    pub fn compile(&self) -> Program {
        let mut g = Dag::new(usize::MAX);
        // Without a budget nothing is too large.
        g.insert(self)
            .and_then(|id| g.compile(id))
            .unwrap_or(Program {
                code: vec![Instr {
                    op: Op::Const(f64::NAN),
                    a: 0,
                    b: 0,
                }],
            })
    }
}

/// A derivative that would build more nodes than its budget allows
/// ([`Dag`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TooLarge;

/// The operation of an [`Instr`], on its operands `a` and `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Op {
    /// A number.
    Const(f64),
    /// `x[i]`.
    Var(usize),
    /// `t`.
    Time,
    /// A hoisted sub-expression of time alone.
    Slot(usize),
    /// `-a`.
    Neg,
    /// `a + b`.
    Add,
    /// `a - b`.
    Sub,
    /// `a * b`.
    Mul,
    /// `a / b`.
    Div,
    /// `a ^ b`.
    Pow,
    /// `a` to an integer power.
    PowI(i32),
    /// The smaller of `a` and `b`.
    Min,
    /// The larger of `a` and `b`.
    Max,
    /// A unary function of `a`.
    Call(Func),
}

/// One instruction of a [`Program`]: `op` on the registers `a` and `b`
/// (those it reads), its result in the register of its own place.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instr {
    op: Op,
    a: u32,
    b: u32,
}

/// A compiled formula: one instruction per distinct sub-expression,
/// operands before the instructions that read them; the last is the
/// value.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    code: Vec<Instr>,
}

impl Program {
    /// Whether the value reads `t` or a slot (an input, a hoisted term of
    /// time): when it reads neither it is a function of the variables
    /// alone, the same at every instant.
    pub fn reads_time_or_slots(&self) -> bool {
        self.code
            .iter()
            .any(|i| matches!(i.op, Op::Time | Op::Slot(_)))
    }

    /// Whether the value reads a slot.
    pub fn reads_slots(&self) -> bool {
        self.code.iter().any(|i| matches!(i.op, Op::Slot(_)))
    }

    /// How many registers [`Program::eval`] needs (one per instruction).
    pub fn depth(&self) -> usize {
        self.code.len()
    }

    /// The value at time `t` and profile `vars`, using `regs` (at least
    /// [`Program::depth`] long) as scratch.
    pub fn eval(&self, t: f64, vars: &[f64], regs: &mut [f64]) -> f64 {
        self.eval_with(t, vars, &[], regs)
    }

    /// As [`Program::eval`], with the values of the hoisted slots.
    pub fn eval_with(&self, t: f64, vars: &[f64], slots: &[f64], regs: &mut [f64]) -> f64 {
        let regs = &mut regs[..self.code.len()];
        for (r, ins) in self.code.iter().enumerate() {
            let (a, b2) = (ins.a as usize, ins.b as usize);
            regs[r] = match ins.op {
                Op::Const(v) => v,
                Op::Var(i) => vars[i],
                Op::Time => t,
                Op::Slot(k) => slots[k],
                Op::Neg => -regs[a],
                Op::Call(f) => f.apply(regs[a]),
                Op::PowI(k) => regs[a].powi(k),
                Op::Add => regs[a] + regs[b2],
                Op::Sub => regs[a] - regs[b2],
                Op::Mul => regs[a] * regs[b2],
                Op::Div => regs[a] / regs[b2],
                Op::Pow => regs[a].powf(regs[b2]),
                Op::Min => regs[a].min(regs[b2]),
                Op::Max => regs[a].max(regs[b2]),
            };
        }
        regs.last().copied().unwrap_or(0.0)
    }

    /// The program at `n <= LANES` points at once ([`LANES`]): variable
    /// `v` of point `l` is `col(v)[l]`, every point at the same `t` and
    /// hoisted `slots` ([`Program::eval_with`]); a uniform column is one
    /// value for all. Each
    /// point's value is [`Program::eval`]'s bit for bit: the same
    /// operations on the same operands, one instruction over all points
    /// before the next (so that the loops vectorise). An instruction
    /// reading no variable is computed once, a variable is read from its
    /// column where it is: neither is copied to every point.
    pub fn eval_lanes<'a, 'w>(
        &self,
        t: f64,
        col: impl Fn(usize) -> Column<'a>,
        slots: &[f64],
        n: usize,
        w: &'w mut LaneScratch,
    ) -> &'w [f64] {
        crate::simd::wide(EvalLanes {
            program: self,
            t,
            col,
            slots,
            n,
            w,
        })
    }

    /// [`Program::eval_lanes`], inlined into its AVX2 copy.
    #[inline(always)]
    fn lanes<'a, 'w>(
        &self,
        t: f64,
        col: impl Fn(usize) -> Column<'a>,
        slots: &[f64],
        n: usize,
        w: &'w mut LaneScratch,
    ) -> &'w [f64] {
        let len = self.code.len();
        assert!(n <= LANES, "at most LANES points at once");
        if w.regs.len() < len.max(1) * LANES {
            w.regs.resize(len.max(1) * LANES, 0.0);
        }
        w.src.clear();
        for (r, ins) in self.code.iter().enumerate() {
            let (a, b) = (ins.a as usize, ins.b as usize);
            let (before, rest) = w.regs.split_at_mut(r * LANES);
            let out = &mut rest[..n];
            let src = &w.src;
            let operand = |k: usize| match src[k] {
                Src::Reg => Column::Points(&before[k * LANES..k * LANES + n]),
                Src::Col(v) => col(v),
                Src::Uniform(v) => Column::Uniform(v),
            };
            let made = match ins.op {
                Op::Const(v) => Src::Uniform(v),
                Op::Time => Src::Uniform(t),
                Op::Slot(k) => Src::Uniform(slots[k]),
                Op::Var(v) => match col(v) {
                    Column::Points(_) => Src::Col(v),
                    Column::Uniform(x) => Src::Uniform(x),
                },
                op @ (Op::Neg | Op::Call(_) | Op::PowI(_)) => match operand(a) {
                    Column::Uniform(x) => Src::Uniform(scalar(op, x, 0.0)),
                    Column::Points(x) => {
                        match op {
                            Op::Neg => unary(out, x, |p| -p),
                            Op::Call(Func::Sin) => trig::sin_each(out, x),
                            Op::Call(Func::Cos) => trig::cos_each(out, x),
                            Op::Call(f) => unary(out, x, |p| f.apply(p)),
                            Op::PowI(k) => unary(out, x, |p| p.powi(k)),
                            _ => unreachable!("unary"),
                        }
                        Src::Reg
                    }
                },
                op => match (operand(a), operand(b)) {
                    (Column::Uniform(x), Column::Uniform(y)) => Src::Uniform(scalar(op, x, y)),
                    (x, y) => {
                        match op {
                            Op::Add => binary(out, x, y, |p, q| p + q),
                            Op::Sub => binary(out, x, y, |p, q| p - q),
                            Op::Mul => binary(out, x, y, |p, q| p * q),
                            Op::Div => binary(out, x, y, |p, q| p / q),
                            Op::Pow => binary(out, x, y, f64::powf),
                            Op::Min => binary(out, x, y, f64::min),
                            Op::Max => binary(out, x, y, f64::max),
                            _ => unreachable!("handled above"),
                        }
                        Src::Reg
                    }
                },
            };
            w.src.push(made);
        }
        // The value: the last register, filled when it is not one.
        let last = len.max(1) - 1;
        let out = &mut w.regs[last * LANES..last * LANES + n];
        match w.src.last().copied().unwrap_or(Src::Uniform(0.0)) {
            Src::Reg => {}
            Src::Uniform(v) => out.fill(v),
            Src::Col(v) => match col(v) {
                Column::Points(x) => out.copy_from_slice(&x[..n]),
                Column::Uniform(x) => out.fill(x),
            },
        }
        out
    }
}

/// [`Program::eval_lanes`]'s arguments, run by [`crate::simd::wide`].
struct EvalLanes<'p, 's, 'w, C> {
    program: &'p Program,
    t: f64,
    col: C,
    slots: &'s [f64],
    n: usize,
    w: &'w mut LaneScratch,
}

impl<'a, 'w, C: Fn(usize) -> Column<'a>> crate::simd::Kernel for EvalLanes<'_, '_, 'w, C> {
    type Out = &'w [f64];
    #[inline(always)]
    fn run(self) -> &'w [f64] {
        let EvalLanes {
            program,
            t,
            col,
            slots,
            n,
            w,
        } = self;
        program.lanes(t, col, slots, n, w)
    }
}

/// Where an instruction's points are in [`Program::eval_lanes`].
#[derive(Clone, Copy, Debug)]
enum Src {
    /// Its own register.
    Reg,
    /// A variable's column.
    Col(usize),
    /// One value for every point.
    Uniform(f64),
}

/// A variable's values in [`Program::eval_lanes`] (and an operand's):
/// one per point, or one for all.
#[derive(Clone, Copy, Debug)]
pub enum Column<'a> {
    /// Point `l`'s value is the `l`-th (at least as many as points).
    Points(&'a [f64]),
    /// The same value at every point.
    Uniform(f64),
}

/// The most points [`Program::eval_lanes`] takes at once.
pub const LANES: usize = 128;

/// Scratch of [`Program::eval_lanes`]: a register of [`LANES`] points
/// per instruction.
#[derive(Clone, Debug, Default)]
pub struct LaneScratch {
    regs: Vec<f64>,
    src: Vec<Src>,
}

/// `op` on `a` (and `b`), as [`Program::eval_with`] computes it.
fn scalar(op: Op, a: f64, b: f64) -> f64 {
    match op {
        Op::Neg => -a,
        Op::Call(f) => f.apply(a),
        Op::PowI(k) => a.powi(k),
        Op::Add => a + b,
        Op::Sub => a - b,
        Op::Mul => a * b,
        Op::Div => a / b,
        Op::Pow => a.powf(b),
        Op::Min => a.min(b),
        Op::Max => a.max(b),
        Op::Const(v) => v,
        Op::Var(_) | Op::Time | Op::Slot(_) => f64::NAN,
    }
}

#[inline(always)]
fn unary(out: &mut [f64], a: &[f64], f: impl Fn(f64) -> f64) {
    let n = out.len();
    let a = &a[..n];
    for l in 0..n {
        out[l] = f(a[l]);
    }
}

/// `f` over the points of `a` and `b`, one of them possibly uniform.
#[inline(always)]
fn binary(out: &mut [f64], a: Column<'_>, b: Column<'_>, f: impl Fn(f64, f64) -> f64) {
    let n = out.len();
    match (a, b) {
        (Column::Points(a), Column::Points(b)) => {
            let (a, b) = (&a[..n], &b[..n]);
            for l in 0..n {
                out[l] = f(a[l], b[l]);
            }
        }
        (Column::Points(a), Column::Uniform(q)) => {
            let a = &a[..n];
            for l in 0..n {
                out[l] = f(a[l], q);
            }
        }
        (Column::Uniform(p), Column::Points(b)) => {
            let b = &b[..n];
            for l in 0..n {
                out[l] = f(p, b[l]);
            }
        }
        (Column::Uniform(p), Column::Uniform(q)) => out.fill(f(p, q)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vars(name: &str) -> Option<usize> {
        match name {
            "t" => Some(TIME),
            "x" => Some(1),
            "y" => Some(2),
            _ => None,
        }
    }

    fn consts(name: &str) -> Option<f64> {
        (name == "w").then_some(0.5)
    }

    fn p(text: &str) -> Result<Expr, FormulaError> {
        parse(text, &vars, &consts)
    }

    fn at(e: &Expr, v: &[f64]) -> f64 {
        let prog = e.compile();
        let mut regs = vec![0.0; prog.depth()];
        prog.eval(v[0], v, &mut regs)
    }

    /// The derivative of `e` along `vars` in turn, as a tree.
    fn diff(e: &Expr, vars: &[usize]) -> (Dag, Id) {
        let mut g = Dag::new(usize::MAX);
        let mut id = g.insert(e).unwrap();
        for &v in vars {
            id = g.diff(id, v).unwrap();
        }
        (g, id)
    }

    fn at_id(g: &mut Dag, id: Id, v: &[f64]) -> f64 {
        let prog = g.compile(id).unwrap();
        let mut regs = vec![0.0; prog.depth()];
        prog.eval(v[0], v, &mut regs)
    }

    #[test]
    fn formulas_evaluate_like_rust() {
        let v = [0.3, 1.7, -0.4];
        let cases: [(&str, f64); 6] = [
            (
                "0.5*(x - 2*sin(w*t))^2",
                0.5 * (1.7 - 2.0 * (0.5f64 * 0.3).sin()).powi(2),
            ),
            ("log(1 + exp(x)) - y", (1.0 + 1.7f64.exp()).ln() + 0.4),
            (
                "sqrt(abs(y)) + tanh(x*y)",
                0.4f64.sqrt() + (1.7f64 * -0.4).tanh(),
            ),
            ("min(x, y) + max(x, y) + tan(t)", 1.7 - 0.4 + 0.3f64.tan()),
            ("-x^2 + x^0.5", -(1.7f64.powi(2)) + 1.7f64.powf(0.5)),
            (
                "2^x / 3 + cos(t) - -y",
                2f64.powf(1.7) / 3.0 + 0.3f64.cos() + -0.4,
            ),
        ];
        for (text, want) in cases {
            let got = at(&p(text).unwrap(), &v);
            assert!((got - want).abs() < 1e-12, "{text}: {got} vs {want}");
        }
    }

    #[test]
    fn bad_formulas_name_the_place() {
        let e = p("x + z").unwrap_err();
        assert_eq!(
            (e.column, e.message.as_str()),
            (Some(5), "unknown variable `z`")
        );
        let e = p("x + foo(y)").unwrap_err();
        assert_eq!(e.column, Some(5));
        assert!(e.message.contains("unknown function `foo`"), "{e}");
        let e = p("x * (y + 1").unwrap_err();
        assert_eq!(e.column, Some(5), "{e}");
        let e = p("x + y)").unwrap_err();
        assert_eq!(e.column, Some(6), "{e}");
        let e = p("x * * y").unwrap_err();
        assert_eq!(e.column, Some(5), "{e}");
        let e = p("max(x)").unwrap_err();
        assert!(e.message.contains("takes 2 argument(s), got 1"), "{e}");
        assert!(p("x == y").unwrap_err().message.contains("not allowed"));
    }

    #[test]
    fn derivatives_match_central_differences() {
        let texts = [
            "0.5*(x - 2*sin(w*t))^2 + 0.2*x*y + 0.3*log(1 + exp(x))",
            "sqrt(1 + x^2) * tanh(y) / (2 + cos(x*t))",
            "abs(x - y) + max(x, 2*y) - min(x^2, y)",
            "x^y + exp(-t*x) + tan(0.3*y)",
        ];
        let v = [0.7, 1.3, 0.45];
        for text in texts {
            let e = p(text).unwrap();
            for var in 0..3 {
                let (mut g, d) = diff(&e, &[if var == 0 { TIME } else { var }]);
                let h = 1e-6;
                let (mut hi, mut lo) = (v, v);
                hi[var] += h;
                lo[var] -= h;
                let fd = (at(&e, &hi) - at(&e, &lo)) / (2.0 * h);
                let exact = at_id(&mut g, d, &v);
                assert!(
                    (exact - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "{text} d/d{var}: {exact} vs {fd}"
                );
            }
        }
    }

    #[test]
    fn a_quadratic_has_constant_second_derivatives() {
        let e = p("0.5*x^2 + 0.3*x*y - w*x*sin(t)").unwrap();
        let (g, dxx) = diff(&e, &[1, 1]);
        assert_eq!(g.constant(dxx), Some(1.0));
        assert!(!g.reads(dxx, TIME));
        let (mut g, dxy) = diff(&e, &[1, 2]);
        let dxy = g.folded(dxy).unwrap();
        assert_eq!(g.constant(dxy), Some(0.3));
        let (g, dx) = diff(&e, &[1]);
        assert!(g.reads(dx, TIME));
    }
}
