//! Quasi-static storages: the singular perturbation of a C or I whose own dynamics are
//! far faster than anything a result depends on. Its state leaves the integration and
//! becomes a run-time unknown whose residual is what was its derivative (the net flow
//! into a C, the net effort on an I), so it is solved with the algebraic loop it now
//! closes. Power into the element is then zero: the energy balance still closes, with
//! the storage holding nothing over time.

use super::build::{Builder, Unk, UnkOrigin};
use super::*;
use crate::diagnostic::{Code, Diagnostic};
use rustc_hash::FxHashMap as HashMap;

impl Builder<'_> {
    /// Take the states of the storages marked `quasi_static` (after `build`, before
    /// `finish`, which groups the new unknowns into blocks with the others).
    pub(super) fn quasi_static(&mut self) {
        let g = self.g;
        let element_of = |s: &StateInfo| match s.kind {
            StateKind::Displacement { element } | StateKind::Momentum { element } => Some(element),
            _ => None,
        };
        // The backward evaluation's demand: a controller state whose derivative is the
        // effort of the source that imposes the speed.
        let demand = g.backward.map(|b| (b.demand, b.source));
        let is_demand = |s: &StateInfo| matches!((s.kind.clone(), demand), (StateKind::Controller { index }, Some((d, _))) if index == d);
        for (i, el) in g.elements.iter().enumerate() {
            if el.quasi_static && self.state_of_element[i].is_none() {
                self.diags.push(
                    Diagnostic::new(
                        Code::BadOverride,
                        format!(
                            "`--quasi-static {}`: {} `{}` is in derivative causality, so it has no state to hold in equilibrium",
                            el.name,
                            el.kind_name(),
                            el.name
                        ),
                    )
                    .label(el.span, "in derivative causality")
                    .help("leave it out of `--quasi-static`: it already follows the storage it is coupled to"),
                );
            }
        }
        let steady: Vec<bool> = self
            .states
            .iter()
            .map(|s| {
                is_demand(s) || element_of(s).is_some_and(|e| g.elements[e as usize].quasi_static)
            })
            .collect();
        if !steady.contains(&true) {
            return;
        }
        // Every state leaf to its unknown, or to its new index among the states kept.
        let mut replace: HashMap<Node, Id> = HashMap::default();
        let mut taken: Vec<usize> = Vec::new();
        let mut kept = 0u32;
        for (k, s) in self.states.iter().enumerate() {
            let to = if steady[k] {
                let u = (self.unknowns.len() + taken.len()) as u32;
                taken.push(k);
                Node::Unknown(u)
            } else {
                kept += 1;
                Node::State(kept - 1)
            };
            if to != Node::State(k as u32) {
                let leaf = self.dag.leaf(to, s.dim);
                replace.insert(Node::State(k as u32), leaf);
            }
        }
        self.substitute_everywhere(&replace);
        // In the order of their leaves: unknown `unknowns.len() + i` is `taken[i]`.
        for &k in &taken {
            let s = &self.states[k];
            if is_demand(s) {
                let source = demand.expect("a demand").1;
                self.unknowns.push(Unk {
                    name: s.name.clone(),
                    dim: Some(s.dim),
                    residual: Some(self.dxdt[k]),
                    origin: UnkOrigin::Demand(source),
                });
                continue;
            }
            let element = element_of(s).expect("a storage's state");
            self.unknowns.push(Unk {
                name: s.name.clone(),
                dim: Some(s.dim),
                residual: Some(self.dxdt[k]),
                origin: UnkOrigin::Steady(element),
            });
            self.quasi.push(element);
        }
        let mut gone = steady.iter();
        self.states
            .retain(|_| !gone.next().expect("a flag per state"));
        self.dxdt = (self.dxdt.iter().zip(&steady))
            .filter(|(_, &s)| !s)
            .map(|(&d, _)| d)
            .collect();
    }
}
