//! diffsol's variable-order BDF (`Method::Bdf`) behind the same driver contract as our
//! one-step methods: it lands on every stop (table samples, the output grid, the end)
//! with `set_stop_time`; it locates the zero crossings of `System::conditions` with
//! diffsol's root finding, pins the state there, steps across the jump by a step too short
//! to see it and restarts the method (the multistep history does not survive a jump); it
//! reports step-size underflow, a failed right-hand side and a sliding mode (`Chattering`)
//! with the time and keeps the last accepted state in `x`.
//!
//! At a table sample the input's slope changes, not its value: the history is kept
//! there (restarting BDF at every sample of a 1 Hz cycle would hold it at order one), and
//! its error test sees the kink.

use super::{changed, Failure, FailureKind, Options, Stats};
use crate::system::{RhsError, System};
use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason};
use std::cell::RefCell;

type M = NalgebraMat<f64>;
type LS = NalgebraLU<f64>;

/// The system, its cached Jacobian and the counts the closures keep.
struct Shared<'s> {
    sys: &'s mut dyn System,
    jac: Vec<f64>,
    /// (t, x) of `jac`.
    at: (f64, Vec<f64>),
    rhs: usize,
    jacobians: usize,
    /// The first right-hand side that failed since it was last read.
    error: Option<RhsError>,
    /// Where a right-hand side last gave a value that is not a number, since the last
    /// accepted step: (t, state).
    nan: Option<(f64, usize)>,
}

pub(crate) fn integrate(
    sys: &mut dyn System,
    t0: f64,
    t1: f64,
    x: &mut [f64],
    o: &Options,
    observe: &mut dyn FnMut(f64, &[f64]),
) -> Result<Stats, Failure> {
    let n = x.len();
    let nc = sys.conditions_len();
    let mut stats = Stats::default();
    let fail = |kind, t, state, stats| {
        Err(Failure {
            kind,
            t,
            state,
            stats,
        })
    };
    // Every state the model reads stays under error control (`System::tolerance_scale`
    // is not read): left out, the energies no longer held BDF's steps short, and the
    // flagship's lowest line pressure came out 1.3 bar too low in a sweep (Rodas4: within
    // 1e-4). Only the unread states (the audit's) are left out, by a tolerance nothing
    // reaches; diffsol's norm is a mean over all states, so the others' tolerances shrink
    // by √(n / controlled) to keep the norm the run without them has.
    let unread = |i: usize| sys.unread().get(i).copied().unwrap_or(false);
    let controlled = (0..n).filter(|&i| !unread(i)).count().max(1);
    let k = (n as f64 / controlled as f64).sqrt();
    let atol: Vec<f64> = (0..n)
        .map(|i| if unread(i) { 1e300 } else { o.atol / k })
        .collect();
    let (stops, grid) = super::stops(sys, t0, t1, o);
    if t1 <= t0 {
        // A span of no time (a cycle of one sample): the start is the result, as with the
        // one-step methods; diffsol refuses a stop at its current time.
        observe(t0, x);
        return Ok(stats);
    }
    if n == 0 {
        // Nothing to integrate (diffsol's solvers need a state).
        observe(t0, x);
        for &stop in &stops {
            if o.every.is_some() || stop == t1 {
                observe(stop, x);
            }
        }
        return Ok(stats);
    }

    let shared = RefCell::new(Shared {
        sys,
        jac: vec![0.0; n * n],
        at: (f64::NAN, vec![f64::NAN; n]),
        rhs: 0,
        jacobians: 0,
        error: None,
        nan: None,
    });
    let x0 = x.to_vec();
    let rhs = |y: &[f64], _p: &[f64], t: f64, dy: &mut [f64]| {
        let mut s = shared.borrow_mut();
        s.rhs += 1;
        if let Err(e) = s.sys.rhs(t, y, dy) {
            s.error.get_or_insert(e);
            dy.iter_mut().for_each(|v| *v = f64::NAN);
        } else if let Some(i) = dy.iter().position(|v| !v.is_finite()) {
            s.nan = Some((t, i));
        }
    };
    // diffsol asks for J·v column by column: the Jacobian is evaluated once per (t, x).
    let jac = |y: &[f64], _p: &[f64], t: f64, v: &[f64], out: &mut [f64]| {
        let mut s = shared.borrow_mut();
        let s = &mut *s;
        if s.at.0 != t || s.at.1 != y {
            s.jacobians += 1;
            if let Err(e) = s.sys.jacobian(t, y, &mut s.jac) {
                s.error.get_or_insert(e);
                s.jac.iter_mut().for_each(|v| *v = f64::NAN);
            }
            s.at.0 = t;
            s.at.1.copy_from_slice(y);
        }
        out.fill(0.0);
        for (c, &vc) in v.iter().enumerate() {
            if vc != 0.0 {
                for (o, j) in out.iter_mut().zip(&s.jac[n * c..n * (c + 1)]) {
                    *o += j * vc;
                }
            }
        }
    };
    // diffsol wants at least one root function when roots are given: a constant one
    // for a model without switches.
    let roots = |y: &[f64], _p: &[f64], t: f64, g: &mut [f64]| {
        if nc == 0 {
            g[0] = 1.0;
            return;
        }
        let mut s = shared.borrow_mut();
        if let Err(e) = s.sys.conditions(t, y, g) {
            s.error.get_or_insert(e);
        }
    };
    let builder = OdeBuilder::<M>::new()
        .t0(t0)
        .rtol(o.rtol / k)
        .atol(atol)
        .rhs_implicit(rhs, jac)
        .init(
            move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&x0),
            n,
        )
        .root(roots, nc.max(1));
    let problem = match builder.build() {
        Ok(p) => p,
        Err(e) => return fail(diffsol_failure(&e), t0, None, stats),
    };
    let mut solver = match problem.bdf::<LS>() {
        Ok(s) => s,
        Err(e) => {
            let s = shared.borrow();
            stats.rhs = s.rhs;
            let kind = s
                .error
                .clone()
                .map_or_else(|| diffsol_failure(&e), FailureKind::Rhs);
            return fail(kind, t0, None, stats);
        }
    };
    // Beyond the steps the stops force, as for the one-step methods.
    *diffsol::OdeSolverConfig::as_base_mut(solver.config_mut()).maximum_number_timesteps =
        o.max_steps.saturating_add(stops.len());
    observe(t0, x);

    let mut g0 = vec![0.0; nc];
    let mut g1 = vec![0.0; nc];
    let mut ya = vec![0.0; n];
    let mut fa = vec![0.0; n];
    let mut chatter = 0usize;
    let mut last_event = f64::NEG_INFINITY;
    let mut gi = 0;
    // One solver for the whole run (a restart resets its state, not its statistics,
    // which are cumulative): its counts are the run's.
    let count = |solver: &diffsol::Bdf<'_, _, LS>, st: &mut Stats| {
        let d = solver.get_statistics();
        st.steps = d.number_of_steps;
        st.rejected = d.number_of_error_test_failures + d.number_of_nonlinear_solver_fails;
        st.factorizations = d.number_of_linear_solver_setups;
    };
    for &stop in &stops {
        if let Err(e) = solver.set_stop_time(stop) {
            count(&solver, &mut stats);
            return fail(diffsol_failure(&e), solver.state().t, None, stats);
        }
        loop {
            let t_prev = solver.state().t;
            // diffsol is not ours: a panic inside it becomes a failure, not an abort.
            let reason = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| solver.step()))
                .unwrap_or_else(|_| {
                    Err(diffsol::error::DiffsolError::Other(
                        "diffsol BDF failed internally (a panic)".into(),
                    ))
                });
            let (t_now, failed) = {
                let s = shared.borrow();
                stats.rhs = s.rhs;
                stats.jacobians = s.jacobians;
                (solver.state().t, s.error.clone())
            };
            count(&solver, &mut stats);
            let reason = match reason {
                Ok(r) => r,
                Err(e) => {
                    // A law that gave NaN is named as such, not as the step-size collapse
                    // it caused.
                    if let (None, Some((t, i))) = (&failed, shared.borrow().nan) {
                        return fail(FailureKind::NonFinite, t, Some(i), stats);
                    }
                    let state = blame(&mut *shared.borrow_mut().sys, t_now, x, o);
                    let kind = failed.map_or_else(|| diffsol_failure(&e), FailureKind::Rhs);
                    return fail(kind, t_now, state, stats);
                }
            };
            shared.borrow_mut().nan = None;
            match reason {
                OdeSolverStopReason::InternalTimestep => {
                    read(solver.state().y, x);
                    if o.every.is_none() {
                        observe(t_now, x);
                    }
                }
                OdeSolverStopReason::TstopReached => {
                    read(solver.state().y, x);
                    break;
                }
                OdeSolverStopReason::RootFound(t_root, _) => {
                    if nc == 0 {
                        continue;
                    }
                    // Bisect the step's interpolant for the crossing to rounding (diffsol
                    // stops at its own tolerance), pin the state just before it, then step
                    // across by a step too short to see the jump (lengthened while rounding
                    // leaves the condition where it was), and restart there.
                    let cond = |t: f64, y: &mut [f64], g: &mut [f64]| -> bool {
                        let Ok(v) = solver.interpolate(t) else {
                            return false;
                        };
                        read(&v, y);
                        shared.borrow_mut().sys.conditions(t, y, g).is_ok()
                    };
                    let (mut lo, mut hi) = (t_prev, t_now.min(t_root.max(t_prev)));
                    if !cond(lo, &mut ya, &mut g0) {
                        return fail(
                            diffsol_failure(&diffsol::error::DiffsolError::Other(
                                "the root could not be bisected".into(),
                            )),
                            t_now,
                            None,
                            stats,
                        );
                    }
                    if !(cond(hi, &mut ya, &mut g1) && changed(&g0, &g1)) {
                        hi = t_now;
                    }
                    let resolution = 8.0 * f64::EPSILON * t_now.abs().max(1.0);
                    while hi - lo > resolution {
                        let mid = 0.5 * (lo + hi);
                        if cond(mid, &mut ya, &mut g1) && !changed(&g0, &g1) {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    if let Err(e) = solver.state_mut_back(lo) {
                        return fail(diffsol_failure(&e), t_now, None, stats);
                    }
                    read(solver.state().y, x);
                    let t = lo;
                    {
                        let mut s = shared.borrow_mut();
                        let before = s.sys.conditions(t, x, &mut g0);
                        if let Err(e) = before.and_then(|()| s.sys.rhs(t, x, &mut fa)) {
                            return fail(FailureKind::Rhs(e), t, None, stats);
                        }
                    }
                    let mut across = 8.0 * f64::EPSILON * t.abs().max(1.0);
                    for _ in 0..8 {
                        for i in 0..n {
                            ya[i] = x[i] + across * fa[i];
                        }
                        let mut s = shared.borrow_mut();
                        let ok = s.sys.conditions(t + across, &ya, &mut g1).is_ok();
                        if !ok || changed(&g0, &g1) {
                            break;
                        }
                        across *= 4.0;
                    }
                    let t = t + across;
                    x.copy_from_slice(&ya);
                    stats.events += 1;
                    chatter = if t - last_event < 1e-6 * t.abs().max(1.0) {
                        chatter + 1
                    } else {
                        0
                    };
                    last_event = t;
                    if chatter >= 8 {
                        let k = (0..nc)
                            .find(|&k| changed(&g0[k..k + 1], &g1[k..k + 1]))
                            .unwrap_or(0);
                        return fail(FailureKind::Chattering(k), t, None, stats);
                    }
                    if o.every.is_none() {
                        observe(t, x);
                    }
                    // The solver from (t, x): order one, its history after the jump.
                    {
                        let st = solver.state_mut();
                        *st.t = t;
                        write(st.y, x);
                    }
                    {
                        let mut s = shared.borrow_mut();
                        if let Err(e) = s.sys.rhs(t, x, &mut fa) {
                            return fail(FailureKind::Rhs(e), t, None, stats);
                        }
                    }
                    write(solver.state_mut().dy, &fa);
                    if t >= stop {
                        break;
                    }
                    if let Err(e) = solver.set_stop_time(stop) {
                        return fail(diffsol_failure(&e), t, None, stats);
                    }
                }
            }
        }
        let on_grid = gi < grid.len() && (grid[gi] - stop).abs() <= 1e-12 * stop.abs().max(1.0);
        if on_grid {
            gi += 1;
        }
        if on_grid || o.every.is_none() || stop == t1 {
            observe(stop, x);
        }
    }
    Ok(stats)
}

/// The state most to blame at a failure, at the last accepted point: the first that is
/// not finite (or whose derivative is not), else the one that moves fastest against its
/// tolerance, which is what made the steps shrink.
fn blame(sys: &mut dyn System, t: f64, x: &[f64], o: &Options) -> Option<usize> {
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Some(i);
    }
    let mut f = vec![0.0; x.len()];
    sys.rhs(t, x, &mut f).ok()?;
    if let Some(i) = f.iter().position(|v| !v.is_finite()) {
        return Some(i);
    }
    (0..x.len()).max_by(|&a, &b| {
        let r = |i: usize| f[i].abs() / (o.atol + o.rtol * x[i].abs());
        r(a).total_cmp(&r(b))
    })
}

fn read(v: &diffsol::NalgebraVec<f64>, x: &mut [f64]) {
    for (i, xi) in x.iter_mut().enumerate() {
        *xi = v[i];
    }
}

fn write(v: &mut diffsol::NalgebraVec<f64>, x: &[f64]) {
    for (i, &xi) in x.iter().enumerate() {
        v[i] = xi;
    }
}

/// diffsol's error as ours: the step-size collapse and the step budget by kind, any
/// other (40 rejected steps in a row, Newton failing within a step) in diffsol's words.
fn diffsol_failure(e: &diffsol::error::DiffsolError) -> FailureKind {
    use diffsol::error::{DiffsolError, OdeSolverError};
    match e {
        DiffsolError::OdeSolverError(OdeSolverError::StepSizeTooSmall { .. }) => {
            FailureKind::StepSizeUnderflow
        }
        DiffsolError::OdeSolverError(OdeSolverError::TooManyTimesteps { .. }) => {
            FailureKind::TooManySteps
        }
        _ => FailureKind::Rhs(RhsError {
            message: format!("diffsol BDF: {e}"),
        }),
    }
}
