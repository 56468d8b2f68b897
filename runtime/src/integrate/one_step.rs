//! The one-step methods (Dormand–Prince, Rodas4, the midpoint rule) under the driver:
//! their step-size control, their error test and what they report when they cannot go
//! on. A proposed step need only be finite: the driver locates an event inside it before
//! the error test decides on it, and the parts on each side of the event are tested on
//! their own (`cut`, then the jump).

use super::driver::{Halt, Proposal, Steps};
use super::{error_norm, initial_step, FailureKind, Method, Options, Stats, Stepper};
use crate::system::{RhsError, System};

pub(crate) struct OneStep<'s, 'o> {
    sys: &'s mut dyn System,
    stepper: Box<dyn Stepper>,
    o: &'o Options,
    /// The system's tolerance factors, copied so that `sys` can be borrowed mutably.
    tol: Option<Vec<f64>>,
    nc: usize,
    /// Steps, accepted and rejected, the run may take.
    budget: usize,
    /// The step to try next; before the start, the one a previous piece left.
    h: f64,
    next: Option<f64>,
    /// The proposed step: its length, whether it ends on the stop, its error norm, and
    /// the shortest step floating point resolves there.
    hs: f64,
    last: bool,
    e: f64,
    h_min: f64,
    err: Vec<f64>,
    em: Vec<f64>,
}

impl<'s, 'o> OneStep<'s, 'o> {
    /// `o` with the fixed step the midpoint rule takes; `next` the step a previous piece
    /// would have tried; `stops` how many stops the run has (each ends a step).
    pub fn new(
        sys: &'s mut dyn System,
        stepper: Box<dyn Stepper>,
        o: &'o Options,
        next: Option<f64>,
        stops: usize,
    ) -> Self {
        let n = sys.len();
        let nc = match o.method {
            Method::Midpoint => 0,
            _ => sys.conditions_len(),
        };
        OneStep {
            tol: sys.tolerance_scale().map(<[f64]>::to_vec),
            sys,
            stepper,
            o,
            nc,
            // The steps a run may take beyond the ones its stops force (every output
            // time and table sample ends a step): a fine output grid is no runaway.
            budget: o.max_steps.saturating_add(stops),
            h: 0.0,
            next,
            hs: 0.0,
            last: false,
            e: 0.0,
            h_min: 0.0,
            err: vec![0.0; n],
            em: vec![0.0; n],
        }
    }

    /// The factor on the step after an error `e`, within `(lo, hi)`.
    fn factor(&self, e: f64, (lo, hi): (f64, f64)) -> f64 {
        (0.9 * e.powf(-self.o.method.error_exponent())).clamp(lo, hi)
    }
}

/// The smallest step floating point resolves between `t` and `stop`.
fn h_min(t: f64, stop: f64) -> f64 {
    16.0 * f64::EPSILON * t.abs().max(stop.abs()).max(1e-300)
}

impl Steps for OneStep<'_, '_> {
    fn conditions(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
        self.sys.conditions(t, x, g)
    }

    fn conditions_len(&self) -> usize {
        self.nc
    }

    fn locates_events(&self) -> bool {
        self.o.fixed_step.is_none()
    }

    fn start(&mut self, t: f64, x: &[f64], stats: &mut Stats) -> Result<(), Halt> {
        let r = self.stepper.restart(self.sys, t, x, stats);
        r.map_err(|e| Halt::rhs(e, t))?;
        let o = self.o;
        self.h = match (o.fixed_step, self.next) {
            (Some(h), _) => h,
            (None, Some(h)) if h > 0.0 && h.is_finite() => h.min(o.h_max),
            (None, _) => {
                let f0 = self.stepper.f0();
                initial_step(self.sys, t, x, f0, o, self.tol.as_deref(), stats).min(o.h_max)
            }
        };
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
        let o = self.o;
        loop {
            if stats.steps + stats.rejected >= self.budget {
                return Err(Halt::new(FailureKind::TooManySteps, t, None));
            }
            let last = self.h >= stop - t;
            let hs = if last { stop - t } else { self.h.min(o.h_max) };
            let h_min = h_min(t, stop);
            if hs < h_min && !last {
                let (_, worst) = error_norm(&self.err, x, end, o, self.tol.as_deref());
                return Err(Halt::new(FailureKind::StepSizeUnderflow, t, Some(worst)));
            }
            let r = self
                .stepper
                .step(self.sys, t, hs, x, end, &mut self.err, stats);
            let (e, worst) = match r {
                Ok(()) if end.iter().all(|v| v.is_finite()) => {
                    if o.fixed_step.is_some() {
                        (0.0, 0)
                    } else {
                        error_norm(&self.err, x, end, o, self.tol.as_deref())
                    }
                }
                Ok(()) => (
                    f64::INFINITY,
                    end.iter().position(|v| !v.is_finite()).unwrap_or(0),
                ),
                Err(why) => {
                    if hs < 1e3 * h_min || o.fixed_step.is_some() {
                        return Err(Halt::rhs(why, t));
                    }
                    (f64::INFINITY, 0)
                }
            };
            if e.is_finite() {
                (self.hs, self.last, self.e, self.h_min) = (hs, last, e, h_min);
                let t_end = if last { stop } else { t + hs };
                return Ok(Proposal { t: t_end, h: hs });
            }
            stats.rejected += 1;
            if hs < 1e3 * h_min {
                return Err(Halt::new(FailureKind::NonFinite, t, Some(worst)));
            }
            self.h = hs * 0.25;
        }
    }

    fn accept(&mut self, stats: &mut Stats) -> bool {
        let (hs, e) = (self.hs, self.e);
        if e > 1.0 {
            stats.rejected += 1;
            self.h = hs * self.factor(e, (0.1, 0.9));
            return false;
        }
        stats.steps += 1;
        self.stepper.accept();
        if self.o.fixed_step.is_none() {
            let fac = if e == 0.0 {
                5.0
            } else {
                self.factor(e, (0.2, 5.0))
            };
            // A step shortened only to land on the stop does not shrink the next one.
            self.h = if self.last {
                self.h.max(hs * fac)
            } else {
                hs * fac
            };
        }
        true
    }

    fn within(&mut self, t: f64, x: &[f64], theta: f64, y: &mut [f64], stats: &mut Stats) -> bool {
        let h = theta * self.hs;
        self.stepper
            .step(self.sys, t, h, x, y, &mut self.em, stats)
            .is_ok()
    }

    fn cut(
        &mut self,
        t: f64,
        x: &[f64],
        theta: f64,
        y: &mut [f64],
        stats: &mut Stats,
    ) -> Result<bool, Halt> {
        let h = theta * self.hs;
        // A trial the right-hand side could not evaluate counts as crossed in the
        // bisection, so `theta` may sit at the edge of where this long a step still
        // evaluates: if the step there fails, it was the step's length, not the state;
        // shorten it, as for any step.
        if let Err(why) = self.stepper.step(self.sys, t, h, x, y, &mut self.em, stats) {
            if h < 1e3 * self.h_min {
                return Err(Halt::rhs(why, t));
            }
            stats.rejected += 1;
            self.h = 0.5 * h;
            return Ok(false);
        }
        let (e, _) = error_norm(&self.em, x, y, self.o, self.tol.as_deref());
        if !(e <= 1.0) {
            stats.rejected += 1;
            let fac = if e.is_finite() {
                self.factor(e, (0.1, 0.9))
            } else {
                0.25
            };
            self.h = h * fac;
            return Ok(false);
        }
        stats.steps += 1;
        self.stepper.accept();
        Ok(true)
    }

    fn jump(
        &mut self,
        t: f64,
        x: &[f64],
        dt: f64,
        y: &mut [f64],
        stats: &mut Stats,
    ) -> Result<(), Halt> {
        let r = self
            .stepper
            .step(self.sys, t, dt, x, y, &mut self.em, stats);
        r.map_err(|e| Halt::rhs(e, t))
    }

    fn restart(&mut self, t: f64, x: &[f64], at_stop: bool, stats: &mut Stats) -> Result<(), Halt> {
        let r = self.stepper.restart(self.sys, t, x, stats);
        r.map_err(|e| Halt::rhs(e, t))?;
        if !at_stop {
            // After a jump, the step that found it.
            self.h = self.hs;
        }
        Ok(())
    }

    fn next_step(&self) -> Option<f64> {
        self.o.fixed_step.is_none().then_some(self.h)
    }
}
