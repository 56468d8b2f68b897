//! Rodas4 (Hairer & Wanner, *Solving ODEs II*, §VI.4): a stiffly accurate, L-stable
//! Rosenbrock method of order 4 with an embedded order-3 solution, in the transformed
//! form W kᵢ = f(t + cᵢh, x + Σ aᵢⱼkⱼ) + Σ (Cᵢⱼ/h) kⱼ + dᵢ h ∂f/∂t, W = I/(γh) − J.
//! The last stage's increment is the error estimate.

use super::{Stats, Stepper};
use crate::linalg::{lu_in_place, lu_solve_slice};
use crate::system::{RhsError, System};
use nalgebra::{DMatrix, DVector};

const GAMMA: f64 = 0.25;
const A: [[f64; 4]; 5] = [
    [0.0; 4],
    [1.544, 0.0, 0.0, 0.0],
    [0.9466785280815826, 0.2557011698983284, 0.0, 0.0],
    [
        3.314825187068521,
        2.896124015972201,
        0.9986419139977817,
        0.0,
    ],
    [
        1.221224509226641,
        6.019134481288629,
        12.53708332932087,
        -0.6878860361058950,
    ],
];
const CC: [[f64; 5]; 6] = [
    [0.0; 5],
    [-5.6688, 0.0, 0.0, 0.0, 0.0],
    [-2.430093356833875, -0.2063599157091915, 0.0, 0.0, 0.0],
    [
        -0.1073529058151375,
        -9.594562251023355,
        -20.47028614809616,
        0.0,
        0.0,
    ],
    [
        7.496443313967647,
        -10.24680431464352,
        -33.99990352819905,
        11.70890893206160,
        0.0,
    ],
    [
        8.083246795921522,
        -7.981132988064893,
        -31.52159432874371,
        16.31930543123136,
        -6.058818238834054,
    ],
];
const C: [f64; 6] = [0.0, 0.386, 0.21, 0.63, 1.0, 1.0];
const D: [f64; 6] = [0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0];

pub(crate) struct Rodas4 {
    n: usize,
    /// The order of one Jacobian block (`System::jacobian_blocks`), and of it the
    /// leading states that are not quadratures (`System::quadratures`): W is d×d, and
    /// `jac` holds J (m×m) then the coupling blocks L₁ … L_{b−1}.
    m: usize,
    d: usize,
    f0: Vec<f64>,
    dfdt: Vec<f64>,
    jac: Vec<f64>,
    /// (t, h) of the current factorisation; the Jacobian is at the step's start.
    have_jac: bool,
    /// Whether `f0` is f at the current step's start.
    f0_ok: bool,
    w: DMatrix<f64>,
    piv: Vec<usize>,
    k: [DVector<f64>; 6],
    xs: Vec<f64>,
    fs: Vec<f64>,
}

impl Rodas4 {
    /// For `n` states whose Jacobian is `blocks` identical diagonal blocks, the last
    /// `quadratures` of them (with one block) quadratures.
    pub fn new(n: usize, blocks: usize, quadratures: usize) -> Self {
        let blocks = blocks.max(1);
        assert_eq!(n % blocks, 0, "System::jacobian_blocks must divide len");
        let m = n / blocks;
        let d = if blocks == 1 {
            m - quadratures.min(m)
        } else {
            m
        };
        Rodas4 {
            n,
            m,
            d,
            f0: vec![0.0; n],
            dfdt: vec![0.0; n],
            jac: vec![0.0; m * m * blocks],
            have_jac: false,
            f0_ok: false,
            w: DMatrix::zeros(d, d),
            piv: vec![0; d],
            k: std::array::from_fn(|_| DVector::zeros(n)),
            xs: vec![0.0; n],
            fs: vec![0.0; n],
        }
    }
}

impl Stepper for Rodas4 {
    fn restart(
        &mut self,
        sys: &mut dyn System,
        t: f64,
        x: &[f64],
        stats: &mut Stats,
    ) -> Result<(), RhsError> {
        self.have_jac = false;
        self.f0_ok = true;
        stats.rhs += 1;
        sys.rhs(t, x, &mut self.f0)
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
        let n = self.n;
        if !self.f0_ok {
            stats.rhs += 1;
            sys.rhs(t, x, &mut self.f0)?;
            self.f0_ok = true;
        }
        if !self.have_jac {
            stats.jacobians += 1;
            sys.jacobian(t, x, &mut self.jac)?;
            // ∂f/∂t by a forward difference (to the right of a breakpoint, as the step goes).
            let dt = f64::EPSILON.sqrt() * t.abs().max(1.0);
            stats.rhs += 1;
            sys.rhs(t + dt, x, &mut self.fs)?;
            for i in 0..n {
                self.dfdt[i] = (self.fs[i] - self.f0[i]) / dt;
            }
            self.have_jac = true;
        }
        let (m, d) = (self.m, self.d);
        for j in 0..d {
            for i in 0..d {
                self.w[(i, j)] = -self.jac[i + m * j];
            }
            self.w[(j, j)] += 1.0 / (GAMMA * h);
        }
        stats.factorizations += 1;
        if !lu_in_place(&mut self.w, &mut self.piv) {
            return Err(RhsError {
                message: "the Rosenbrock matrix I/(γh) − J is singular".into(),
            });
        }
        for s in 0..6 {
            // The stage's argument and its derivative.
            let fsrc: &[f64] = if s == 0 {
                &self.f0
            } else {
                for i in 0..n {
                    let mut v = x[i];
                    if s <= 4 {
                        for j in 0..s {
                            v += A[s][j] * self.k[j][i];
                        }
                    } else {
                        // Stage 6 starts from stage 5's point plus k5.
                        for j in 0..4 {
                            v += A[4][j] * self.k[j][i];
                        }
                        v += self.k[4][i];
                    }
                    self.xs[i] = v;
                }
                stats.rhs += 1;
                sys.rhs(t + C[s] * h, &self.xs, &mut self.fs)?;
                &self.fs
            };
            let (prev, cur) = self.k.split_at_mut(s);
            let rhs = &mut cur[0];
            for i in 0..n {
                let mut v = fsrc[i] + D[s] * h * self.dfdt[i];
                for (j, kj) in prev.iter().enumerate() {
                    v += CC[s][j] / h * kj[i];
                }
                rhs[i] = v;
            }
            if m == 0 {
                continue; // no states: nothing to solve
            }
            // Block-lower-triangular W: the first block, then W_J kⱼ = rhsⱼ + Lⱼ k₀.
            let (first, rest) = rhs.as_mut_slice().split_at_mut(m);
            // Within it, the quadratures' rows are k_q/(γh) − J_qd k_d = rhs_q.
            let (dynamic, quad) = first.split_at_mut(d);
            lu_solve_slice(&self.w, &self.piv, dynamic);
            for (r, v) in quad.iter_mut().enumerate() {
                let i = d + r;
                let mut s = *v;
                for (c, &k) in dynamic.iter().enumerate() {
                    s += self.jac[i + m * c] * k;
                }
                *v = GAMMA * h * s;
            }
            for (j, block) in rest.chunks_exact_mut(m).enumerate() {
                let l = &self.jac[m * m * (j + 1)..m * m * (j + 2)];
                for (c, &k0) in first.iter().enumerate() {
                    if k0 != 0.0 {
                        for (v, a) in block.iter_mut().zip(&l[m * c..m * (c + 1)]) {
                            *v += a * k0;
                        }
                    }
                }
                lu_solve_slice(&self.w, &self.piv, block);
            }
        }
        for i in 0..n {
            x1[i] = self.xs[i] + self.k[5][i];
            err[i] = self.k[5][i];
        }
        Ok(())
    }

    fn accept(&mut self) {
        // The next step starts at the new point: a new Jacobian and a new f0.
        self.have_jac = false;
        self.f0_ok = false;
    }

    fn f0(&self) -> &[f64] {
        &self.f0
    }
}
