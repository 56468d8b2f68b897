//! The one driver every method runs under. It keeps what is the same whatever the
//! method: the stops (table samples, the output grid, the end), what is recorded, event
//! location and the jump across a discontinuity, chattering, and failures reported with
//! the time, the state to blame and the counts. A method keeps its steps: their size, its
//! error test, its history ([`Steps`]).

use super::{changed, Failure, FailureKind, Options, Stats};
use crate::system::RhsError;

/// Why a method cannot go on: what, when, and the state to blame; the driver adds the
/// counts.
pub(crate) struct Halt {
    pub kind: FailureKind,
    pub t: f64,
    pub state: Option<usize>,
}

impl Halt {
    pub fn new(kind: FailureKind, t: f64, state: Option<usize>) -> Halt {
        Halt { kind, t, state }
    }
    pub fn rhs(e: RhsError, t: f64) -> Halt {
        Halt::new(FailureKind::Rhs(e), t, None)
    }
}

/// A step a method proposes: where it ends, and its length (what `within` and `cut`
/// take fractions of).
pub(crate) struct Proposal {
    pub t: f64,
    pub h: f64,
}

/// What the driver asks of a method, one-step or multistep. A step is proposed, checked
/// for events by the driver, then tested and taken (`accept`) or cut short at an event
/// (`cut`).
pub(crate) trait Steps {
    /// The system's conditions (`System::conditions`) at (t, x).
    fn conditions(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError>;
    /// How many conditions it evaluates (after every step, whether or not it locates
    /// events).
    fn conditions_len(&self) -> usize;
    /// Whether events are located (fixed steps step over them).
    fn locates_events(&self) -> bool;
    /// Begin at (t, x).
    fn start(&mut self, t: f64, x: &[f64], stats: &mut Stats) -> Result<(), Halt>;
    /// One step from (t, x) toward `stop`, never past it, that passes the method's error
    /// test: its end state into `end`.
    fn propose(
        &mut self,
        t: f64,
        x: &[f64],
        stop: f64,
        end: &mut [f64],
        stats: &mut Stats,
    ) -> Result<Proposal, Halt>;
    /// The method's error test on the proposed step: true, it is taken; false, it is
    /// refused (the method then proposes a shorter one).
    fn accept(&mut self, stats: &mut Stats) -> bool;
    /// The solution at fraction `theta` of the proposed step, into `y`; false where the
    /// system cannot be evaluated there.
    fn within(&mut self, t: f64, x: &[f64], theta: f64, y: &mut [f64], stats: &mut Stats) -> bool;
    /// Take the proposed step only up to fraction `theta`, its state into `y`: true, or
    /// false where the method's error test refuses so long a step (it then proposes a
    /// shorter one).
    fn cut(
        &mut self,
        t: f64,
        x: &[f64],
        theta: f64,
        y: &mut [f64],
        stats: &mut Stats,
    ) -> Result<bool, Halt>;
    /// The state `dt` after (t, x) into `y`: a step too short to see the jump there.
    fn jump(
        &mut self,
        t: f64,
        x: &[f64],
        dt: f64,
        y: &mut [f64],
        stats: &mut Stats,
    ) -> Result<(), Halt>;
    /// Begin again at (t, x): after a jump (the derivative jumped), or at a stop
    /// (`at_stop`: a table sample, where a one-step method starts afresh and a multistep
    /// one keeps its history).
    fn restart(&mut self, t: f64, x: &[f64], at_stop: bool, stats: &mut Stats) -> Result<(), Halt>;
    /// The step it would try next, for a run cut into pieces (`integrate_on`).
    fn next_step(&self) -> Option<f64>;
}

/// Events found in a row at nearly one time: a sliding mode, no longer located.
const CHATTER: usize = 8;

/// Integrate `m` from (t0, x) through `stops` (sorted, the last t1), recording at the
/// start, on `grid` (or after every step when `o.every` is `None`) and at the end.
pub(crate) fn drive(
    m: &mut dyn Steps,
    t0: f64,
    x: &mut [f64],
    o: &Options,
    (stops, grid): (&[f64], &[f64]),
    observe: &mut dyn FnMut(f64, &[f64]),
) -> Result<Stats, Failure> {
    let mut stats = Stats::default();
    let fail = |h: Halt, stats: Stats| {
        Err(Failure {
            kind: h.kind,
            t: h.t,
            state: h.state,
            stats,
        })
    };
    let t1 = *stops.last().expect("stops end at t1");
    observe(t0, x);
    let n = x.len();
    let mut t = t0;
    if let Err(h) = m.start(t, x, &mut stats) {
        return fail(h, stats);
    }
    let nc = m.conditions_len();
    let (mut g0, mut g1) = (vec![0.0; nc], vec![0.0; nc]);
    if nc > 0 {
        if let Err(e) = m.conditions(t, x, &mut g0) {
            return fail(Halt::rhs(e, t), stats);
        }
    }
    let (mut x1, mut xm) = (vec![0.0; n], vec![0.0; n]);
    let mut chatter = 0usize;
    let mut last_event = f64::NEG_INFINITY;
    let mut gi = 0; // next grid point
    for &stop in stops {
        while t < stop {
            let Proposal { t: t_end, h } = match m.propose(t, x, stop, &mut x1, &mut stats) {
                Ok(p) => p,
                Err(h) => return fail(h, stats),
            };
            let crossed = m.locates_events()
                && nc > 0
                && match m.conditions(t_end, &x1, &mut g1) {
                    Ok(()) => changed(&g0, &g1),
                    Err(_) => false,
                };
            if !crossed {
                if !m.accept(&mut stats) {
                    continue;
                }
                t = t_end;
                x.copy_from_slice(&x1);
                if nc > 0 {
                    if let Err(e) = m.conditions(t, x, &mut g0) {
                        return fail(Halt::rhs(e, t), stats);
                    }
                }
                if o.every.is_none() && t < stop {
                    observe(t, x);
                }
                continue;
            }
            // A condition changed sign inside the step: bisect for the crossing, take the
            // step up to it, then step across it by a step too short to see the jump.
            let (mut lo, mut hi) = (0.0f64, 1.0f64);
            let resolution = 8.0 * f64::EPSILON * t.abs().max(1.0);
            while (hi - lo) * h > resolution {
                let mid = 0.5 * (lo + hi);
                let ok = m.within(t, x, mid, &mut xm, &mut stats)
                    && m.conditions(t + mid * h, &xm, &mut g1).is_ok();
                if !ok || changed(&g0, &g1) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            if lo > 0.0 {
                match m.cut(t, x, lo, &mut xm, &mut stats) {
                    Ok(true) => {}
                    Ok(false) => continue,
                    Err(h) => return fail(h, stats),
                }
                t += lo * h;
                x.copy_from_slice(&xm);
            }
            // Lengthened while rounding leaves the condition where it was. A crossing at
            // a stop (a switch at a table's sample) is stepped across to the stop itself
            // first: past it by rounding, the row at the sample came after a later one
            // and the CSV at the samples lost it.
            let room = stop - t;
            let mut across = ((hi - lo) * h).max(resolution);
            if room > 0.0 && across > room {
                across = room;
            }
            for tries in 1.. {
                if let Err(h) = m.jump(t, x, across, &mut xm, &mut stats) {
                    return fail(h, stats);
                }
                let ok = m.conditions(t + across, &xm, &mut g1).is_ok();
                if !ok || changed(&g0, &g1) || tries >= 8 {
                    break;
                }
                across *= 4.0;
            }
            stats.steps += 1;
            stats.events += 1;
            t += across;
            x.copy_from_slice(&xm);
            chatter = if t - last_event < 1e-6 * t.abs().max(1.0) {
                chatter + 1
            } else {
                0
            };
            last_event = t;
            if chatter >= CHATTER {
                let k = (0..nc)
                    .find(|&k| changed(&g0[k..k + 1], &g1[k..k + 1]))
                    .unwrap_or(0);
                return fail(Halt::new(FailureKind::Chattering(k), t, None), stats);
            }
            if let Err(h) = m.restart(t, x, false, &mut stats) {
                return fail(h, stats);
            }
            if let Err(e) = m.conditions(t, x, &mut g0) {
                return fail(Halt::rhs(e, t), stats);
            }
            if o.every.is_none() {
                observe(t, x);
            }
        }
        // At a stop: record it if it is on the grid (or the end), and restart the method.
        let on_grid = gi < grid.len() && (grid[gi] - stop).abs() <= 1e-12 * stop.abs().max(1.0);
        if on_grid {
            gi += 1;
        }
        if on_grid || o.every.is_none() || stop == t1 {
            // `t` is past the stop only where a jump across an event had to be: the row
            // says when its state is.
            observe(t.max(stop), x);
        }
        if stop < t1 {
            if let Err(h) = m.restart(t, x, true, &mut stats) {
                return fail(h, stats);
            }
            if nc > 0 {
                if let Err(e) = m.conditions(t, x, &mut g0) {
                    return fail(Halt::rhs(e, t), stats);
                }
            }
        }
    }
    Ok(stats)
}
