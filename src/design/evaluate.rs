//! One design → its numbers: simulate the cycle (with forward sensitivities when a
//! gradient is asked for), then the objective, the trace miss and every constraint.

use super::problem::{Agg, Objective, Problem};
use crate::simulate::Shortfall;
use shhs_compiler::codegen::{CompiledModel, Sensitivity, Series, Settling, Simulation};
use shhs_runtime::{integrate, Stats, System};

/// The factor on the tolerance of the forward sensitivities in a gradient run. Held to
/// the states' own tolerance they decide the steps: over the hybrid's UDDS at rtol 1e-6,
/// 89,500 steps against a plain run's 24,900; out of error control altogether they drift
/// by up to 3 %. With check valves that pass nothing below cracking, 100× left dη/dV_a
/// over the first 200 s 0.7 % from a run at rtol 1e-10, 30× 0.6 % or 0.07 % as the steps
/// fell; 20× keeps every component within 7e-4 in 7,487 steps against a plain run's
/// 3,935 (10×: 1e-4, in 8,751; the test asks for 1e-3 in under twice a plain run).
pub const SENSITIVITY_TOLERANCE: f64 = 20.0;

/// The central differences' step in the backward evaluation, as a fraction of each
/// variable's range: well above its demand's Newton tolerance (1e-10 of each unknown),
/// small against the curvature of η over Table 4's box.
pub const DIFFERENCE_STEP: f64 = 1e-3;

/// What one design scored. `objective` is minimised (η enters as −η).
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// The design variables' values (SI).
    pub design: Vec<f64>,
    pub objective: f64,
    pub eta: f64,
    pub e_in: f64,
    pub e_out: f64,
    /// RMS speed error over the cycle (NaN without a trace-miss constraint); in the
    /// backward evaluation, the RMS speed lost while short (`Shortfall::lost_rms`).
    pub miss_rms: f64,
    /// The backward evaluation's time short of the cycle (s); `None` forward.
    pub short_seconds: Option<f64>,
    /// Each limit's value over the run (`Problem::limits` order).
    pub limit_values: Vec<f64>,
    /// P0 / min(p_acc), with the precharge rule.
    pub precharge_ratio: Option<f64>,
    /// Each constraint that does not hold, in words.
    pub violations: Vec<String>,
    /// The simulation failed: why, when and where.
    pub failure: Option<String>,
    /// The model refuses these values (a `require`, a negative mass): never run.
    pub refused: Option<String>,
    /// d objective / d design variable (SI), with `gradient`.
    pub gradient: Option<Vec<f64>>,
    /// d miss_rms / d design variable (SI), with `gradient` and a trace-miss constraint.
    pub miss_gradient: Option<Vec<f64>>,
    /// d (limit value) / d design variable per limit, with `gradient`: the output's
    /// sensitivity at the time of its extreme (Danskin: the derivative of a maximum is
    /// that of its active point).
    pub limit_gradients: Vec<Vec<f64>>,
    pub stats: Stats,
    /// (t, E_in, E_out) at every step, with `keep_energies`.
    pub energies: Vec<(f64, f64, f64)>,
}

impl Evaluation {
    pub fn feasible(&self) -> bool {
        self.unusable().is_none() && self.violations.is_empty()
    }

    /// Why the design has no result at all: refused by the model, or failed to run.
    pub fn unusable(&self) -> Option<&str> {
        self.refused.as_deref().or(self.failure.as_deref())
    }
}

pub struct Evaluator<'a> {
    pub problem: &'a Problem,
    /// Compiled with `CompileOptions::sensitivities = problem.sensitivity_params()`
    /// when gradients are wanted.
    pub model: &'a CompiledModel,
    pub series: &'a [Series],
}

impl Evaluator<'_> {
    /// The model's parameters with `design` applied (and the accumulator's mass).
    pub fn params(&self, design: &[f64]) -> Vec<f64> {
        let mut p: Vec<f64> = self.model.ss.params.iter().map(|q| q.value).collect();
        for (v, &x) in self.problem.vars.iter().zip(design) {
            p[v.param] = x;
        }
        if let Some(m) = &self.problem.mass {
            p[m.mass] = m.base + m.per_volume * p[m.volume];
        }
        p
    }

    pub fn evaluate(&self, design: &[f64], gradient: bool, keep_energies: bool) -> Evaluation {
        if gradient && self.model.ss.demand.is_some() {
            return self.evaluate_differenced(design, keep_energies);
        }
        let pr = self.problem;
        let ss = &self.model.ss;
        let n = ss.states.len();
        let mut e = Evaluation {
            design: design.to_vec(),
            objective: f64::NAN,
            eta: f64::NAN,
            e_in: f64::NAN,
            e_out: f64::NAN,
            miss_rms: f64::NAN,
            short_seconds: None,
            limit_values: vec![f64::NAN; pr.limits.len()],
            precharge_ratio: None,
            violations: Vec::new(),
            failure: None,
            refused: None,
            gradient: None,
            miss_gradient: None,
            limit_gradients: Vec::new(),
            stats: Stats::default(),
            energies: Vec::new(),
        };
        let params = self.params(design);
        if let Some(why) = ss.refusal(&params) {
            e.refused = Some(why);
            return e;
        }
        let mut sim = match Simulation::new(self.model, self.series.to_vec()) {
            Ok(s) => s,
            Err(why) => {
                e.failure = Some(why);
                return e;
            }
        };
        sim.set_params(&params);
        let mut rows: Vec<(f64, Vec<f64>)> = Vec::new();
        // With sensitivities, the rows keep them, for the limits' gradients.
        let mut observe = |t: f64, x: &[f64]| rows.push((t, x.to_vec()));
        let mut scales = Vec::new();
        // The energies the problem reads are error-controlled; the others (fuel, the
        // audit's) are left to follow, so that they neither cost steps nor move them.
        let watched = &pr.watched;
        sim.watch_energies(watched);
        let backward = ss.demand.is_some();
        let mut shortfalls = Vec::new();
        let mut settling = Vec::new();
        let (result, final_x, dxdp) = if gradient {
            let cols = pr.sensitivity_params();
            assert_eq!(
                self.model.fns.sensitivities, cols,
                "compile the model with the problem's sensitivity parameters"
            );
            let mut sens = Sensitivity::new(&mut sim, watched);
            sens.loosen(SENSITIVITY_TOLERANCE);
            let mut xa = sens.initial();
            scales = sens.scales().to_vec();
            let r = integrate(&mut sens, 0.0, pr.t_end, &mut xa, &pr.options, &mut observe);
            // A failed sensitivity is named by its parameter (the describer knows states).
            if let Err(f) = &r {
                if let Some(i) = f.state.filter(|&i| i >= n) {
                    e.failure = Some(format!(
                        "{f}; in the forward sensitivity {}",
                        sens.state_name(i)
                    ));
                }
            }
            // dxdp[j][i] = ∂x_i/∂p_cols[j] at the end.
            let d: Vec<Vec<f64>> = (0..cols.len())
                .map(|j| (0..n).map(|i| sens.dxdp(&xa, i, j)).collect())
                .collect();
            (r, xa[..n].to_vec(), Some(d))
        } else {
            let mut x = sim.initial();
            sim.record_shortfalls(backward);
            sim.record_settling(backward);
            let r = integrate(&mut sim, 0.0, pr.t_end, &mut x, &pr.options, &mut observe);
            shortfalls = sim.record_shortfalls(false);
            settling = sim.record_settling(false);
            (r, x, None)
        };
        match result {
            Ok(s) => e.stats = s,
            Err(f) => {
                e.stats = f.stats;
                if e.failure.is_none() {
                    e.failure = Some(crate::simulate::describe_failure(ss, &f));
                }
            }
        }
        let x = &final_x;
        e.e_in = x[pr.e_in];
        e.e_out = x[pr.e_out];
        e.eta = e.e_out / e.e_in;
        let acc_mass = pr
            .mass
            .as_ref()
            .map_or(0.0, |m| m.per_volume * self.params(design)[m.volume]);
        e.objective = match pr.objective {
            Objective::Eta => -e.eta,
            Objective::Ein => e.e_in / 1e6,
            Objective::EtaMass { per_kg } => -(e.eta - per_kg * acc_mass),
        };
        if let Some(m) = &pr.miss {
            e.miss_rms = (x[m.state].max(0.0) / pr.t_end).sqrt();
        }
        if let Some(d) = dxdp {
            let (g, gm) = self.gradients(x, &d, e.miss_rms);
            e.gradient = Some(g);
            e.miss_gradient = gm;
        }
        if keep_energies {
            e.energies = rows
                .iter()
                .map(|(t, x)| (*t, x[pr.e_in], x[pr.e_out]))
                .collect();
        }
        let (extremes, flow) = self.constraints(&mut sim, &rows, &mut e);
        if backward {
            self.backward_verdict(design, &rows, &flow, (&shortfalls, &settling), &mut e);
        }
        if gradient {
            e.limit_gradients = extremes
                .iter()
                .map(|&(l, r)| self.limit_gradient(&mut sim, design, &rows[r], &scales, l))
                .collect();
        }
        e
    }

    /// The backward evaluation with its gradients by central differences: it has no
    /// forward sensitivities (its midpoint steps take no block structure), and a run
    /// costs a fiftieth of a forward one. The 2n runs beside go on all cores.
    fn evaluate_differenced(&self, design: &[f64], keep_energies: bool) -> Evaluation {
        use rayon::prelude::*;
        let pr = self.problem;
        let e = self.evaluate(design, false, keep_energies);
        let n = pr.vars.len();
        let h: Vec<f64> = (pr.vars.iter())
            .map(|v| DIFFERENCE_STEP * (v.hi - v.lo))
            .collect();
        let sides: Vec<Evaluation> = (0..2 * n)
            .into_par_iter()
            .map(|j| {
                let mut d = design.to_vec();
                d[j / 2] += if j % 2 == 0 { h[j / 2] } else { -h[j / 2] };
                self.evaluate(&d, false, false)
            })
            .collect();
        // Central where both sides ran; one-sided where one failed or was refused (at
        // the edge of what a `require` allows); no slope where neither did.
        let slope = |f: &dyn Fn(&Evaluation) -> f64| -> Vec<f64> {
            let c = f(&e);
            (0..n)
                .map(|k| {
                    let (up, down) = (f(&sides[2 * k]), f(&sides[2 * k + 1]));
                    let g = match (up.is_finite(), down.is_finite()) {
                        (true, true) => (up - down) / (2.0 * h[k]),
                        (true, false) => (up - c) / h[k],
                        (false, true) => (c - down) / h[k],
                        (false, false) => 0.0,
                    };
                    if g.is_finite() {
                        g
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let gradient = Some(slope(&|x| x.objective));
        let miss_gradient = pr.miss.as_ref().map(|_| slope(&|x| x.miss_rms));
        let limit_gradients = (0..pr.limits.len())
            .map(|l| slope(&|x| x.limit_values[l]))
            .collect();
        Evaluation {
            gradient,
            miss_gradient,
            limit_gradients,
            ..e
        }
    }

    /// d h_out/d var at one recorded point: a central difference of the output along
    /// the state's sensitivity and the parameter's direction together.
    fn limit_gradient(
        &self,
        sim: &mut Simulation,
        design: &[f64],
        row: &(f64, Vec<f64>),
        scales: &[f64],
        limit: usize,
    ) -> Vec<f64> {
        let pr = self.problem;
        let n = self.model.ss.states.len();
        let out_k = pr.limits[limit].output;
        let (t, xa) = row;
        let base = self.params(design);
        let mut out = vec![0.0; self.model.ss.outputs.len()];
        let mut g = Vec::with_capacity(pr.vars.len());
        for (k, v) in pr.vars.iter().enumerate() {
            let eps = 1e-6 * design[k].abs().max(1e-300);
            let mut value = [0.0; 2];
            for (side, sign) in [(0, 1.0), (1, -1.0)] {
                let mut d = design.to_vec();
                d[k] += sign * eps;
                let p = self.params(&d);
                // x + ε·dx/dv: the variable's own column, plus the mass's for the variable
                // the added mass grows with.
                let x: Vec<f64> = (0..n)
                    .map(|i| {
                        let mut dx = xa[n * (1 + k) + i] / scales[k];
                        if let Some(m) = pr.mass.as_ref().filter(|m| m.volume == v.param) {
                            let c = pr.vars.len();
                            dx += m.per_volume * xa[n * (1 + c) + i] / scales[c];
                        }
                        xa[i] + sign * eps * dx
                    })
                    .collect();
                sim.set_params(&p);
                value[side] = match sim.outputs(*t, &x, &mut out) {
                    Ok(()) => out[out_k],
                    Err(_) => f64::NAN,
                };
            }
            g.push((value[0] - value[1]) / (2.0 * eps));
        }
        sim.set_params(&base);
        g
    }

    /// d objective/d var and d miss_rms/d var from the final sensitivities `d`
    /// (per compiled parameter, then per state).
    fn gradients(&self, x: &[f64], d: &[Vec<f64>], miss_rms: f64) -> (Vec<f64>, Option<Vec<f64>>) {
        let pr = self.problem;
        let (ei, eo) = (x[pr.e_in], x[pr.e_out]);
        let mass_col = pr.mass.as_ref().map(|_| pr.vars.len());
        // The total derivative of state i by variable k: its own column, plus the mass's
        // for the variable the added mass grows with (mass = base + per_volume·variable).
        let total = |i: usize, k: usize| {
            let mut g = d[k][i];
            if let (Some(m), Some(c)) = (&pr.mass, mass_col) {
                if pr.vars[k].param == m.volume {
                    g += m.per_volume * d[c][i];
                }
            }
            g
        };
        let mut g = Vec::with_capacity(pr.vars.len());
        let mut gm = Vec::with_capacity(pr.vars.len());
        for (k, v) in pr.vars.iter().enumerate() {
            let (dei, deo) = (total(pr.e_in, k), total(pr.e_out, k));
            let deta = (deo * ei - eo * dei) / (ei * ei);
            g.push(match pr.objective {
                Objective::Eta => -deta,
                Objective::Ein => dei / 1e6,
                Objective::EtaMass { per_kg } => {
                    let dm = pr
                        .mass
                        .as_ref()
                        .filter(|m| m.volume == v.param)
                        .map_or(0.0, |m| m.per_volume);
                    -(deta - per_kg * dm)
                }
            });
            if let Some(m) = &pr.miss {
                gm.push(if miss_rms > 0.0 {
                    0.5 / miss_rms * total(m.state, k) / pr.t_end
                } else {
                    0.0
                });
            }
        }
        (g, pr.miss.as_ref().map(|_| gm))
    }

    /// The backward evaluation's trace verdict: the time short of the cycle and the RMS
    /// speed lost while short, which stands for the trace miss (in the forward verdict,
    /// the RMS speed error); without the study's `mass`, any time short fails it.
    fn backward_verdict(
        &self,
        design: &[f64],
        rows: &[(f64, Vec<f64>)],
        flow: &[f64],
        (shortfalls, settling): (&[(f64, f64)], &[Settling]),
        e: &mut Evaluation,
    ) {
        let ss = &self.model.ss;
        let times: Vec<f64> = rows.iter().map(|(t, _)| *t).collect();
        // A held storage too slow to settle: the evaluation does not hold for the design.
        for h in crate::held::slow_holds(ss, &times, settling) {
            e.violations
                .push(format!("{h}: the backward evaluation does not hold"));
        }
        let flow = (flow.len() == times.len()).then_some(flow);
        let mass = Shortfall::mass(ss, &self.params(design));
        let s = Shortfall::of(ss, &times, flow, shortfalls, mass);
        e.short_seconds = Some(s.seconds);
        let Some(m) = &self.problem.miss else {
            return;
        };
        e.miss_rms = s
            .lost_rms
            .unwrap_or(if s.seconds > 0.0 { f64::INFINITY } else { 0.0 });
        if !(e.miss_rms <= m.bound) {
            e.violations.push(match s.lost_rms {
                Some(lost) => format!(
                    "{MISSED}: short of it for {} s, speed lost while short RMS {lost:.3} m/s > {:.3} m/s (backward estimate)",
                    s.seconds, m.bound
                ),
                None => format!(
                    "{MISSED}: short of it for {} s (backward; the study names no `mass` to reckon the speed lost with)",
                    s.seconds
                ),
            });
        }
    }

    /// Every constraint over the recorded trajectory; for each limit, the row of its
    /// extreme: (limit, row); and the imposed flow at every row (backward).
    fn constraints(
        &self,
        sim: &mut Simulation,
        rows: &[(f64, Vec<f64>)],
        e: &mut Evaluation,
    ) -> (Vec<(usize, usize)>, Vec<f64>) {
        let pr = self.problem;
        let ss = &self.model.ss;
        let n = ss.states.len();
        let mut out = vec![0.0; ss.outputs.len()];
        let mut lo = vec![(f64::INFINITY, 0); out.len()];
        let mut hi = vec![(f64::NEG_INFINITY, 0); out.len()];
        let mut last = vec![f64::NAN; out.len()];
        let flow_k = Shortfall::flow_output(ss);
        let mut flow = Vec::new();
        let mut reach = crate::off_grid::Reach::new(self.model);
        let mut args = vec![0.0; reach.args()];
        for (r, (t, x)) in rows.iter().enumerate() {
            match sim.outputs_and_map_args(*t, &x[..n], &mut out, &mut args) {
                Ok(()) => reach.observe(*t, &args),
                Err(_) => out.iter_mut().for_each(|v| *v = f64::NAN),
            }
            flow.extend(flow_k.map(|k| out[k]));
            for k in 0..out.len() {
                // NaN poisons the extremes, so a bad value cannot pass a limit.
                if out[k].is_nan() {
                    lo[k].0 = f64::NAN;
                    hi[k].0 = f64::NAN;
                }
                if out[k] < lo[k].0 {
                    lo[k] = (out[k], r);
                }
                if out[k] > hi[k].0 {
                    hi[k] = (out[k], r);
                }
                last[k] = out[k];
            }
        }
        // A component taken beyond its map's data (an engine asked for more torque than
        // it has): what the design's figures read there is the edge's.
        for g in reach.off_grid() {
            e.violations
                .push(format!("{g}: the design takes it beyond its data"));
        }
        let mut extremes = Vec::new();
        for (li, (l, value)) in pr.limits.iter().zip(e.limit_values.iter_mut()).enumerate() {
            let (v, r) = match l.agg {
                Agg::Max => hi[l.output],
                Agg::Min => lo[l.output],
                Agg::Final => (last[l.output], rows.len().saturating_sub(1)),
            };
            *value = v;
            if !rows.is_empty() {
                extremes.push((li, r));
            }
            if !l.holds(*value) {
                let unit = ss.outputs[l.output].dim;
                e.violations
                    .push(format!("{} does not hold: {value:.4e} {unit}", l.text));
            }
        }
        // Backward, the trace verdict is the shortfall's (`shortfall_verdict`).
        if let Some(m) = pr.miss.as_ref().filter(|_| ss.demand.is_none()) {
            if !(e.miss_rms <= m.bound) {
                e.violations.push(format!(
                    "{MISSED}: RMS speed error {:.3} m/s > {:.3} m/s",
                    e.miss_rms, m.bound
                ));
            }
        }
        if let Some(c) = &pr.precharge {
            let ratio = sim.params()[c.p0] / lo[c.pressure].0;
            e.precharge_ratio = Some(ratio);
            if !(ratio <= c.ratio) {
                e.violations.push(format!(
                    "precharge rule: P0 = {ratio:.3} × the lowest working pressure > {}",
                    c.ratio
                ));
            }
        }
        if !e.eta.is_finite() {
            e.violations
                .push("η_EE is not finite (no input energy?)".to_string());
        }
        (extremes, flow)
    }
}

/// How the trace-miss violation begins.
const MISSED: &str = "the cycle is not followed";
