//! The backward-facing (kinematic) evaluation, derived from the model as written.
//!
//! The `follow` statement names a 1-junction (the vehicle's), the speed it must have and
//! the signal that stands for the driver's demand. This stage returns a new bond graph:
//!
//! - a flow source on that junction imposes the speed, so the inertias the junction
//!   drives go into derivative causality (their effort is i·d(speed)/dt, the table's
//!   slope) and everything downstream of the wheels is imposed in turn;
//! - the source's effort is what the powertrain fails to give: the demand signal is
//!   replaced by a controller state whose derivative is that effort and which is held
//!   quasi-static, so `equations` makes the demand a run-time unknown with that effort
//!   as its residual, solved with the junction pressures at every instant;
//! - the storages the statement holds are held quasi-static, the oil volumes between
//!   the actuators and the wheels whose pressure would otherwise be a state the demand
//!   acts on only through its derivative (a higher-index problem);
//! - outputs `follow.shortfall` and `follow.flow` record the source's effort and flow.
//!
//! Everything else (the energy management, the accumulator, the energies) is the
//! model's own. Controller states that integrate the speed error stay at their initial
//! value: the error is zero by construction.

use crate::diagnostic::{Code, Diagnostic};
use crate::expr::{Expr, Ref, Var};
use crate::graph::{Backward, Bond, BondGraph, Element, Law, Output, State};

/// The name of the source `derive` adds and the prefix of what it records.
pub const SOURCE: &str = "follow";

/// The backward-facing graph of `g`, or a diagnostic if `g` has no `follow` statement.
pub fn derive(g: &BondGraph) -> Result<BondGraph, Diagnostic> {
    let Some(w) = g.follow.clone() else {
        return Err(Diagnostic::new(
            Code::BadFollow,
            format!("model `{}` has no `follow` statement, so it has no backward-facing evaluation", g.name),
        )
        .help("declare what the vehicle follows and which signal is the driver's demand, e.g. `follow car.v = cycle.speed by ems.demand holding tm`"));
    };
    let mut b = g.clone();
    let junction = &g.elements[w.junction as usize];
    let domain = junction.domain.expect("a junction's domain is known");
    let source = b.elements.len() as u32;
    let bond = b.bonds.len() as u32;
    b.bonds.push(Bond {
        from: source,
        to: w.junction,
        domain,
        span: w.span,
    });
    b.elements[w.junction as usize].bonds.push(bond);
    b.elements.push(Element {
        name: SOURCE.to_string(),
        law: Law::Sf(w.speed.clone()),
        modulated: false,
        bonds: vec![bond],
        domain: Some(domain),
        initial: None,
        span: w.span,
        instance: None,
        quasi_static: false,
    });
    for &e in &w.holding {
        b.elements[e as usize].quasi_static = true;
    }
    let signal = &g.signals[w.demand as usize];
    let demand = b.states.len() as u32;
    b.states.push(State {
        name: signal.name.clone(),
        initial: Expr::Num(0.0, Some(signal.dim)),
        derivative: Expr::Ref(Ref::Var(source, Var::Effort)),
        dim: signal.dim,
        span: signal.span,
    });
    b.signals[w.demand as usize].value = Expr::Ref(Ref::State(demand));
    b.outputs.push(Output {
        name: format!("{SOURCE}.shortfall"),
        value: Expr::Ref(Ref::Var(source, Var::Effort)),
        dim: domain.dim(Var::Effort),
        span: w.span,
    });
    b.outputs.push(Output {
        name: format!("{SOURCE}.flow"),
        value: Expr::Ref(Ref::Var(source, Var::Flow)),
        dim: domain.dim(Var::Flow),
        span: w.span,
    });
    b.backward = Some(Backward { source, demand });
    Ok(b)
}
