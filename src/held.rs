//! Whether the storages the backward evaluation holds quasi-static may be held. A held
//! storage is taken at its equilibrium at every step; it reaches it in about
//! 1/|∂(dq/dt)/∂q| (`Simulation::record_settling`). Where that is longer than the step,
//! the storage would not have got there, and the figures that depend on it (an engine
//! revving freely with its clutch open, a slow oil volume) do not hold: `simulate` says
//! where.

use shhs_compiler::codegen::Settling;
use shhs_compiler::graph::fmt_num;
use shhs_compiler::StateSpace;
use std::collections::BTreeMap;
use std::fmt;

/// A held storage that settled slower than the steps.
#[derive(Clone, Debug, PartialEq)]
pub struct SlowHold {
    /// The storage's name.
    pub element: String,
    /// The time over the steps in which it was the slowest held storage and settled
    /// slower than the step.
    pub seconds: f64,
    /// The longest it took to settle, and when.
    pub longest: f64,
    pub at: f64,
}

/// "`flywheel` is held quasi-static but settles slower than the steps for 7 s (up to
/// 30 s, at t = 20.5 s)": what `simulate` warns of and a study's verdict says.
impl fmt::Display for SlowHold {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}` is held quasi-static but settles slower than the steps for {} s (up to {} s, at t = {} s)",
            self.element,
            fmt_num(self.seconds),
            fmt_num(self.longest),
            fmt_num(self.at)
        )
    }
}

/// From the recorded times (each step's ends, as a backward run records them) and every
/// solve's slowest held storage: each storage that settled slower than its step.
pub fn slow_holds(ss: &StateSpace, times: &[f64], log: &[Settling]) -> Vec<SlowHold> {
    // Per storage: the steps it was too slow in, the longest time and when.
    let mut slow: BTreeMap<u32, (Vec<usize>, f64, f64)> = BTreeMap::new();
    for s in log {
        let after = times.partition_point(|&t| t < s.t);
        if after == 0 || after >= times.len() {
            continue;
        }
        let step = after - 1;
        let h = times[after] - times[step];
        if !(s.tau > h) {
            continue;
        }
        let e = slow.entry(s.element).or_insert((Vec::new(), 0.0, s.t));
        if e.0.last() != Some(&step) {
            e.0.push(step);
        }
        if !(s.tau <= e.1) {
            (e.1, e.2) = (s.tau, s.t);
        }
    }
    slow.into_iter()
        .map(|(element, (steps, longest, at))| SlowHold {
            element: ss.graph.elements[element as usize].name.clone(),
            seconds: steps.iter().map(|&j| times[j + 1] - times[j]).sum(),
            longest,
            at,
        })
        .collect()
}
