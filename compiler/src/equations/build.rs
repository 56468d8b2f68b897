//! Building the equations: each bond's effort and flow from the element that sets it.

use super::*;
use crate::ast::BinOp;
use crate::causality::{self, Storage};
use crate::dag::{Bin, Un};
use crate::diagnostic::{Code, Diagnostic};
use crate::expr::{Expr, Func, Ref, Var};
use crate::graph::{Domain, InputSource, Kind, Law, ResistorLaw, StorageLaw};
use crate::source::Span;

/// Derive the state equations of a checked bond graph.
pub fn derive(g: &BondGraph) -> Result<StateSpace, Vec<Diagnostic>> {
    derive_with(g, &DeriveOptions::default())
}

/// Derive with options (the energy audit).
pub fn derive_with(g: &BondGraph, opts: &DeriveOptions) -> Result<StateSpace, Vec<Diagnostic>> {
    let c = causality::assign(g)?;
    let mut b = Builder::new(g, c, opts.audit);
    b.diags.extend(super::values::check(g));
    if !b.diags.is_empty() {
        return Err(b.diags);
    }
    b.build();
    b.quasi_static();
    b.displacement_sources();
    if !b.diags.is_empty() {
        return Err(b.diags);
    }
    Ok(b.finish())
}

#[derive(Clone, Copy)]
enum Slot {
    Todo,
    /// Being built; the number is the depth of the element stack when it began.
    Busy(usize),
    /// Asked for while being built: torn into this unknown.
    Torn(u32),
    Done(Id),
}

#[derive(Clone, Copy, PartialEq)]
enum Side {
    Effort,
    Flow,
}

pub(super) struct Unk {
    pub name: String,
    pub dim: Option<Dim>,
    pub residual: Option<Id>,
    /// The loop it opens (torn variables) or the state whose derivative it is.
    pub origin: UnkOrigin,
}

#[derive(Clone, Copy, PartialEq)]
pub(super) enum UnkOrigin {
    Loop(usize),
    /// A storage forced out of its law's form: its law is solved for the variable.
    Inverse(u32),
    Derivative(u32),
    /// The stored quantity of a quasi-static storage (this element), from dq/dt = 0.
    Steady(u32),
    /// The backward evaluation's demand, from the effort of this source being zero.
    Demand(u32),
}

pub(super) struct Builder<'g> {
    pub g: &'g BondGraph,
    pub c: Causality,
    pub dag: Dag,
    pub params: Vec<ParamInfo>,
    param_id: Vec<Option<Id>>,
    pub inputs: Vec<InputInfo>,
    input_id: Vec<Vec<Option<Id>>>,
    pub states: Vec<StateInfo>,
    pub(super) state_of_element: Vec<Option<u32>>,
    state_of_controller: Vec<u32>,
    state_of_energy: Vec<u32>,
    effort: Vec<Slot>,
    flow: Vec<Slot>,
    signal: Vec<Option<Id>>,
    output: Vec<Option<Id>>,
    pub unknowns: Vec<Unk>,
    der_unknown: Vec<Option<u32>>,
    /// Elements whose variables are being built, outermost first.
    stack: Vec<u32>,
    pub loops: Vec<(Vec<String>, Vec<String>)>,
    pub dxdt: Vec<Id>,
    pub outputs: Vec<OutputInfo>,
    pub eliminated: Vec<EliminatedInfo>,
    pub diags: Vec<Diagnostic>,
    /// Quasi-static storages (elements), once `quasi_static` has taken their states.
    pub quasi: Vec<u32>,
}

fn quantity(d: Domain, v: Var) -> &'static str {
    match (d, v) {
        (Domain::Hydraulic, Var::Displacement) => "volume",
        (Domain::Rotational, Var::Displacement) => "angle",
        (Domain::Translational, Var::Displacement) => "displacement",
        (Domain::Electrical, Var::Displacement) => "charge",
        (Domain::Hydraulic, _) => "pressure momentum",
        (Domain::Rotational, _) => "angular momentum",
        (Domain::Translational, _) => "momentum",
        (Domain::Electrical, _) => "flux linkage",
    }
}

impl<'g> Builder<'g> {
    fn new(g: &'g BondGraph, c: Causality, audit: bool) -> Self {
        let nb = g.bonds.len();
        let mut dag = Dag::default();
        // In the graph's order, so `Expr::Map(m, …)` is `Bin::Map(m, …)`.
        dag.maps = g
            .maps
            .iter()
            .map(|m| crate::dag::DagMap {
                name: m.name.clone(),
                data: m.data.clone(),
                value: m.value.dim,
                x: m.axes[0].dim,
                y: m.axes.get(1).map(|c| c.dim),
            })
            .collect();
        let mut b = Builder {
            g,
            c,
            dag,
            params: Vec::new(),
            param_id: vec![None; g.params.len()],
            inputs: Vec::new(),
            input_id: g
                .inputs
                .iter()
                .map(|i| match &i.source {
                    InputSource::Table { columns, .. } => vec![None; columns.len()],
                    InputSource::Expr(..) => vec![None],
                })
                .collect(),
            states: Vec::new(),
            state_of_element: vec![None; g.elements.len()],
            state_of_controller: Vec::new(),
            state_of_energy: Vec::new(),
            effort: vec![Slot::Todo; nb],
            flow: vec![Slot::Todo; nb],
            signal: vec![None; g.signals.len()],
            output: vec![None; g.outputs.len()],
            unknowns: Vec::new(),
            der_unknown: Vec::new(),
            stack: Vec::new(),
            loops: Vec::new(),
            dxdt: Vec::new(),
            outputs: Vec::new(),
            eliminated: Vec::new(),
            diags: Vec::new(),
            quasi: Vec::new(),
        };
        // Parameters in the model's order, so the listing follows the source.
        for i in 0..g.params.len() {
            b.param(i as u32);
        }
        b.declare_states(audit);
        b
    }

    /// States first, so every expression can name them: integral storages, controller
    /// states, energies.
    fn declare_states(&mut self, audit: bool) {
        let g = self.g;
        for (i, el) in g.elements.iter().enumerate() {
            if self.c.storage[i] != Some(Storage::Integral) {
                continue;
            }
            let d = el.domain.expect("1-ports have a domain");
            let (v, kind) = if el.kind() == Kind::C {
                (
                    Var::Displacement,
                    StateKind::Displacement { element: i as u32 },
                )
            } else {
                (Var::Momentum, StateKind::Momentum { element: i as u32 })
            };
            let k = self.states.len() as u32;
            self.state_of_element[i] = Some(k);
            let name = format!("{}.{}", el.name, v.letter());
            let meaning = format!("{} of {} {}", quantity(d, v), el.kind_name(), el.name);
            self.push_state(name, kind, meaning, d.dim(v), None);
        }
        for (i, s) in g.states.iter().enumerate() {
            self.state_of_controller.push(self.states.len() as u32);
            let meaning = "controller state".to_string();
            self.push_state(
                s.name.clone(),
                StateKind::Controller { index: i as u32 },
                meaning,
                s.dim,
                None,
            );
        }
        for (i, e) in g.energies.iter().enumerate() {
            self.state_of_energy.push(self.states.len() as u32);
            let meaning = "energy, the integral of its integrand".to_string();
            self.push_state(
                e.name.clone(),
                StateKind::Energy { index: i as u32 },
                meaning,
                e.dim,
                None,
            );
        }
        if audit {
            for (i, el) in g.elements.iter().enumerate() {
                if el.kind().is_junction() || el.kind().is_two_port() {
                    continue;
                }
                let meaning = format!("energy into {} {}", el.kind_name(), el.name);
                self.push_state(
                    format!("audit.{}", el.name),
                    StateKind::Audit { element: i as u32 },
                    meaning,
                    Dim::new(2, 1, -2, 0),
                    None,
                );
            }
        }
        self.der_unknown = vec![None; self.states.len()];
        // Initial values are expressions of parameters.
        for k in 0..self.states.len() {
            let init = match self.states[k].kind.clone() {
                StateKind::Displacement { element } | StateKind::Momentum { element } => {
                    match &g.elements[element as usize].initial {
                        Some((e, _)) => self.conv(e, None),
                        None => self.dag.num(0.0),
                    }
                }
                StateKind::Controller { index } => {
                    self.conv(&g.states[index as usize].initial, None)
                }
                StateKind::Energy { .. } | StateKind::Audit { .. } => self.dag.num(0.0),
            };
            self.states[k].initial = init;
        }
    }

    fn push_state(
        &mut self,
        name: String,
        kind: StateKind,
        meaning: String,
        dim: Dim,
        init: Option<Id>,
    ) {
        let initial = init.unwrap_or(0);
        let k = self.states.len() as u32;
        self.dag.leaf(Node::State(k), dim);
        self.states.push(StateInfo {
            name,
            kind,
            meaning,
            dim,
            initial,
        });
    }

    fn build(&mut self) {
        let g = self.g;
        for k in 0..self.states.len() {
            let d = match self.states[k].kind.clone() {
                StateKind::Displacement { element } => {
                    let b = g.elements[element as usize].bonds[0];
                    let f = self.var(Side::Flow, b);
                    self.dag.signed(self.sgn(element, b), f)
                }
                StateKind::Momentum { element } => {
                    let b = g.elements[element as usize].bonds[0];
                    self.var(Side::Effort, b)
                }
                StateKind::Controller { index } => {
                    self.conv(&g.states[index as usize].derivative, None)
                }
                StateKind::Energy { index } => self.conv(&g.energies[index as usize].value, None),
                StateKind::Audit { element } => {
                    // Power into the element: e·f, signed by the bond's direction.
                    let b = g.elements[element as usize].bonds[0];
                    let e = self.var(Side::Effort, b);
                    let f = self.var(Side::Flow, b);
                    let p = self.dag.mul(e, f);
                    self.dag.signed(self.sgn(element, b), p)
                }
            };
            self.dxdt.push(d);
        }
        for (i, o) in g.outputs.iter().enumerate() {
            let v = self.output_ref(i as u32);
            self.outputs.push(OutputInfo {
                name: o.name.clone(),
                value: v,
                dim: o.dim,
            });
        }
        for (i, el) in g.elements.iter().enumerate() {
            if self.c.storage[i] == Some(Storage::Derivative) {
                let b = el.bonds[0];
                let effort = self.var(Side::Effort, b);
                let f = self.var(Side::Flow, b);
                let flow = self.dag.signed(self.sgn(i as u32, b), f);
                let mut coupled = Vec::new();
                for id in self.dag.reachable(&[effort, flow]) {
                    if let Node::Unknown(u) = self.dag.node(id) {
                        if let UnkOrigin::Derivative(s) = self.unknowns[u as usize].origin {
                            coupled.push(self.states[s as usize].name.clone());
                        }
                    }
                    if let Node::State(s) = self.dag.node(id) {
                        coupled.push(self.states[s as usize].name.clone());
                    }
                }
                coupled.sort();
                coupled.dedup();
                if let Some((_, at)) = &el.initial {
                    self.dependent_initial(i as u32, *at, &coupled);
                }
                self.eliminated.push(EliminatedInfo {
                    element: i as u32,
                    coupled,
                    effort,
                    flow,
                });
            }
        }
        // The unknowns standing for state derivatives equal the derivatives.
        for k in 0..self.states.len() {
            if let Some(u) = self.der_unknown[k] {
                let z = self.dag.leaf(
                    Node::Unknown(u),
                    self.states[k].dim.div(Dim::new(0, 0, 1, 0)),
                );
                let r = self.dag.sub(z, self.dxdt[k]);
                self.unknowns[u as usize].residual = Some(r);
            }
        }
    }

    /// +1 if bond `b` points into element `e`, else -1.
    fn sgn(&self, e: u32, b: u32) -> f64 {
        if self.g.bonds[b as usize].to == e {
            1.0
        } else {
            -1.0
        }
    }

    fn slot(&mut self, side: Side, b: u32) -> &mut Slot {
        match side {
            Side::Effort => &mut self.effort[b as usize],
            Side::Flow => &mut self.flow[b as usize],
        }
    }

    fn var_name(&self, side: Side, b: u32) -> String {
        let bond = &self.g.bonds[b as usize];
        let (x, y) = (
            &self.g.elements[bond.from as usize].name,
            &self.g.elements[bond.to as usize].name,
        );
        format!(
            "{}[{x} -> {y}]",
            if side == Side::Effort { "e" } else { "f" }
        )
    }

    /// The effort or flow of a bond, built once; asking for it while it is being built
    /// tears the loop there.
    fn var(&mut self, side: Side, b: u32) -> Id {
        match *self.slot(side, b) {
            Slot::Done(id) => id,
            Slot::Torn(u) => self.dag.leaf(Node::Unknown(u), self.bond_dim(side, b)),
            Slot::Busy(depth) => {
                let u = self.unknowns.len() as u32;
                let elements: Vec<String> = {
                    let mut v: Vec<u32> = self.stack[depth..].to_vec();
                    v.sort();
                    v.dedup();
                    v.iter()
                        .map(|&e| self.g.elements[e as usize].name.clone())
                        .collect()
                };
                let name = self.var_name(side, b);
                self.loops.push((vec![name.clone()], elements));
                let dim = Some(self.bond_dim(side, b));
                self.unknowns.push(Unk {
                    name,
                    dim,
                    residual: None,
                    origin: UnkOrigin::Loop(self.loops.len() - 1),
                });
                *self.slot(side, b) = Slot::Torn(u);
                self.dag.leaf(Node::Unknown(u), self.bond_dim(side, b))
            }
            Slot::Todo => {
                *self.slot(side, b) = Slot::Busy(self.stack.len());
                let id = stacker::maybe_grow(64 * 1024, 4 * 1024 * 1024, || match side {
                    Side::Effort => self.compute_effort(b),
                    Side::Flow => self.compute_flow(b),
                });
                match *self.slot(side, b) {
                    Slot::Torn(u) => {
                        let z = self.dag.leaf(Node::Unknown(u), self.bond_dim(side, b));
                        let r = self.dag.sub(z, id);
                        self.unknowns[u as usize].residual = Some(r);
                        *self.slot(side, b) = Slot::Done(z);
                        z
                    }
                    _ => {
                        *self.slot(side, b) = Slot::Done(id);
                        id
                    }
                }
            }
        }
    }

    fn bond_dim(&self, side: Side, b: u32) -> Dim {
        let d = self.g.bonds[b as usize].domain;
        d.dim(if side == Side::Effort {
            Var::Effort
        } else {
            Var::Flow
        })
    }

    /// The effort of bond `b`, from the element that sets it.
    fn compute_effort(&mut self, b: u32) -> Id {
        let g = self.g;
        let s = self.c.effort_setter(g, b);
        let el = &g.elements[s as usize];
        self.stack.push(s);
        let out = match &el.law {
            Law::Se(x) => self.conv(x, None),
            Law::C(law) => {
                let q = self.dag.leaf(
                    Node::State(
                        self.state_of_element[s as usize].expect("an effort-setting C is integral"),
                    ),
                    el.domain.expect("domain").dim(Var::Displacement),
                );
                match law {
                    StorageLaw::Linear(c) => {
                        let c = self.conv(c, None);
                        self.dag.div(q, c)
                    }
                    StorageLaw::Curve(x) => self.conv(x, Some((s, Var::Displacement, q))),
                }
            }
            Law::I(law) => self.derivative_storage(s, b, law),
            Law::R(law) => self.resistor(s, b, Side::Effort, law),
            Law::Zero => {
                let strong = self.strong_bond(s);
                self.var(Side::Effort, strong)
            }
            Law::One => self.junction_sum(s, b, Side::Effort),
            Law::TF(k) => self.two_port(s, b, Side::Effort, k, false),
            Law::GY(k) => self.two_port(s, b, Side::Effort, k, true),
            Law::Sf(_) | Law::Sq(_) => {
                unreachable!("causality: a flow source never sets an effort")
            }
        };
        self.stack.pop();
        out
    }

    /// The flow of bond `b`, from the element the effort goes into.
    fn compute_flow(&mut self, b: u32) -> Id {
        let g = self.g;
        let r = self.c.effort_into[b as usize];
        let el = &g.elements[r as usize];
        self.stack.push(r);
        let out = match &el.law {
            Law::Sf(x) => self.conv(x, None),
            // Its rate, once every equation is built (`displacement_sources`).
            Law::Sq(_) => {
                let d = el.domain.expect("1-ports have a domain");
                self.dag.leaf(Node::Rate(r), d.dim(Var::Flow))
            }
            Law::I(law) => {
                let p = self.dag.leaf(
                    Node::State(
                        self.state_of_element[r as usize].expect("a flow-setting I is integral"),
                    ),
                    el.domain.expect("domain").dim(Var::Momentum),
                );
                let f_el = match law {
                    StorageLaw::Linear(i) => {
                        let i = self.conv(i, None);
                        self.dag.div(p, i)
                    }
                    StorageLaw::Curve(x) => self.conv(x, Some((r, Var::Momentum, p))),
                };
                self.dag.signed(self.sgn(r, b), f_el)
            }
            Law::C(law) => self.derivative_storage(r, b, law),
            Law::R(law) => self.resistor(r, b, Side::Flow, law),
            Law::Zero => self.junction_sum(r, b, Side::Flow),
            Law::One => {
                let strong = self.strong_bond(r);
                self.var(Side::Flow, strong)
            }
            Law::TF(k) => self.two_port(r, b, Side::Flow, k, false),
            Law::GY(k) => self.two_port(r, b, Side::Flow, k, true),
            Law::Se(_) => unreachable!("causality: an effort source never sets a flow"),
        };
        self.stack.pop();
        out
    }

    /// A junction's strong bond: on a 0 the one that brings the effort in, on a 1 the one
    /// that brings the flow in.
    fn strong_bond(&self, j: u32) -> u32 {
        let el = &self.g.elements[j as usize];
        let zero = el.kind() == Kind::Zero;
        *el.bonds
            .iter()
            .find(|&&b| self.c.effort_in(b, j) == zero)
            .expect("causality gives every junction one strong bond")
    }

    /// The balance of a junction solved for bond `b`: Σ σₖ·vₖ = 0, σ = +1 into the junction.
    fn junction_sum(&mut self, j: u32, b: u32, side: Side) -> Id {
        let bonds = self.g.elements[j as usize].bonds.clone();
        let mut terms = Vec::new();
        for k in bonds {
            if k != b {
                let v = self.var(side, k);
                terms.push(self.dag.signed(self.sgn(j, k), v));
            }
        }
        let s = self.dag.sum(&terms);
        self.dag.signed(-self.sgn(j, b), s)
    }

    /// A TF (or a GY, `gy`) of ratio `k` computing the variable `side` of bond `b`.
    fn two_port(&mut self, t: u32, b: u32, side: Side, k: &Expr, gy: bool) -> Id {
        let el = &self.g.elements[t as usize];
        let k = self.conv(k, None);
        let (b1, b2) = (el.bonds[0], el.bonds[1]);
        let first = b == b1;
        let other = if first { b2 } else { b1 };
        // TF: e1 = k·e2, f2 = k·f1.   GY: e1 = k·f2, e2 = k·f1.
        match (gy, side, first) {
            (false, Side::Effort, true) => {
                let e2 = self.var(Side::Effort, other);
                self.dag.mul(k, e2)
            }
            (false, Side::Effort, false) => {
                let e1 = self.var(Side::Effort, other);
                self.dag.div(e1, k)
            }
            (false, Side::Flow, true) => {
                let f2 = self.var(Side::Flow, other);
                self.dag.div(f2, k)
            }
            (false, Side::Flow, false) => {
                let f1 = self.var(Side::Flow, other);
                self.dag.mul(k, f1)
            }
            (true, Side::Effort, _) => {
                let f = self.var(Side::Flow, other);
                self.dag.mul(k, f)
            }
            (true, Side::Flow, _) => {
                let e = self.var(Side::Effort, other);
                self.dag.div(e, k)
            }
        }
    }

    /// An R computing `side` (its effort in impedance form, its flow in admittance form).
    /// A law written in the other form is solved for the variable at run time or, when
    /// linear, symbolically.
    fn resistor(&mut self, r: u32, b: u32, side: Side, law: &ResistorLaw) -> Id {
        let sg = self.sgn(r, b);
        match (side, law) {
            (Side::Effort, ResistorLaw::Linear(k)) => {
                let k = self.conv(k, None);
                let f = self.var(Side::Flow, b);
                let f_el = self.dag.signed(sg, f);
                self.dag.mul(k, f_el)
            }
            (Side::Flow, ResistorLaw::Linear(k)) => {
                let k = self.conv(k, None);
                let e = self.var(Side::Effort, b);
                let f_el = self.dag.div(e, k);
                self.dag.signed(sg, f_el)
            }
            (Side::Effort, ResistorLaw::Effort(x)) => {
                let f = self.var(Side::Flow, b);
                let f_el = self.dag.signed(sg, f);
                self.conv(x, Some((r, Var::Flow, f_el)))
            }
            (Side::Flow, ResistorLaw::Flow(x)) => {
                let e = self.var(Side::Effort, b);
                let f_el = self.conv(x, Some((r, Var::Effort, e)));
                self.dag.signed(sg, f_el)
            }
            // Forced out of its law's form: the law becomes a residual in a new unknown.
            (Side::Effort, ResistorLaw::Flow(x)) => {
                let u = self.inverse_unknown(r, b, Side::Effort);
                let z = self
                    .dag
                    .leaf(Node::Unknown(u), self.bond_dim(Side::Effort, b));
                let phi = self.conv(x, Some((r, Var::Effort, z)));
                let f = self.var(Side::Flow, b);
                let f_el = self.dag.signed(sg, f);
                let res = self.dag.sub(phi, f_el);
                self.unknowns[u as usize].residual = Some(res);
                z
            }
            (Side::Flow, ResistorLaw::Effort(x)) => {
                let u = self.inverse_unknown(r, b, Side::Flow);
                let z = self
                    .dag
                    .leaf(Node::Unknown(u), self.bond_dim(Side::Flow, b));
                let phi = self.conv(x, Some((r, Var::Flow, z)));
                let e = self.var(Side::Effort, b);
                let res = self.dag.sub(phi, e);
                self.unknowns[u as usize].residual = Some(res);
                self.dag.signed(sg, z)
            }
        }
    }

    fn inverse_unknown(&mut self, r: u32, b: u32, side: Side) -> u32 {
        let u = self.unknowns.len() as u32;
        let el = &self.g.elements[r as usize];
        let what = if side == Side::Effort { "e" } else { "f" };
        self.unknowns.push(Unk {
            name: format!("{}.{what}", el.name),
            dim: Some(self.bond_dim(side, b)),
            residual: None,
            origin: UnkOrigin::Inverse(r),
        });
        u
    }

    /// A C or I in derivative causality: its state follows from the variable imposed on
    /// it, so its output is the time derivative of that (C: f = c·de/dt; I: e = i·df/dt).
    fn derivative_storage(&mut self, s: u32, b: u32, law: &StorageLaw) -> Id {
        let g = self.g;
        let el = &g.elements[s as usize];
        let sg = self.sgn(s, b);
        let StorageLaw::Linear(k) = law else {
            self.nonlinear_dependent(s);
            return self.dag.num(0.0);
        };
        let k = self.conv(k, None);
        if el.kind() == Kind::C {
            let e = self.var(Side::Effort, b);
            let de = self.ddt(e, s);
            let f_el = self.dag.mul(k, de);
            self.dag.signed(sg, f_el)
        } else {
            let f = self.var(Side::Flow, b);
            let f_el = self.dag.signed(sg, f);
            let df = self.ddt(f_el, s);
            self.dag.mul(k, df)
        }
    }

    /// d/dt of an expression of states, table inputs and time: Σ ∂x/∂xⱼ · ẋⱼ (ẋⱼ an
    /// unknown) + Σ ∂x/∂uᵢ · u̇ᵢ (the table's slope, an input of its own) + ∂x/∂t.
    fn ddt(&mut self, x: Id, storage: u32) -> Id {
        // Only the backward evaluation imposes a table's speed on an inertia: it samples
        // the slope inside its intervals, where an adaptive method's stage at a sample
        // would take the next interval's.
        let imposed = |n: Node| match n {
            Node::Unknown(_) | Node::Rate(_) => true,
            Node::Time | Node::Input(_) => self.g.backward.is_none(),
            _ => false,
        };
        if self.dag.depends(x, imposed) {
            let el = &self.g.elements[storage as usize];
            let what = if el.kind() == Kind::C {
                "effort"
            } else {
                "flow"
            };
            let fix = if el.kind() == Kind::C {
                "a resistance or an inertance"
            } else {
                "a compliance or a resistance"
            };
            let junction = self.neighbour(storage);
            self.diags.push(
                Diagnostic::new(
                    Code::DerivativeCausality,
                    format!(
                        "{} `{}` is in derivative causality and its {what} is imposed by a source or an algebraic loop, whose time derivative is not known",
                        el.kind_name(),
                        el.name
                    ),
                )
                .label(el.span, "in derivative causality")
                .help(format!("add {fix} between `{}` and `{junction}`, so that it gets a state of its own", el.name)),
            );
            return self.dag.num(0.0);
        }
        let mut terms = Vec::new();
        let leaves: Vec<Node> = (self.dag.reachable(&[x]).into_iter())
            .map(|id| self.dag.node(id))
            .filter(|n| matches!(n, Node::State(_) | Node::Input(_) | Node::Time))
            .collect();
        for leaf in leaves {
            let d = self.dag.derivative(&[x], leaf)[0];
            let rate = match leaf {
                Node::State(s) => self.der_unknown(s),
                Node::Input(i) => self.slope_input(i),
                _ => self.dag.num(1.0),
            };
            terms.push(self.dag.mul(d, rate));
        }
        self.dag.sum(&terms)
    }

    /// The slope of table input `i`, an input of its own (`InputInfo::slope`).
    pub(super) fn slope_input(&mut self, i: u32) -> Id {
        let of = &self.inputs[i as usize];
        let dim = of.dim.div(Dim::new(0, 0, 1, 0));
        if of.slope {
            // A linear interpolant's slope is constant between samples.
            return self.dag.num(0.0);
        }
        let name = of.name.clone();
        let k = match self.inputs.iter().position(|u| u.slope && u.name == name) {
            Some(k) => k as u32,
            None => {
                let mut slope = of.clone();
                slope.dim = dim;
                slope.slope = true;
                self.inputs.push(slope);
                (self.inputs.len() - 1) as u32
            }
        };
        self.dag.leaf(Node::Input(k), dim)
    }

    fn der_unknown(&mut self, s: u32) -> Id {
        let dim = self.states[s as usize].dim.div(Dim::new(0, 0, 1, 0));
        let u = match self.der_unknown[s as usize] {
            Some(u) => u,
            None => {
                let u = self.unknowns.len() as u32;
                self.unknowns.push(Unk {
                    name: format!("d({})/dt", self.states[s as usize].name),
                    dim: Some(dim),
                    residual: None,
                    origin: UnkOrigin::Derivative(s),
                });
                self.der_unknown[s as usize] = Some(u);
                u
            }
        };
        self.dag.leaf(Node::Unknown(u), dim)
    }

    fn neighbour(&self, e: u32) -> String {
        let b = self.g.elements[e as usize].bonds[0] as usize;
        let bond = &self.g.bonds[b];
        let other = if bond.from == e { bond.to } else { bond.from };
        self.g.elements[other as usize].name.clone()
    }

    /// An initial value given to a storage in derivative causality: its stored quantity is
    /// no state but follows from `coupled`, so the value would be dropped (or, beside one
    /// given to a coupled storage, contradict it). Refused, naming who holds the state.
    fn dependent_initial(&mut self, s: u32, at: Span, coupled: &[String]) {
        let el = &self.g.elements[s as usize];
        let (what, var, fix) = if el.kind() == Kind::C {
            ("stored quantity", "q", "a resistance")
        } else {
            ("momentum", "p", "a compliance")
        };
        let holders = if coupled.is_empty() {
            "the storages it is coupled to".to_string()
        } else {
            coupled
                .iter()
                .map(|c| format!("`{c}`"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        self.diags.push(
            Diagnostic::new(
                Code::DerivativeCausality,
                format!(
                    "`{}` is in derivative causality: its {what} `{var}` is not a state, so an initial value cannot be given to it",
                    el.name
                ),
            )
            .label(at, "this initial value would be ignored")
            .label(el.span, "its state follows from the coupled storages")
            .help(format!(
                "give the initial value to the state that holds it: {holders} (`shhs equations` lists how `{}` follows from it); or add {fix} between `{}` and `{}` so that it keeps a state of its own",
                el.name,
                el.name,
                self.neighbour(s)
            )),
        );
    }

    fn nonlinear_dependent(&mut self, s: u32) {
        let el = &self.g.elements[s as usize];
        let fix = if el.kind() == Kind::C {
            "an inertance (I) or a resistance (R)"
        } else {
            "a compliance (C) or a resistance (R)"
        };
        let junction = self.neighbour(s);
        self.diags.push(
            Diagnostic::new(
                Code::DerivativeCausality,
                format!(
                    "{} `{}` has a nonlinear law and is forced into derivative causality",
                    el.kind_name(),
                    el.name
                ),
            )
            .label(
                el.span,
                "its state would have to follow from the others through its inverse law",
            )
            .help(format!(
                "add {fix} between `{}` and `{junction}`, so that it keeps a state of its own",
                el.name
            )),
        );
    }

    // ---- expressions of the graph to the DAG ----

    fn param(&mut self, i: u32) -> Id {
        if let Some(id) = self.param_id[i as usize] {
            return id;
        }
        let p = &self.g.params[i as usize];
        let id = match &p.value {
            // A value that sets a dimension is a constant of the compiled model.
            Expr::Num(v, _) if p.fixed => self.dag.num(*v),
            Expr::Num(v, _) => {
                let k = self.params.len() as u32;
                self.params.push(ParamInfo {
                    name: p.name.clone(),
                    value: *v,
                    dim: p.dim,
                });
                self.dag.leaf(Node::Param(k), p.dim)
            }
            other => self.conv(other, None),
        };
        self.param_id[i as usize] = Some(id);
        id
    }

    fn output_ref(&mut self, i: u32) -> Id {
        if let Some(id) = self.output[i as usize] {
            return id;
        }
        let id = self.conv(&self.g.outputs[i as usize].value, None);
        self.output[i as usize] = Some(id);
        id
    }

    /// The variable `v` of element `e`, as a law or a signal sees it: for R, C and I with
    /// power flowing into the element, for sources as on their bond.
    fn element_var(&mut self, e: u32, v: Var) -> Id {
        let el = &self.g.elements[e as usize];
        let b = el.bonds[0];
        match (&el.law, v) {
            (Law::Zero, _) | (_, Var::Effort) => self.var(Side::Effort, b),
            (Law::One, _) => self.var(Side::Flow, b),
            // A source's variables are its bond's, in the direction of the half-arrow.
            (Law::Se(_) | Law::Sf(_) | Law::Sq(_), Var::Flow) => self.var(Side::Flow, b),
            (Law::Sq(x), _) => self.conv(x, None),
            (_, Var::Flow) => {
                let f = self.var(Side::Flow, b);
                self.dag.signed(self.sgn(e, b), f)
            }
            (_, Var::Displacement | Var::Momentum) => match self.state_of_element[e as usize] {
                Some(s) => self
                    .dag
                    .leaf(Node::State(s), el.domain.expect("domain").dim(v)),
                None => {
                    // A storage in derivative causality: its state follows from its law.
                    let (Law::C(StorageLaw::Linear(k)) | Law::I(StorageLaw::Linear(k))) = &el.law
                    else {
                        self.nonlinear_dependent(e);
                        return self.dag.num(0.0);
                    };
                    let k = self.conv(k, None);
                    let other = if v == Var::Displacement {
                        Var::Effort
                    } else {
                        Var::Flow
                    };
                    let x = self.element_var(e, other);
                    self.dag.mul(k, x)
                }
            },
        }
    }

    fn reference(&mut self, r: Ref, local: Option<(u32, Var, Id)>) -> Id {
        let g = self.g;
        match r {
            Ref::Time => self.dag.leaf(Node::Time, Dim::new(0, 0, 1, 0)),
            Ref::Param(i) => self.param(i),
            Ref::Var(e, v) => match local {
                Some((le, lv, id)) if le == e && lv == v => id,
                _ => self.element_var(e, v),
            },
            Ref::Bond(b, Var::Effort) => self.var(Side::Effort, b),
            Ref::Bond(b, _) => self.var(Side::Flow, b),
            Ref::Input(i, col) => {
                if let Some(id) = self.input_id[i as usize][col as usize] {
                    return id;
                }
                let input = &g.inputs[i as usize];
                let id = match &input.source {
                    InputSource::Table {
                        path,
                        time,
                        columns,
                    } => {
                        let c = &columns[col as usize];
                        let k = self.inputs.len() as u32;
                        self.inputs.push(InputInfo {
                            name: c.name.clone(),
                            path: path.clone(),
                            time_column: time.column.clone(),
                            time_factor: time.factor,
                            column: c.column.clone(),
                            factor: c.factor,
                            dim: c.dim,
                            slope: false,
                        });
                        self.dag.leaf(Node::Input(k), c.dim)
                    }
                    InputSource::Expr(e, _) => self.conv(e, None),
                };
                self.input_id[i as usize][col as usize] = Some(id);
                id
            }
            Ref::Signal(i) => {
                if let Some(id) = self.signal[i as usize] {
                    return id;
                }
                let id = self.conv(&g.signals[i as usize].value, None);
                self.signal[i as usize] = Some(id);
                id
            }
            Ref::State(i) => {
                let s = self.state_of_controller[i as usize];
                self.dag.leaf(Node::State(s), self.states[s as usize].dim)
            }
            Ref::Output(i) => self.output_ref(i),
            Ref::Energy(i) => {
                let s = self.state_of_energy[i as usize];
                self.dag.leaf(Node::State(s), self.states[s as usize].dim)
            }
        }
    }

    /// A graph expression in the DAG; `local` gives the value of an element's own variable.
    pub(super) fn conv(&mut self, e: &Expr, local: Option<(u32, Var, Id)>) -> Id {
        match e {
            Expr::Num(v, Some(d)) => self.dag.num_dim(*v, *d),
            Expr::Num(v, None) => self.dag.num(*v),
            Expr::Ref(r) => self.reference(*r, local),
            Expr::Neg(a) => {
                let a = self.conv(a, local);
                self.dag.neg(a)
            }
            Expr::Not(a) => {
                let a = self.conv(a, local);
                self.dag.un(Un::Not, a)
            }
            Expr::Bin(op, a, b) => {
                let (a, b) = (self.conv(a, local), self.conv(b, local));
                let d = &mut self.dag;
                match op {
                    BinOp::Add => d.add(a, b),
                    BinOp::Sub => d.sub(a, b),
                    BinOp::Mul => d.mul(a, b),
                    BinOp::Div => d.div(a, b),
                    BinOp::Pow => d.bin(Bin::Pow, a, b),
                    BinOp::Lt => d.bin(Bin::Lt, a, b),
                    BinOp::Le => d.bin(Bin::Le, a, b),
                    BinOp::Gt => d.bin(Bin::Lt, b, a),
                    BinOp::Ge => d.bin(Bin::Le, b, a),
                    BinOp::Eq => d.bin(Bin::Eq, a, b),
                    BinOp::Ne => d.bin(Bin::Ne, a, b),
                    BinOp::And => d.bin(Bin::And, a, b),
                    BinOp::Or => d.bin(Bin::Or, a, b),
                }
            }
            Expr::Map(m, args) => {
                let a: Vec<Id> = args.iter().map(|x| self.conv(x, local)).collect();
                let y = match a.get(1) {
                    Some(&y) => y,
                    None => self.dag.num(0.0),
                };
                self.dag.map(*m, crate::dag::Part::Value, a[0], y)
            }
            Expr::Call(f, args) => {
                let a: Vec<Id> = args.iter().map(|x| self.conv(x, local)).collect();
                let d = &mut self.dag;
                let un = |d: &mut Dag, op| d.un(op, a[0]);
                match f {
                    Func::Sqrt => un(d, Un::Sqrt),
                    Func::Abs => un(d, Un::Abs),
                    Func::Exp => un(d, Un::Exp),
                    Func::Ln => un(d, Un::Ln),
                    Func::Log10 => un(d, Un::Log10),
                    Func::Sin => un(d, Un::Sin),
                    Func::Cos => un(d, Un::Cos),
                    Func::Tan => un(d, Un::Tan),
                    Func::Tanh => un(d, Un::Tanh),
                    Func::Atan => un(d, Un::Atan),
                    Func::Sign => un(d, Un::Sign),
                    Func::Step => un(d, Un::Step),
                    Func::Min => d.bin(Bin::Min, a[0], a[1]),
                    Func::Max => d.bin(Bin::Max, a[0], a[1]),
                    // clamp(x, lo, hi) = min(max(x, lo), hi), as `expr::eval_func` has it.
                    Func::Clamp => {
                        let m = d.bin(Bin::Max, a[0], a[1]);
                        d.bin(Bin::Min, m, a[2])
                    }
                    // x / (x² + x0²)^¼
                    Func::SqrtReg => {
                        let x2 = d.mul(a[0], a[0]);
                        let y2 = d.mul(a[1], a[1]);
                        let s = d.add(x2, y2);
                        let r = d.un(Un::Sqrt, s);
                        let r = d.un(Un::Sqrt, r);
                        d.div(a[0], r)
                    }
                    // ½(1 + tanh(x/w))
                    Func::SmoothStep => {
                        let q = d.div(a[0], a[1]);
                        let t = d.un(Un::Tanh, q);
                        let one = d.num(1.0);
                        let s = d.add(one, t);
                        let half = d.num(0.5);
                        d.mul(half, s)
                    }
                }
            }
            Expr::If(c, a, b) => {
                let (c, a, b) = (
                    self.conv(c, local),
                    self.conv(a, local),
                    self.conv(b, local),
                );
                self.dag.select(c, a, b)
            }
        }
    }
}
