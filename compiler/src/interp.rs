//! The reference interpreter of a [`StateSpace`]: evaluates the DAG node by node, and
//! solves the run-time unknowns by Newton's method with the symbolic Jacobian. It is
//! the yardstick the generated code is tested against, so it favours plainness.

use crate::dag::{eval_un, Id, Node};
use crate::equations::{Block, Partials, StateSpace};
use nalgebra::{DMatrix, DVector};

/// Why the unknowns could not be solved.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveFailure {
    /// The unknown with the largest remaining step.
    pub unknown: String,
    /// Newton iterations spent.
    pub iterations: usize,
}

/// The tree-walking interpreter of a [`StateSpace`]: the reference the generated code is held to.
pub struct Interp {
    ss: StateSpace,
    parts: Partials,
    order: Vec<Id>,
    vals: Vec<f64>,
    /// The unknowns' values, kept between calls as the next starting guess.
    pub z: Vec<f64>,
}

const MAX_NEWTON: usize = 100;

impl Interp {
    /// An interpreter of `ss`.
    pub fn new(ss: &StateSpace) -> Interp {
        let mut ss = ss.clone();
        let parts = ss.partials(&[]);
        let mut roots: Vec<Id> = ss.dxdt.clone();
        roots.extend(ss.outputs.iter().map(|o| o.value));
        roots.extend(ss.unknowns.iter().map(|u| u.residual));
        roots.extend(ss.states.iter().map(|s| s.initial));
        for m in [&parts.drdz, &parts.dfdx, &parts.dfdz, &parts.drdx] {
            roots.extend(m.nonzeros().map(|(_, _, e)| e));
        }
        let order = ss.dag.reachable(&roots);
        let n = ss.dag.len();
        let z = vec![0.0; ss.unknowns.len()];
        Interp {
            ss,
            parts,
            order,
            vals: vec![0.0; n],
            z,
        }
    }

    /// The state-space form it interprets.
    pub fn state_space(&self) -> &StateSpace {
        &self.ss
    }

    /// The default parameter vector.
    pub fn params(&self) -> Vec<f64> {
        self.ss.params.iter().map(|p| p.value).collect()
    }

    /// Evaluate every node at (t, x, p, u) with the current unknowns.
    fn sweep(&mut self, t: f64, x: &[f64], p: &[f64], u: &[f64]) {
        for &id in &self.order {
            let v = match self.ss.dag.node(id) {
                Node::Const(b, _) => f64::from_bits(b),
                Node::Time => t,
                Node::Param(i) => p[i as usize],
                Node::State(i) => x[i as usize],
                Node::Input(i) => u[i as usize],
                Node::Unknown(i) => self.z[i as usize],
                Node::Rate(_) => unreachable!("equations::build replaces every Rate"),
                Node::Un(op, a) => eval_un(op, self.vals[a as usize]),
                Node::Bin(op, a, b) => {
                    self.ss
                        .dag
                        .apply(op, self.vals[a as usize], self.vals[b as usize])
                }
                Node::Select(c, a, b) => {
                    if self.vals[c as usize] != 0.0 {
                        self.vals[a as usize]
                    } else {
                        self.vals[b as usize]
                    }
                }
            };
            self.vals[id as usize] = v;
        }
    }

    /// Solve the unknowns block by block: Newton with the symbolic Jacobian, damped by
    /// the natural monotonicity test (Deuflhard): a step λΔ is taken when the next
    /// simplified Newton correction is smaller than (1 − λ/2)‖Δ‖. Starts from the last
    /// solution, and once more from zero if that fails.
    pub fn solve(&mut self, t: f64, x: &[f64], p: &[f64], u: &[f64]) -> Result<(), SolveFailure> {
        let blocks = self.ss.blocks.clone();
        for block in &blocks {
            let start: Vec<f64> = block.unknowns.iter().map(|&k| self.z[k as usize]).collect();
            if self.newton(block, t, x, p, u).is_err() {
                for &k in &block.unknowns {
                    self.z[k as usize] = 0.0;
                }
                if let Err(e) = self.newton(block, t, x, p, u) {
                    for (&k, v) in block.unknowns.iter().zip(start) {
                        self.z[k as usize] = v;
                    }
                    return Err(e);
                }
            }
        }
        Ok(())
    }

    /// Residuals and Jacobian of one block at the current unknowns.
    fn block_system(
        &mut self,
        block: &Block,
        t: f64,
        x: &[f64],
        p: &[f64],
        u: &[f64],
    ) -> (DVector<f64>, DMatrix<f64>) {
        self.sweep(t, x, p, u);
        let n = block.unknowns.len();
        let r = DVector::from_fn(n, |a, _| {
            self.vals[self.ss.unknowns[block.unknowns[a] as usize].residual as usize]
        });
        let j = DMatrix::from_fn(n, n, |a, b| {
            let (ka, kb) = (block.unknowns[a] as usize, block.unknowns[b] as usize);
            self.vals[self.parts.drdz.get(ka, kb) as usize]
        });
        (r, j)
    }

    /// Scaled size of a correction: relative to the unknowns, absolute near zero.
    fn newton(
        &mut self,
        block: &Block,
        t: f64,
        x: &[f64],
        p: &[f64],
        u: &[f64],
    ) -> Result<(), SolveFailure> {
        let first = block.unknowns[0];
        for it in 0..MAX_NEWTON {
            let (r, j) = self.block_system(block, t, x, p, u);
            let lu = j.lu();
            let Some(step) = lu.solve(&(-&r)).filter(|s| s.iter().all(|v| v.is_finite())) else {
                return Err(self.failure(first, it));
            };
            // Weights fixed for this iteration, so both norms of the test measure alike.
            let w: Vec<f64> = block
                .unknowns
                .iter()
                .map(|&k| {
                    1.0 / self.z[k as usize]
                        .abs()
                        .max(self.ss.unknowns[k as usize].typical())
                })
                .collect();
            let wnorm = |d: &DVector<f64>| {
                w.iter()
                    .zip(d.iter())
                    .map(|(w, v)| (w * v).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            let norm = wnorm(&step);
            if block.linear {
                self.shift(block, &step, 1.0);
                return Ok(());
            }
            // Converged when every correction is below 1e-10 of the unknown's size (or of
            // its typical size, near zero), where rounding leaves the iteration.
            let size = w
                .iter()
                .zip(step.iter())
                .map(|(w, v)| (w * v).abs())
                .fold(0.0, f64::max);
            if size <= 1e-10 {
                self.shift(block, &step, 1.0);
                return Ok(());
            }
            let mut lambda = 1.0;
            loop {
                self.shift(block, &step, lambda);
                let (r2, _) = self.block_system(block, t, x, p, u);
                let next = lu.solve(&(-&r2)).map_or(f64::INFINITY, |s| wnorm(&s));
                if next.is_finite() && next <= (1.0 - lambda / 2.0) * norm {
                    break;
                }
                self.shift(block, &step, -lambda);
                lambda /= 2.0;
                if lambda < 1e-10 {
                    // No decrease left: at rounding level that is convergence.
                    if size <= 1e-7 {
                        self.shift(block, &step, 1.0);
                        return Ok(());
                    }
                    return Err(self.failure(first, it));
                }
            }
        }
        Err(self.failure(first, MAX_NEWTON))
    }

    fn shift(&mut self, block: &Block, step: &DVector<f64>, lambda: f64) {
        for (a, &k) in block.unknowns.iter().enumerate() {
            self.z[k as usize] += lambda * step[a];
        }
    }

    fn failure(&self, k: u32, iterations: usize) -> SolveFailure {
        SolveFailure {
            unknown: self.ss.unknowns[k as usize].name.clone(),
            iterations,
        }
    }

    /// dx/dt at (t, x) with parameters `p` and inputs `u`.
    /// dx/dt with the unknowns given (not solved): the generated `rhs` function's meaning.
    pub fn rhs_with(
        &mut self,
        t: f64,
        x: &[f64],
        p: &[f64],
        u: &[f64],
        z: &[f64],
        dxdt: &mut [f64],
    ) {
        self.z.copy_from_slice(z);
        self.sweep(t, x, p, u);
        for (d, &id) in dxdt.iter_mut().zip(&self.ss.dxdt) {
            *d = self.vals[id as usize];
        }
    }

    /// dx/dt at (t, x) with parameters `p` and inputs `u`, solving the run-time unknowns.
    pub fn rhs(
        &mut self,
        t: f64,
        x: &[f64],
        p: &[f64],
        u: &[f64],
        dxdt: &mut [f64],
    ) -> Result<(), SolveFailure> {
        self.solve(t, x, p, u)?;
        self.sweep(t, x, p, u);
        for (d, &id) in dxdt.iter_mut().zip(&self.ss.dxdt) {
            *d = self.vals[id as usize];
        }
        Ok(())
    }

    /// The outputs at (t, x), after `rhs` or `solve` at the same point.
    pub fn outputs(
        &mut self,
        t: f64,
        x: &[f64],
        p: &[f64],
        u: &[f64],
    ) -> Result<Vec<f64>, SolveFailure> {
        self.solve(t, x, p, u)?;
        self.sweep(t, x, p, u);
        Ok(self
            .ss
            .outputs
            .iter()
            .map(|o| self.vals[o.value as usize])
            .collect())
    }

    /// The initial state for parameters `p`, the inputs read as 0 (the interpreter has no
    /// tables; `Simulation::initial` reads them at t = 0, where a state that follows a
    /// displacement source from a table starts less its value).
    pub fn initial(&mut self, p: &[f64]) -> Vec<f64> {
        let x = vec![0.0; self.ss.states.len()];
        let u = vec![0.0; self.ss.inputs.len()];
        self.sweep(0.0, &x, p, &u);
        self.ss
            .states
            .iter()
            .map(|s| self.vals[s.initial as usize])
            .collect()
    }

    /// The full Jacobian d(dx/dt)/dx, the unknowns eliminated: ∂f/∂x − ∂f/∂z (∂r/∂z)⁻¹ ∂r/∂x.
    pub fn jacobian(
        &mut self,
        t: f64,
        x: &[f64],
        p: &[f64],
        u: &[f64],
    ) -> Result<DMatrix<f64>, SolveFailure> {
        self.solve(t, x, p, u)?;
        self.sweep(t, x, p, u);
        let v = |id: Id| self.vals[id as usize];
        let nx = x.len();
        let nz = self.z.len();
        let fx = DMatrix::from_fn(nx, nx, |i, j| v(self.parts.dfdx.get(i, j)));
        if nz == 0 {
            return Ok(fx);
        }
        let fz = DMatrix::from_fn(nx, nz, |i, j| v(self.parts.dfdz.get(i, j)));
        let rz = DMatrix::from_fn(nz, nz, |i, j| v(self.parts.drdz.get(i, j)));
        let rx = DMatrix::from_fn(nz, nx, |i, j| v(self.parts.drdx.get(i, j)));
        let dzdx = rz.lu().solve(&rx).ok_or_else(|| self.failure(0, 0))?;
        Ok(fx - fz * dzdx)
    }
}
