//! Forward sensitivities: the states and their derivatives with respect to k parameters,
//! integrated together as one `runtime::System`.
//!
//! For each parameter p_j the scaled sensitivity s_j = p_j·∂x/∂p_j obeys
//! ds_j/dt = J s_j + p_j·∂f/∂p_j, s_j(0) = p_j·∂x(0)/∂p_j, with J and ∂f/∂p the total
//! derivatives through the run-time unknowns. Scaling by the parameter's value gives s_j
//! the units and size of x, so one absolute/relative tolerance controls both (as CVODES
//! does with its `pbar`). The augmented Jacobian is block-lower-triangular with J on the
//! diagonal (`System::jacobian_blocks`); its coupling blocks Lⱼ = ∂(J sⱼ + pⱼ ∂f/∂pⱼ)/∂x
//! hold second derivatives, taken by forward differences over the states that the
//! right-hand side reads. Leaving them out (a W-method) is unstable on the stiff
//! hydraulic modes: the steps fall to their time constants.

use super::Simulation;
use shhs_runtime::{RhsError, System};

/// A simulation with its scaled forward sensitivities p_j·∂x/∂p_j integrated beside its states (the module explains).
pub struct Sensitivity<'s, 'm> {
    /// The simulation whose states it follows.
    pub sim: &'s mut Simulation<'m>,
    n: usize,
    /// The parameters' values at which s_j is scaled.
    scale: Vec<f64>,
    jac: Vec<f64>,
    fp: Vec<f64>,
    /// At a perturbed point, for the coupling blocks.
    jac1: Vec<f64>,
    fp1: Vec<f64>,
    dx: Vec<f64>,
    xp: Vec<f64>,
    /// States the right-hand side reads (not energies and audits, which nothing reads).
    read: Vec<usize>,
    /// A state's name per index, for messages: the states, then ∂x/∂p per parameter.
    names: Vec<String>,
    /// Factors on the tolerance (`System::tolerance_scale`).
    tolerance: Vec<f64>,
}

impl<'s, 'm> Sensitivity<'s, 'm> {
    /// Sensitivities to the parameters the model was compiled for
    /// (`CompileOptions::sensitivities`), at the simulation's current parameters.
    /// The sensitivities of energies other than `watched` (state indices) are left out
    /// of the error control: nothing depends on an energy, and an unread one's
    /// sensitivity (of a `max(…, 0)` that flips at standstill, say) only costs steps.
    pub fn new(sim: &'s mut Simulation<'m>, watched: &[usize]) -> Self {
        let model = sim.model;
        let n = model.ss.states.len();
        let cols = &model.fns.sensitivities;
        let scale: Vec<f64> = cols
            .iter()
            .map(|&j| {
                let v = sim.params()[j];
                if v != 0.0 {
                    v
                } else {
                    1.0
                }
            })
            .collect();
        let mut names: Vec<String> = model.ss.states.iter().map(|s| s.name.clone()).collect();
        for &j in cols {
            let p = &model.ss.params[j].name;
            names.extend(model.ss.states.iter().map(|s| format!("∂{}/∂{p}", s.name)));
        }
        let mut tolerance = vec![1.0; n * (1 + cols.len())];
        for (i, t) in tolerance.iter_mut().take(n).enumerate() {
            *t = sim.tolerance_of(i);
        }
        for (i, st) in model.ss.states.iter().enumerate() {
            let energy = matches!(
                st.kind,
                crate::equations::StateKind::Energy { .. }
                    | crate::equations::StateKind::Audit { .. }
            );
            if energy && !watched.contains(&i) {
                for j in 0..cols.len() {
                    tolerance[n * (1 + j) + i] = f64::INFINITY;
                }
            }
        }
        let read = (0..n)
            .filter(|&i| {
                !matches!(
                    model.ss.states[i].kind,
                    crate::equations::StateKind::Energy { .. }
                        | crate::equations::StateKind::Audit { .. }
                )
            })
            .collect();
        Sensitivity {
            jac1: vec![0.0; n * n],
            fp1: vec![0.0; n * cols.len()],
            dx: vec![0.0; n],
            xp: vec![0.0; n],
            read,
            tolerance,
            n,
            jac: vec![0.0; n * n],
            fp: vec![0.0; n * cols.len()],
            scale,
            names,
            sim,
        }
    }

    /// Control the sensitivities' errors at `factor` times the states' tolerance (1, as
    /// built: as tightly as the states; ∞: not at all, the states' steps alone).
    pub fn loosen(&mut self, factor: f64) {
        let n = self.n;
        for t in &mut self.tolerance[n..] {
            *t *= factor;
        }
    }

    /// The number of parameters.
    pub fn k(&self) -> usize {
        self.scale.len()
    }

    /// The initial augmented state: x(0), then s_j(0) per parameter.
    pub fn initial(&self) -> Vec<f64> {
        let mut x = self.sim.initial();
        let d = self.sim.initial_sensitivities();
        for (j, &c) in self.scale.iter().enumerate() {
            x.extend(d[self.n * j..self.n * (j + 1)].iter().map(|v| c * v));
        }
        x
    }

    /// The factors cⱼ of the scaled sensitivities sⱼ = cⱼ·∂x/∂pⱼ.
    pub fn scales(&self) -> &[f64] {
        &self.scale
    }

    /// ∂x_i/∂p_j from an augmented state.
    pub fn dxdp(&self, x: &[f64], i: usize, j: usize) -> f64 {
        x[self.n * (1 + j) + i] / self.scale[j]
    }
}

impl System for Sensitivity<'_, '_> {
    fn len(&self) -> usize {
        self.n * (1 + self.k())
    }

    fn rhs(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) -> Result<(), RhsError> {
        let n = self.n;
        let (dx, ds) = dxdt.split_at_mut(n);
        self.sim
            .sensitivity_terms(t, &x[..n], dx, &mut self.jac, &mut self.fp)?;
        for (j, out) in ds.chunks_exact_mut(n).enumerate() {
            let s = &x[n * (1 + j)..n * (2 + j)];
            let c = self.scale[j];
            for (i, o) in out.iter_mut().enumerate() {
                *o = c * self.fp[i + n * j];
            }
            for (col, &sv) in s.iter().enumerate() {
                if sv != 0.0 {
                    let jc = &self.jac[n * col..n * (col + 1)];
                    for (o, a) in out.iter_mut().zip(jc) {
                        *o += a * sv;
                    }
                }
            }
        }
        Ok(())
    }

    fn jacobian(&mut self, t: f64, x: &[f64], jac: &mut [f64]) -> Result<(), RhsError> {
        let (n, k) = (self.n, self.k());
        let (j0, coupling) = jac.split_at_mut(n * n);
        self.sim
            .sensitivity_terms(t, &x[..n], &mut self.dx, j0, &mut self.fp)?;
        coupling.iter_mut().for_each(|v| *v = 0.0);
        self.xp.copy_from_slice(&x[..n]);
        for &c in &self.read {
            let h = f64::EPSILON.sqrt() * x[c].abs().max(1e-8);
            self.xp[c] = x[c] + h;
            let r = self.sim.sensitivity_terms(
                t,
                &self.xp,
                &mut self.dx,
                &mut self.jac1,
                &mut self.fp1,
            );
            self.xp[c] = x[c];
            r?;
            // Column c of Lⱼ: ∂(J sⱼ + cⱼ fpⱼ)/∂x_c.
            for j in 0..k {
                let s = &x[n * (1 + j)..n * (2 + j)];
                let l = &mut coupling[n * n * j + n * c..n * n * j + n * (c + 1)];
                for (i, li) in l.iter_mut().enumerate() {
                    let mut d = self.scale[j] * (self.fp1[i + n * j] - self.fp[i + n * j]);
                    for (q, &sq) in s.iter().enumerate() {
                        d += (self.jac1[i + n * q] - j0[i + n * q]) * sq;
                    }
                    *li = d / h;
                }
            }
        }
        Ok(())
    }

    fn jacobian_blocks(&self) -> usize {
        1 + self.k()
    }

    fn breakpoints(&self) -> &[f64] {
        self.sim.breakpoints()
    }

    fn tolerance_scale(&self) -> Option<&[f64]> {
        Some(&self.tolerance)
    }

    fn conditions_len(&self) -> usize {
        self.sim.conditions_len()
    }

    fn conditions(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
        self.sim.conditions(t, &x[..self.n], g)
    }

    fn state_name(&self, i: usize) -> String {
        self.names
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("x{i}"))
    }
}
