//! Projected BFGS on the box of the design variables, with exact gradients.
//!
//! Works in unit coordinates u = (x − lo)/(hi − lo), so every variable has the range
//! [0, 1] and the first inverse Hessian (the identity) is sensibly scaled. A variable at
//! a bound whose gradient pushes outward is held there (the active set); the search
//! direction is −H·g over the free ones; trial points are projected onto the box and
//! accepted by the Armijo condition on the projected step. The trace miss enters as a
//! quadratic penalty (its gradient is exact). The limits (peak pressure, accumulator
//! volume) are handled by gradient projection: a limit within 0.1 % of its bound is active,
//! the direction loses its component into it (its gradient is the output's sensitivity at
//! the extreme); a feasible point only moves to feasible points, and an infeasible one
//! descends the exact penalty f + ρ·Σ violations.
//!
//! Every comparison is between plain runs (the objective and the limits, no
//! sensitivities: a fifth to an eighth of the cost), and only the point a line search
//! accepts is run again with sensitivities, for its gradient: a plain run and one with
//! sensitivities take different steps (ARCHITECTURE.md, "Design studies", says what
//! comparing the two kinds did).

use super::evaluate::{Evaluation, Evaluator};
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug)]
pub struct Options {
    pub max_evaluations: usize,
    /// Stop when the projected gradient (unit coordinates) is below this.
    pub gtol: f64,
    /// Stop when two iterations in a row improve the objective by less than this
    /// (relative). The default, 1e-5, is 0.001 points of η_EE: about twenty times the
    /// objective's noise at rtol 1e-6 with Rodas4 (its spread over 30 designs 1 ppm apart:
    /// 6e-7 relative; BDF's is ten times that), and a thousandth of how much η varies
    /// along the valley the hybrid's optimum lies in.
    pub ftol: f64,
    /// Weight of the trace-miss penalty: μ·max(0, rms/bound − 1)².
    pub penalty: f64,
    /// Set by the caller to stop the search at its next iterate.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            max_evaluations: 60,
            gtol: 1e-5,
            ftol: 1e-5,
            penalty: 1.0,
            stop: None,
        }
    }
}

/// One accepted iterate.
#[derive(Clone, Debug)]
pub struct Iterate {
    pub iteration: usize,
    /// Evaluations (objective and gradient) used so far.
    pub evaluations: usize,
    /// Line-search trials of the objective alone (no gradient) so far.
    pub trials: usize,
    /// The penalised objective.
    pub merit: f64,
    pub eval: Evaluation,
    pub projected_gradient: f64,
}

pub struct Outcome {
    pub history: Vec<Iterate>,
    /// Evaluations with gradients, and of the objective alone.
    pub evaluations: usize,
    pub trials: usize,
    pub reason: String,
}

impl Outcome {
    /// The best feasible iterate, else the last (infeasible: the report says so).
    pub fn best(&self) -> &Iterate {
        self.history
            .iter()
            .filter(|it| it.eval.feasible())
            .min_by(|a, b| a.merit.total_cmp(&b.merit))
            .or(self.history.last())
            .expect("the start is always recorded")
    }
}

/// The penalised objective and its gradient in unit coordinates.
pub(crate) fn merit(ev: &Evaluator, e: &Evaluation, penalty: f64) -> (f64, Option<Vec<f64>>) {
    let mut f = e.objective;
    let mut g = e.gradient.clone();
    if let Some(m) = &ev.problem.miss {
        let over = (e.miss_rms / m.bound - 1.0).max(0.0);
        f += penalty * over * over;
        if let (Some(g), Some(gm)) = (g.as_mut(), e.miss_gradient.as_ref()) {
            for (gi, gmi) in g.iter_mut().zip(gm) {
                *gi += penalty * 2.0 * over / m.bound * gmi;
            }
        }
    }
    let g = g.map(|g| {
        g.iter()
            .zip(&ev.problem.vars)
            .map(|(gi, v)| gi * (v.hi - v.lo))
            .collect()
    });
    if !f.is_finite() || e.unusable().is_some() {
        return (f64::INFINITY, g);
    }
    (f, g)
}

/// Constraints other than the trace miss that do not hold (the barrier's count).
pub(crate) fn hard_violations(e: &Evaluation) -> usize {
    e.violations
        .iter()
        .filter(|v| !v.starts_with("the cycle is not followed"))
        .count()
        + e.unusable().is_some() as usize
}

/// The limits as c ≤ 0, relative to their bounds: c > 0 is a violation.
fn margins(ev: &Evaluator, e: &Evaluation) -> Vec<f64> {
    ev.problem
        .limits
        .iter()
        .zip(&e.limit_values)
        .map(|(l, &v)| {
            let c = (v - l.bound) / l.bound.abs().max(1e-300);
            let c = if l.upper { c } else { -c };
            if c.is_nan() {
                f64::INFINITY
            } else {
                c
            }
        })
        .collect()
}

/// ∇c of each limit in unit coordinates (see `margins`).
fn margin_gradients(ev: &Evaluator, e: &Evaluation) -> Vec<DVector<f64>> {
    let vars = &ev.problem.vars;
    ev.problem
        .limits
        .iter()
        .zip(&e.limit_gradients)
        .map(|(l, g)| {
            let sign = if l.upper { 1.0 } else { -1.0 };
            DVector::from_iterator(
                vars.len(),
                g.iter()
                    .zip(vars)
                    .map(|(gi, v)| sign * gi * (v.hi - v.lo) / l.bound.abs().max(1e-300)),
            )
        })
        .collect()
}

fn violation(c: &[f64]) -> f64 {
    c.iter().map(|v| v.max(0.0)).sum()
}

/// Limits closer than this (relative) to their bound are treated as active. At 1 % the
/// search stopped 1 % short of a limit (on `tests/models/divider.shhs`), and from two of
/// four starts of the hybrid (oil quasi-static) it stopped 12 points below the valley;
/// at 0.1 % all four reach the valley (85.0–85.8 %).
const NEAR: f64 = 0.001;
/// Weight of the relative violation in the merit an infeasible point descends.
const RHO: f64 = 10.0;

pub fn minimise(
    ev: &Evaluator,
    start: &[f64],
    o: &Options,
    progress: &mut dyn FnMut(&Iterate),
) -> Outcome {
    let vars = &ev.problem.vars;
    let n = vars.len();
    let to_x = |u: &DVector<f64>| -> Vec<f64> {
        vars.iter()
            .zip(u.iter())
            .map(|(v, ui)| v.lo + ui.clamp(0.0, 1.0) * (v.hi - v.lo))
            .collect()
    };
    let mut u = DVector::from_iterator(
        n,
        vars.iter()
            .zip(start)
            .map(|(v, x)| ((x - v.lo) / (v.hi - v.lo)).clamp(0.0, 1.0)),
    );
    // The start: its objective and limits from a plain run, its gradient from one with
    // sensitivities.
    let (mut evaluations, mut trials) = (1, 1);
    let e0 = ev.evaluate(&to_x(&u), false, false);
    let eg = ev.evaluate(&to_x(&u), true, false);
    let mut f = merit(ev, &e0, o.penalty).0;
    let mut g = DVector::from_vec(merit(ev, &eg, o.penalty).1.unwrap_or_else(|| vec![0.0; n]));
    let mut c = margins(ev, &e0);
    let mut a = margin_gradients(ev, &eg);
    let mut history = vec![Iterate {
        iteration: 0,
        evaluations,
        trials,
        merit: f,
        projected_gradient: projected(&u, &g),
        eval: e0,
    }];
    progress(&history[0]);
    if !f.is_finite() || eg.unusable().is_some() {
        return Outcome {
            history,
            evaluations,
            trials,
            reason: match &eg.refused {
                Some(why) => format!("the model refuses the starting design: {why}"),
                None => "the starting design does not simulate".into(),
            },
        };
    }
    let mut h = DMatrix::<f64>::identity(n, n);
    let mut updated = false;
    let mut slow = 0;
    let reason;
    loop {
        let pg = projected(&u, &g);
        let infeasible = violation(&c) > 0.0;
        if pg <= o.gtol && !infeasible {
            reason = format!("converged: projected gradient {pg:.2e} ≤ {:.0e}", o.gtol);
            break;
        }
        // Checked before an iteration spends more: `--max-evals 1` is the start alone.
        if evaluations >= o.max_evaluations {
            reason = format!(
                "stopped: the budget of {} evaluations is spent",
                o.max_evaluations
            );
            break;
        }
        // Where limits are violated, the direction descends the merit the line search
        // judges by, f + ρ·Σ violations (its gradient adds ρ·∇c of each violated limit);
        // along the objective's alone an infeasible point can only get worse.
        let mut gm = g.clone();
        for (cl, al) in c.iter().zip(&a) {
            if *cl > 0.0 {
                gm += al * RHO;
            }
        }
        let free: Vec<bool> = (0..n)
            .map(|i| !((u[i] <= 0.0 && gm[i] > 0.0) || (u[i] >= 1.0 && gm[i] < 0.0)))
            .collect();
        let mut d = DVector::zeros(n);
        for i in (0..n).filter(|&i| free[i]) {
            d[i] = -(0..n)
                .filter(|&j| free[j])
                .map(|j| h[(i, j)] * gm[j])
                .sum::<f64>();
        }
        if gm.dot(&d) >= 0.0 {
            h = DMatrix::identity(n, n);
            updated = false;
            d = DVector::from_iterator(n, (0..n).map(|i| if free[i] { -gm[i] } else { 0.0 }));
        }
        // Limits that hold but are near their bound: no motion further into them (the
        // gradient of a peak is the output's sensitivity at the peak). A violated limit
        // gets no linearised step back: a pressure capped by the relief valve has a
        // gradient near zero there, and the step would be wild; the merit makes the line
        // search trade objective for feasibility instead.
        for (cl, al) in c.iter().zip(&a) {
            let aa = al.dot(al);
            if *cl <= 0.0 && *cl > -NEAR && aa > 0.0 {
                let ad = al.dot(&d);
                if ad > 0.0 {
                    d -= al * (ad / aa);
                }
            }
        }
        for i in 0..n {
            if (u[i] <= 0.0 && d[i] < 0.0) || (u[i] >= 1.0 && d[i] > 0.0) {
                d[i] = 0.0;
            }
        }
        // No move beyond a quarter of the box until the inverse Hessian has been updated,
        // from an infeasible point too: the gradient's scale says nothing of the step's.
        let dmax = d.amax();
        if dmax <= 1e-14 {
            reason = "stopped: no feasible descent direction".into();
            break;
        }
        let mut alpha = if updated { 1.0 } else { (0.25 / dmax).min(1.0) };
        let mut accepted = None;
        for _ in 0..12 {
            let ut = (&u + alpha * &d).map(|v| v.clamp(0.0, 1.0));
            let s = &ut - &u;
            if s.amax() <= 1e-12 {
                break;
            }
            trials += 1;
            let et = ev.evaluate(&to_x(&ut), false, false);
            let ft = merit(ev, &et, o.penalty).0;
            let ct = margins(ev, &et);
            let (v0, vt) = (violation(&c), violation(&ct));
            // Feasible points stay feasible; infeasible ones must gain feasibility, or
            // keep it and descend.
            let ok = ft.is_finite()
                && et.unusable().is_none()
                && if v0 == 0.0 {
                    vt == 0.0 && ft <= f + 1e-4 * g.dot(&s)
                } else {
                    // The exact (ℓ1) penalty: feasibility first, not at any price.
                    ft + RHO * vt < f + RHO * v0
                };
            if ok {
                accepted = Some((ut, ft, ct, et));
                break;
            }
            // Back off to where a limit that held is crossed (linearly), else halve.
            let mut next = 0.5;
            for (c0, c1) in c.iter().zip(&ct) {
                if *c0 <= 0.0 && *c1 > 0.0 && c1.is_finite() {
                    next = f64::min(next, 0.9 * (-c0) / (c1 - c0)).max(0.1);
                }
            }
            alpha *= next;
        }
        // The gradient where the line search ended, from a run with sensitivities.
        let accepted = accepted.and_then(|(ut, ft, ct, et)| {
            evaluations += 1;
            let eg = ev.evaluate(&to_x(&ut), true, false);
            let gt = merit(ev, &eg, o.penalty).1;
            (eg.unusable().is_none()).then(|| (ut, ft, gt, ct, et, margin_gradients(ev, &eg)))
        });
        let Some((ut, ft, gt, ct, et, at)) = accepted else {
            // The quasi-Newton direction led nowhere: once more along the (projected)
            // gradient before giving up.
            if updated && evaluations < o.max_evaluations {
                h = DMatrix::identity(n, n);
                updated = false;
                continue;
            }
            reason = if evaluations >= o.max_evaluations {
                format!(
                    "stopped: the budget of {} evaluations is spent",
                    o.max_evaluations
                )
            } else {
                "stopped: the line search found no better point (at the resolution of the simulation)".into()
            };
            break;
        };
        let gt = DVector::from_vec(gt.unwrap_or_else(|| vec![0.0; n]));
        let s = &ut - &u;
        let y = &gt - &g;
        let sy = s.dot(&y);
        if sy > 1e-12 * s.norm() * y.norm() {
            if !updated {
                h = DMatrix::identity(n, n) * (sy / y.dot(&y));
                updated = true;
            }
            let rho = 1.0 / sy;
            let i = DMatrix::<f64>::identity(n, n);
            let m = &i - rho * &s * y.transpose();
            h = &m * &h * m.transpose() + rho * &s * s.transpose();
        }
        let gain = (f - ft) / f.abs().max(1e-12);
        slow = if gain < o.ftol && violation(&ct) == 0.0 {
            slow + 1
        } else {
            0
        };
        a = at;
        u = ut;
        f = ft;
        g = gt;
        c = ct;
        history.push(Iterate {
            iteration: history.len(),
            evaluations,
            trials,
            merit: f,
            projected_gradient: projected(&u, &g),
            eval: et,
        });
        progress(history.last().expect("just pushed"));
        if (o.stop.as_ref()).is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
            reason = "stopped by the caller".into();
            break;
        }
        if slow >= 2 {
            reason = format!("converged: two iterations gained less than {:.0e}", o.ftol);
            break;
        }
    }
    Outcome {
        history,
        evaluations,
        trials,
        reason,
    }
}

/// The largest gradient component that could move: zero for a variable at a bound
/// whose gradient points out of the box.
fn projected(u: &DVector<f64>, g: &DVector<f64>) -> f64 {
    (0..u.len())
        .map(|i| {
            if (u[i] <= 0.0 && g[i] > 0.0) || (u[i] >= 1.0 && g[i] < 0.0) {
                0.0
            } else {
                g[i].abs()
            }
        })
        .fold(0.0, f64::max)
}
