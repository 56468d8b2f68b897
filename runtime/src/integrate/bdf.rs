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
    /// BDF's states (`kept`) and the quadratures (`quad`), indices into the system's.
    kept: Vec<usize>,
    quad: Vec<usize>,
    /// The system's state, BDF's scattered into it (the quadratures' entries are read by
    /// nothing), and its derivative.
    full: Vec<f64>,
    dfull: Vec<f64>,
    /// The system's Jacobian, n×n by columns.
    jac: Vec<f64>,
    /// (t, BDF's state) of `jac`.
    at: (f64, Vec<f64>),
    rhs: usize,
    jacobians: usize,
    /// The first right-hand side that failed since it was last read.
    error: Option<RhsError>,
    /// Where a right-hand side last gave a value that is not a number, since the last
    /// accepted step: (t, state).
    nan: Option<(f64, usize)>,
}

/// Which of the system's states a closure of diffsol's is about.
#[derive(Clone, Copy)]
enum Part {
    Kept,
    Quad,
}

impl Shared<'_> {
    fn part(&self, p: Part) -> &[usize] {
        match p {
            Part::Kept => &self.kept,
            Part::Quad => &self.quad,
        }
    }

    fn scatter(&mut self, y: &[f64]) {
        for (&i, &v) in self.kept.iter().zip(y) {
            self.full[i] = v;
        }
    }

    /// The derivative of `p`'s states at BDF's state `y` into `d`; where one is not
    /// finite, its place in `p`. A failed right-hand side is kept, `d` made NaN.
    fn derivative(&mut self, t: f64, y: &[f64], d: &mut [f64], p: Part) -> Option<usize> {
        self.rhs += 1;
        self.scatter(y);
        let r = match p {
            Part::Kept => self.sys.rhs(t, &self.full, &mut self.dfull),
            Part::Quad => self.sys.rhs_aside(t, &self.full, &mut self.dfull),
        };
        if let Err(e) = r {
            self.error.get_or_insert(e);
            d.iter_mut().for_each(|v| *v = f64::NAN);
            return None;
        }
        for (v, &i) in d.iter_mut().zip(self.part(p)) {
            *v = self.dfull[i];
        }
        d.iter().position(|v| !v.is_finite())
    }

    /// `out` = J_{p,kept}·v at BDF's state `y`, the Jacobian evaluated once per (t, y).
    fn jacobian_times(&mut self, t: f64, y: &[f64], v: &[f64], out: &mut [f64], p: Part) {
        let n = self.full.len();
        if self.at.0 != t || self.at.1 != y {
            self.jacobians += 1;
            self.scatter(y);
            if let Err(e) = self.sys.jacobian(t, &self.full, &mut self.jac) {
                self.error.get_or_insert(e);
                self.jac.iter_mut().for_each(|v| *v = f64::NAN);
            }
            self.at.0 = t;
            self.at.1.copy_from_slice(y);
        }
        out.fill(0.0);
        let rows = self.part(p);
        for (&c, &vc) in self.kept.iter().zip(v) {
            if vc != 0.0 {
                let column = &self.jac[n * c..n * (c + 1)];
                for (o, &r) in out.iter_mut().zip(rows) {
                    *o += column[r] * vc;
                }
            }
        }
    }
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
    // Every state the model reads is BDF's, under error control (`System::tolerance_scale`
    // is not read): left out, the energies no longer held BDF's steps short, and the
    // flagship's lowest line pressure came out 1.3 bar too low in a sweep (Rodas4: within
    // 1e-4). The unread states (the audit's integrals) are diffsol's integrated outputs
    // instead: outside its Newton matrix and its error control, so that the run which
    // watches them takes the very steps of the run which does not.
    let unread = |i: usize| sys.unread().get(i).copied().unwrap_or(false);
    let (mut kept, mut quad): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| !unread(i));
    if kept.is_empty() {
        // Nothing but quadratures: BDF needs a state, so they are its states.
        (kept, quad) = ((0..n).collect(), Vec::new());
    }
    let (m, nq) = (kept.len(), quad.len());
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

    // The quadratures' values at the start: diffsol's integrals start from 0.
    let q0: Vec<f64> = quad.iter().map(|&i| x[i]).collect();
    let y0: Vec<f64> = kept.iter().map(|&i| x[i]).collect();
    let shared = RefCell::new(Shared {
        sys,
        kept: kept.clone(),
        quad: quad.clone(),
        full: x.to_vec(),
        dfull: vec![0.0; n],
        jac: vec![0.0; n * n],
        at: (f64::NAN, vec![f64::NAN; m]),
        rhs: 0,
        jacobians: 0,
        error: None,
        nan: None,
    });
    let rhs = |y: &[f64], _p: &[f64], t: f64, dy: &mut [f64]| {
        let mut s = shared.borrow_mut();
        if let Some(i) = s.derivative(t, y, dy, Part::Kept) {
            s.nan = Some((t, s.kept[i]));
        }
    };
    let out = |y: &[f64], _p: &[f64], t: f64, g: &mut [f64]| {
        let mut s = shared.borrow_mut();
        if let Some(i) = s.derivative(t, y, g, Part::Quad) {
            s.nan = Some((t, s.quad[i]));
        }
    };
    // diffsol asks for J·v column by column: the Jacobian is evaluated once per (t, x).
    let jac = |y: &[f64], _p: &[f64], t: f64, v: &[f64], out: &mut [f64]| {
        shared.borrow_mut().jacobian_times(t, y, v, out, Part::Kept);
    };
    let out_jac = |y: &[f64], _p: &[f64], t: f64, v: &[f64], out: &mut [f64]| {
        shared.borrow_mut().jacobian_times(t, y, v, out, Part::Quad);
    };
    // diffsol wants at least one root function when roots are given: a constant one
    // for a model without switches.
    let roots = |y: &[f64], _p: &[f64], t: f64, g: &mut [f64]| {
        if nc == 0 {
            g[0] = 1.0;
            return;
        }
        let mut s = shared.borrow_mut();
        let s = &mut *s;
        s.scatter(y);
        if let Err(e) = s.sys.conditions(t, &s.full, g) {
            s.error.get_or_insert(e);
        }
    };
    let builder = OdeBuilder::<M>::new()
        .t0(t0)
        .rtol(o.rtol)
        .atol(vec![o.atol; m])
        .rhs_implicit(rhs, jac)
        .init(
            move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&y0),
            m,
        )
        .root(roots, nc.max(1))
        .out_implicit(out, out_jac, nq.max(1))
        .integrate_out(nq > 0);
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
                    let state = blame(&mut *shared.borrow_mut().sys, t_now, x, o, &kept);
                    let kind = failed.map_or_else(|| diffsol_failure(&e), FailureKind::Rhs);
                    return fail(kind, t_now, state, stats);
                }
            };
            shared.borrow_mut().nan = None;
            match reason {
                OdeSolverStopReason::InternalTimestep => {
                    take(&solver.state(), &kept, &quad, &q0, x);
                    if o.every.is_none() {
                        observe(t_now, x);
                    }
                }
                OdeSolverStopReason::TstopReached => {
                    take(&solver.state(), &kept, &quad, &q0, x);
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
                        read(&v, &kept, y);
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
                    take(&solver.state(), &kept, &quad, &q0, x);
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
                        let mut s = shared.borrow_mut();
                        if let Err(e) = s.sys.rhs(t, x, &mut fa) {
                            return fail(FailureKind::Rhs(e), t, None, stats);
                        }
                    }
                    {
                        let st = solver.state_mut();
                        *st.t = t;
                        write(st.y, &kept, x, None);
                        write(st.dy, &kept, &fa, None);
                        write(st.g, &quad, x, Some(&q0));
                        write(st.dg, &quad, &fa, None);
                    }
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
fn blame(sys: &mut dyn System, t: f64, x: &[f64], o: &Options, kept: &[usize]) -> Option<usize> {
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Some(i);
    }
    let mut f = vec![0.0; x.len()];
    sys.rhs(t, x, &mut f).ok()?;
    if let Some(i) = f.iter().position(|v| !v.is_finite()) {
        return Some(i);
    }
    kept.iter().copied().max_by(|&a, &b| {
        let r = |i: usize| f[i].abs() / (o.atol + o.rtol * x[i].abs());
        r(a).total_cmp(&r(b))
    })
}

/// The solver's state as the system's: BDF's states, and the quadratures from their start.
fn take(
    st: &diffsol::StateRef<'_, diffsol::NalgebraVec<f64>>,
    kept: &[usize],
    quad: &[usize],
    q0: &[f64],
    x: &mut [f64],
) {
    read(st.y, kept, x);
    for (j, &i) in quad.iter().enumerate() {
        x[i] = q0[j] + st.g[j];
    }
}

/// `v`'s entries at `idx` of the system's state `x`.
fn read(v: &diffsol::NalgebraVec<f64>, idx: &[usize], x: &mut [f64]) {
    for (j, &i) in idx.iter().enumerate() {
        x[i] = v[j];
    }
}

/// `x` at `idx` into `v`, less `from` (the quadratures' start, where diffsol's integrals
/// are 0).
fn write(v: &mut diffsol::NalgebraVec<f64>, idx: &[usize], x: &[f64], from: Option<&[f64]>) {
    for (j, &i) in idx.iter().enumerate() {
        v[j] = x[i] - from.map_or(0.0, |f| f[j]);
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
