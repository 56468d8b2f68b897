//! The abstract syntax tree of a `.shhs` file. Every node carries its [`Span`].
//!
//! The AST is what the author wrote, nothing resolved: names are strings, numbers are in
//! the unit written. `resolve` turns it into a flat [`crate::graph::BondGraph`].

use crate::source::Span;

#[derive(Clone, Debug)]
pub struct Ident {
    pub name: String,
    pub span: Span,
}

/// `a.b.c`
#[derive(Clone, Debug)]
pub struct Path {
    pub parts: Vec<Ident>,
    pub span: Span,
}

impl Path {
    pub fn text(&self) -> String {
        self.parts
            .iter()
            .map(|p| p.name.as_str())
            .collect::<Vec<_>>()
            .join(".")
    }
}

#[derive(Clone, Debug)]
pub struct File {
    pub uses: Vec<Use>,
    pub components: Vec<Component>,
}

/// `use "lib/hydraulics.shhs"`
#[derive(Clone, Debug)]
pub struct Use {
    pub path: String,
    pub span: Span,
}

/// A `component` (with ports and parameters) or the `model` (the root, no ports).
#[derive(Clone, Debug)]
pub struct Component {
    pub name: Ident,
    pub is_model: bool,
    /// Parameters from the `(…)` list, then `param` statements of the body, in order.
    pub params: Vec<ParamDecl>,
    pub body: Vec<Stmt>,
}

#[derive(Clone, Debug)]
pub struct ParamDecl {
    /// `signal x`: may depend on time, states and signals (a component's command input).
    pub signal: bool,
    pub name: Ident,
    pub unit: Option<UnitExpr>,
    pub default: Option<Expr>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub enum Stmt {
    Port(PortDecl),
    Junction(JunctionDecl),
    Element(ElementDecl),
    Bond(BondDecl),
    Input(InputDecl),
    Map(MapDecl),
    Controller(ControllerDecl),
    Initial(InitialDecl),
    Output(OutputDecl),
    Energy(EnergyDecl),
    Design(DesignDecl),
    Require(RequireDecl),
    Follow(FollowDecl),
    Study(StudyDecl),
    Limit(LimitDecl),
    Instance(InstanceDecl),
}

#[derive(Clone, Debug)]
pub struct PortDecl {
    pub name: Ident,
    pub domain: Ident,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JunctionKind {
    Zero,
    One,
}

#[derive(Clone, Debug)]
pub struct JunctionDecl {
    pub name: Ident,
    pub kind: JunctionKind,
    pub span: Span,
}

/// `element name: Kind(flags…, arg = value…) { law = value … }`
#[derive(Clone, Debug)]
pub struct ElementDecl {
    pub name: Ident,
    pub kind: Ident,
    /// Bare words among the arguments: domains, `through`.
    pub flags: Vec<Ident>,
    /// Named arguments and laws, from the parentheses and the braces alike.
    pub args: Vec<NamedArg>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct NamedArg {
    pub name: Ident,
    pub value: Expr,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arrow {
    /// `a -> b`: positive power flows from a to b.
    Right,
    /// `a <- b`: positive power flows from b to a.
    Left,
}

/// `bond a -> j -> b`: a chain of `ends.len() - 1` bonds.
#[derive(Clone, Debug)]
pub struct BondDecl {
    pub ends: Vec<Path>,
    pub arrows: Vec<Arrow>,
}

#[derive(Clone, Debug)]
pub struct InputDecl {
    pub name: Ident,
    pub source: InputSource,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub enum InputSource {
    Table(TableDecl),
    Expr(Expr),
}

/// `map bsfc = table("bsfc.csv", speed = rpm [rev/min], …, bsfc = g_kWh [g/(kW*h)])`: the
/// last column is the value, the ones before it the axes.
#[derive(Clone, Debug)]
pub struct MapDecl {
    pub name: Ident,
    pub table: TableDecl,
    pub span: Span,
}

/// `table("cycles/udds.csv", time = cycSecs [s], speed = cycMps [m/s])`
#[derive(Clone, Debug)]
pub struct TableDecl {
    pub path: String,
    pub path_span: Span,
    pub columns: Vec<ColumnMap>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct ColumnMap {
    pub name: Ident,
    pub column: Ident,
    pub unit: Option<UnitExpr>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct ControllerDecl {
    pub name: Ident,
    pub stmts: Vec<CtrlStmt>,
}

#[derive(Clone, Debug)]
pub enum CtrlStmt {
    State {
        name: Ident,
        initial: Expr,
        span: Span,
    },
    Der {
        state: Ident,
        value: Expr,
        span: Span,
    },
    Signal {
        name: Ident,
        value: Expr,
        span: Span,
    },
    Param(ParamDecl),
}

#[derive(Clone, Debug)]
pub struct InitialDecl {
    pub target: Path,
    pub value: Expr,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct OutputDecl {
    pub name: Ident,
    pub value: Expr,
    pub span: Span,
}

/// `energy E = integral(P)`: a quadrature state.
#[derive(Clone, Debug)]
pub struct EnergyDecl {
    pub name: Ident,
    pub integrand: Expr,
    pub span: Span,
}

/// `design V_a(min = 8 L, max = 20 L, step = 1 L)`: a parameter the design studies vary.
#[derive(Clone, Debug)]
pub struct DesignDecl {
    pub name: Ident,
    pub args: Vec<NamedArg>,
    pub span: Span,
}

/// `require V_a > 0 L, "…"`: a condition every parameter set must meet.
#[derive(Clone, Debug)]
pub struct RequireDecl {
    pub cond: Expr,
    pub message: Option<String>,
    pub span: Span,
}

/// `follow car.v = cycle.speed by ems.demand holding mp, tm`: what the backward-facing
/// evaluation imposes, what it solves for, and which storages it holds quasi-static.
#[derive(Clone, Debug)]
pub struct FollowDecl {
    pub target: Path,
    pub speed: Expr,
    pub demand: Path,
    /// `min = …, max = …`: the demand's range.
    pub range: Vec<NamedArg>,
    pub holding: Vec<Path>,
    pub span: Span,
}

/// `study(supplied = E_in, delivered = E_out, …)`: the roles of the model's quantities in its
/// design studies.
#[derive(Clone, Debug)]
pub struct StudyDecl {
    pub args: Vec<NamedArg>,
    pub span: Span,
}

/// `limit max(p_acc) <= 40 MPa`: a bound on an output, over the run or at its end.
#[derive(Clone, Debug)]
pub struct LimitDecl {
    pub cond: Expr,
    pub span: Span,
}

/// `mp = Pump(D = 11 cc/rev, …)`
#[derive(Clone, Debug)]
pub struct InstanceDecl {
    pub name: Ident,
    pub component: Ident,
    pub args: Vec<NamedArg>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct Expr {
    pub kind: ExprKind,
    pub span: Span,
    /// The height of the tree below (a leaf is 1): later stages recurse over it, so the
    /// parser refuses an expression deeper than `MAX_DEPTH`.
    pub depth: u32,
}

/// The deepest expression the language takes (a chain `a + b + …` counts one per term).
pub const MAX_DEPTH: u32 = 400;

impl Expr {
    pub fn new(kind: ExprKind, span: Span) -> Expr {
        let d = |e: &Expr| e.depth;
        let below = match &kind {
            ExprKind::Number { .. } | ExprKind::Path(_) => 0,
            ExprKind::Unary(_, a) => d(a),
            ExprKind::Binary(_, a, b) => d(a).max(d(b)),
            ExprKind::Call(_, args) => args.iter().map(d).max().unwrap_or(0),
            ExprKind::If(c, a, b) => d(c).max(d(a)).max(d(b)),
        };
        Expr {
            kind,
            span,
            depth: below + 1,
        }
    }
}

#[derive(Clone, Debug)]
pub enum ExprKind {
    /// A literal in the unit written (converted to SI by `resolve`).
    Number {
        value: f64,
        unit: Option<UnitExpr>,
    },
    Path(Path),
    Unary(UnOp, Box<Expr>),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    Call(Ident, Vec<Expr>),
    If(Box<Expr>, Box<Expr>, Box<Expr>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum UnOp {
    Neg,
    Not,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
    And,
    Or,
}

impl BinOp {
    pub fn symbol(self) -> &'static str {
        use BinOp::*;
        match self {
            Add => "+",
            Sub => "-",
            Mul => "*",
            Div => "/",
            Pow => "^",
            Lt => "<",
            Le => "<=",
            Gt => ">",
            Ge => ">=",
            Eq => "==",
            Ne => "!=",
            And => "and",
            Or => "or",
        }
    }
    pub fn is_comparison(self) -> bool {
        matches!(
            self,
            BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge | BinOp::Eq | BinOp::Ne
        )
    }
    pub fn is_logical(self) -> bool {
        matches!(self, BinOp::And | BinOp::Or)
    }
}

/// A unit as written: `N*m*s`, `cc/rev`, `m/s^2`.
#[derive(Clone, Debug)]
pub enum UnitExpr {
    Name(Ident),
    Pow(Box<UnitExpr>, i32, Span),
    Mul(Box<UnitExpr>, Box<UnitExpr>),
    Div(Box<UnitExpr>, Box<UnitExpr>),
}

impl UnitExpr {
    pub fn span(&self) -> Span {
        match self {
            UnitExpr::Name(i) => i.span,
            UnitExpr::Pow(_, _, s) => *s,
            UnitExpr::Mul(a, b) | UnitExpr::Div(a, b) => a.span().to(b.span()),
        }
    }
}
