//! The reference interpreter of a [`StateSpace`]: evaluates the DAG node by node, and
//! solves the run-time unknowns by Newton's method with the symbolic Jacobian. It is
//! the yardstick the generated code is tested against, so it favours plainness.

use crate::dag::{eval_bin, eval_un, Id, Node};
use crate::equations::{Partials, StateSpace};

/// Why the unknowns could not be solved.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveFailure {
    /// The unknown with the largest remaining step.
    pub unknown: String,
    pub iterations: usize,
}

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
    pub fn new(ss: &StateSpace) -> Interp {
        let mut ss = ss.clone();
        let parts = ss.partials();
        let mut roots: Vec<Id> = ss.dxdt.clone();
        roots.extend(ss.outputs.iter().map(|o| o.value));
        roots.extend(ss.unknowns.iter().map(|u| u.residual));
        roots.extend(ss.states.iter().map(|s| s.initial));
        roots.extend(parts.drdz.iter().flatten());
        roots.extend(parts.dfdx.iter().flatten());
        roots.extend(parts.dfdz.iter().flatten());
        roots.extend(parts.drdx.iter().flatten());
        roots.extend(parts.dfdp.iter().flatten());
        roots.extend(parts.drdp.iter().flatten());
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
                Node::Const(b) => f64::from_bits(b),
                Node::Time => t,
                Node::Param(i) => p[i as usize],
                Node::State(i) => x[i as usize],
                Node::Input(i) => u[i as usize],
                Node::Unknown(i) => self.z[i as usize],
                Node::Un(op, a) => eval_un(op, self.vals[a as usize]),
                Node::Bin(op, a, b) => eval_bin(op, self.vals[a as usize], self.vals[b as usize]),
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

    /// Solve the unknowns block by block (Newton with the symbolic Jacobian).
    pub fn solve(&mut self, t: f64, x: &[f64], p: &[f64], u: &[f64]) -> Result<(), SolveFailure> {
        let blocks = self.ss.blocks.clone();
        for block in &blocks {
            let n = block.unknowns.len();
            let mut it = 0;
            loop {
                self.sweep(t, x, p, u);
                let r: Vec<f64> = block
                    .unknowns
                    .iter()
                    .map(|&k| self.vals[self.ss.unknowns[k as usize].residual as usize])
                    .collect();
                let j = nalgebra::DMatrix::from_fn(n, n, |a, b| {
                    let (ka, kb) = (block.unknowns[a] as usize, block.unknowns[b] as usize);
                    self.vals[self.parts.drdz[ka][kb] as usize]
                });
                let step = j
                    .lu()
                    .solve(&nalgebra::DVector::from_vec(r.iter().map(|v| -v).collect()));
                let Some(step) = step.filter(|s| s.iter().all(|v| v.is_finite())) else {
                    return Err(self.failure(block.unknowns[0], it));
                };
                let mut worst = (0.0f64, block.unknowns[0]);
                for (a, &k) in block.unknowns.iter().enumerate() {
                    let z = &mut self.z[k as usize];
                    *z += step[a];
                    let rel = step[a].abs() / (z.abs() + 1e-300);
                    if rel > worst.0 {
                        worst = (rel, k);
                    }
                }
                it += 1;
                if block.linear || worst.0 <= 1e-12 {
                    break;
                }
                if it >= MAX_NEWTON {
                    return Err(self.failure(worst.1, it));
                }
            }
        }
        Ok(())
    }

    fn failure(&self, k: u32, iterations: usize) -> SolveFailure {
        SolveFailure {
            unknown: self.ss.unknowns[k as usize].name.clone(),
            iterations,
        }
    }

    /// dx/dt at (t, x) with parameters `p` and inputs `u`.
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

    /// The initial state for parameters `p`.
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
    ) -> Result<nalgebra::DMatrix<f64>, SolveFailure> {
        self.solve(t, x, p, u)?;
        self.sweep(t, x, p, u);
        let v = |id: Id| self.vals[id as usize];
        let nx = x.len();
        let nz = self.z.len();
        let fx = nalgebra::DMatrix::from_fn(nx, nx, |i, j| v(self.parts.dfdx[i][j]));
        if nz == 0 {
            return Ok(fx);
        }
        let fz = nalgebra::DMatrix::from_fn(nx, nz, |i, j| v(self.parts.dfdz[i][j]));
        let rz = nalgebra::DMatrix::from_fn(nz, nz, |i, j| v(self.parts.drdz[i][j]));
        let rx = nalgebra::DMatrix::from_fn(nz, nx, |i, j| v(self.parts.drdx[i][j]));
        let dzdx = rz.lu().solve(&rx).ok_or_else(|| self.failure(0, 0))?;
        Ok(fx - fz * dzdx)
    }
}
