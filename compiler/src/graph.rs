//! The flat bond graph: what `resolve` produces and `causality` consumes.
//!
//! Components are expanded (hierarchical names such as `mp.leak`), ports are joined into
//! plain bonds, every number is SI, every bond has a domain, every expression is typed.

use crate::ast::BinOp;
use crate::expr::{Expr, Func, Ref, Var};
use crate::source::Span;
use crate::units::Dim;
use std::fmt;

/// Energy domains: what effort and flow mean on a bond.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Domain {
    /// Pressure (Pa) and volume flow (m³/s).
    Hydraulic,
    /// Torque (N·m/rad) and angular speed (rad/s).
    Rotational,
    /// Force (N) and speed (m/s).
    Translational,
    /// Voltage (V) and current (A).
    Electrical,
}

impl Domain {
    /// Every domain.
    pub const ALL: [Domain; 4] = [
        Domain::Hydraulic,
        Domain::Rotational,
        Domain::Translational,
        Domain::Electrical,
    ];

    /// Its name in the language.
    pub fn name(self) -> &'static str {
        match self {
            Domain::Hydraulic => "hydraulic",
            Domain::Rotational => "rotational",
            Domain::Translational => "translational",
            Domain::Electrical => "electrical",
        }
    }
    /// The domain of that name.
    pub fn from_name(s: &str) -> Option<Domain> {
        Domain::ALL.into_iter().find(|d| d.name() == s)
    }
    /// SI dimension of each power variable in this domain.
    pub fn dim(self, v: Var) -> Dim {
        let (e, f) = match self {
            Domain::Hydraulic => (Dim::new(-1, 1, -2, 0), Dim::new(3, 0, -1, 0)),
            // A torque is energy per radian, so that torque × speed is a power with no
            // angle left over (`units::TORQUE`).
            Domain::Rotational => (crate::units::TORQUE, Dim::new(0, 0, -1, 0).with_angle(1)),
            Domain::Translational => (Dim::new(1, 1, -2, 0), Dim::new(1, 0, -1, 0)),
            Domain::Electrical => (Dim::new(2, 1, -3, -1), Dim::new(0, 0, 0, 1)),
        };
        let s = Dim::new(0, 0, 1, 0);
        match v {
            Var::Effort => e,
            Var::Flow => f,
            Var::Displacement => f.mul(s),
            Var::Momentum => e.mul(s),
        }
    }
}

named_enum! {
    /// An element's kind, by the name the language writes (junctions last).
    pub enum Kind, fn name {
        Se => "Se",
        Sf => "Sf",
        /// A source of displacement: its bond's flow is the rate of an imposed q(t).
        Sq => "Sq",
        R => "R",
        C => "C",
        I => "I",
        TF => "TF",
        GY => "GY",
        Zero => "0",
        One => "1",
    }
}

impl Kind {
    /// The kinds an `element` statement declares (junctions have their own statement).
    pub fn elements() -> impl Iterator<Item = Kind> {
        Kind::ALL.iter().copied().filter(|k| !k.is_junction())
    }
    /// Whether the kind has a modulated twin (`MSe`, `MSf`, `MR`, `MTF`, `MGY`): the same
    /// element whose law reads signals, named with an `M` as bond graphs write it.
    pub fn modulable(self) -> bool {
        matches!(self, Kind::Se | Kind::Sf | Kind::R | Kind::TF | Kind::GY)
    }
    /// The name an element of this kind is written with, modulated or not.
    pub fn name_as(self, modulated: bool) -> &'static str {
        match (self, modulated && self.modulable()) {
            (Kind::Se, true) => "MSe",
            (Kind::Sf, true) => "MSf",
            (Kind::R, true) => "MR",
            (Kind::TF, true) => "MTF",
            (Kind::GY, true) => "MGY",
            (k, _) => k.name(),
        }
    }
    /// Every name an `element` statement takes, each kind's modulated twin after it.
    pub fn element_names() -> impl Iterator<Item = &'static str> {
        Kind::elements().flat_map(|k| {
            let twin = k.modulable().then(|| k.name_as(true));
            std::iter::once(k.name()).chain(twin)
        })
    }
    /// The kind a name writes, and whether it is the modulated twin.
    pub fn from_name(s: &str) -> Option<(Kind, bool)> {
        Kind::elements()
            .flat_map(|k| [(k, false), (k, true)])
            .find(|&(k, m)| (!m || k.modulable()) && k.name_as(m) == s)
    }
    /// A 0- or 1-junction.
    pub fn is_junction(self) -> bool {
        matches!(self, Kind::Zero | Kind::One)
    }
    /// A TF or a GY.
    pub fn is_two_port(self) -> bool {
        matches!(self, Kind::TF | Kind::GY)
    }
    /// A C or an I.
    pub fn is_storage(self) -> bool {
        matches!(self, Kind::C | Kind::I)
    }
    /// An Se, Sf or Sq.
    pub fn is_source(self) -> bool {
        matches!(self, Kind::Se | Kind::Sf | Kind::Sq)
    }
    /// An R.
    pub fn is_resistor(self) -> bool {
        matches!(self, Kind::R)
    }
    /// A GY.
    pub fn is_gyrator(self) -> bool {
        matches!(self, Kind::GY)
    }
}

/// An element's kind with its constitutive law: each kind carries the laws it may have,
/// so a law that does not fit its kind cannot be written. Linear laws keep their
/// coefficient so later stages can invert them.
#[derive(Clone, Debug, PartialEq)]
pub enum Law {
    /// Source of effort: e = φ(time, inputs, signals, parameters).
    Se(Expr),
    /// Source of flow: f = φ(…).
    Sf(Expr),
    /// Source of displacement: q = φ(time, inputs, parameters); its bond's flow is dq/dt.
    Sq(Expr),
    /// Resistor: e = r·f, e = φ(f) or f = φ(e).
    R(ResistorLaw),
    /// Compliance: e = q/c, or e = φ(q).
    C(StorageLaw),
    /// Inertance: f = p/i, or f = φ(p).
    I(StorageLaw),
    /// Transformer: f₂ = k·f₁, e₁ = k·e₂ (bond 1 in, bond 2 out).
    TF(Expr),
    /// Gyrator: e₁ = k·f₂, e₂ = k·f₁.
    GY(Expr),
    /// Common-effort junction: no law of its own.
    Zero,
    /// Common-flow junction.
    One,
}

/// A resistor's law.
#[derive(Clone, Debug, PartialEq)]
pub enum ResistorLaw {
    /// e = r·f, `r` kept.
    Linear(Expr),
    /// e = φ(f).
    Effort(Expr),
    /// f = φ(e).
    Flow(Expr),
}

/// A storage's law, from its stored quantity (q of a C, p of an I) to its port variable
/// (e of a C, f of an I).
#[derive(Clone, Debug, PartialEq)]
pub enum StorageLaw {
    /// e = q/c or f = p/i, the coefficient `c` or `i` kept.
    Linear(Expr),
    /// e = φ(q) or f = φ(p).
    Curve(Expr),
}

impl Law {
    /// The kind it is the law of.
    pub fn kind(&self) -> Kind {
        match self {
            Law::Se(_) => Kind::Se,
            Law::Sf(_) => Kind::Sf,
            Law::Sq(_) => Kind::Sq,
            Law::R(_) => Kind::R,
            Law::C(_) => Kind::C,
            Law::I(_) => Kind::I,
            Law::TF(_) => Kind::TF,
            Law::GY(_) => Kind::GY,
            Law::Zero => Kind::Zero,
            Law::One => Kind::One,
        }
    }
    /// A placeholder for a law an error left unresolved (the graph is then not handed
    /// out), or the law of a junction.
    pub fn unresolved(kind: Kind) -> Law {
        let nan = || Expr::Num(f64::NAN, None);
        match kind {
            Kind::Se => Law::Se(nan()),
            Kind::Sf => Law::Sf(nan()),
            Kind::Sq => Law::Sq(nan()),
            Kind::R => Law::R(ResistorLaw::Linear(nan())),
            Kind::C => Law::C(StorageLaw::Linear(nan())),
            Kind::I => Law::I(StorageLaw::Linear(nan())),
            Kind::TF => Law::TF(nan()),
            Kind::GY => Law::GY(nan()),
            Kind::Zero => Law::Zero,
            Kind::One => Law::One,
        }
    }
}

/// An element of the flat graph: a one-port, a two-port or a junction.
#[derive(Clone, Debug)]
pub struct Element {
    /// Hierarchical name, `mp.leak`.
    pub name: String,
    /// Its kind and law.
    pub law: Law,
    /// Written as the kind's modulated twin (`MTF`): the same element, named so.
    pub modulated: bool,
    /// Bonds in the order they were written; for two-ports `[input, output]`.
    pub bonds: Vec<u32>,
    /// The common domain of a 1-port or junction; two-ports take theirs from the bonds.
    pub domain: Option<Domain>,
    /// Initial value of the state of a C (q) or I (p), SI, and the `initial` statement.
    pub initial: Option<(Expr, Span)>,
    /// Where it was declared (inside its component, for an instance's element).
    pub span: Span,
    /// The statement in the model that brought it in (`mp = Pump(…)`); `None` for
    /// elements declared in the model itself.
    pub instance: Option<Span>,
    /// A C or I held in equilibrium (`--quasi-static`): its stored quantity follows from
    /// dq/dt = 0 (dp/dt = 0) at every instant instead of being integrated.
    pub quasi_static: bool,
}

impl Element {
    /// Its kind, from its law.
    pub fn kind(&self) -> Kind {
        self.law.kind()
    }
    /// Its kind as written: `MTF` for a modulated transformer.
    pub fn kind_name(&self) -> &'static str {
        self.kind().name_as(self.modulated)
    }
}

/// A bond between two elements (indices in `elements`).
#[derive(Clone, Debug)]
pub struct Bond {
    /// Positive power flows from `from` to `to` (the half-arrow).
    pub from: u32,
    /// The element the half-arrow points to.
    pub to: u32,
    /// What its effort and flow are.
    pub domain: Domain,
    /// Where it was written.
    pub span: Span,
}

/// A parameter of the model.
#[derive(Clone, Debug)]
pub struct Param {
    /// Its flat name (`mp.D`).
    pub name: String,
    /// SI; a constant expression of literals and other parameters.
    pub value: Expr,
    /// Its dimension.
    pub dim: Dim,
    /// Where it was declared.
    pub span: Span,
    /// Its value sets a dimension (`p ^ gamma`, `p` with a unit): a constant of the
    /// compiled model, not a parameter a run can set.
    pub fixed: bool,
}

/// A column of a table, as the model reads it.
#[derive(Clone, Debug)]
pub struct Column {
    /// The name the model uses, `cycle.speed`.
    pub name: String,
    /// The column's header in the file.
    pub column: String,
    /// Multiplies the file's numbers into SI.
    pub factor: f64,
    /// Its dimension in SI.
    pub dim: Dim,
}

/// `speed = cycMps [×1 → m/s]`: the name, the file's column, its factor to SI and dimension.
impl fmt::Display for Column {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} = {} [×{} → {}]",
            self.name,
            self.column,
            fmt_num(self.factor),
            self.dim
        )
    }
}

/// Where an input's values come from.
#[derive(Clone, Debug)]
pub enum InputSource {
    /// A CSV table, interpolated linearly in its first (time) column.
    Table {
        /// The file, as the model names it.
        path: String,
        /// The time column.
        time: Column,
        /// The columns the model reads.
        columns: Vec<Column>,
    },
    /// A function of time and parameters.
    Expr(Expr, Dim),
}

/// An `input` statement: a table or a function of time.
#[derive(Clone, Debug)]
pub struct Input {
    /// Its name (`cycle`).
    pub name: String,
    /// Its values.
    pub source: InputSource,
    /// Where it was declared.
    pub span: Span,
}

/// A quantity tabulated over one or two axes (`map bsfc = table(…)`), called in
/// expressions as `bsfc(w, T)`.
#[derive(Clone, Debug)]
pub struct Map {
    /// Its name, as calls write it.
    pub name: String,
    /// The file, as the model names it.
    pub path: String,
    /// The axes in the order the calls give them; `name` is the mapping's name.
    pub axes: Vec<Column>,
    /// The tabulated quantity.
    pub value: Column,
    /// In SI.
    pub data: std::sync::Arc<shhs_runtime::map::Map>,
    /// Where it was declared.
    pub span: Span,
}

/// A named expression of a controller.
#[derive(Clone, Debug)]
pub struct Signal {
    /// Its flat name (`ems.demand`).
    pub name: String,
    /// Its expression.
    pub value: Expr,
    /// Its dimension.
    pub dim: Dim,
    /// Where it was declared.
    pub span: Span,
}

/// A controller's own state: `state x = x0`, `der(x) = …`.
#[derive(Clone, Debug)]
pub struct State {
    /// Its flat name.
    pub name: String,
    /// x(0), an expression of parameters.
    pub initial: Expr,
    /// dx/dt.
    pub derivative: Expr,
    /// Its dimension.
    pub dim: Dim,
    /// Where it was declared.
    pub span: Span,
}

/// An output (recorded) or an energy (∫ of its integrand, an extra state).
#[derive(Clone, Debug)]
pub struct Output {
    /// Its name.
    pub name: String,
    /// The value recorded, or the energy's integrand.
    pub value: Expr,
    /// Its dimension.
    pub dim: Dim,
    /// Where it was declared.
    pub span: Span,
}

/// The checked, flattened model.
#[derive(Clone, Debug, Default)]
pub struct BondGraph {
    /// The model's name.
    pub name: String,
    /// Every parameter, of the model and its instances.
    pub params: Vec<Param>,
    /// Inputs (tables, functions of time).
    pub inputs: Vec<Input>,
    /// Maps (`map … = table(…)`).
    pub maps: Vec<Map>,
    /// Elements, instances' included, junctions last.
    pub elements: Vec<Element>,
    /// Bonds, ports joined.
    pub bonds: Vec<Bond>,
    /// Controllers' signals.
    pub signals: Vec<Signal>,
    /// Controllers' states.
    pub states: Vec<State>,
    /// What a run records.
    pub outputs: Vec<Output>,
    /// `dim` is that of the integral.
    pub energies: Vec<Output>,
    /// The model's `design` statements, in the order written.
    pub designs: Vec<Design>,
    /// The roles of its quantities in design studies (`study(…)`), and its `limit`s.
    pub study: Option<Study>,
    /// Its `limit` statements.
    pub limits: Vec<Limit>,
    /// Every `require` statement of the model and its instances.
    pub requirements: Vec<Requirement>,
    /// The model's `follow` statement: what its backward-facing evaluation imposes.
    pub follow: Option<Follow>,
    /// Set by `backward::derive` on the graph it returns: the source it added and the
    /// controller state standing for the demand.
    pub backward: Option<Backward>,
    /// SHA-256 (hex) of every text the model was read from, in the order read: the
    /// model, its imports, its maps, its tables' headers. What a study's key and an
    /// FMU's GUID name the model by: its contents, not its paths.
    pub files_digest: String,
}

/// `follow car.v = cycle.speed by ems.demand holding mp, tm`: in the backward-facing
/// evaluation the flow of `junction` is `speed`, the signal `demand` is solved for so
/// that imposing it needs no effort from outside, and `holding` is held quasi-static.
#[derive(Clone, Debug)]
pub struct Follow {
    /// A 1-junction: its flow is the one imposed.
    pub junction: u32,
    /// An expression of time, inputs and parameters, of the junction's flow dimension.
    pub speed: Expr,
    /// A controller's signal (index in `signals`).
    pub demand: u32,
    /// The demand's range (SI): no root inside it means the powertrain saturates.
    pub lo: f64,
    /// The demand's upper end (SI).
    pub hi: f64,
    /// C and I elements, by index.
    pub holding: Vec<u32>,
    /// Where the statement was written.
    pub span: Span,
}

/// What `backward::derive` added to a graph.
#[derive(Clone, Copy, Debug)]
pub struct Backward {
    /// The flow source on the followed junction: its effort is what the powertrain
    /// fails to give (zero while it follows).
    pub source: u32,
    /// The controller state that replaces the demand signal; its derivative is the
    /// source's effort, and it is held quasi-static, so it is solved for.
    pub demand: u32,
}

/// `require V_a > 0 L, "…"`: a condition on parameters that every parameter set must
/// meet; `equations` checks it with the values in force (`--set`, `--params`).
#[derive(Clone, Debug)]
pub struct Requirement {
    /// A condition of parameters and numbers.
    pub cond: Expr,
    /// The condition as written, and the author's reason, for messages.
    pub text: String,
    /// The author's reason, if given.
    pub message: Option<String>,
    /// The scope's prefix (`acc.`), empty in the model.
    pub prefix: String,
    /// Where it was written.
    pub span: Span,
    /// The instance statement in the model that brought it in.
    pub instance: Option<Span>,
}

/// `design V_a(min = 8 L, max = 20 L, step = 1 L)`: a parameter the design studies vary
/// between bounds (SI), on a grid of `step` where one is given.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    /// Index in `params`; its value is a number (an independent parameter).
    pub param: u32,
    /// Lower bound, SI.
    pub lo: f64,
    /// Upper bound, SI.
    pub hi: f64,
    /// The grid's step, SI.
    pub step: Option<f64>,
    /// The unit `min` was written in and its SI factor, for reports (`""`, 1: none).
    pub unit: (String, f64),
    /// Where it was written.
    pub span: Span,
}

/// What the model's design studies optimise and read (`study(…)`): each role filled by one
/// of its quantities, so that the study layer names none of any particular model.
#[derive(Clone, Debug, PartialEq)]
pub struct Study {
    /// Energies (indices in `energies`): what the powertrain is given and what it
    /// delivers; η = delivered / supplied.
    pub supplied: Option<u32>,
    /// What it delivers (index in `energies`).
    pub delivered: Option<u32>,
    /// An energy ∫(v_ref − v)² dt / (1 m/s) and the bound on the RMS it gives (m/s).
    pub trace: Option<(u32, f64)>,
    /// Outputs: the vehicle's speed and the speed it is to follow.
    pub speed: Option<u32>,
    /// The speed it is to follow (index in `outputs`).
    pub reference: Option<u32>,
    /// The vehicle's mass, a parameter: what the backward evaluation reckons the speed
    /// lost while short with (`study(mass = m)`).
    pub mass: Option<u32>,
    /// The mass a design adds to it: `mass = m, added_mass = RATE * V`.
    pub added_mass: Option<AddedMass>,
    /// The precharge rule: parameter `.0` at most 0.9 × the lowest value of output `.1`.
    pub precharge: Option<(u32, u32)>,
    /// Where `study(…)` was written.
    pub span: Span,
}

/// `mass = m, added_mass = 1.5 kg/L * V_a`: m grows by `rate` per unit of parameter `per`.
#[derive(Clone, Debug, PartialEq)]
pub struct AddedMass {
    /// The mass parameter.
    pub mass: u32,
    /// The parameter the mass grows with.
    pub per: u32,
    /// Mass per unit of `per`, SI.
    pub rate: f64,
}

/// How a limit reads its output over a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Agg {
    /// Its largest value over the run.
    Max,
    /// Its smallest value.
    Min,
    /// Its value at the end.
    Final,
}

/// `limit max(p_acc) <= 40 MPa`: a bound on an output (index in `outputs`) that every
/// design a study reports must respect.
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    /// As written, for reports: `max(p_acc) <= 40 MPa`.
    pub text: String,
    /// How the output is read.
    pub agg: Agg,
    /// The output (index in `outputs`).
    pub output: u32,
    /// `<=` (an upper bound) or `>=`.
    pub upper: bool,
    /// SI.
    pub bound: f64,
    /// Where it was written.
    pub span: Span,
}

impl BondGraph {
    /// How many 0- and 1-junctions.
    pub fn junction_count(&self) -> usize {
        self.elements
            .iter()
            .filter(|e| e.kind().is_junction())
            .count()
    }
    /// States before causality: every C and I, controller states, energies.
    pub fn storage_count(&self) -> usize {
        self.elements
            .iter()
            .filter(|e| e.kind().is_storage())
            .count()
            + self.states.len()
            + self.energies.len()
    }
    /// The index of the parameter called `name`.
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }
    /// A printable view of an expression with names.
    pub fn show<'a>(&'a self, e: &'a Expr) -> Show<'a> {
        Show { g: self, e }
    }
    /// The name a reference is written with.
    pub fn ref_name(&self, r: Ref) -> String {
        match r {
            Ref::Time => "t".into(),
            Ref::Param(i) => self.params[i as usize].name.clone(),
            Ref::Var(i, v) => format!("{}.{}", self.elements[i as usize].name, v.letter()),
            Ref::Bond(i, v) => format!("b{i}.{}", v.letter()),
            Ref::Input(i, c) => match &self.inputs[i as usize].source {
                InputSource::Table { columns, .. } => columns[c as usize].name.clone(),
                InputSource::Expr(..) => self.inputs[i as usize].name.clone(),
            },
            Ref::Signal(i) => self.signals[i as usize].name.clone(),
            Ref::State(i) => self.states[i as usize].name.clone(),
            Ref::Output(i) => self.outputs[i as usize].name.clone(),
            Ref::Energy(i) => self.energies[i as usize].name.clone(),
        }
    }
}

/// `Display` of an expression inside its graph.
pub struct Show<'a> {
    g: &'a BondGraph,
    e: &'a Expr,
}

fn prec(e: &Expr) -> u8 {
    match e {
        Expr::If(..) => 0,
        Expr::Bin(BinOp::Or, ..) => 1,
        Expr::Bin(BinOp::And, ..) => 2,
        Expr::Not(_) => 3,
        Expr::Bin(op, ..) if op.is_comparison() => 4,
        Expr::Bin(BinOp::Add | BinOp::Sub, ..) => 5,
        Expr::Bin(BinOp::Mul | BinOp::Div, ..) => 6,
        Expr::Neg(_) => 7,
        Expr::Bin(BinOp::Pow, ..) => 8,
        Expr::Num(v, _) if *v < 0.0 => 7,
        _ => 9,
    }
}

/// Shortest text that reads back as the same f64.
pub fn fmt_num(v: f64) -> String {
    let s = format!("{v}");
    let e = format!("{v:e}");
    if s.len() <= e.len() {
        s
    } else {
        e
    }
}

impl fmt::Display for Show<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sub = |e: &'_ Expr, min: u8, f: &mut fmt::Formatter<'_>| -> fmt::Result {
            let s = Show { g: self.g, e };
            if prec(e) < min {
                write!(f, "({s})")
            } else {
                write!(f, "{s}")
            }
        };
        match self.e {
            // A literal written with a unit is shown with it, in SI (zero needs none).
            Expr::Num(v, Some(d)) if !d.is_none() && *v != 0.0 => {
                write!(f, "({} {d})", fmt_num(*v))
            }
            Expr::Num(v, _) => write!(f, "{}", fmt_num(*v)),
            Expr::Ref(r) => write!(f, "{}", self.g.ref_name(*r)),
            Expr::Neg(a) => {
                write!(f, "-")?;
                sub(a, 8, f)
            }
            Expr::Not(a) => {
                write!(f, "not ")?;
                sub(a, 4, f)
            }
            Expr::Bin(op, a, b) => {
                let p = prec(self.e);
                // Left-associative except `^`.
                let (lmin, rmin) = if *op == BinOp::Pow {
                    (p + 1, p)
                } else {
                    (p, p + 1)
                };
                sub(a, lmin, f)?;
                write!(f, " {} ", op.symbol())?;
                sub(b, rmin, f)
            }
            Expr::Map(m, args) => {
                write!(f, "{}(", self.g.maps[*m as usize].name)?;
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    sub(a, 0, f)?;
                }
                write!(f, ")")
            }
            Expr::Call(func, args) => {
                write!(f, "{}(", func.name())?;
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    sub(a, 0, f)?;
                }
                write!(f, ")")
            }
            Expr::If(c, a, b) => {
                write!(f, "if ")?;
                sub(c, 1, f)?;
                write!(f, " then ")?;
                sub(a, 1, f)?;
                write!(f, " else ")?;
                sub(b, 0, f)
            }
        }
    }
}

impl fmt::Display for BondGraph {
    /// The stable listing that `shhs check --emit graph` prints and the snapshots hold.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "model {}", self.name)?;
        if !self.params.is_empty() {
            writeln!(f, "params")?;
            for p in &self.params {
                match p.value.constant() {
                    Some(v) if matches!(p.value, Expr::Num(..)) => {
                        writeln!(f, "  {} = {} [{}]", p.name, fmt_num(v), p.dim)?
                    }
                    Some(v) => writeln!(
                        f,
                        "  {} = {} = {} [{}]",
                        p.name,
                        self.show(&p.value),
                        fmt_num(v),
                        p.dim
                    )?,
                    None => writeln!(f, "  {} = {} [{}]", p.name, self.show(&p.value), p.dim)?,
                }
            }
        }
        if !self.requirements.is_empty() {
            writeln!(f, "requirements")?;
            for q in &self.requirements {
                writeln!(f, "  {}", self.show(&q.cond))?;
            }
        }
        if let Some(w) = &self.follow {
            let demand = &self.signals[w.demand as usize];
            write!(
                f,
                "follow {}.f = {} by {} in {} .. {} [{}]",
                self.elements[w.junction as usize].name,
                self.show(&w.speed),
                demand.name,
                fmt_num(w.lo),
                fmt_num(w.hi),
                demand.dim
            )?;
            let held: Vec<&str> = (w.holding.iter())
                .map(|&e| self.elements[e as usize].name.as_str())
                .collect();
            if held.is_empty() {
                writeln!(f)?;
            } else {
                writeln!(f, " holding {}", held.join(", "))?;
            }
        }
        if !self.designs.is_empty() {
            writeln!(f, "design variables")?;
            for d in &self.designs {
                let (u, k) = &d.unit;
                // Twelve significant digits: `6 cc/rev`, not its round trip through SI.
                let show = |v: f64| {
                    let x: f64 = format!("{:.11e}", v / k).parse().unwrap_or(v / k);
                    if u.is_empty() {
                        fmt_num(x)
                    } else {
                        format!("{} {u}", fmt_num(x))
                    }
                };
                write!(
                    f,
                    "  {} in {} .. {}",
                    self.params[d.param as usize].name,
                    show(d.lo),
                    show(d.hi)
                )?;
                match d.step {
                    Some(s) => writeln!(f, " step {}", show(s))?,
                    None => writeln!(f)?,
                }
            }
        }
        if !self.inputs.is_empty() {
            writeln!(f, "inputs")?;
            for i in &self.inputs {
                match &i.source {
                    InputSource::Table {
                        path,
                        time,
                        columns,
                    } => {
                        write!(
                            f,
                            "  {} = table(\"{}\", t = {} [×{}]",
                            i.name,
                            path,
                            time.column,
                            fmt_num(time.factor)
                        )?;
                        for c in columns {
                            write!(f, ", {c}")?;
                        }
                        writeln!(f, ")")?;
                    }
                    InputSource::Expr(e, d) => {
                        writeln!(f, "  {} = {} [{}]", i.name, self.show(e), d)?
                    }
                }
            }
        }
        if !self.maps.is_empty() {
            writeln!(f, "maps")?;
            for m in &self.maps {
                let shape: Vec<String> = [m.data.x.len(), m.data.y.len()][..m.axes.len()]
                    .iter()
                    .map(|n| n.to_string())
                    .collect();
                write!(
                    f,
                    "  {}[{}] = table(\"{}\"",
                    m.name,
                    shape.join("×"),
                    m.path
                )?;
                for c in m.axes.iter().chain([&m.value]) {
                    write!(f, ", {c}")?;
                }
                writeln!(f, ")")?;
            }
        }
        writeln!(f, "elements")?;
        for (i, e) in self.elements.iter().enumerate() {
            let dom = e.domain.map_or_else(
                || {
                    let ds: Vec<&str> = e
                        .bonds
                        .iter()
                        .map(|b| self.bonds[*b as usize].domain.name())
                        .collect();
                    ds.join(" → ")
                },
                |d| d.name().to_string(),
            );
            write!(f, "  e{i} {} {} ({dom})", e.kind_name(), e.name)?;
            match &e.law {
                Law::Zero | Law::One => {}
                Law::R(ResistorLaw::Linear(k)) => write!(f, " r = {}", self.show(k))?,
                Law::C(StorageLaw::Linear(k)) => write!(f, " c = {}", self.show(k))?,
                Law::I(StorageLaw::Linear(k)) => write!(f, " i = {}", self.show(k))?,
                Law::Se(x) | Law::R(ResistorLaw::Effort(x)) | Law::C(StorageLaw::Curve(x)) => {
                    write!(f, " e = {}", self.show(x))?
                }
                Law::Sf(x) | Law::R(ResistorLaw::Flow(x)) | Law::I(StorageLaw::Curve(x)) => {
                    write!(f, " f = {}", self.show(x))?
                }
                Law::TF(x) | Law::GY(x) => write!(f, " ratio = {}", self.show(x))?,
                Law::Sq(x) => write!(f, " q = {}", self.show(x))?,
            }
            if let Some((x, _)) = &e.initial {
                write!(
                    f,
                    "; initial {} = {}",
                    if e.kind() == Kind::C { "q" } else { "p" },
                    self.show(x)
                )?;
            }
            if e.quasi_static {
                write!(f, "; quasi-static")?;
            }
            let bonds: Vec<String> = e.bonds.iter().map(|b| format!("b{b}")).collect();
            writeln!(f, "  [{}]", bonds.join(" "))?;
        }
        writeln!(f, "bonds")?;
        for (i, b) in self.bonds.iter().enumerate() {
            writeln!(
                f,
                "  b{i} {} -> {} ({})",
                self.elements[b.from as usize].name,
                self.elements[b.to as usize].name,
                b.domain.name()
            )?;
        }
        if !self.states.is_empty() || !self.signals.is_empty() {
            writeln!(f, "controllers")?;
            for s in &self.states {
                writeln!(
                    f,
                    "  state {} = {} [{}]; der = {}",
                    s.name,
                    self.show(&s.initial),
                    s.dim,
                    self.show(&s.derivative)
                )?;
            }
            for s in &self.signals {
                writeln!(
                    f,
                    "  signal {} = {} [{}]",
                    s.name,
                    self.show(&s.value),
                    s.dim
                )?;
            }
        }
        for (title, list) in [("outputs", &self.outputs), ("energies", &self.energies)] {
            if !list.is_empty() {
                writeln!(f, "{title}")?;
                for o in list {
                    let unit = if title == "energies" && o.dim.same(Dim::new(2, 1, -2, 0)) {
                        "J".to_string()
                    } else {
                        o.dim.to_string()
                    };
                    let integral = if title == "energies" {
                        "integral of "
                    } else {
                        ""
                    };
                    writeln!(
                        f,
                        "  {} = {integral}{} [{unit}]",
                        o.name,
                        self.show(&o.value)
                    )?;
                }
            }
        }
        Ok(())
    }
}

/// `Func` and `Ref` are shown by name; this keeps `Display` impls next to their types.
impl fmt::Display for Func {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
