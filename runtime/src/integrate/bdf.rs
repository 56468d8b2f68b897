//! diffsol's variable-order BDF (`Method::Bdf`) under the one driver (`driver::drive`):
//! a proposed step is one of diffsol's internal steps, landing on every stop with
//! `set_stop_time`; a step cut at an event moves the solver back along its interpolant
//! (`state_mut_back`), and after the jump the solver starts again from the new point at
//! order one (the multistep history does not survive a jump).
//!
//! At a table sample the input's slope changes, not its value: the history is kept
//! there (restarting BDF at every sample of a 1 Hz cycle would hold it at order one), and
//! its error test sees the kink.

use super::driver::{drive, Halt, Proposal, Steps};
use super::{Failure, FailureKind, Options, Stats};
use crate::system::{RhsError, System};
use diffsol::{
    NalgebraLU, NalgebraMat, NalgebraVec, OdeBuilder, OdeEquations, OdeSolverMethod,
    OdeSolverStopReason, Op,
};
use std::cell::RefCell;
use std::marker::PhantomData;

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

/// Integrate `sys` from (t0, x) through the stops with BDF.
pub(crate) fn integrate(
    sys: &mut dyn System,
    t0: f64,
    x: &mut [f64],
    o: &Options,
    stops: (&[f64], &[f64]),
    observe: &mut dyn FnMut(f64, &[f64]),
) -> Result<Stats, Failure> {
    let n = x.len();
    let nc = sys.conditions_len();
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
    let fail = |kind, stats| {
        Err(Failure {
            kind,
            t: t0,
            state: None,
            stats,
        })
    };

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
    let builder = OdeBuilder::<M>::new()
        .t0(t0)
        .rtol(o.rtol)
        .atol(vec![o.atol; m])
        .rhs_implicit(rhs, jac)
        .init(
            move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&y0),
            m,
        )
        .out_implicit(out, out_jac, nq.max(1))
        .integrate_out(nq > 0);
    let problem = match builder.build() {
        Ok(p) => p,
        Err(e) => return fail(diffsol_failure(&e), Stats::default()),
    };
    let mut solver = match problem.bdf::<LS>() {
        Ok(s) => s,
        Err(e) => {
            let s = shared.borrow();
            let stats = Stats {
                rhs: s.rhs,
                ..Stats::default()
            };
            let kind = s
                .error
                .clone()
                .map_or_else(|| diffsol_failure(&e), FailureKind::Rhs);
            return fail(kind, stats);
        }
    };
    // Beyond the steps the stops force, as for the one-step methods.
    *diffsol::OdeSolverConfig::as_base_mut(solver.config_mut()).maximum_number_timesteps =
        o.max_steps.saturating_add(stops.0.len());
    let mut run = Run {
        solver,
        shared: &shared,
        kept,
        quad,
        q0,
        nc,
        o,
        stop: None,
        h: 0.0,
        seen: Stats::default(),
        fa: vec![0.0; n],
        fa_at: f64::NAN,
        eqn: equations_of(&problem),
    };
    drive(&mut run, t0, x, o, stops, observe)
}

/// The problem's equation type, which its closures leave unnamed.
fn equations_of<Eqn>(_: &diffsol::OdeSolverProblem<Eqn>) -> PhantomData<&Eqn>
where
    Eqn: OdeEquations,
{
    PhantomData
}

/// One BDF run under the driver: the solver, its system, and what the driver's calls
/// carry from one to the next.
struct Run<'r, 's, 'a, Eqn, S>
where
    Eqn: OdeEquations + 'a,
{
    solver: S,
    shared: &'r RefCell<Shared<'s>>,
    kept: Vec<usize>,
    quad: Vec<usize>,
    q0: Vec<f64>,
    nc: usize,
    o: &'r Options,
    /// The stop the solver was last told to land on; `None` after a restart.
    stop: Option<f64>,
    /// The length of the proposed step.
    h: f64,
    /// diffsol's and the closures' counts when last read (they are cumulative).
    seen: Stats,
    /// The derivative at `fa_at`, for the jump across an event.
    fa: Vec<f64>,
    fa_at: f64,
    eqn: PhantomData<&'a Eqn>,
}

impl<'a, Eqn, S> Run<'_, '_, 'a, Eqn, S>
where
    Eqn: OdeEquations + Op<T = f64, V = NalgebraVec<f64>> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    /// Add what diffsol and the closures did since they were last read.
    fn count(&mut self, st: &mut Stats) {
        let d = self.solver.get_statistics();
        let s = self.shared.borrow();
        let now = Stats {
            steps: d.number_of_steps,
            rejected: d.number_of_error_test_failures + d.number_of_nonlinear_solver_fails,
            factorizations: d.number_of_linear_solver_setups,
            rhs: s.rhs,
            jacobians: s.jacobians,
            events: 0,
        };
        st.steps += now.steps - self.seen.steps;
        st.rejected += now.rejected - self.seen.rejected;
        st.factorizations += now.factorizations - self.seen.factorizations;
        st.rhs += now.rhs - self.seen.rhs;
        st.jacobians += now.jacobians - self.seen.jacobians;
        self.seen = now;
    }

    /// The system's state at the solver's current point into `y`.
    fn take(&self, y: &mut [f64]) {
        take(&self.solver.state(), &self.kept, &self.quad, &self.q0, y);
    }
}

impl<'a, Eqn, S> Steps for Run<'_, '_, 'a, Eqn, S>
where
    Eqn: OdeEquations + Op<T = f64, V = NalgebraVec<f64>> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    fn conditions(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
        self.shared.borrow_mut().sys.conditions(t, x, g)
    }

    fn conditions_len(&self) -> usize {
        self.nc
    }

    fn locates_events(&self) -> bool {
        true
    }

    fn start(&mut self, _t: f64, _x: &[f64], _stats: &mut Stats) -> Result<(), Halt> {
        // The solver began at (t0, x) when it was built.
        Ok(())
    }

    fn propose(
        &mut self,
        t: f64,
        x: &[f64],
        stop: f64,
        end: &mut [f64],
        stats: &mut Stats,
    ) -> Result<Proposal, Halt> {
        if self.stop != Some(stop) {
            match self.solver.set_stop_time(stop) {
                Ok(()) => self.stop = Some(stop),
                // A stop within diffsol's rounding of the time (100 ε of |t| + |h|: a run
                // of 1e-300 s) is where the solver already is: diffsol has moved its
                // time onto it, and the state is the same.
                Err(diffsol::error::DiffsolError::OdeSolverError(
                    diffsol::error::OdeSolverError::StopTimeAtCurrentTime,
                )) => {
                    self.take(end);
                    self.h = stop - t;
                    return Ok(Proposal { t: stop, h: self.h });
                }
                Err(e) => {
                    self.count(stats);
                    return Err(Halt::new(diffsol_failure(&e), t, None));
                }
            }
        }
        // diffsol is not ours: a panic inside it becomes a failure, not an abort.
        let solver = &mut self.solver;
        let reason = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| solver.step()))
            .unwrap_or_else(|_| {
                Err(diffsol::error::DiffsolError::Other(
                    "diffsol BDF failed internally (a panic)".into(),
                ))
            });
        self.count(stats);
        let t_now = self.solver.state().t;
        let failed = self.shared.borrow_mut().error.take();
        match reason {
            Ok(reason) => {
                self.shared.borrow_mut().nan = None;
                self.take(end);
                let t_end = match reason {
                    OdeSolverStopReason::TstopReached => stop,
                    OdeSolverStopReason::InternalTimestep | OdeSolverStopReason::RootFound(..) => {
                        t_now
                    }
                };
                self.h = t_end - t;
                Ok(Proposal {
                    t: t_end,
                    h: self.h,
                })
            }
            Err(e) => {
                // A law that gave NaN is named as such, not as the step-size collapse it
                // caused.
                if let (None, Some((t, i))) = (&failed, self.shared.borrow().nan) {
                    return Err(Halt::new(FailureKind::NonFinite, t, Some(i)));
                }
                let state = blame(
                    &mut *self.shared.borrow_mut().sys,
                    t_now,
                    x,
                    self.o,
                    &self.kept,
                );
                let kind = failed.map_or_else(|| diffsol_failure(&e), FailureKind::Rhs);
                Err(Halt::new(kind, t_now, state))
            }
        }
    }

    fn accept(&mut self, _stats: &mut Stats) -> bool {
        // diffsol took the step, its error test passed, when it proposed it.
        true
    }

    fn within(&mut self, t: f64, x: &[f64], theta: f64, y: &mut [f64], _stats: &mut Stats) -> bool {
        let Ok(v) = self.solver.interpolate(t + theta * self.h) else {
            return false;
        };
        y.copy_from_slice(x);
        read(&v, &self.kept, y);
        true
    }

    fn cut(
        &mut self,
        t: f64,
        _x: &[f64],
        theta: f64,
        y: &mut [f64],
        stats: &mut Stats,
    ) -> Result<bool, Halt> {
        if let Err(e) = self.solver.state_mut_back(t + theta * self.h) {
            self.count(stats);
            return Err(Halt::new(diffsol_failure(&e), t + self.h, None));
        }
        self.take(y);
        Ok(true)
    }

    fn jump(
        &mut self,
        t: f64,
        x: &[f64],
        dt: f64,
        y: &mut [f64],
        _stats: &mut Stats,
    ) -> Result<(), Halt> {
        // An explicit Euler step: diffsol's own would reach back into the history.
        if self.fa_at != t {
            let r = self.shared.borrow_mut().sys.rhs(t, x, &mut self.fa);
            r.map_err(|e| Halt::rhs(e, t))?;
            self.fa_at = t;
        }
        for ((y, &x), &f) in y.iter_mut().zip(x).zip(&self.fa) {
            *y = x + dt * f;
        }
        Ok(())
    }

    fn restart(
        &mut self,
        t: f64,
        x: &[f64],
        at_stop: bool,
        _stats: &mut Stats,
    ) -> Result<(), Halt> {
        if at_stop {
            return Ok(());
        }
        // The solver from (t, x): order one, its history after the jump.
        let r = self.shared.borrow_mut().sys.rhs(t, x, &mut self.fa);
        r.map_err(|e| Halt::rhs(e, t))?;
        self.fa_at = f64::NAN;
        let st = self.solver.state_mut();
        *st.t = t;
        write(st.y, &self.kept, x, None);
        write(st.dy, &self.kept, &self.fa, None);
        write(st.g, &self.quad, x, Some(&self.q0));
        write(st.dg, &self.quad, &self.fa, None);
        self.stop = None;
        Ok(())
    }

    fn next_step(&self) -> Option<f64> {
        // BDF keeps its own step control and starts afresh in the next piece.
        None
    }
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
