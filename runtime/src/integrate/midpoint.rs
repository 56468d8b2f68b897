//! The implicit midpoint rule (order 2, A-stable), for the backward-facing evaluation:
//! its states (an accumulator's oil, controller states, energies) are slow, and the
//! driver gives it one step per table sample, whose middle is where a linearly
//! interpolated table's slope is the sample interval's own.
//!
//! y = x + h/2·f(t + h/2, y) is solved by a simplified Newton iteration (the Jacobian
//! once per step); the step is x₁ = x + h·f(t + h/2, y) with the last f evaluated, so
//! that every state moves by the same rule and quadratures whose integrands sum to zero
//! (the energy audit) still do. A step whose iteration does not converge is halved; one
//! that converges at no length is taken by the explicit midpoint rule (counted as
//! rejected in the statistics).
//!
//! The rule multiplies a mode's error by (1 + hλ/2)/(1 − hλ/2), which tends to −1 as
//! hλ → −∞: a state much faster than the samples (a 1 s filter under 1,000 s samples)
//! alternates about its value instead of settling. Where a step's Jacobian has a
//! diagonal entry with h·J_ii < −2 (a negative factor), the step is taken again in
//! parts short enough that none is negative (at most `MAX_PARTS`).

use super::{Stats, Stepper};
use crate::linalg::{lu_in_place, lu_solve_slice};
use crate::system::{RhsError, System};
use nalgebra::DMatrix;

const MAX_ITERATIONS: usize = 10;
/// Halvings of a step whose iteration fails before the step fails.
const MAX_HALVINGS: usize = 6;
/// The most parts a step is cut into for a state faster than it.
const MAX_PARTS: usize = 1 << 16;

pub(crate) struct Midpoint {
    rtol: f64,
    atol: f64,
    k: Vec<f64>,
    y: Vec<f64>,
    dy: Vec<f64>,
    jac: Vec<f64>,
    m: DMatrix<f64>,
    piv: Vec<usize>,
    /// The last step's f, as the next one's first guess for it.
    last: Vec<f64>,
    xs: Vec<f64>,
}

impl Midpoint {
    pub fn new(n: usize, rtol: f64, atol: f64) -> Self {
        Midpoint {
            rtol,
            atol,
            k: vec![0.0; n],
            y: vec![0.0; n],
            dy: vec![0.0; n],
            jac: vec![0.0; n * n],
            m: DMatrix::zeros(n, n),
            piv: vec![0; n],
            last: vec![0.0; n],
            xs: vec![0.0; n],
        }
    }

    /// The parts a step of length `h` takes so that no state's factor is negative: from
    /// the last Jacobian, h/parts · |J_ii| ≤ 2 where J_ii < 0.
    fn parts_not_ringing(&self, h: f64) -> usize {
        let n = self.y.len();
        let fastest = (0..n).map(|i| -self.jac[i + n * i]).fold(0.0, f64::max);
        let need = (h * fastest / 2.0).ceil();
        if need.is_finite() && need > 1.0 {
            (need as usize).min(MAX_PARTS)
        } else {
            1
        }
    }

    /// The step in `parts` equal parts, each by the rule, and each halved again where
    /// its iteration fails, as a whole step is. Taken only for a state faster than the
    /// samples, so it may allocate.
    #[allow(clippy::too_many_arguments)]
    fn step_in(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        h: f64,
        x: &[f64],
        x1: &mut [f64],
        parts: usize,
        stats: &mut Stats,
    ) -> Result<(), RhsError> {
        let hp = h / parts as f64;
        let mut here = x.to_vec();
        for p in 0..parts {
            let tp = t + p as f64 * hp;
            let mut halves = 1usize;
            loop {
                let hq = hp / halves as f64;
                let mut at = here.clone();
                let mut ok = true;
                for q in 0..halves {
                    if !self.try_step(sys, tp + q as f64 * hq, hq, &at, x1, stats)? {
                        ok = false;
                        break;
                    }
                    at.copy_from_slice(x1);
                }
                if ok {
                    here = at;
                    break;
                }
                if halves >= 1 << MAX_HALVINGS {
                    return Err(RhsError {
                        message: format!(
                            "the midpoint rule did not converge at t = {tp} s on a step of {hq} s (a state faster than the samples)"
                        ),
                    });
                }
                halves *= 2;
                self.last.fill(0.0);
            }
        }
        x1.copy_from_slice(&here);
        Ok(())
    }

    /// One step of the rule from (t, x) over h into x1; `false` if the iteration does not
    /// converge.
    fn try_step(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        h: f64,
        x: &[f64],
        x1: &mut [f64],
        stats: &mut Stats,
    ) -> Result<bool, RhsError> {
        let n = x.len();
        let tm = t + 0.5 * h;
        for i in 0..n {
            self.y[i] = x[i] + 0.5 * h * self.last[i];
        }
        let mut factored = false;
        let mut previous = f64::INFINITY;
        for it in 0..MAX_ITERATIONS {
            stats.rhs += 1;
            sys.rhs(tm, &self.y, &mut self.k)?;
            if !factored {
                stats.jacobians += 1;
                sys.jacobian(tm, &self.y, &mut self.jac)?;
                for j in 0..n {
                    for i in 0..n {
                        let d = if i == j { 1.0 } else { 0.0 };
                        self.m[(i, j)] = d - 0.5 * h * self.jac[i + n * j];
                    }
                }
                stats.factorizations += 1;
                if !lu_in_place(&mut self.m, &mut self.piv) {
                    return Ok(false);
                }
                factored = true;
            }
            for i in 0..n {
                self.dy[i] = x[i] + 0.5 * h * self.k[i] - self.y[i];
            }
            lu_solve_slice(&self.m, &self.piv, &mut self.dy);
            let mut norm = 0f64;
            for i in 0..n {
                let w = self.atol + self.rtol * self.y[i].abs();
                norm = norm.max((self.dy[i] / w).abs());
            }
            if !norm.is_finite() || (it > 1 && norm > previous) {
                return Ok(false);
            }
            previous = norm;
            // Converged: the step from the f just evaluated (its y is within the
            // tolerance of the rule's solution).
            if norm <= 1.0 {
                for i in 0..n {
                    x1[i] = x[i] + h * self.k[i];
                }
                self.last.copy_from_slice(&self.k);
                return Ok(true);
            }
            for i in 0..n {
                self.y[i] += self.dy[i];
            }
        }
        Ok(false)
    }
}

impl Stepper for Midpoint {
    fn restart(
        &mut self,
        _sys: &mut dyn System,
        _t: f64,
        _x: &[f64],
        _stats: &mut Stats,
    ) -> Result<(), RhsError> {
        Ok(())
    }

    fn step(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        h: f64,
        x: &[f64],
        x1: &mut [f64],
        err: &mut [f64],
        stats: &mut Stats,
    ) -> Result<(), RhsError> {
        err.fill(0.0);
        // Whole, else in 2, 4, … equal parts.
        for halving in 0..=MAX_HALVINGS {
            let parts = 1usize << halving;
            let hp = h / parts as f64;
            self.xs.copy_from_slice(x);
            let mut ok = true;
            for p in 0..parts {
                // Taken out while the step borrows the stepper (no allocation).
                let start = std::mem::take(&mut self.xs);
                let r = self.try_step(sys, t + p as f64 * hp, hp, &start, x1, stats);
                self.xs = start;
                if !r? {
                    ok = false;
                    break;
                }
                self.xs.copy_from_slice(x1);
            }
            if ok {
                let need = self.parts_not_ringing(h);
                if need <= parts {
                    return Ok(());
                }
                // A state faster than these parts: once more from the start of the
                // step, in as many parts as it needs.
                return self.step_in(sys, t, h, x, x1, need, stats);
            }
            self.last.fill(0.0);
        }
        // A right-hand side that is not smooth inside the step (a demand that saturates
        // and recovers) can keep the iteration from converging at any length: the
        // explicit midpoint rule then takes the step, as accurate for slow states.
        stats.rejected += 1;
        stats.rhs += 2;
        sys.rhs(t, x, &mut self.k)?;
        for i in 0..x.len() {
            self.y[i] = x[i] + 0.5 * h * self.k[i];
        }
        sys.rhs(t + 0.5 * h, &self.y, &mut self.k)?;
        for i in 0..x.len() {
            x1[i] = x[i] + h * self.k[i];
        }
        self.last.copy_from_slice(&self.k);
        Ok(())
    }

    fn accept(&mut self) {}

    fn f0(&self) -> &[f64] {
        &self.last
    }
}
