//! Resolved expressions: every name replaced by a [`Ref`] into the bond graph, every
//! number in SI. This is the input of the equations stage.

use crate::ast::BinOp;
use crate::units::Dim;

/// A resolved expression tree. Numbers are SI.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// An SI value; `Some(dim)` if a unit was written, `None` for a bare number.
    Num(f64, Option<Dim>),
    /// A name: a parameter, a variable, an input, a signal …
    Ref(Ref),
    /// −x.
    Neg(Box<Expr>),
    /// not x (1 or 0).
    Not(Box<Expr>),
    /// An operator of two operands.
    Bin(BinOp, Box<Expr>, Box<Expr>),
    /// A built-in function.
    Call(Func, Vec<Expr>),
    /// Map `0` of the graph (`BondGraph::maps`) at its axes' values.
    Map(u32, Vec<Expr>),
    /// `if c then a else b`.
    If(Box<Expr>, Box<Expr>, Box<Expr>),
}

/// The power variables of an element or bond a law may name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Var {
    /// `e`
    Effort,
    /// `f`
    Flow,
    /// `q`: the displacement (∫f dt) of a C.
    Displacement,
    /// `p`: the momentum (∫e dt) of an I.
    Momentum,
}

impl Var {
    /// Its letter in names (`mp.leak.f`).
    pub fn letter(self) -> &'static str {
        match self {
            Var::Effort => "e",
            Var::Flow => "f",
            Var::Displacement => "q",
            Var::Momentum => "p",
        }
    }
    /// The variable a letter names.
    pub fn from_letter(s: &str) -> Option<Var> {
        Some(match s {
            "e" => Var::Effort,
            "f" => Var::Flow,
            "q" => Var::Displacement,
            "p" => Var::Momentum,
            _ => return None,
        })
    }
}

/// What a name in an expression stands for. Indices are into the `BondGraph`'s vectors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Ref {
    /// `t`.
    Time,
    /// A parameter.
    Param(u32),
    /// A power variable of an element (1-ports: its bond; junctions: the common variable).
    Var(u32, Var),
    /// The effort or flow of a bond (what `instance.port.e` names).
    Bond(u32, Var),
    /// Column `1` of input `0` (expression inputs have one column, 0).
    Input(u32, u32),
    /// A controller's signal.
    Signal(u32),
    /// A controller's state.
    State(u32),
    /// An output.
    Output(u32),
    /// An energy (its integral so far).
    Energy(u32),
}

named_enum! {
    /// A function of the language, by the name it is called with.
    pub enum Func, fn name {
        Sqrt => "sqrt",
        Abs => "abs",
        Min => "min",
        Max => "max",
        Clamp => "clamp",
        Exp => "exp",
        Ln => "ln",
        Log10 => "log10",
        Sin => "sin",
        Cos => "cos",
        Tan => "tan",
        Tanh => "tanh",
        Atan => "atan",
        Sign => "sign",
        Step => "step",
        /// A signed square root made linear near 0 (`Func::signature`).
        SqrtReg => "sqrt_reg",
        SmoothStep => "smooth_step",
    }
}

impl Func {
    /// The function called `s`.
    pub fn from_name(s: &str) -> Option<Func> {
        Func::ALL.iter().copied().find(|f| f.name() == s)
    }
    /// How many arguments it takes.
    pub fn arity(self) -> usize {
        use Func::*;
        match self {
            Min | Max | SqrtReg | SmoothStep => 2,
            Clamp => 3,
            _ => 1,
        }
    }
    /// What it computes, for messages and the README.
    pub fn signature(self) -> &'static str {
        use Func::*;
        match self {
            Min => "min(a, b)",
            Max => "max(a, b)",
            Clamp => "clamp(x, lo, hi)",
            SqrtReg => {
                "sqrt_reg(x, x0): x/(x²+x0²)^¼, a signed square root made linear for |x| < x0"
            }
            SmoothStep => "smooth_step(x, w): ½(1 + tanh(x/w))",
            Step => "step(x): 1 where x ≥ 0, else 0",
            Sign => "sign(x): -1, 0 or 1",
            _ => "f(x)",
        }
    }
}

impl Expr {
    /// Every reference in the expression, in order.
    pub fn refs(&self, out: &mut Vec<Ref>) {
        match self {
            Expr::Num(..) => {}
            Expr::Ref(r) => out.push(*r),
            Expr::Neg(a) | Expr::Not(a) => a.refs(out),
            Expr::Bin(_, a, b) => {
                a.refs(out);
                b.refs(out);
            }
            Expr::Call(_, args) | Expr::Map(_, args) => args.iter().for_each(|a| a.refs(out)),
            Expr::If(c, a, b) => {
                c.refs(out);
                a.refs(out);
                b.refs(out);
            }
        }
    }

    /// Rewrite every reference in place.
    pub fn map_refs(&mut self, f: &mut impl FnMut(Ref) -> Ref) {
        match self {
            Expr::Num(..) => {}
            Expr::Ref(r) => *r = f(*r),
            Expr::Neg(a) | Expr::Not(a) => a.map_refs(f),
            Expr::Bin(_, a, b) => {
                a.map_refs(f);
                b.map_refs(f);
            }
            Expr::Call(_, args) | Expr::Map(_, args) => args.iter_mut().for_each(|a| a.map_refs(f)),
            Expr::If(c, a, b) => {
                c.map_refs(f);
                a.map_refs(f);
                b.map_refs(f);
            }
        }
    }

    /// The value, if the expression holds numbers only.
    pub fn constant(&self) -> Option<f64> {
        self.value_with(&|_| None)
    }

    /// The value, with `leaf` giving each reference's (`None` where it has none).
    pub fn value_with(&self, leaf: &dyn Fn(Ref) -> Option<f64>) -> Option<f64> {
        let v = |e: &Expr| e.value_with(leaf);
        Some(match self {
            Expr::Num(v, _) => *v,
            Expr::Ref(r) => leaf(*r)?,
            Expr::Neg(a) => -v(a)?,
            Expr::Not(a) => f64::from(v(a)? == 0.0),
            Expr::Bin(op, a, b) => eval_bin(*op, v(a)?, v(b)?),
            Expr::Call(f, args) => {
                let x: Option<Vec<f64>> = args.iter().map(v).collect();
                eval_func(*f, &x?)
            }
            // A map's data is the graph's; the equations stage folds constant calls.
            Expr::Map(..) => return None,
            Expr::If(c, a, b) => {
                if v(c)? != 0.0 {
                    v(a)?
                } else {
                    v(b)?
                }
            }
        })
    }
}

/// The meaning of a binary operator on numbers (booleans are 0 and 1).
pub fn eval_bin(op: BinOp, a: f64, b: f64) -> f64 {
    use BinOp::*;
    match op {
        Add => a + b,
        Sub => a - b,
        Mul => a * b,
        Div => a / b,
        Pow => a.powf(b),
        Lt => f64::from(a < b),
        Le => f64::from(a <= b),
        Gt => f64::from(a > b),
        Ge => f64::from(a >= b),
        Eq => f64::from(a == b),
        Ne => f64::from(a != b),
        And => f64::from(a != 0.0 && b != 0.0),
        Or => f64::from(a != 0.0 || b != 0.0),
    }
}

/// The meaning of a built-in function. `args.len()` is the function's arity.
pub fn eval_func(f: Func, a: &[f64]) -> f64 {
    use Func::*;
    match f {
        Sqrt => a[0].sqrt(),
        Abs => a[0].abs(),
        Min => a[0].min(a[1]),
        Max => a[0].max(a[1]),
        Clamp => a[0].max(a[1]).min(a[2]),
        Exp => a[0].exp(),
        Ln => a[0].ln(),
        Log10 => a[0].log10(),
        Sin => a[0].sin(),
        Cos => a[0].cos(),
        Tan => a[0].tan(),
        Tanh => a[0].tanh(),
        Atan => a[0].atan(),
        Sign => {
            if a[0] > 0.0 {
                1.0
            } else if a[0] < 0.0 {
                -1.0
            } else {
                0.0
            }
        }
        Step => f64::from(a[0] >= 0.0),
        SqrtReg => a[0] / (a[0] * a[0] + a[1] * a[1]).sqrt().sqrt(),
        SmoothStep => 0.5 * (1.0 + (a[0] / a[1]).tanh()),
    }
}
