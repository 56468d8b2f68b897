//! Causality: which end of every bond sets its effort, by Karnopp's sequential causality
//! assignment procedure (SCAP) in 20-sim's order of preference.
//!
//! 1. Sources (fixed causality), each followed by propagation.
//! 2. Storages in integral causality (preferred), each followed by propagation; a storage
//!    whose bond propagation has already set the other way is in derivative causality.
//! 3. Resistors: first those whose law is written in one form (it is kept where it can
//!    be), then linear ones (impedance), each followed by propagation.
//! 4. Any bond still free (between junctions and two-ports) gets an arbitrary causality.
//!
//! Propagation: a 0-junction has exactly one bond that brings its effort in; a 1-junction
//! exactly one bond that brings its flow in; a TF passes effort-in to effort-out; a GY turns
//! it around. A contradiction between fixed causalities (two effort sources on one
//! 0-junction) is a diagnostic naming both elements and the junction.

use crate::diagnostic::{Code, Diagnostic};
use crate::graph::{BondGraph, Kind, Law, ResistorLaw};
use std::fmt;

/// How a storage element got its causality.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Storage {
    /// Receives its flow (C) or effort (I) and integrates it: a state.
    Integral,
    /// Receives its effort (C) or flow (I): no state of its own; it depends on others.
    Derivative,
}

/// How a resistor computes: `Impedance` sets the effort from the flow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// e = φ(f): the flow comes in, the effort goes out.
    Impedance,
    /// f = φ(e): the effort comes in, the flow goes out.
    Admittance,
}

/// The causality side table of a [`BondGraph`].
#[derive(Clone, Debug)]
pub struct Causality {
    /// Per bond: the element the effort goes into, which is where the causal stroke sits.
    /// The other end sets the effort; this end sets the flow.
    pub effort_into: Vec<u32>,
    /// Per element: `Some` for C and I.
    pub storage: Vec<Option<Storage>>,
    /// Per element: `Some` for R and MR.
    pub form: Vec<Option<Form>>,
}

impl Causality {
    /// The element that sets the effort on bond `b`.
    pub fn effort_setter(&self, g: &BondGraph, b: u32) -> u32 {
        let bond = &g.bonds[b as usize];
        if self.effort_into[b as usize] == bond.to {
            bond.from
        } else {
            bond.to
        }
    }
    /// Whether the effort on bond `b` goes into element `e` (which then sets its flow).
    pub fn effort_in(&self, b: u32, e: u32) -> bool {
        self.effort_into[b as usize] == e
    }
}

/// Who fixed a bond's causality, for conflict messages.
#[derive(Clone, Copy)]
struct Origin {
    /// The element whose assignment propagated here.
    element: u32,
    /// The junction or two-port that forced it (`None` at the element itself).
    via: Option<u32>,
}

struct Scap<'g> {
    g: &'g BondGraph,
    into: Vec<Option<u32>>,
    origin: Vec<Option<Origin>>,
    diags: Vec<Diagnostic>,
}

/// Assign causality to every bond.
pub fn assign(g: &BondGraph) -> Result<Causality, Vec<Diagnostic>> {
    let mut s = Scap {
        g,
        into: vec![None; g.bonds.len()],
        origin: vec![None; g.bonds.len()],
        diags: Vec::new(),
    };
    let n = g.elements.len();
    let mut storage = vec![None; n];
    let mut form = vec![None; n];

    // 1. Sources.
    for (i, el) in g.elements.iter().enumerate() {
        let i = i as u32;
        match el.kind() {
            Kind::Se => s.fix(el.bonds[0], s.other(el.bonds[0], i), i),
            Kind::Sf | Kind::Sq => s.fix(el.bonds[0], i, i),
            // Storages and resistors are assigned below; two-ports and junctions only
            // pass on what reaches them.
            Kind::R | Kind::C | Kind::I | Kind::TF | Kind::GY | Kind::Zero | Kind::One => {}
        }
    }
    // 2. Storages, preferring integral causality.
    for (i, el) in g.elements.iter().enumerate() {
        let i = i as u32;
        if !el.kind().is_storage() {
            continue;
        }
        let b = el.bonds[0];
        let integral_into = if el.kind() == Kind::C {
            s.other(b, i)
        } else {
            i
        };
        if s.into[b as usize].is_none() {
            s.fix(b, integral_into, i);
        }
        storage[i as usize] = Some(if s.into[b as usize] == Some(integral_into) {
            Storage::Integral
        } else {
            Storage::Derivative
        });
    }
    // 3. Resistors: laws written in one form first, then linear ones.
    for pass in [false, true] {
        for (i, el) in g.elements.iter().enumerate() {
            let i = i as u32;
            let Law::R(law) = &el.law else {
                continue;
            };
            if matches!(law, ResistorLaw::Linear(_)) != pass {
                continue;
            }
            let b = el.bonds[0];
            if s.into[b as usize].is_none() {
                // A law f = φ(e) takes the effort in; e = φ(f) and e = r·f the flow.
                let wants = match law {
                    ResistorLaw::Flow(_) => i,
                    ResistorLaw::Effort(_) | ResistorLaw::Linear(_) => s.other(b, i),
                };
                s.fix(b, wants, i);
            }
        }
    }
    for (i, el) in g.elements.iter().enumerate() {
        if el.kind().is_resistor() {
            let b = el.bonds[0];
            form[i] = Some(if s.into[b as usize] == Some(i as u32) {
                Form::Admittance
            } else {
                Form::Impedance
            });
        }
    }
    // 4. Whatever is left.
    for b in 0..g.bonds.len() {
        if s.into[b].is_none() {
            let to = g.bonds[b].to;
            s.fix(b as u32, to, to);
        }
    }
    if !s.diags.is_empty() {
        return Err(s.diags);
    }
    let effort_into = s
        .into
        .into_iter()
        .map(|x| x.expect("every bond is assigned"))
        .collect();
    Ok(Causality {
        effort_into,
        storage,
        form,
    })
}

impl Scap<'_> {
    fn other(&self, b: u32, e: u32) -> u32 {
        let bond = &self.g.bonds[b as usize];
        if bond.from == e {
            bond.to
        } else {
            bond.from
        }
    }

    /// Fix bond `b`'s effort to go into `into`, on behalf of `element`, and propagate.
    fn fix(&mut self, b: u32, into: u32, element: u32) {
        let mut work = Vec::new();
        self.set(b, into, Origin { element, via: None }, &mut work);
        while let Some((node, origin)) = work.pop() {
            self.propagate(node, origin, &mut work);
        }
    }

    /// Set one bond; queue its two ends for propagation. A contradiction is reported.
    fn set(&mut self, b: u32, into: u32, origin: Origin, work: &mut Vec<(u32, Origin)>) {
        match self.into[b as usize] {
            Some(x) if x == into => {}
            Some(_) => self.conflict(b, origin),
            None => {
                self.into[b as usize] = Some(into);
                self.origin[b as usize] = Some(origin);
                let bond = &self.g.bonds[b as usize];
                work.push((bond.from, origin));
                work.push((bond.to, origin));
            }
        }
    }

    /// Apply a node's causal constraint to its bonds.
    fn propagate(&mut self, node: u32, origin: Origin, work: &mut Vec<(u32, Origin)>) {
        let el = &self.g.elements[node as usize];
        let via = Origin {
            element: origin.element,
            via: Some(node),
        };
        match el.kind() {
            // 0: one bond brings the effort in; 1: one bond brings the flow in, i.e. on
            // exactly one bond the effort goes out of the junction.
            Kind::Zero | Kind::One => {
                let strong_in = el.kind() == Kind::Zero; // strong bond: effort into the node
                let is_strong =
                    |s: &Self, b: u32| s.into[b as usize].map(|x| (x == node) == strong_in);
                let bonds = el.bonds.clone();
                let strong: Vec<u32> = bonds
                    .iter()
                    .copied()
                    .filter(|&b| is_strong(self, b) == Some(true))
                    .collect();
                let free: Vec<u32> = bonds
                    .iter()
                    .copied()
                    .filter(|&b| self.into[b as usize].is_none())
                    .collect();
                if strong.len() > 1 {
                    self.conflict_at(node, strong[0], strong[1]);
                    return;
                }
                if strong.len() == 1 {
                    for b in free {
                        let into = if strong_in { self.other(b, node) } else { node };
                        self.set(b, into, via, work);
                    }
                } else if free.len() == 1 {
                    let b = free[0];
                    let into = if strong_in { node } else { self.other(b, node) };
                    self.set(b, into, via, work);
                }
            }
            Kind::TF | Kind::GY => {
                let (b1, b2) = (el.bonds[0], el.bonds[1]);
                let gy = el.kind().is_gyrator();
                // TF: effort into the node on exactly one side. GY: on both or neither.
                for (a, c) in [(b1, b2), (b2, b1)] {
                    if let Some(x) = self.into[a as usize] {
                        let a_in = x == node;
                        let c_in = if gy { a_in } else { !a_in };
                        let into = if c_in { node } else { self.other(c, node) };
                        self.set(c, into, via, work);
                    }
                }
            }
            // A one-port's bond was fixed when the port was; nothing goes on from it.
            Kind::Se | Kind::Sf | Kind::Sq | Kind::R | Kind::C | Kind::I => {}
        }
    }

    fn conflict(&mut self, b: u32, new: Origin) {
        let old = self.origin[b as usize].expect("an assigned bond has an origin");
        let at = new.via.or(old.via).unwrap_or(new.element);
        self.report(at, new.element, old.element);
    }

    fn conflict_at(&mut self, node: u32, a: u32, b: u32) {
        if let (Some(oa), Some(ob)) = (self.origin[a as usize], self.origin[b as usize]) {
            self.report(node, oa.element, ob.element);
        }
    }

    /// `first` and `second` impose contradictory causality, meeting at `at`.
    fn report(&mut self, at: u32, first: u32, second: u32) {
        let g = self.g;
        let new = Origin {
            element: first,
            via: None,
        };
        let old = Origin {
            element: second,
            via: None,
        };
        let name = |e: u32| g.elements[e as usize].name.clone();
        let what = match g.elements[at as usize].kind() {
            Kind::Zero => format!("the effort of 0-junction `{}`", name(at)),
            Kind::One => format!("the flow of 1-junction `{}`", name(at)),
            k => format!("the causality of {} `{}`", k.name(), name(at)),
        };
        let mut d = Diagnostic::new(
            Code::Causality,
            format!(
                "causality conflict: `{}` and `{}` both set {what}",
                name(new.element),
                name(old.element)
            ),
        )
        .label(
            g.elements[new.element as usize].span,
            format!("`{}`", name(new.element)),
        )
        .label(
            g.elements[old.element as usize].span,
            format!("`{}`", name(old.element)),
        );
        if at != new.element && at != old.element {
            d = d.label(g.elements[at as usize].span, "where they meet");
        }
        d = d.help(match g.elements[at as usize].kind() {
            Kind::Zero => "a 0-junction has one effort: two sources of effort on it contradict each other; join them through a resistor or a compliance",
            Kind::One => "a 1-junction has one flow: two sources of flow on it contradict each other; join them through a resistor or an inertance",
            _ => "the two sources impose the same variable; put a storage or a resistor between them",
        });
        self.diags.push(d);
    }
}

/// Printable strokes and storage causalities, for the listing.
pub struct Show<'a> {
    /// The bond graph shown.
    pub g: &'a BondGraph,
    /// Its causality.
    pub c: &'a Causality,
}

impl fmt::Display for Show<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (g, c) = (self.g, self.c);
        for (i, b) in g.bonds.iter().enumerate() {
            let into = c.effort_into[i];
            let (from, to) = (
                &g.elements[b.from as usize].name,
                &g.elements[b.to as usize].name,
            );
            let setter = c.effort_setter(g, i as u32);
            writeln!(
                f,
                "  b{i} {from} -> {to}: stroke at {}, effort set by {}",
                g.elements[into as usize].name, g.elements[setter as usize].name
            )?;
        }
        Ok(())
    }
}
