//! Dormand–Prince 5(4) with first-same-as-last.

use super::{Stats, Stepper};
use crate::system::{RhsError, System};

const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// The fifth-order solution minus the fourth-order one.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

pub(crate) struct Dopri5 {
    k: [Vec<f64>; 7],
    tmp: Vec<f64>,
}

impl Dopri5 {
    pub fn new(n: usize) -> Self {
        Dopri5 {
            k: std::array::from_fn(|_| vec![0.0; n]),
            tmp: vec![0.0; n],
        }
    }
}

impl Stepper for Dopri5 {
    fn restart(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        x: &[f64],
        stats: &mut Stats,
    ) -> Result<(), RhsError> {
        stats.rhs += 1;
        sys.rhs(t, x, &mut self.k[0])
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
        let n = x.len();
        for s in 1..7 {
            for i in 0..n {
                let mut acc = 0.0;
                for (j, a) in A[s].iter().enumerate().take(s) {
                    acc += a * self.k[j][i];
                }
                self.tmp[i] = x[i] + h * acc;
            }
            let (done, rest) = self.k.split_at_mut(s);
            let _ = done;
            stats.rhs += 1;
            sys.rhs(t + C[s] * h, &self.tmp, &mut rest[0])?;
        }
        // Stage 7 was evaluated at the fifth-order solution.
        x1.copy_from_slice(&self.tmp);
        for i in 0..n {
            let mut e = 0.0;
            for (s, es) in E.iter().enumerate() {
                e += es * self.k[s][i];
            }
            err[i] = h * e;
        }
        Ok(())
    }

    fn accept(&mut self) {
        self.k.swap(0, 6);
    }

    fn f0(&self) -> &[f64] {
        &self.k[0]
    }
}
