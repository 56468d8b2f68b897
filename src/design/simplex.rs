//! The derivative-free comparison: argmin's Nelder–Mead on the same penalised objective
//! in unit coordinates, the box enforced by evaluating at the nearest point inside and
//! adding the squared distance outside it.

use super::bfgs::{hard_violations, merit, Iterate};
use super::evaluate::Evaluator;
use argmin::core::{CostFunction, Error, Executor, State};
use argmin::solver::neldermead::NelderMead;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};

struct Cost<'e, 'a> {
    ev: &'e Evaluator<'a>,
    penalty: f64,
    /// Hard constraints broken at the start: a point that breaks more is infeasible.
    hard: usize,
    max_evaluations: usize,
    stop: Option<&'e AtomicBool>,
    history: RefCell<Vec<Iterate>>,
    evaluations: RefCell<usize>,
    progress: RefCell<&'e mut dyn FnMut(&Iterate)>,
}

impl Cost<'_, '_> {
    fn to_x(&self, u: &[f64]) -> Vec<f64> {
        self.ev
            .problem
            .vars
            .iter()
            .zip(u)
            .map(|(v, ui)| v.lo + ui.clamp(0.0, 1.0) * (v.hi - v.lo))
            .collect()
    }
}

impl CostFunction for Cost<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Vec<f64>) -> Result<f64, Error> {
        let outside: f64 = u.iter().map(|v| (v - v.clamp(0.0, 1.0)).powi(2)).sum();
        let mut count = self.evaluations.borrow_mut();
        let stopped = (self.stop).is_some_and(|s| s.load(Ordering::Relaxed));
        if *count >= self.max_evaluations || stopped {
            // Out of budget, or stopped: no more simulations; the simplex stalls on
            // this value.
            return Ok(f64::MAX);
        }
        *count += 1;
        let e = self.ev.evaluate(&self.to_x(u), false, false);
        let (f, _) = merit(self.ev, &e, self.penalty);
        let f = if hard_violations(&e) > self.hard {
            f64::INFINITY
        } else {
            f
        };
        let mut h = self.history.borrow_mut();
        if f.is_finite() && h.last().is_none_or(|b| f < b.merit) {
            let it = Iterate {
                iteration: h.len(),
                evaluations: *count,
                trials: 0,
                merit: f,
                projected_gradient: f64::NAN,
                eval: e,
            };
            (self.progress.borrow_mut())(&it);
            h.push(it);
        }
        Ok(if f.is_finite() {
            f + 10.0 * outside
        } else {
            1e6 + outside
        })
    }
}

/// Minimise from `start` with at most `max_evaluations` simulations, none after `stop`
/// is set; the history holds each improvement of the best point.
pub fn minimise(
    ev: &Evaluator,
    start: &[f64],
    max_evaluations: usize,
    penalty: f64,
    stop: Option<&AtomicBool>,
    progress: &mut dyn FnMut(&Iterate),
) -> Result<(Vec<Iterate>, usize), String> {
    let vars = &ev.problem.vars;
    let u0: Vec<f64> = vars
        .iter()
        .zip(start)
        .map(|(v, x)| ((x - v.lo) / (v.hi - v.lo)).clamp(0.0, 1.0))
        .collect();
    let first = ev.evaluate(start, false, false);
    let hard = hard_violations(&first);
    // The initial simplex: the start and a tenth of the box along each axis (inward).
    let mut simplex = vec![u0.clone()];
    for i in 0..u0.len() {
        let mut p = u0.clone();
        p[i] += if p[i] + 0.1 <= 1.0 { 0.1 } else { -0.1 };
        simplex.push(p);
    }
    let cost = Cost {
        ev,
        penalty,
        hard,
        max_evaluations,
        stop,
        history: RefCell::new(Vec::new()),
        evaluations: RefCell::new(0),
        progress: RefCell::new(progress),
    };
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-7)
        .map_err(|e| e.to_string())?;
    let res = Executor::new(cost, solver)
        .configure(|s| s.max_iters(max_evaluations as u64))
        .run()
        .map_err(|e| e.to_string())?;
    let _ = res.state().get_best_param();
    let cost = res.problem.problem.ok_or("argmin kept no problem")?;
    let n = *cost.evaluations.borrow();
    Ok((cost.history.into_inner(), n))
}
