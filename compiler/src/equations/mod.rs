//! State equations: from a bond graph with causality to `dx/dt = f(t, x, p, u)`.
//!
//! Every bond's effort and flow is built as an expression by asking the element that sets
//! it (`build`). A variable asked for while it is being built closes a zero-order causal
//! loop: it is torn into an algebraic unknown with a residual. A storage in derivative
//! causality needs the time derivative of its imposed variable: that becomes a linear
//! expression in unknowns standing for the state derivatives. Unknowns are then grouped
//! into blocks (strongly connected components); a linear block of up to four unknowns is
//! solved symbolically, any other block is left to a Newton iteration at run time (`solve`).

mod build;
mod displacement;
mod quasi_static;
mod solve;
pub(crate) mod values;

pub use build::{derive, derive_with};

/// What to derive besides the model's own equations.
#[derive(Clone, Copy, Debug, Default)]
pub struct DeriveOptions {
    /// Add an audit quadrature per one-port element (`StateKind::Audit`).
    pub audit: bool,
}

use crate::causality::Causality;
use crate::dag::{Dag, Id, Node};
use crate::graph::{fmt_num, BondGraph};
use crate::units::Dim;
use std::fmt;

/// What a state is.
#[derive(Clone, Debug, PartialEq)]
pub enum StateKind {
    /// q of a C in integral causality.
    Displacement {
        /// The C (index in `BondGraph::elements`).
        element: u32,
    },
    /// p of an I in integral causality.
    Momentum {
        /// The I.
        element: u32,
    },
    /// A controller's own state.
    Controller {
        /// Index in `BondGraph::states`.
        index: u32,
    },
    /// An energy: the integral of its integrand.
    Energy {
        /// Index in `BondGraph::energies`.
        index: u32,
    },
    /// The energy audit: the energy that has flowed into a one-port element (a source's
    /// is negative while it delivers). Over all one-ports these sum to zero, because
    /// junctions and two-ports conserve power.
    Audit {
        /// The one-port.
        element: u32,
    },
}

/// A state of the state-space form.
#[derive(Clone, Debug)]
pub struct StateInfo {
    /// Its name (`line.oil.q`, `E_in`).
    pub name: String,
    /// What it is.
    pub kind: StateKind,
    /// In words: "oil volume stored in line.oil".
    pub meaning: String,
    /// Its dimension.
    pub dim: Dim,
    /// An expression of parameters.
    pub initial: Id,
}

/// An independent parameter: one whose value in the model is a number. Parameters defined
/// by expressions of others are inlined, so sensitivities reach through them.
#[derive(Clone, Debug)]
pub struct ParamInfo {
    /// Its flat name.
    pub name: String,
    /// Its value in the model, SI.
    pub value: f64,
    /// Its dimension.
    pub dim: Dim,
}

/// One column of a table input.
#[derive(Clone, Debug)]
pub struct InputInfo {
    /// Its name in expressions (`cycle.speed`).
    pub name: String,
    /// The table's file, as the model names it.
    pub path: String,
    /// The time column's header.
    pub time_column: String,
    /// Multiplies the time column into seconds.
    pub time_factor: f64,
    /// The column's header.
    pub column: String,
    /// Multiplies the column into SI.
    pub factor: f64,
    /// Its dimension.
    pub dim: Dim,
    /// The column's time derivative (the slope of its linear interpolant, constant
    /// between samples), not its value: what an inertia in derivative causality needs
    /// when the backward evaluation imposes a speed from a table.
    pub slope: bool,
}

/// An algebraic unknown left to the run-time Newton iteration.
#[derive(Clone, Debug)]
pub struct UnknownInfo {
    /// Its name (`mp.leak.f`).
    pub name: String,
    /// Its dimension, `None` where any fits.
    pub dim: Option<Dim>,
    /// Zero when the unknown has its value.
    pub residual: Id,
    /// The storage (an element) whose stored quantity it is, held quasi-static: its
    /// residual is that storage's d/dt.
    pub held: Option<u32>,
}

/// Unknowns solved together, in order.
#[derive(Clone, Debug)]
pub struct Block {
    /// Its unknowns (indices in `StateSpace::unknowns`).
    pub unknowns: Vec<u32>,
    /// Affine in its unknowns: one Newton step solves it.
    pub linear: bool,
    /// Its residuals jump in its unknowns (`sign`, `step`, a comparison of one): it may
    /// have no solution (a Coulomb friction that sticks), which a failure says.
    pub jumps: bool,
}

/// How a zero-order causal loop was solved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoopSolution {
    /// Linear, solved symbolically when the equations were derived.
    Symbolic,
    /// Solved by a Newton iteration inside the right-hand side.
    Newton {
        /// Every block of it is affine in its unknowns.
        linear: bool,
    },
}

/// A zero-order causal loop, for the listing.
#[derive(Clone, Debug)]
pub struct LoopInfo {
    /// The variables torn to open it.
    pub torn: Vec<String>,
    /// The elements around it.
    pub elements: Vec<String>,
    /// How the run-time part is solved (symbolic only if all of it is).
    pub solution: LoopSolution,
    /// Torn variables solved explicitly from the others (`solve::peel`): they leave
    /// the Newton iteration.
    pub explicit: usize,
}

/// A storage in derivative causality, eliminated: it has no state of its own.
#[derive(Clone, Debug)]
pub struct EliminatedInfo {
    /// The storage.
    pub element: u32,
    /// The integral storages it is coupled to.
    pub coupled: Vec<String>,
    /// Its effort.
    pub effort: Id,
    /// Its flow.
    pub flow: Id,
}

/// An output of the state-space form.
#[derive(Clone, Debug)]
pub struct OutputInfo {
    /// Its name.
    pub name: String,
    /// Its value.
    pub value: Id,
    /// Its dimension.
    pub dim: Dim,
}

/// Where a run reads a map: map `map` (`BondGraph::maps`) at `at`, one node per axis.
#[derive(Clone, Debug, PartialEq)]
pub struct MapRead {
    /// The map.
    pub map: u32,
    /// Its arguments, in the order of its axes.
    pub at: Vec<Id>,
}

/// The state-space form of a model: what the code generator and the interpreter run.
#[derive(Clone)]
pub struct StateSpace {
    /// The model's name.
    pub name: String,
    /// The graph it was derived from.
    pub graph: BondGraph,
    /// The graph's causality.
    pub causality: Causality,
    /// Every expression, as one DAG.
    pub dag: Dag,
    /// The independent parameters, in the order the generated code reads them.
    pub params: Vec<ParamInfo>,
    /// The table columns, in the order the generated code reads them.
    pub inputs: Vec<InputInfo>,
    /// The states.
    pub states: Vec<StateInfo>,
    /// `dxdt[i]` is the derivative of `states[i]`.
    pub dxdt: Vec<Id>,
    /// The run-time unknowns.
    pub unknowns: Vec<UnknownInfo>,
    /// The run-time unknowns in the order they are solved.
    pub blocks: Vec<Block>,
    /// The outputs.
    pub outputs: Vec<OutputInfo>,
    /// Its zero-order causal loops.
    pub loops: Vec<LoopInfo>,
    /// The storages in derivative causality.
    pub eliminated: Vec<EliminatedInfo>,
    /// Storages held in equilibrium (elements): their stored quantity is a run-time
    /// unknown with the state's derivative as its residual.
    pub quasi_static: Vec<u32>,
    /// The backward evaluation's demand (`backward::derive`), when it is left to the
    /// run-time iteration: its residual is the effort the followed junction still needs.
    pub demand: Option<u32>,
}

/// Symbolic partial derivatives for the code generator.
#[derive(Clone, Debug)]
pub struct Partials {
    /// `dfdx.get(i, j)` = ∂(dx_i/dt)/∂x_j, holding the run-time unknowns fixed.
    pub dfdx: Sparse,
    /// ∂(dx_i/dt)/∂p_k for the k-th parameter asked for.
    pub dfdp: Sparse,
    /// ∂x_i(0)/∂p_k: where the sensitivities start.
    pub dx0dp: Sparse,
    /// ∂f/∂z, ∂r/∂x, ∂r/∂z, ∂r/∂p: the run-time unknowns' part, combined by the implicit
    /// function theorem: dz/dx = -(∂r/∂z)⁻¹ ∂r/∂x.
    pub dfdz: Sparse,
    /// ∂r/∂x.
    pub drdx: Sparse,
    /// ∂r/∂z.
    pub drdz: Sparse,
    /// ∂r/∂p.
    pub drdp: Sparse,
}

/// A matrix of DAG nodes that holds only the entries that are not the constant zero, in
/// column-major order: a model of n states has a Jacobian of a few n entries, not n².
#[derive(Clone, Debug)]
pub struct Sparse {
    /// How many rows.
    pub rows: usize,
    /// How many columns.
    pub cols: usize,
    /// The constant zero, what every entry not held is.
    pub zero: Id,
    /// (row, column, entry), sorted by column, then row.
    entries: Vec<(u32, u32, Id)>,
}

impl Sparse {
    /// From columns of (row, entry); entries that are `zero` are dropped.
    fn from_columns(rows: usize, columns: Vec<Vec<(u32, Id)>>, zero: Id) -> Sparse {
        let cols = columns.len();
        let mut entries = Vec::new();
        for (j, mut col) in columns.into_iter().enumerate() {
            col.sort_unstable();
            entries.extend(
                col.into_iter()
                    .filter(|&(_, e)| e != zero)
                    .map(|(i, e)| (i, j as u32, e)),
            );
        }
        Sparse {
            rows,
            cols,
            zero,
            entries,
        }
    }
    /// The entry (i, j).
    pub fn get(&self, i: usize, j: usize) -> Id {
        let key = (j as u32, i as u32);
        match self.entries.binary_search_by(|&(r, c, _)| (c, r).cmp(&key)) {
            Ok(k) => self.entries[k].2,
            Err(_) => self.zero,
        }
    }
    /// The entries held: (row, column, entry), column-major.
    pub fn nonzeros(&self) -> impl Iterator<Item = (usize, usize, Id)> + '_ {
        self.entries
            .iter()
            .map(|&(i, j, e)| (i as usize, j as usize, e))
    }
    /// Whether column `j` holds no entry.
    pub fn column_is_zero(&self, j: usize) -> bool {
        let j = j as u32;
        let k = self.entries.partition_point(|&(_, c, _)| c < j);
        self.entries.get(k).is_none_or(|&(_, c, _)| c != j)
    }
}

impl UnknownInfo {
    /// A typical magnitude, for weighing Newton corrections of unknowns in different units
    /// against each other: 10 bar, 6 L/min, or 1 in SI for anything else.
    pub fn typical(&self) -> f64 {
        match self.dim {
            Some(d) if d.same(Dim::new(-1, 1, -2, 0)) => 1e6,
            Some(d) if d.same(Dim::new(3, 0, -1, 0)) => 1e-4,
            // A quasi-static oil volume's compression: 1 mL.
            Some(d) if d.same(Dim::new(3, 0, 0, 0)) => 1e-6,
            _ => 1.0,
        }
    }
}

impl StateSpace {
    /// Every place a run reads a map (a map at each distinct argument), in what a run
    /// evaluates: the derivatives, the loops' residuals and the outputs. A map beyond its
    /// grid holds its edge value; these are what a run checks it against.
    pub fn map_reads(&self) -> Vec<MapRead> {
        let roots: Vec<Id> = (self.dxdt.iter().copied())
            .chain(self.unknowns.iter().map(|u| u.residual))
            .chain(self.outputs.iter().map(|o| o.value))
            .collect();
        let mut reads: Vec<MapRead> = Vec::new();
        for id in self.dag.reachable(&roots) {
            let Node::Bin(crate::dag::Bin::Map(map, crate::dag::Part::Value), a, b) =
                self.dag.node(id)
            else {
                continue;
            };
            let axes = self.graph.maps[map as usize].axes.len();
            let read = MapRead {
                map,
                at: [a, b][..axes.min(2)].to_vec(),
            };
            if !reads.contains(&read) {
                reads.push(read);
            }
        }
        reads
    }

    /// The name of a leaf, for listings.
    pub fn leaf_name(&self, n: Node) -> String {
        match n {
            Node::Param(i) => self.params[i as usize].name.clone(),
            Node::State(i) => self.states[i as usize].name.clone(),
            Node::Input(i) if self.inputs[i as usize].slope => {
                format!("slope({})", self.inputs[i as usize].name)
            }
            Node::Input(i) => self.inputs[i as usize].name.clone(),
            Node::Unknown(i) => self.unknowns[i as usize].name.clone(),
            Node::Time => "t".into(),
            _ => "?".into(),
        }
    }

    /// Node `id` as an expression with the model's names.
    pub fn show(&self, id: Id) -> String {
        let names = |n: Node| self.leaf_name(n);
        self.dag.show(id, &names).to_string()
    }

    /// ∂f/∂x, the unknowns' partials, and ∂f/∂p, ∂r/∂p, ∂x(0)/∂p for the parameters
    /// `sens` (indices into `params`), built in the DAG.
    pub fn partials(&mut self, sens: &[usize]) -> Partials {
        let nx = self.states.len();
        let nz = self.unknowns.len();
        let f = self.dxdt.clone();
        let r: Vec<Id> = self.unknowns.iter().map(|u| u.residual).collect();
        let x0: Vec<Id> = self.states.iter().map(|s| s.initial).collect();
        let zero = self.dag.num(0.0);
        let mut rows = |roots: &[Id], leaves: Vec<Node>| -> Sparse {
            let c = self.dag.derivatives(roots, &leaves);
            Sparse::from_columns(roots.len(), c, zero)
        };
        let params: Vec<Node> = sens.iter().map(|&k| Node::Param(k as u32)).collect();
        let states: Vec<Node> = (0..nx as u32).map(Node::State).collect();
        let unknowns: Vec<Node> = (0..nz as u32).map(Node::Unknown).collect();
        Partials {
            dfdp: rows(&f, params.clone()),
            drdp: rows(&r, params.clone()),
            dx0dp: rows(&x0, params),
            dfdx: rows(&f, states.clone()),
            dfdz: rows(&f, unknowns.clone()),
            drdx: rows(&r, states),
            drdz: rows(&r, unknowns),
        }
    }

    /// Zero-crossing functions of the discontinuities in the right-hand side: `a − b` of
    /// every comparison and the argument of every `step`/`sign`, in node order.
    pub fn conditions(&mut self) -> Vec<Id> {
        use crate::dag::{Bin, Un};
        let mut roots: Vec<Id> = self.dxdt.clone();
        roots.extend(self.unknowns.iter().map(|u| u.residual));
        let mut out = Vec::new();
        for id in self.dag.reachable(&roots) {
            match self.dag.node(id) {
                Node::Bin(Bin::Lt | Bin::Le | Bin::Eq | Bin::Ne, a, b) => {
                    out.push(self.dag.sub(a, b))
                }
                Node::Un(Un::Step | Un::Sign, a) => out.push(a),
                _ => {}
            }
        }
        out.sort();
        out.dedup();
        out.retain(|&g| self.dag.constant(g).is_none());
        out
    }

    /// The index of the independent parameter called `name`.
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }
}

impl fmt::Display for StateSpace {
    /// The listing `shhs equations` prints; deterministic, and what the snapshots hold.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = &self.graph;
        writeln!(f, "model {}", self.name)?;
        writeln!(f, "states ({})", self.states.len())?;
        for (i, s) in self.states.iter().enumerate() {
            let unit = match s.kind {
                StateKind::Energy { .. } if s.dim.same(Dim::new(2, 1, -2, 0)) => "J".to_string(),
                _ => s.dim.to_string(),
            };
            writeln!(
                f,
                "  x{i} {} — {} [{unit}], initial {}",
                s.name,
                s.meaning,
                self.show(s.initial)
            )?;
        }
        writeln!(f, "parameters ({})", self.params.len())?;
        for p in &self.params {
            writeln!(f, "  {} = {} [{}]", p.name, fmt_num(p.value), p.dim)?;
        }
        if !self.inputs.is_empty() {
            writeln!(f, "inputs ({})", self.inputs.len())?;
            for u in &self.inputs {
                let (name, of) = match u.slope {
                    true => (format!("slope({})", u.name), "the slope of column"),
                    false => (u.name.clone(), "column"),
                };
                writeln!(f, "  {name} = {of} {} of {} [{}]", u.column, u.path, u.dim)?;
            }
        }
        writeln!(f, "causality")?;
        write!(
            f,
            "{}",
            crate::causality::Show {
                g,
                c: &self.causality
            }
        )?;
        let mut storages = Vec::new();
        for (i, el) in g.elements.iter().enumerate() {
            if let Some(s) = self.causality.storage[i] {
                let how = match s {
                    crate::causality::Storage::Integral => "integral",
                    crate::causality::Storage::Derivative => "derivative",
                };
                storages.push(format!("{} {how}", el.name));
            }
        }
        if !storages.is_empty() {
            writeln!(f, "  storages: {}", storages.join(", "))?;
        }
        writeln!(f, "algebraic loops ({})", self.loops.len())?;
        for (k, l) in self.loops.iter().enumerate() {
            let how = match l.solution {
                LoopSolution::Symbolic => "linear, solved symbolically".to_string(),
                LoopSolution::Newton { linear: true } => {
                    "linear, solved at run time (one Newton step)".to_string()
                }
                LoopSolution::Newton { linear: false } => {
                    "nonlinear, Newton iteration in the right-hand side".to_string()
                }
            };
            let explicit = match (l.solution, l.explicit) {
                (LoopSolution::Newton { .. }, n) if n > 0 => {
                    format!(" for {} of them, the other {n} explicit", l.torn.len() - n)
                }
                _ => String::new(),
            };
            writeln!(
                f,
                "  loop {k}: {}; torn: {}; {how}{explicit}",
                l.elements.join(", "),
                l.torn.join(", ")
            )?;
        }
        if !self.eliminated.is_empty() {
            writeln!(f, "eliminated storages ({})", self.eliminated.len())?;
            for e in &self.eliminated {
                let el = &g.elements[e.element as usize];
                let coupled = match e.coupled.is_empty() {
                    true => "nothing (its variable is imposed)".to_string(),
                    false => e.coupled.join(", "),
                };
                writeln!(
                    f,
                    "  {} ({}): derivative causality, coupled to {coupled}; e = {}; f = {}",
                    el.name,
                    el.kind_name(),
                    self.show(e.effort),
                    self.show(e.flow)
                )?;
            }
        }
        if !self.quasi_static.is_empty() {
            let names: Vec<&str> = self
                .quasi_static
                .iter()
                .map(|&e| g.elements[e as usize].name.as_str())
                .collect();
            writeln!(
                f,
                "quasi-static storages ({}): {}; no state, the stored quantity solved from d/dt = 0",
                names.len(),
                names.join(", ")
            )?;
        }
        if let (Some(b), Some(w)) = (&g.backward, &g.follow) {
            let demand = match self.demand {
                Some(k) => format!("solved at run time as `{}`", self.unknowns[k as usize].name),
                None => "solved symbolically".to_string(),
            };
            writeln!(
                f,
                "backward-facing: {} imposes the flow of {}; the demand `{}` is {demand}, from {}.e = 0",
                g.elements[b.source as usize].name,
                g.elements[w.junction as usize].name,
                g.signals[w.demand as usize].name,
                g.elements[b.source as usize].name,
            )?;
        }
        if !self.unknowns.is_empty() {
            writeln!(f, "run-time unknowns ({})", self.unknowns.len())?;
            for u in &self.unknowns {
                writeln!(f, "  0 = {}   (for {})", self.show(u.residual), u.name)?;
            }
        }
        writeln!(f, "derivatives")?;
        for (i, s) in self.states.iter().enumerate() {
            writeln!(f, "  d({})/dt = {}", s.name, self.show(self.dxdt[i]))?;
        }
        if !self.outputs.is_empty() {
            writeln!(f, "outputs")?;
            for o in &self.outputs {
                writeln!(f, "  {} = {} [{}]", o.name, self.show(o.value), o.dim)?;
            }
        }
        Ok(())
    }
}
