//! Integrators: an adaptive explicit pair (Dormand–Prince 5(4)), an adaptive L-stable
//! Rosenbrock method with the analytic Jacobian (Rodas4), the implicit midpoint rule and
//! diffsol's BDF, all under one driver (`driver`) that never steps across a breakpoint
//! (the samples of a drive cycle), stops on the output grid, locates events and steps
//! across them, and ends a failure with the time, the state and what was computed so
//! far. The one-step methods are `Stepper`s under `one_step`; BDF is `bdf`.

mod bdf;
mod dopri5;
mod driver;
mod midpoint;
mod one_step;
mod rodas4;

use crate::system::{RhsError, System};
use driver::Steps;
use std::fmt;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Dormand–Prince 5(4), explicit: for non-stiff models.
    Dopri5,
    /// Rodas4 (Hairer–Wanner), L-stable Rosenbrock of order 4(3): for stiff models.
    Rodas4,
    /// diffsol's variable-order BDF (orders 1–5) with the analytic Jacobian: for stiff
    /// models at moderate accuracy, where it takes fewer right-hand sides than Rodas4.
    Bdf,
    /// The implicit midpoint rule, one step from table sample to table sample (no
    /// longer than `h_max`), with no error control and no event location: for the
    /// backward-facing evaluation, whose switches move its algebraic solution, not its
    /// steps. `rtol` and `atol` set when its implicit equations are solved.
    Midpoint,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Dopri5 => "dopri5",
            Method::Rodas4 => "rodas4",
            Method::Bdf => "bdf",
            Method::Midpoint => "midpoint",
        }
    }
    /// The order of the embedded (lower) solution plus one, for step-size control.
    fn error_exponent(self) -> f64 {
        match self {
            Method::Dopri5 => 1.0 / 5.0,
            Method::Rodas4 | Method::Bdf => 1.0 / 4.0,
            Method::Midpoint => 1.0 / 2.0,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Options {
    pub method: Method,
    pub rtol: f64,
    pub atol: f64,
    /// Record the solution on this grid (and at the end); `None` records every step.
    pub every: Option<f64>,
    /// The largest step.
    pub h_max: f64,
    /// Take steps of exactly this size with no error control (for convergence studies).
    pub fixed_step: Option<f64>,
    /// Steps (accepted and rejected) a run may take beyond one per stop (output time,
    /// table sample).
    pub max_steps: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            method: Method::Rodas4,
            rtol: 1e-6,
            atol: 1e-9,
            every: None,
            h_max: f64::INFINITY,
            fixed_step: None,
            max_steps: 2_000_000,
        }
    }
}

/// An option the chosen method cannot carry out, found before integrating: the request
/// is wrong, not the model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unsupported {
    pub method: Method,
    /// What it cannot do, and what to use instead.
    pub what: &'static str,
}

impl fmt::Display for Unsupported {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.method.name(), self.what)
    }
}

impl std::error::Error for Unsupported {}

impl Options {
    /// Whether the method can integrate `sys` as asked: what `integrate` would refuse.
    pub fn supported_by(&self, sys: &dyn System) -> Result<(), Unsupported> {
        let refuse = |what| {
            Err(Unsupported {
                method: self.method,
                what,
            })
        };
        let blocks = sys.jacobian_blocks() > 1;
        match self.method {
            Method::Bdf if blocks => {
                refuse("does not take the forward-sensitivity block structure; use rodas4")
            }
            Method::Bdf if self.fixed_step.is_some() => {
                refuse("takes no fixed step; use rodas4 or dopri5")
            }
            Method::Midpoint if blocks => {
                refuse("does not take the forward-sensitivity block structure; use rodas4")
            }
            _ => Ok(()),
        }
    }
}

/// Counts of the work done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    pub steps: usize,
    pub rejected: usize,
    pub rhs: usize,
    pub jacobians: usize,
    pub factorizations: usize,
    /// Discontinuities located (a condition changed sign inside a step).
    pub events: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub enum FailureKind {
    /// The step needed fell below what floating point can resolve at this time.
    StepSizeUnderflow,
    /// A state or derivative became NaN or infinite.
    NonFinite,
    /// The right-hand side could not be evaluated (an algebraic loop did not solve).
    Rhs(RhsError),
    /// `max_steps` was reached.
    TooManySteps,
    /// Condition `k` switches back and forth at one time (a sliding mode): the model's
    /// switch needs hysteresis or a smooth transition.
    Chattering(usize),
    /// A value computed from the solution (an output) is not a number: what it is.
    Invalid(String),
    /// The method cannot carry out the options (`Options::supported_by`); nothing was
    /// integrated.
    Unsupported(Unsupported),
}

/// Why an integration stopped early: when, and which state is to blame.
/// A time in seconds as a person reads it: shortest decimal from 1e-4 s to 1e7 s,
/// else in exponent form (`1e300`, not three hundred digits).
pub struct Time(pub f64);

impl fmt::Display for Time {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = self.0;
        if t == 0.0 || (1e-4..1e7).contains(&t.abs()) || !t.is_finite() {
            write!(f, "{t}")
        } else {
            write!(f, "{t:e}")
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    pub kind: FailureKind,
    pub t: f64,
    /// The state most responsible (the largest error, or the first non-finite one).
    pub state: Option<usize>,
    pub stats: Stats,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            FailureKind::StepSizeUnderflow => {
                write!(f, "the step size underflowed at t = {} s", Time(self.t))
            }
            FailureKind::NonFinite => {
                write!(f, "a state became NaN or infinite at t = {} s", Time(self.t))
            }
            FailureKind::Rhs(e) => write!(f, "the right-hand side failed at t = {} s: {e}", Time(self.t)),
            FailureKind::TooManySteps => write!(
                f,
                "more than the allowed number of steps by t = {} s",
                Time(self.t)
            ),
            FailureKind::Invalid(what) => write!(f, "{what} at t = {} s", Time(self.t)),
            FailureKind::Unsupported(u) => write!(f, "{u}"),
            FailureKind::Chattering(k) => write!(
                f,
                "condition {k} switches back and forth at t = {} s (chattering); give the switch hysteresis or a smooth_step",
                Time(self.t)
            ),
        }
    }
}

/// Scaled RMS norm of an error vector, with the system's factors on the tolerance.
fn error_norm(
    err: &[f64],
    x0: &[f64],
    x1: &[f64],
    o: &Options,
    scale: Option<&[f64]>,
) -> (f64, usize) {
    // The mean is over the states under error control: leaving some out must not loosen
    // the tolerance on the others.
    let n = scale
        .map_or(err.len(), |f| f.iter().filter(|v| v.is_finite()).count())
        .max(1) as f64;
    let mut s = 0.0;
    let mut worst = (0.0, 0);
    for i in 0..err.len() {
        let sc = (o.atol + o.rtol * x0[i].abs().max(x1[i].abs())) * scale.map_or(1.0, |f| f[i]);
        let e = err[i] / sc;
        if !(e.abs() <= worst.0) {
            worst = (e.abs(), i);
        }
        s += e * e;
    }
    ((s / n).sqrt(), worst.1)
}

/// One step of a method: from (t, x) with step h to `x1`, with an error estimate.
pub(crate) trait Stepper {
    /// Called at the start and after every stop, where the derivative may jump.
    fn restart(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        x: &[f64],
        stats: &mut Stats,
    ) -> Result<(), RhsError>;
    fn step(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        h: f64,
        x: &[f64],
        x1: &mut [f64],
        err: &mut [f64],
        stats: &mut Stats,
    ) -> Result<(), RhsError>;
    /// The step was accepted: (t + h, x1) is the new point.
    fn accept(&mut self);
    /// dx/dt at the start of the current step.
    fn f0(&self) -> &[f64];
}

/// Integrate from `t0` to `t1`, updating `x` in place; `observe(t, x)` sees the solution
/// at the start, on the output grid (or every step) and at the end.
pub fn integrate(
    sys: &mut dyn System,
    t0: f64,
    t1: f64,
    x: &mut [f64],
    o: &Options,
    observe: &mut dyn FnMut(f64, &[f64]),
) -> Result<Stats, Failure> {
    integrate_on(sys, t0, t1, x, o, &mut None, observe)
}

/// `integrate`, for a run cut into pieces (an FMU's communication steps): `next` is the
/// step to try first (`None`: estimate it, as a run's start does) and, on return, the
/// step the run would try next. Passed from one piece to the next, the pieces take the
/// steps of one run stopping at their ends, as it stops at every table sample. BDF
/// keeps its own step control and starts afresh.
pub fn integrate_on(
    sys: &mut dyn System,
    t0: f64,
    t1: f64,
    x: &mut [f64],
    o: &Options,
    next: &mut Option<f64>,
    observe: &mut dyn FnMut(f64, &[f64]),
) -> Result<Stats, Failure> {
    if let Err(u) = o.supported_by(sys) {
        return Err(Failure {
            kind: FailureKind::Unsupported(u),
            t: t0,
            state: None,
            stats: Stats::default(),
        });
    }
    if t1 <= t0 {
        // A span of no time (a cycle of one sample): the start is the result.
        observe(t0, x);
        return Ok(Stats::default());
    }
    // The midpoint rule steps from stop to stop: a fixed step of at most `h_max`.
    let fixed_step = match o.method {
        Method::Midpoint => Some(o.fixed_step.unwrap_or(o.h_max)),
        _ => o.fixed_step,
    };
    let o = &Options {
        fixed_step,
        ..o.clone()
    };
    let (stops, grid) = stops(sys, t0, t1, o);
    if x.is_empty() {
        // Nothing to integrate: the start is every point, recorded where the driver
        // records one (every stop, or only the grid's with `every`): a model of no
        // states wrote its first and last rows only, not its tables' samples.
        observe(t0, x);
        let on_grid = |s: f64| {
            grid.iter()
                .any(|&g| (g - s).abs() <= 1e-12 * s.abs().max(1.0))
        };
        for &stop in &stops {
            if o.every.is_none() || stop == t1 || on_grid(stop) {
                observe(stop, x);
            }
        }
        return Ok(Stats::default());
    }
    let n = x.len();
    let stepper: Box<dyn Stepper> = match o.method {
        Method::Bdf => return bdf::integrate(sys, t0, x, o, (&stops, &grid), observe),
        Method::Dopri5 => Box::new(dopri5::Dopri5::new(n)),
        Method::Midpoint => Box::new(midpoint::Midpoint::new(n, o.rtol, o.atol)),
        Method::Rodas4 => Box::new(rodas4::Rodas4::new(
            n,
            sys.jacobian_blocks(),
            sys.quadratures(),
        )),
    };
    let mut m = one_step::OneStep::new(sys, stepper, o, *next, stops.len());
    let stats = driver::drive(&mut m, t0, x, o, (&stops, &grid), observe)?;
    if let Some(h) = m.next_step() {
        *next = Some(h);
    }
    Ok(stats)
}

/// Where every method stops: the breakpoints inside (t0, t1), the output grid, and t1,
/// in order; and the grid alone.
pub(crate) fn stops(sys: &dyn System, t0: f64, t1: f64, o: &Options) -> (Vec<f64>, Vec<f64>) {
    // Two times closer than this are one stop: a table sampled at 0 and 1e-16 s has no
    // step between them that an integrator could take (BDF's shortest is ε s).
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    let mut stops: Vec<f64> = sys
        .breakpoints()
        .iter()
        .copied()
        .filter(|&b| b > t0 && b < t1 && !near(b, t0) && !near(b, t1))
        .collect();
    let mut grid: Vec<f64> = Vec::new();
    if let Some(dt) = o.every {
        let mut k = 1.0;
        while t0 + k * dt < t1 - 1e-12 * dt {
            grid.push(t0 + k * dt);
            k += 1.0;
        }
    }
    stops.extend(&grid);
    stops.push(t1);
    stops.sort_by(f64::total_cmp);
    stops.dedup_by(|a, b| near(*a, *b));
    (stops, grid)
}

/// Whether any condition changed sign (−, 0, +) between two points.
pub(crate) fn changed(a: &[f64], b: &[f64]) -> bool {
    let s = |v: f64| (v > 0.0) as i8 - (v < 0.0) as i8;
    a.iter().zip(b).any(|(&x, &y)| s(x) != s(y))
}

/// Hairer's starting step: an explicit Euler probe of the local derivative scale.
fn initial_step(
    sys: &mut dyn System,
    t: f64,
    x: &[f64],
    f0: &[f64],
    o: &Options,
    scale: Option<&[f64]>,
    stats: &mut Stats,
) -> f64 {
    let n = x.len();
    // Over the states under error control, as `error_norm`: the ones left out (an
    // audit's) must not choose the first step.
    let controlled: Vec<usize> = (0..n)
        .filter(|&i| scale.is_none_or(|f| f[i].is_finite()))
        .collect();
    let sc = |i: usize| (o.atol + o.rtol * x[i].abs()) * scale.map_or(1.0, |f| f[i]);
    let norm = |v: &dyn Fn(usize) -> f64| {
        let sum: f64 = controlled.iter().map(|&i| (v(i) / sc(i)).powi(2)).sum();
        (sum / controlled.len().max(1) as f64).sqrt()
    };
    let d0 = norm(&|i| x[i]);
    let d1 = norm(&|i| f0[i]);
    let h0 = if d0 < 1e-5 || d1 < 1e-5 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    let x1: Vec<f64> = (0..n).map(|i| x[i] + h0 * f0[i]).collect();
    let mut f1 = vec![0.0; n];
    stats.rhs += 1;
    if sys.rhs(t + h0, &x1, &mut f1).is_err() {
        return h0;
    }
    let d2 = norm(&|i| (f1[i] - f0[i]) / h0);
    let q = 1.0 / o.method.error_exponent();
    let h1 = if d1.max(d2) <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(1.0 / q)
    };
    (100.0 * h0).min(h1)
}

#[cfg(test)]
mod tests;
