//! Displacement sources (`Sq`): an element that imposes the displacement q(t) of its bond
//! (a road's height under a tyre, a piston's stroke). Its flow is the rate q̇, which a step
//! in q does not have. So where q may jump (a step, a comparison of time) or comes from a
//! table (whose slope is not known at its samples), every integral state whose derivative
//! takes that flow with a constant factor c is integrated less its imposed part,
//! ζ = x − c·q(t), and x = ζ + c·q(t) wherever it is read: a step in q is then a step in x
//! (a spring compressed at once, a mass given the impulse of a damper), and there is no
//! impulse to integrate. Anything else that reads the flow of such a source is refused
//! (and, where q jumps, an output that does); an energy or an audit reads the rate, so the
//! energy a jump delivers at once is not in them, and the audit's balance shows it.
//! Where q is smooth, its rate is taken symbolically and nothing else changes.
//!
//! Runs after `quasi_static` and before `finish`: every equation is built, and the
//! `Node::Rate` leaves that stood for the sources' flows leave with it.

use super::build::Builder;
use super::*;
use crate::diagnostic::{Code, Diagnostic};
use crate::graph::Law;
use rustc_hash::FxHashMap as HashMap;

impl Builder<'_> {
    pub(super) fn displacement_sources(&mut self) {
        let g = self.g;
        for (i, el) in g.elements.iter().enumerate() {
            let Law::Sq(law) = &el.law else {
                continue;
            };
            let q = self.conv(law, None);
            let leaf = Node::Rate(i as u32);
            let reads = |n: Node| n == leaf;
            let jumps = self.dag.jumps_in(&[q], |n| n == Node::Time);
            let tabled = self.dag.depends(q, |n| matches!(n, Node::Input(_)));
            let mut offsets: Vec<(usize, Id)> = Vec::new();
            if jumps || tabled {
                for k in 0..self.states.len() {
                    if !integral(&self.states[k].kind) || !self.dag.depends(self.dxdt[k], reads) {
                        continue;
                    }
                    let c = self.dag.derivative(&[self.dxdt[k]], leaf)[0];
                    let constant = !self
                        .dag
                        .depends(c, |n| !matches!(n, Node::Param(_) | Node::Const(..)));
                    if constant && self.dag.affine_in(&[self.dxdt[k]], reads) {
                        offsets.push((k, c));
                    }
                }
                if let Some(reader) = self.reader_of(leaf, &offsets, jumps) {
                    let (why, rate) = match jumps {
                        true => ("jumps", "an impulse"),
                        false => ("comes from a table", "not known at the table's samples"),
                    };
                    self.diags.push(
                        Diagnostic::new(
                            Code::DerivativeCausality,
                            format!(
                                "the flow of Sq `{}` is the rate of a displacement that {why}, and {reader} reads it: that rate is {rate}",
                                el.name
                            ),
                        )
                        .label(el.span, "its displacement")
                        .help(format!(
                            "only states that take this flow with a constant factor follow it (a compliance on `{}`, a mass behind a linear damper); put a compliance between `{}` and what reads its flow, show `{}.q` instead, or impose a displacement without steps, as a smooth function of time",
                            el.name, el.name, el.name
                        )),
                    );
                    continue;
                }
            }
            // Every state that follows the source is read as ζ + c·q.
            let mut replace: HashMap<Node, Id> = HashMap::default();
            for &(k, c) in &offsets {
                let s = self.dag.leaf(Node::State(k as u32), self.states[k].dim);
                let cq = self.dag.mul(c, q);
                replace.insert(Node::State(k as u32), self.dag.add(s, cq));
            }
            // Their derivatives lose the source's term (they are affine in it), everything
            // else reads the rate.
            let mut own = replace.clone();
            own.insert(leaf, self.dag.num(0.0));
            let followers: Vec<Id> = offsets.iter().map(|&(k, _)| self.dxdt[k]).collect();
            let m = self.dag.substitute(&followers, &own);
            let followed: Vec<Id> = followers.iter().map(|d| m[d]).collect();
            // The rate only where something else reads the flow (a table's slope is an
            // input of its own).
            let mut others: Vec<Id> = (0..self.states.len())
                .filter(|k| offsets.iter().all(|&(o, _)| o != *k))
                .map(|k| self.dxdt[k])
                .collect();
            others.extend(self.outputs.iter().map(|o| o.value));
            others.extend(self.eliminated.iter().flat_map(|e| [e.effort, e.flow]));
            others.extend(self.unknowns.iter().filter_map(|u| u.residual));
            let read = others.iter().any(|&r| self.dag.depends(r, reads));
            let rate = match read {
                true => self.rate_of(q),
                false => self.dag.num(0.0),
            };
            replace.insert(leaf, rate);
            self.substitute_everywhere(&replace);
            for (&(k, c), d) in offsets.iter().zip(followed) {
                self.dxdt[k] = d;
                let at_start = self.at_start(q);
                let imposed = self.dag.mul(c, at_start);
                self.states[k].initial = self.dag.sub(self.states[k].initial, imposed);
                let names = |n: Node| match n {
                    Node::Param(p) => self.params[p as usize].name.clone(),
                    _ => "?".into(),
                };
                let factor = match (self.dag.constant(c), self.dag.node(c)) {
                    (Some(v), _) if v == 1.0 => format!("-{}.q", el.name),
                    (Some(v), _) if v == -1.0 => format!("+{}.q", el.name),
                    (_, Node::Param(_)) => format!("-{}*{}.q", self.dag.show(c, &names), el.name),
                    _ => format!("-({})*{}.q", self.dag.show(c, &names), el.name),
                };
                let s = &mut self.states[k];
                s.meaning = format!("{}, less its part imposed by Sq {}", s.meaning, el.name);
                s.name = format!("{}{factor}", s.name);
            }
        }
    }

    /// d/dt of an expression of time, table inputs and parameters: ∂x/∂t + Σ ∂x/∂uᵢ·u̇ᵢ,
    /// each table's slope an input of its own.
    fn rate_of(&mut self, x: Id) -> Id {
        let leaves: Vec<Node> = (self.dag.reachable(&[x]).into_iter())
            .map(|id| self.dag.node(id))
            .filter(|n| matches!(n, Node::Input(_) | Node::Time))
            .collect();
        let mut terms = Vec::new();
        for leaf in leaves {
            let d = self.dag.derivative(&[x], leaf)[0];
            let rate = match leaf {
                Node::Input(i) => self.slope_input(i),
                _ => self.dag.num(1.0),
            };
            terms.push(self.dag.mul(d, rate));
        }
        self.dag.sum(&terms)
    }

    /// `x` at t = 0 (its inputs are read at the start when the initial state is).
    fn at_start(&mut self, x: Id) -> Id {
        let zero = self.dag.num(0.0);
        let replace: HashMap<Node, Id> = [(Node::Time, zero)].into_iter().collect();
        self.dag.substitute(&[x], &replace)[&x]
    }

    /// What still reads `leaf` once the states in `offsets` follow it, in words; with
    /// `impulse` (the displacement jumps), an output too.
    fn reader_of(&self, leaf: Node, offsets: &[(usize, Id)], impulse: bool) -> Option<String> {
        let reads = |n: Node| n == leaf;
        if impulse {
            if let Some(o) = (self.outputs.iter()).find(|o| self.dag.depends(o.value, reads)) {
                return Some(format!("output `{}`", o.name));
            }
        }
        for (k, s) in self.states.iter().enumerate() {
            let follows = offsets.iter().any(|&(o, _)| o == k);
            if integral(&s.kind) && !follows && self.dag.depends(self.dxdt[k], reads) {
                return Some(format!("the derivative of `{}`", s.name));
            }
        }
        for e in &self.eliminated {
            if self.dag.depends(e.effort, reads) || self.dag.depends(e.flow, reads) {
                let el = &self.g.elements[e.element as usize];
                return Some(format!("{} `{}`", el.kind_name(), el.name));
            }
        }
        for u in &self.unknowns {
            if u.residual.is_some_and(|r| self.dag.depends(r, reads)) {
                return Some(format!("the equation of `{}`", u.name));
            }
        }
        None
    }

    /// Rebuild every equation (derivatives, outputs, eliminated storages' variables,
    /// residuals) with these leaves replaced.
    pub(super) fn substitute_everywhere(&mut self, replace: &HashMap<Node, Id>) {
        let mut roots: Vec<Id> = self.dxdt.clone();
        roots.extend(self.outputs.iter().map(|o| o.value));
        roots.extend(self.eliminated.iter().flat_map(|e| [e.effort, e.flow]));
        roots.extend(self.unknowns.iter().filter_map(|u| u.residual));
        let m = self.dag.substitute(&roots, replace);
        for d in &mut self.dxdt {
            *d = m[d];
        }
        for o in &mut self.outputs {
            o.value = m[&o.value];
        }
        for e in &mut self.eliminated {
            e.effort = m[&e.effort];
            e.flow = m[&e.flow];
        }
        for u in &mut self.unknowns {
            if let Some(r) = &mut u.residual {
                *r = m[r];
            }
        }
    }
}

/// A state integrated from a derivative the bonds give (not an energy or an audit, whose
/// integrands may read a rate where it has no impulse).
fn integral(k: &StateKind) -> bool {
    match k {
        StateKind::Displacement { .. } | StateKind::Momentum { .. } => true,
        StateKind::Controller { .. } => true,
        StateKind::Energy { .. } | StateKind::Audit { .. } => false,
    }
}
