//! The backward evaluation's demand when Newton cannot solve its block, or solves it
//! outside the demand's range (`follow … by d(min = …, max = …)`): the demand is
//! bracketed on its own, the block's other unknowns solved at every trial value, so the
//! residual left (the effort the followed junction still needs) is a function of the
//! demand alone.
//!
//! - A secant walk from the last solution's demand looks for a sign change nearby first:
//!   the demand moves little from one instant to the next, and trials far from the root
//!   (the ends of the range) cost the most Newton iterations.
//! - Failing that, the whole range: a sign change over it is a root; none means the
//!   powertrain saturates, and the end that comes nearest is kept, with what it leaves
//!   short (`Simulation::shortfall`).
//!
//! Inside a bracket, the whole block's Newton from the secant's estimate of the root
//! converges in most cases; where it does not, the Illinois method narrows the bracket
//! first. Every trial starts from the block's solution at the nearest demand tried
//! before.

use super::Simulation;
use shhs_runtime::RhsError;

const MAX_BISECTIONS: usize = 100;
/// Trials of the secant walk before the whole range is bracketed.
const WALK: usize = 12;
/// The walk's first step, as a fraction of the range, and how much it may grow a step.
const FIRST_STEP: f64 = 1e-2;
const GROWTH: f64 = 4.0;

/// One trial of the demand: its value, the residual left and the block's unknowns there.
#[derive(Default)]
pub(super) struct Trial {
    d: f64,
    r: f64,
    z: Vec<f64>,
}

impl Trial {
    /// A trial with room for a block of `n` unknowns.
    pub(super) fn with_capacity(n: usize) -> Trial {
        Trial {
            z: Vec::with_capacity(n),
            ..Trial::default()
        }
    }
}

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
        // The trials live in the block's own buffers (this runs inside the step loop,
        // which allocates nothing): the last good solution, the bracket's two ends, and
        // the range's ends as last tried.
        let mut good = std::mem::take(&mut self.work[bi].good_trial);
        good.z.clear();
        good.z.extend_from_slice(&self.work[bi].good);
        let mut pair = std::mem::take(&mut self.work[bi].pair);
        let mut range = std::mem::take(&mut self.work[bi].range_ends);
        let r = self.bracket_from(bi, t, x, &good, &mut pair, &mut range);
        self.work[bi].good_trial = good;
        self.work[bi].pair = pair;
        self.work[bi].range_ends = range;
        r
    }

    fn bracket_from(
        &mut self,
        bi: usize,
        t: f64,
        x: &[f64],
        good: &Trial,
        pair: &mut [Trial; 2],
        range: &mut [Vec<f64>; 2],
    ) -> Result<(), RhsError> {
        let model = self.model;
        let k = model.ss.demand.expect("a block with the demand");
        let (lo, hi) = self.demand_range().expect("a demand has a range");
        if self.bracket_near(bi, t, x, &good.z, pair) {
            let tol = 1e-12 * self.demand_scale;
            self.root_in(bi, t, x, pair, tol);
            return Ok(());
        }
        // Each end's trial starts where the last one at that end ended, if it solved,
        // and else (or if it does not solve from there) from the last good solution.
        let mut solved = [false; 2];
        for (end, d) in [lo, hi].into_iter().enumerate() {
            let mut r = None;
            if !range[end].is_empty() {
                self.load(bi, &range[end]);
                r = self.at_demand(bi, t, x, d);
            }
            if r.is_none() {
                self.load(bi, &good.z);
                r = self.at_demand(bi, t, x, d);
            }
            pair[end].d = d;
            pair[end].r = r.unwrap_or(f64::NAN);
            self.store(bi, &mut pair[end].z);
            solved[end] = r.is_some();
            range[end].clear();
            if solved[end] {
                range[end].extend_from_slice(&pair[end].z);
            }
        }
        if solved != [true; 2] {
            self.load(bi, &good.z);
            return Err(RhsError {
                message: format!(
                    "the backward evaluation's block in `{}` does not solve at the ends of the demand's range",
                    model.ss.unknowns[k as usize].name
                ),
            });
        }
        let (r0, r1) = (pair[0].r, pair[1].r);
        self.demand_scale = self.demand_scale.max((r1 - r0).abs());
        let tol = 1e-12 * self.demand_scale;
        if r0.signum() != r1.signum() || r0.abs().min(r1.abs()) <= tol {
            self.root_in(bi, t, x, pair, tol);
        } else {
            // Saturated: the end that comes nearest, and what it leaves short.
            let near = &pair[usize::from(r1.abs() < r0.abs())];
            self.load(bi, &near.z);
            self.shortfall = Some(near.r);
            self.keep_good(bi);
        }
        Ok(())
    }

    /// Look for a sign change of the residual near the last solution's demand, by a
    /// secant walk from there whose step grows at most `GROWTH`-fold at a time. `true`
    /// with the bracket in `pair`; `false` if the walk leaves the range, finds the
    /// residual flat, fails to solve or takes more than `WALK` trials.
    fn bracket_near(
        &mut self,
        bi: usize,
        t: f64,
        x: &[f64],
        good: &[f64],
        pair: &mut [Trial; 2],
    ) -> bool {
        let (lo, hi) = self.demand_range().expect("a demand has a range");
        let a = self.demand_index(bi);
        let d0 = good[a].clamp(lo, hi);
        let step = FIRST_STEP * (hi - lo);
        let d1 = if d0 + step <= hi {
            d0 + step
        } else {
            d0 - step
        };
        self.load(bi, good);
        if !self.trial(bi, t, x, d0, &mut pair[0]) {
            return false;
        }
        if !self.trial(bi, t, x, d1, &mut pair[1]) {
            return false;
        }
        for _ in 0..WALK {
            let [p, q] = &*pair;
            if p.r == 0.0 || q.r == 0.0 || p.r.signum() != q.r.signum() {
                return true;
            }
            let secant = -q.r * (q.d - p.d) / (q.r - p.r);
            if !secant.is_finite() {
                return false;
            }
            let reach = GROWTH * (q.d - p.d).abs();
            let d = (q.d + secant.clamp(-reach, reach)).clamp(lo, hi);
            if d == q.d || d == p.d {
                return false;
            }
            self.load_nearer(bi, pair, d);
            // The walk keeps its last two trials.
            pair.swap(0, 1);
            if !self.trial(bi, t, x, d, &mut pair[1]) {
                return false;
            }
        }
        false
    }

    /// The root in the bracket `pair`: the whole block's Newton from the secant's
    /// estimate of it, which converges from near the root; where it fails or leaves the
    /// range, Illinois steps narrow the bracket to `tol` and the polish is tried again
    /// from the nearer end, which is kept if that fails too.
    fn root_in(&mut self, bi: usize, t: f64, x: &[f64], pair: &mut [Trial; 2], tol: f64) {
        let [p, q] = &*pair;
        let d = q.d - q.r * (q.d - p.d) / (q.r - p.r);
        if d.is_finite() && d >= p.d.min(q.d) && d <= p.d.max(q.d) {
            self.load_nearer(bi, pair, d);
            let k = self.model.ss.demand.expect("a block with the demand");
            self.z[k as usize] = d;
            if self.polish(bi, t, x) {
                self.keep_good(bi);
                return;
            }
        }
        self.narrow(bi, t, x, pair, tol);
        let best = usize::from(pair[1].r.abs() <= pair[0].r.abs());
        self.load(bi, &pair[best].z);
        if !self.polish(bi, t, x) {
            self.load(bi, &pair[best].z);
        }
        self.keep_good(bi);
    }

    /// The whole block's Newton from the unknowns in `z`; `true` if it converges with
    /// the demand inside its range.
    fn polish(&mut self, bi: usize, t: f64, x: &[f64]) -> bool {
        let (lo, hi) = self.demand_range().expect("a demand has a range");
        let k = self.model.ss.demand.expect("a block with the demand") as usize;
        self.newton(bi, t, x).is_ok() && (lo..=hi).contains(&self.z[k])
    }

    /// Narrow the bracket `pair` by Illinois steps (secant steps that keep the bracket,
    /// halving a stale end's weight) until a residual is within `tol`, the bracket is at
    /// rounding level or a trial does not solve.
    fn narrow(&mut self, bi: usize, t: f64, x: &[f64], pair: &mut [Trial; 2], tol: f64) {
        let (lo, hi) = self.demand_range().expect("a demand has a range");
        let mut side = 0;
        // The trial that would have been the other end, kept for its buffer.
        let mut spare = std::mem::take(&mut self.work[bi].spare);
        for _ in 0..MAX_BISECTIONS {
            let [p, q] = &*pair;
            if p.r.abs() <= tol || q.r.abs() <= tol || (q.d - p.d).abs() <= 1e-13 * (hi - lo) {
                break;
            }
            let mut d = q.d - q.r * (q.d - p.d) / (q.r - p.r);
            if !d.is_finite() || d <= p.d.min(q.d) || d >= p.d.max(q.d) {
                d = 0.5 * (p.d + q.d);
            }
            self.load_nearer(bi, pair, d);
            // Where the rest of the block does not solve, the bracket is as good as it gets.
            if !self.trial(bi, t, x, d, &mut spare) {
                break;
            }
            if spare.r.signum() == pair[1].r.signum() {
                std::mem::swap(&mut pair[1], &mut spare);
                if side == 1 {
                    pair[0].r /= 2.0;
                }
                side = 1;
            } else {
                pair.swap(0, 1);
                std::mem::swap(&mut pair[1], &mut spare);
                side = 0;
            }
        }
        self.work[bi].spare = spare;
    }

    /// Try the demand at `d`, the block's other unknowns from their values in `z`, into
    /// `into`; `false` if they do not solve there.
    fn trial(&mut self, bi: usize, t: f64, x: &[f64], d: f64, into: &mut Trial) -> bool {
        let Some(r) = self.at_demand(bi, t, x, d) else {
            return false;
        };
        into.d = d;
        into.r = r;
        self.store(bi, &mut into.z);
        true
    }

    /// The demand's residual with the demand at `d` and the block's other unknowns
    /// solved by its Newton iteration from their values in `z`; `None` if they do not
    /// solve.
    fn at_demand(&mut self, bi: usize, t: f64, x: &[f64], d: f64) -> Option<f64> {
        let a = self.demand_index(bi);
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

    /// The demand's place among block `bi`'s unknowns.
    fn demand_index(&self, bi: usize) -> usize {
        let k = self.model.ss.demand.expect("a block with the demand");
        (self.model.ss.blocks[bi].unknowns.iter())
            .position(|&u| u == k)
            .expect("the demand's block")
    }

    /// Block `bi`'s unknowns from the trial of `pair` whose demand is nearer `d`.
    fn load_nearer(&mut self, bi: usize, pair: &[Trial; 2], d: f64) {
        let [p, q] = pair;
        self.load(
            bi,
            if (d - p.d).abs() < (d - q.d).abs() {
                &p.z
            } else {
                &q.z
            },
        );
    }

    /// Set block `bi`'s unknowns to `from`.
    fn load(&mut self, bi: usize, from: &[f64]) {
        for (j, &u) in self.model.ss.blocks[bi].unknowns.iter().enumerate() {
            self.z[u as usize] = from[j];
        }
    }

    /// Block `bi`'s unknowns into `into`.
    fn store(&self, bi: usize, into: &mut Vec<f64>) {
        into.clear();
        into.extend(
            self.model.ss.blocks[bi]
                .unknowns
                .iter()
                .map(|&u| self.z[u as usize]),
        );
    }
}
