//! A compiled model with its parameters, inputs and unknowns: a `runtime::System`.

use super::CompiledModel;
use nalgebra::{DMatrix, DVector};
use shhs_runtime::linalg::{lu_in_place, lu_solve};
use shhs_runtime::{RhsError, System};

mod demand;
use demand::Trial;

/// One input column sampled over time (SI), interpolated linearly and held constant
/// beyond its ends.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// The sample times, increasing.
    pub times: Vec<f64>,
    /// The values at `times`.
    pub values: Vec<f64>,
}

impl Series {
    /// The value at `t`, starting the search at `*cursor` (kept between calls).
    pub fn at(&self, t: f64, cursor: &mut usize) -> f64 {
        let n = self.times.len();
        if n == 0 {
            return 0.0;
        }
        if t <= self.times[0] {
            return self.values[0];
        }
        if t >= self.times[n - 1] {
            return self.values[n - 1];
        }
        let mut i = (*cursor).min(n - 2);
        while i > 0 && self.times[i] > t {
            i -= 1;
        }
        while i + 1 < n - 1 && self.times[i + 1] <= t {
            i += 1;
        }
        *cursor = i;
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let w = (t - t0) / (t1 - t0);
        self.values[i] + w * (self.values[i + 1] - self.values[i])
    }

    /// The slope at `t` of the interpolant `at` gives: that of the sample interval that
    /// begins at or before `t` (at a sample, the interval after it), zero beyond the ends.
    pub fn slope_at(&self, t: f64, cursor: &mut usize) -> f64 {
        let n = self.times.len();
        if n < 2 || t < self.times[0] || t >= self.times[n - 1] {
            return 0.0;
        }
        if t == self.times[0] {
            // `at` returns the first value here without moving the cursor.
            *cursor = 0;
        } else {
            self.at(t, cursor);
        }
        let i = *cursor;
        (self.values[i + 1] - self.values[i]) / (self.times[i + 1] - self.times[i])
    }
}

const MAX_NEWTON: usize = 100;

/// How fast the slowest held storage settled at one solve (`Simulation::record_settling`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settling {
    /// When.
    pub t: f64,
    /// 1/|∂(dq/dt)/∂q| of the storage, s (infinite where its own rate does not move it).
    pub tau: f64,
    /// The storage (an element).
    pub element: u32,
}

/// A compiled model with one parameter set and its inputs: a `System` the integrators run.
pub struct Simulation<'m> {
    /// The model it runs.
    pub model: &'m CompiledModel,
    /// Parameters in `StateSpace::params` order, then their derived values: change them
    /// only through `set`/`set_params`, which keep the two in step.
    p: Vec<f64>,
    series: Vec<Series>,
    cursor: Vec<usize>,
    u: Vec<f64>,
    /// The run-time unknowns; the last solution is the next starting guess.
    pub z: Vec<f64>,
    breaks: Vec<f64>,
    rz: Vec<f64>,
    work: Vec<BlockWork>,
    /// ∂r/∂z factorised for the Jacobian.
    w: DMatrix<f64>,
    piv: Vec<usize>,
    fz: Vec<f64>,
    rx: Vec<f64>,
    rp: Vec<f64>,
    col: DVector<f64>,
    /// Factors on the tolerance per state (`System::tolerance_scale`); empty for none.
    tolerance: Vec<f64>,
    /// The energy audit's states, after `leave_out_audit` (`System::unread`).
    unread: Vec<bool>,
    /// The backward evaluation's last solve found no demand that follows: the effort
    /// the followed junction was left short of (`backward`).
    pub shortfall: Option<f64>,
    /// (block, unknown in it, value): `block_system` replaces that unknown's residual by
    /// z − value, so Newton solves the rest of the block with it held (`demand`).
    pin: Option<(usize, usize, f64)>,
    /// While `Some`, every solve appends (t, shortfall or 0), the last one at a time
    /// replacing those before it: the backward evaluation's record of where it fell
    /// short, at the times the integrator evaluated (`record_shortfalls`).
    shortfall_log: Option<Vec<(f64, f64)>>,
    /// The held storages' unknowns, as (block, place in it, element).
    held: Vec<(usize, usize, u32)>,
    /// While `Some`, every solve appends how fast the slowest held storage settles, the
    /// last one at a time replacing those before it (`record_settling`).
    settling_log: Option<Vec<Settling>>,
    /// The last Jacobian held the demand fixed (`total_jacobian`).
    demand_held: bool,
    /// The largest difference in the demand's residual over its range met so far.
    demand_scale: f64,
    /// `rhs_aside`'s copy of what `solve` leaves behind.
    aside: Vec<f64>,
}

impl<'m> Simulation<'m> {
    /// `series[i]` feeds `StateSpace::inputs[i]`.
    pub fn new(model: &'m CompiledModel, series: Vec<Series>) -> Result<Self, String> {
        let ss = &model.ss;
        if series.len() != ss.inputs.len() {
            return Err(format!(
                "the model reads {} input columns, {} were given",
                ss.inputs.len(),
                series.len()
            ));
        }
        let mut breaks: Vec<f64> = series
            .iter()
            .flat_map(|s| s.times.iter().copied())
            .collect();
        breaks.sort_by(f64::total_cmp);
        breaks.dedup();
        let (nx, nz) = (ss.states.len(), ss.unknowns.len());
        Ok(Simulation {
            model,
            p: model.params(&ss.params.iter().map(|p| p.value).collect::<Vec<_>>()),
            cursor: vec![0; series.len()],
            u: vec![0.0; series.len()],
            series,
            z: vec![0.0; nz],
            breaks,
            rz: vec![0.0; nz * nz],
            work: ss
                .blocks
                .iter()
                .map(|b| {
                    let typical = b
                        .unknowns
                        .iter()
                        .map(|&k| ss.unknowns[k as usize].typical());
                    BlockWork::new(typical.collect())
                })
                .collect(),
            w: DMatrix::zeros(nz, nz),
            piv: vec![0; nz],
            fz: vec![0.0; nx * nz],
            rx: vec![0.0; nz * nx],
            rp: vec![0.0; nz * model.fns.sensitivities.len()],
            col: DVector::zeros(nz),
            tolerance: Vec::new(),
            unread: Vec::new(),
            shortfall: None,
            pin: None,
            shortfall_log: None,
            held: (ss.blocks.iter().enumerate())
                .flat_map(|(bi, b)| {
                    (b.unknowns.iter().enumerate())
                        .filter_map(move |(a, &k)| ss.unknowns[k as usize].held.map(|e| (bi, a, e)))
                })
                .collect(),
            settling_log: None,
            demand_held: false,
            demand_scale: 0.0,
            aside: Vec::new(),
        })
    }

    /// Leave every energy but `watched` (state indices) out of the error control. Nothing
    /// depends on an energy, so the others' values are as accurate as before; only the
    /// steps their integrands' kinks (a fuel map's grid lines) would cost are saved.
    pub fn watch_energies(&mut self, watched: &[usize]) {
        self.tolerance = self
            .model
            .ss
            .states
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let energy = matches!(
                    s.kind,
                    crate::equations::StateKind::Energy { .. }
                        | crate::equations::StateKind::Audit { .. }
                );
                if energy && !watched.contains(&i) {
                    f64::INFINITY
                } else {
                    1.0
                }
            })
            .collect();
    }

    /// Leave the energy audit's states out of the error control: they are read by
    /// nothing, so the run with `--audit` takes the steps of the run without it.
    pub fn leave_out_audit(&mut self) {
        let audit = |s: &crate::equations::StateInfo| {
            matches!(s.kind, crate::equations::StateKind::Audit { .. })
        };
        self.unread = self.model.ss.states.iter().map(audit).collect();
        self.tolerance = (self.model.ss.states.iter())
            .enumerate()
            .map(|(i, s)| match s.kind {
                crate::equations::StateKind::Audit { .. } => f64::INFINITY,
                _ => self.tolerance.get(i).copied().unwrap_or(1.0),
            })
            .collect();
    }

    /// The tolerance factor of state `i` (1 unless `watch_energies` left it out).
    pub fn tolerance_of(&self, i: usize) -> f64 {
        self.tolerance.get(i).copied().unwrap_or(1.0)
    }

    /// Set a parameter by name; `false` if there is none.
    pub fn set(&mut self, name: &str, value: f64) -> bool {
        match self.model.ss.param_index(name) {
            Some(i) => {
                self.p[i] = value;
                self.model.refresh(&mut self.p);
                true
            }
            None => false,
        }
    }

    /// Set every parameter (`StateSpace::params` order).
    pub fn set_params(&mut self, params: &[f64]) {
        let np = self.model.lens().p;
        assert_eq!(params.len(), np, "parameters");
        self.p[..np].copy_from_slice(params);
        self.model.refresh(&mut self.p);
    }

    /// The parameters (`StateSpace::params` order).
    pub fn params(&self) -> &[f64] {
        &self.p[..self.model.lens().p]
    }

    /// The `p` argument of the compiled functions: parameters and derived values.
    pub fn p_arg(&self) -> &[f64] {
        &self.p
    }

    /// The initial state for the current parameters.
    pub fn initial(&self) -> Vec<f64> {
        let l = self.model.lens();
        let mut x0 = vec![0.0; l.x];
        let zeros = (vec![0.0; l.x], vec![0.0; l.z]);
        let u = self.inputs_at_start();
        self.model
            .fns
            .initial
            .call(0.0, &zeros.0, &self.p, &u, &zeros.1, &mut x0);
        x0
    }

    /// The inputs at t = 0: an initial state may read them (a state that follows a
    /// displacement source starts less its imposed part).
    fn inputs_at_start(&self) -> Vec<f64> {
        let inputs = &self.model.ss.inputs;
        (self.series.iter().enumerate())
            .map(|(k, s)| match inputs[k].slope {
                true => s.slope_at(0.0, &mut 0),
                false => s.at(0.0, &mut 0),
            })
            .collect()
    }

    fn inputs_at(&mut self, t: f64) {
        let inputs = &self.model.ss.inputs;
        for (k, s) in self.series.iter().enumerate() {
            self.u[k] = if inputs[k].slope {
                s.slope_at(t, &mut self.cursor[k])
            } else {
                s.at(t, &mut self.cursor[k])
            };
        }
    }

    /// The outputs at (t, x).
    pub fn outputs(&mut self, t: f64, x: &[f64], out: &mut [f64]) -> Result<(), RhsError> {
        self.inputs_at(t);
        self.solve(t, x)?;
        self.model
            .fns
            .outputs
            .call(t, x, &self.p, &self.u, &self.z, out);
        Ok(())
    }

    /// The outputs at (t, x), and into `args` the arguments of every map read
    /// (`CompiledModel::map_reads`, each read's `at` in turn), from one solve.
    pub fn outputs_and_map_args(
        &mut self,
        t: f64,
        x: &[f64],
        out: &mut [f64],
        args: &mut [f64],
    ) -> Result<(), RhsError> {
        self.outputs(t, x, out)?;
        if let Some(f) = self.model.fns.map_args {
            f.call(t, x, &self.p, &self.u, &self.z, args);
        }
        Ok(())
    }

    /// Solve the run-time unknowns block by block (damped Newton, as `interp` does),
    /// from the last solution and, if that fails, from the last one that converged (the
    /// last call may have been a rejected trial far from here, and left its failed
    /// iterate), then from zero. A block that fails everywhere is left at its last good
    /// solution, so that the integrator's retry with a shorter step starts from there.
    fn solve(&mut self, t: f64, x: &[f64]) -> Result<(), RhsError> {
        let model = self.model;
        self.shortfall = None;
        for (bi, block) in model.ss.blocks.iter().enumerate() {
            // The demand's block tries Newton briefly from its last solution: where that
            // fails the demand is bracketed, which also finds where it saturates.
            if let Some(d) = model.ss.demand.filter(|d| block.unknowns.contains(d)) {
                let (lo, hi) = self.demand_range().expect("a demand has a range");
                let solved = self.newton_with(bi, t, x, 20, 1e-3).is_ok();
                if solved && (lo..=hi).contains(&self.z[d as usize]) {
                    self.keep_good(bi);
                } else {
                    self.bracket_demand(bi, t, x)?;
                }
                continue;
            }
            let first = match self.newton(bi, t, x) {
                Ok(()) => {
                    self.keep_good(bi);
                    continue;
                }
                Err(e) => e,
            };
            let good = std::mem::take(&mut self.work[bi].good);
            let mut solved = false;
            for from_zero in [false, true] {
                for (a, &k) in block.unknowns.iter().enumerate() {
                    self.z[k as usize] = if from_zero { 0.0 } else { good[a] };
                }
                if from_zero && good.iter().all(|&v| v == 0.0) {
                    break;
                }
                if self.newton(bi, t, x).is_ok() {
                    solved = true;
                    break;
                }
            }
            if !solved {
                for (a, &k) in block.unknowns.iter().enumerate() {
                    self.z[k as usize] = good[a];
                }
            }
            self.work[bi].good = good;
            if !solved {
                return Err(first);
            }
            self.keep_good(bi);
        }
        if let Some(log) = &mut self.shortfall_log {
            let f = self.shortfall.unwrap_or(0.0);
            match log.last_mut() {
                Some(last) if last.0 == t => last.1 = f,
                _ => log.push((t, f)),
            }
        }
        if self.settling_log.is_some() {
            self.log_settling(t);
        }
        Ok(())
    }

    /// The slowest held storage at this solve, from its block's last ∂r/∂z: its own
    /// residual is its d/dt, so 1/|∂ṙ/∂q| is the time it takes to settle, the others
    /// held where they are.
    fn log_settling(&mut self, t: f64) {
        let mut slowest: Option<Settling> = None;
        for &(bi, a, element) in &self.held {
            let wk = &self.work[bi];
            let nb = wk.step.len();
            let rate = wk.buf[nb + a + nb * a].abs();
            let tau = if rate > 0.0 {
                1.0 / rate
            } else {
                f64::INFINITY
            };
            if slowest.is_none_or(|s| !(tau <= s.tau)) {
                slowest = Some(Settling { t, tau, element });
            }
        }
        let (Some(log), Some(s)) = (&mut self.settling_log, slowest) else {
            return;
        };
        match log.last_mut() {
            Some(last) if last.t == t => *last = s,
            _ => log.push(s),
        }
    }

    /// Start recording how fast the held storages settle (every solve's slowest), or stop
    /// and take the record. Holding a storage quasi-static is sound where it settles
    /// well within a step; `simulate` reports where it does not.
    pub fn record_settling(&mut self, on: bool) -> Vec<Settling> {
        let on = on && !self.held.is_empty();
        let log = std::mem::replace(&mut self.settling_log, on.then(Vec::new));
        log.unwrap_or_default()
    }

    /// Start recording where the backward evaluation falls short (every solve's time and
    /// shortfall), or stop and take the record.
    pub fn record_shortfalls(&mut self, on: bool) -> Vec<(f64, f64)> {
        let log = std::mem::replace(&mut self.shortfall_log, on.then(Vec::new));
        log.unwrap_or_default()
    }

    fn keep_good(&mut self, bi: usize) {
        let block = &self.model.ss.blocks[bi];
        for (a, &k) in block.unknowns.iter().enumerate() {
            self.work[bi].good[a] = self.z[k as usize];
        }
    }

    /// The negated residuals of block `bi` into its `step`; with `factor`, its Jacobian
    /// factorised in place. Only the block's own residuals (and partials) are computed.
    fn block_system(&mut self, bi: usize, t: f64, x: &[f64], factor: bool) -> bool {
        let f = &self.model.fns.blocks[bi];
        let wk = &mut self.work[bi];
        let nb = wk.step.len();
        if factor {
            f.system.call(t, x, &self.p, &self.u, &self.z, &mut wk.buf);
        } else {
            f.residuals
                .call(t, x, &self.p, &self.u, &self.z, &mut wk.buf[..nb]);
        }
        if let Some((_, a, v)) = self.pin.filter(|p| p.0 == bi) {
            let block = &self.model.ss.blocks[bi];
            wk.buf[a] = self.z[block.unknowns[a] as usize] - v;
            if factor {
                for b in 0..nb {
                    wk.buf[nb + a + nb * b] = if a == b { 1.0 } else { 0.0 };
                }
            }
        }
        for a in 0..nb {
            wk.step[a] = -wk.buf[a];
        }
        if factor {
            for b in 0..nb {
                for a in 0..nb {
                    wk.w[(a, b)] = wk.buf[nb + a + nb * b];
                }
            }
            return lu_in_place(&mut wk.w, &mut wk.piv);
        }
        true
    }

    fn newton(&mut self, bi: usize, t: f64, x: &[f64]) -> Result<(), RhsError> {
        self.newton_with(bi, t, x, MAX_NEWTON, 1e-10)
    }

    /// Damped Newton on block `bi`: at most `iterations`, a step halved down to `lambda_min`.
    fn newton_with(
        &mut self,
        bi: usize,
        t: f64,
        x: &[f64],
        iterations: usize,
        lambda_min: f64,
    ) -> Result<(), RhsError> {
        let model = self.model;
        let block = &model.ss.blocks[bi];
        let fail = |it: usize| {
            let name = &model.ss.unknowns[block.unknowns[0] as usize].name;
            let mut message =
                format!("the algebraic loop in `{name}` did not solve ({it} Newton iterations)");
            if block.jumps {
                message.push_str(&format!(
                    "; its law jumps in `{name}` (sign, step or a comparison of it), and may have no solution here, as a Coulomb friction that sticks: regularise the jump (`tanh(f / 1 mm/s)` for `sign(f)`, `smooth_step` for `step`), or give the element a state of its own (a mass or a compliance beside it) so that its law is not inverted"
                ));
            }
            RhsError { message }
        };
        for it in 0..iterations {
            if !self.block_system(bi, t, x, true) {
                return Err(fail(it));
            }
            let wk = &mut self.work[bi];
            lu_solve(&wk.w, &wk.piv, &mut wk.step);
            if !wk.step.iter().all(|v| v.is_finite()) {
                return Err(fail(it));
            }
            wk.d.copy_from(&wk.step);
            // Weights fixed for this iteration, so both norms of the test measure alike.
            for (a, &k) in block.unknowns.iter().enumerate() {
                wk.wts[a] = 1.0 / self.z[k as usize].abs().max(wk.typical[a]);
            }
            let norm = weighted(&wk.wts, &wk.d);
            // Converged when every correction is below 1e-10 of the unknown's size (or of
            // its typical size, near zero), where rounding leaves the iteration.
            let size = wk
                .wts
                .iter()
                .zip(wk.d.iter())
                .map(|(w, v)| (w * v).abs())
                .fold(0.0, f64::max);
            if block.linear || size <= 1e-10 {
                self.shift(bi, 1.0);
                return Ok(());
            }
            let mut lambda = 1.0;
            loop {
                self.shift(bi, lambda);
                self.block_system(bi, t, x, false);
                let wk = &mut self.work[bi];
                lu_solve(&wk.w, &wk.piv, &mut wk.step);
                let next = weighted(&wk.wts, &wk.step);
                if next.is_finite() && next <= (1.0 - lambda / 2.0) * norm {
                    // The check already holds the next (chord) correction: if it is below
                    // the tolerance, take it and stop, without a new ∂r/∂z.
                    let tiny = wk
                        .wts
                        .iter()
                        .zip(wk.step.iter())
                        .all(|(w, v)| (w * v).abs() <= 1e-10);
                    if lambda == 1.0 && tiny {
                        wk.d.copy_from(&wk.step);
                        self.shift(bi, 1.0);
                        return Ok(());
                    }
                    break;
                }
                self.shift(bi, -lambda);
                lambda /= 2.0;
                if lambda < lambda_min {
                    // No decrease left: at rounding level that is convergence.
                    if size <= 1e-7 {
                        self.shift(bi, 1.0);
                        return Ok(());
                    }
                    return Err(fail(it));
                }
            }
        }
        Err(fail(iterations))
    }

    /// The total ∂f/∂x at (t, x) with the unknowns already solved there:
    /// J = ∂f/∂x − ∂f/∂z (∂r/∂z)⁻¹ ∂r/∂x, leaving ∂r/∂z factorised in `w`.
    fn total_jacobian(&mut self, t: f64, x: &[f64], jac: &mut [f64]) -> Result<(), RhsError> {
        let f = &self.model.fns;
        f.dfdx.call(t, x, &self.p, &self.u, &self.z, jac);
        if self.z.is_empty() {
            return Ok(());
        }
        let (nx, nz) = (x.len(), self.z.len());
        f.dfdz
            .expect("∂f/∂z")
            .call(t, x, &self.p, &self.u, &self.z, &mut self.fz);
        f.drdx
            .expect("∂r/∂x")
            .call(t, x, &self.p, &self.u, &self.z, &mut self.rx);
        f.drdz
            .expect("∂r/∂z")
            .call(t, x, &self.p, &self.u, &self.z, &mut self.rz);
        let fill = |w: &mut DMatrix<f64>, rz: &[f64]| {
            for b in 0..nz {
                for a in 0..nz {
                    w[(a, b)] = rz[a + nz * b];
                }
            }
        };
        fill(&mut self.w, &self.rz);
        // The backward evaluation's demand where it moves nothing (saturated at the end
        // of its range, or at rest): held where it is, so the rest follows the states.
        let saturated = self.shortfall.is_some();
        if saturated || !lu_in_place(&mut self.w, &mut self.piv) {
            let Some(d) = self.model.ss.demand.map(|d| d as usize).filter(|_| nz > 0) else {
                return Err(RhsError {
                    message: "∂r/∂z is singular: an algebraic loop has no unique solution here"
                        .into(),
                });
            };
            self.demand_held = true;
            for b in 0..nz {
                self.rz[d + nz * b] = if b == d { 1.0 } else { 0.0 };
            }
            for j in 0..nx {
                self.rx[d + nz * j] = 0.0;
            }
            fill(&mut self.w, &self.rz);
            if !lu_in_place(&mut self.w, &mut self.piv) {
                return Err(RhsError {
                    message: "∂r/∂z is singular: an algebraic loop has no unique solution here"
                        .into(),
                });
            }
        } else {
            self.demand_held = false;
        }
        eliminate(
            &self.w,
            &self.piv,
            &self.fz,
            &mut self.col,
            &self.rx,
            jac,
            nx,
        );
        Ok(())
    }

    /// dx/dt, the total ∂f/∂x and the total ∂f/∂p of the compiled sensitivity parameters
    /// (nx×k, column-major: ∂f/∂p − ∂f/∂z (∂r/∂z)⁻¹ ∂r/∂p) at (t, x), solving the
    /// unknowns once for all three.
    pub fn sensitivity_terms(
        &mut self,
        t: f64,
        x: &[f64],
        dxdt: &mut [f64],
        jac: &mut [f64],
        fp: &mut [f64],
    ) -> Result<(), RhsError> {
        let f = &self.model.fns;
        let dfdp = f
            .dfdp
            .expect("the model was compiled with CompileOptions::sensitivities");
        self.inputs_at(t);
        if !self.z.is_empty() {
            self.solve(t, x)?;
        }
        f.rhs.call(t, x, &self.p, &self.u, &self.z, dxdt);
        self.total_jacobian(t, x, jac)?;
        dfdp.call(t, x, &self.p, &self.u, &self.z, fp);
        if self.z.is_empty() {
            return Ok(());
        }
        let drdp = self.model.fns.drdp.expect("∂r/∂p");
        drdp.call(t, x, &self.p, &self.u, &self.z, &mut self.rp);
        if let (true, Some(d)) = (self.demand_held, self.model.ss.demand) {
            let nz = self.z.len();
            for j in 0..self.rp.len() / nz.max(1) {
                self.rp[d as usize + nz * j] = 0.0;
            }
        }
        eliminate(
            &self.w,
            &self.piv,
            &self.fz,
            &mut self.col,
            &self.rp,
            fp,
            x.len(),
        );
        Ok(())
    }

    /// ∂x(0)/∂p of the compiled sensitivity parameters (nx×k, column-major).
    pub fn initial_sensitivities(&self) -> Vec<f64> {
        let l = self.model.lens();
        let Some(f) = self.model.fns.dx0dp else {
            return Vec::new();
        };
        let mut out = vec![0.0; f.outputs];
        let zeros = (vec![0.0; l.x], vec![0.0; l.z]);
        let u = self.inputs_at_start();
        f.call(0.0, &zeros.0, &self.p, &u, &zeros.1, &mut out);
        out
    }

    /// z += λ·d over block `bi`.
    fn shift(&mut self, bi: usize, lambda: f64) {
        let block = &self.model.ss.blocks[bi];
        let d = &self.work[bi].d;
        for (a, &k) in block.unknowns.iter().enumerate() {
            self.z[k as usize] += lambda * d[a];
        }
    }
}

/// The unknowns eliminated by the implicit function theorem: for each column j of `src`
/// (nz×k, ∂r/∂x or ∂r/∂p), out[:, j] −= ∂f/∂z · (∂r/∂z)⁻¹ · src[:, j], with `w` holding
/// ∂r/∂z factorised and `fz` ∂f/∂z (nx×nz).
fn eliminate(
    w: &DMatrix<f64>,
    piv: &[usize],
    fz: &[f64],
    col: &mut DVector<f64>,
    src: &[f64],
    out: &mut [f64],
    nx: usize,
) {
    let nz = col.len();
    for (j, s) in src.chunks_exact(nz.max(1)).enumerate() {
        col.as_mut_slice().copy_from_slice(s);
        lu_solve(w, piv, col);
        for i in 0..nx {
            let v: f64 = (0..nz).map(|a| fz[i + nx * a] * col[a]).sum();
            out[i + nx * j] -= v;
        }
    }
}

/// Preallocated Newton buffers for one block, so the right-hand side never allocates.
struct BlockWork {
    w: DMatrix<f64>,
    piv: Vec<usize>,
    step: DVector<f64>,
    d: DVector<f64>,
    wts: Vec<f64>,
    /// The block's unknowns as last solved (a start for Newton when the last call's
    /// failed).
    good: Vec<f64>,
    /// The block's residuals, then its ∂r/∂z, as its functions write them.
    buf: Vec<f64>,
    /// The demand's bracketing (`demand`): the last good solution as a trial, the
    /// bracket's two ends and a spare, and the block's unknowns at the range's ends as
    /// last tried (empty where they did not solve).
    good_trial: Trial,
    pair: [Trial; 2],
    spare: Trial,
    range_ends: [Vec<f64>; 2],
    /// Each unknown's typical size (`UnknownInfo::typical`), for the Newton weights.
    typical: Vec<f64>,
}

impl BlockWork {
    fn new(typical: Vec<f64>) -> BlockWork {
        let n = typical.len();
        BlockWork {
            typical,
            w: DMatrix::zeros(n, n),
            piv: vec![0; n],
            step: DVector::zeros(n),
            d: DVector::zeros(n),
            wts: vec![0.0; n],
            good: vec![0.0; n],
            buf: vec![0.0; n + n * n],
            good_trial: Trial::with_capacity(n),
            pair: [Trial::with_capacity(n), Trial::with_capacity(n)],
            spare: Trial::with_capacity(n),
            range_ends: [Vec::with_capacity(n), Vec::with_capacity(n)],
        }
    }
}

impl System for Simulation<'_> {
    fn len(&self) -> usize {
        self.model.ss.states.len()
    }

    fn rhs(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) -> Result<(), RhsError> {
        self.inputs_at(t);
        if !self.z.is_empty() {
            self.solve(t, x)?;
        }
        self.model
            .fns
            .rhs
            .call(t, x, &self.p, &self.u, &self.z, dxdt);
        Ok(())
    }

    fn rhs_aside(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) -> Result<(), RhsError> {
        // What `solve` leaves for the next call: the unknowns, each block's last good
        // solution, the shortfall and its record, the demand's scale.
        let mut kept = std::mem::take(&mut self.aside);
        kept.clear();
        kept.extend_from_slice(&self.z);
        for w in &self.work {
            kept.extend_from_slice(&w.good);
        }
        let (shortfall, log, scale) =
            (self.shortfall, self.shortfall_log.take(), self.demand_scale);
        let settling = self.settling_log.take();
        let r = self.rhs(t, x, dxdt);
        let (z, goods) = kept.split_at(self.z.len());
        self.z.copy_from_slice(z);
        let mut at = 0;
        for w in &mut self.work {
            let len = w.good.len();
            w.good.copy_from_slice(&goods[at..at + len]);
            at += len;
        }
        (self.shortfall, self.shortfall_log, self.demand_scale) = (shortfall, log, scale);
        self.settling_log = settling;
        self.aside = kept;
        r
    }

    fn jacobian(&mut self, t: f64, x: &[f64], jac: &mut [f64]) -> Result<(), RhsError> {
        self.inputs_at(t);
        if !self.z.is_empty() {
            self.solve(t, x)?;
        }
        self.total_jacobian(t, x, jac)
    }

    fn breakpoints(&self) -> &[f64] {
        &self.breaks
    }

    fn tolerance_scale(&self) -> Option<&[f64]> {
        (!self.tolerance.is_empty()).then_some(&self.tolerance[..])
    }

    fn unread(&self) -> &[bool] {
        &self.unread
    }

    fn quadratures(&self) -> usize {
        self.model.quadratures
    }

    fn conditions_len(&self) -> usize {
        self.model.fns.conditions.map_or(0, |f| f.outputs)
    }

    fn conditions(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
        let Some(f) = self.model.fns.conditions else {
            return Ok(());
        };
        self.inputs_at(t);
        if !self.z.is_empty() {
            self.solve(t, x)?;
        }
        f.call(t, x, &self.p, &self.u, &self.z, g);
        Ok(())
    }

    fn state_name(&self, i: usize) -> String {
        self.model.ss.states[i].name.clone()
    }
}

/// ‖w ∘ d‖₂.
fn weighted(w: &[f64], d: &DVector<f64>) -> f64 {
    w.iter()
        .zip(d.iter())
        .map(|(w, v)| (w * v).powi(2))
        .sum::<f64>()
        .sqrt()
}
