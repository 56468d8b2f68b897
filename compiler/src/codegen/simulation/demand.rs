//! The backward evaluation's demand when Newton cannot solve its block, or solves it
//! outside the demand's range (`follow … by d(min = …, max = …)`): the demand is
//! bracketed on its own, the block's other unknowns solved at every trial value, so the
//! residual left (the effort the followed junction still needs) is a function of the
//! demand alone. A sign change over the range is a root, found by the Illinois method;
//! none means the powertrain saturates, and the end that comes nearest is kept, with
//! what it leaves short (`Simulation::shortfall`).

use super::Simulation;
use shhs_runtime::RhsError;

const MAX_BISECTIONS: usize = 100;

impl Simulation<'_> {
    /// The demand's range, from the model's `follow` statement.
    pub fn demand_range(&self) -> Option<(f64, f64)> {
        let w = self.model.ss.graph.follow.as_ref()?;
        self.model.ss.demand.map(|_| (w.lo, w.hi))
    }

    /// Solve block `bi`, which holds the demand, by bracketing the demand over its range.
    /// `Ok` with `shortfall` set when it saturates; `Err` when the rest of the block
    /// solves at no demand tried.
    pub(super) fn bracket_demand(&mut self, bi: usize, t: f64, x: &[f64]) -> Result<(), RhsError> {
        // The block's last good solution, each trial's start: copied into the block's own
        // buffer (this runs inside the step loop, which allocates nothing).
        let mut good = std::mem::take(&mut self.work[bi].start);
        good.clear();
        good.extend_from_slice(&self.work[bi].good);
        let r = self.bracket_from(bi, t, x, &good);
        self.work[bi].start = good;
        r
    }

    fn bracket_from(&mut self, bi: usize, t: f64, x: &[f64], good: &[f64]) -> Result<(), RhsError> {
        let model = self.model;
        let block = &model.ss.blocks[bi];
        let k = model.ss.demand.expect("a block with the demand");
        let (lo, hi) = self.demand_range().expect("a demand has a range");
        let a = (block.unknowns.iter())
            .position(|&u| u == k)
            .expect("the demand's block");
        let restore = |s: &mut Self| {
            for (j, &u) in block.unknowns.iter().enumerate() {
                s.z[u as usize] = good[j];
            }
        };
        let at = |s: &mut Self, d: f64| {
            restore(s);
            s.at_demand(bi, a, t, x, d).map(|r| (d, r))
        };
        let ends = (at(self, lo), at(self, hi));
        if let (Some((_, r0)), Some((_, r1))) = ends {
            self.demand_scale = self.demand_scale.max((r1 - r0).abs());
        }
        let tol = 1e-12 * self.demand_scale;
        let ((mut d0, mut r0), (mut d1, mut r1)) = match ends {
            (Some(p), Some(q))
                if p.1.signum() != q.1.signum() || p.1.abs().min(q.1.abs()) <= tol =>
            {
                (p, q)
            }
            (Some(p), Some(q)) => {
                // Saturated: the end that comes nearest, and what it leaves short.
                let (d, r) = if p.1.abs() <= q.1.abs() { p } else { q };
                at(self, d);
                self.shortfall = Some(r);
                self.keep_good(bi);
                return Ok(());
            }
            _ => {
                restore(self);
                return Err(RhsError {
                    message: format!(
                        "the backward evaluation's block in `{}` does not solve at the ends of the demand's range",
                        model.ss.unknowns[k as usize].name
                    ),
                });
            }
        };
        // Illinois: secant steps that keep the bracket, halving a stale end's weight.
        let mut side = 0;
        for _ in 0..MAX_BISECTIONS {
            if r0.abs() <= tol || r1.abs() <= tol || (d1 - d0).abs() <= 1e-13 * (hi - lo) {
                break;
            }
            let mut d = d1 - r1 * (d1 - d0) / (r1 - r0);
            if !d.is_finite() || d <= d0.min(d1) || d >= d0.max(d1) {
                d = 0.5 * (d0 + d1);
            }
            // Where the rest of the block does not solve, the bracket is as good as it gets.
            let Some((d, r)) = at(self, d) else {
                break;
            };
            if r.signum() == r1.signum() {
                (d1, r1) = (d, r);
                if side == 1 {
                    r0 /= 2.0;
                }
                side = 1;
            } else {
                (d0, r0) = (d1, r1);
                (d1, r1) = (d, r);
                side = 0;
            }
        }
        let d = if r0.abs() < r1.abs() { d0 } else { d1 };
        at(self, d);
        // Polish with the whole block's Newton from there; keep the bracket's if it fails
        // or leaves the range.
        let mut bracketed = std::mem::take(&mut self.work[bi].bracketed);
        bracketed.clear();
        bracketed.extend(block.unknowns.iter().map(|&u| self.z[u as usize]));
        let inside = |z: f64| (lo..=hi).contains(&z);
        if self.newton(bi, t, x).is_err() || !inside(self.z[k as usize]) {
            for (j, &u) in block.unknowns.iter().enumerate() {
                self.z[u as usize] = bracketed[j];
            }
        }
        self.work[bi].bracketed = bracketed;
        self.keep_good(bi);
        Ok(())
    }

    /// The demand's residual with the demand (unknown `a` of block `bi`) at `d` and the
    /// block's other unknowns solved by its Newton iteration from their values in `z`;
    /// `None` if they do not solve.
    fn at_demand(&mut self, bi: usize, a: usize, t: f64, x: &[f64], d: f64) -> Option<f64> {
        let block = &self.model.ss.blocks[bi];
        self.z[block.unknowns[a] as usize] = d;
        self.pin = Some((bi, a, d));
        let solved = self.newton(bi, t, x).is_ok();
        self.pin = None;
        if !solved {
            return None;
        }
        self.block_system(bi, t, x, false);
        let r = self.work[bi].buf[a];
        r.is_finite().then_some(r)
    }
}
