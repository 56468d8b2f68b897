//! What a design study asks: the design variables (model parameters with bounds and grid
//! steps), the objective, and the constraints, checked against the model's names.

use crate::value::parse_value;
use shhs_compiler::dag::Node;
use shhs_compiler::equations::{StateKind, StateSpace};
use shhs_compiler::units::Dim;
use shhs_runtime::Options;
use std::fmt;

/// A design variable: a model parameter between bounds, on a grid of `step`.
#[derive(Clone, Debug, PartialEq)]
pub struct Var {
    pub name: String,
    /// Index in `StateSpace::params`.
    pub param: usize,
    pub lo: f64,
    pub hi: f64,
    /// The grid step (SI); `None` where only the optimiser uses the variable.
    pub step: Option<f64>,
    /// The unit it was written in, for reports: its name and SI factor.
    pub unit: (String, f64),
}

impl Var {
    /// How many grid levels lie in [lo, hi] (both ends included).
    pub fn levels(&self) -> usize {
        match self.step {
            Some(s) => ((self.hi - self.lo) / s + 1e-9).floor() as usize + 1,
            None => 1,
        }
    }
    /// Grid level `k` (computed from the index, so every shard gets the same number).
    pub fn level(&self, k: usize) -> f64 {
        let s = self.step.unwrap_or(0.0);
        (self.lo + k as f64 * s).min(self.hi)
    }
    /// `v` in the unit the variable was given in.
    pub fn show(&self, v: f64) -> String {
        let (u, f) = &self.unit;
        let x = v / f;
        if u.is_empty() {
            format!("{x:.6}")
        } else {
            format!("{} {u}", trim(x))
        }
    }
}

fn trim(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Objective {
    /// Maximise η_EE = delivered / supplied energy (the paper's objective).
    Eta,
    /// Minimise the energy supplied to drive the fixed cycle.
    Ein,
    /// Maximise η_EE − `per_kg`·(the added mass).
    EtaMass { per_kg: f64 },
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Objective::Eta => write!(f, "maximise η_EE = delivered / supplied energy"),
            Objective::Ein => write!(f, "minimise the energy supplied"),
            Objective::EtaMass { per_kg } => {
                write!(f, "maximise η_EE − {per_kg}/kg × the added mass")
            }
        }
    }
}

pub use shhs_compiler::graph::Agg;

/// A bound on an output over the run: `max(p_acc) <= 40 MPa`, `min(V_oil_acc) >= 1 mL`,
/// `miss_rms <= 1 m/s` (its final value).
#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    pub text: String,
    pub agg: Agg,
    /// Index in `StateSpace::outputs`.
    pub output: usize,
    /// `<=` (an upper bound) or `>=`.
    pub upper: bool,
    pub bound: f64,
}

impl From<&shhs_compiler::graph::Limit> for Limit {
    /// A model's own `limit` statement.
    fn from(l: &shhs_compiler::graph::Limit) -> Limit {
        Limit {
            text: l.text.clone(),
            agg: l.agg,
            output: l.output as usize,
            upper: l.upper,
            bound: l.bound,
        }
    }
}

impl Limit {
    /// What it reads of its output's values over a run: the largest, the smallest or the
    /// last, and where; a value that is not a number is the one read (it fails every
    /// limit). `None` for no values.
    pub fn read(&self, values: &[f64]) -> Option<(f64, usize)> {
        if let Some(k) = values.iter().position(|v| v.is_nan()) {
            return Some((f64::NAN, k));
        }
        let better = |a: f64, b: f64| match self.agg {
            Agg::Max => a > b,
            Agg::Min => a < b,
            Agg::Final => true,
        };
        let mut found: Option<(f64, usize)> = None;
        for (k, &v) in values.iter().enumerate() {
            if found.is_none_or(|(f, _)| better(v, f)) {
                found = Some((v, k));
            }
        }
        found
    }

    pub fn holds(&self, value: f64) -> bool {
        if self.upper {
            value <= self.bound
        } else {
            value >= self.bound
        }
    }
}

/// The cycle must be followed: the RMS speed error, sqrt(trace / t_end) from the energy
/// the model's study names `trace` (∫(v_ref − v)² dt / (1 m/s)), at most `bound`. A state, so its
/// gradient is exact and the optimiser can use it as a penalty.
#[derive(Clone, Debug, PartialEq)]
pub struct Miss {
    pub state: usize,
    pub bound: f64,
}

/// The mass a design adds (the model's `study(mass = m, added_mass = RATE * V)`; the
/// paper's constraint 1, the accumulator's mass carried by the vehicle): the parameter
/// `mass` is base + per_volume·`volume`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mass {
    /// The parameters (indices in `StateSpace::params`): what grows and what it grows with.
    pub volume: usize,
    pub mass: usize,
    /// `mass` without what the design adds (its value in the model).
    pub base: f64,
    /// kg per unit of `volume`.
    pub per_volume: f64,
}

/// The precharge rule (`study(precharge = P0, pressure = p_acc)`; the paper's
/// constraint 2): the parameter at most `ratio` × the lowest of the output.
#[derive(Clone, Debug, PartialEq)]
pub struct Precharge {
    /// The parameter and the output.
    pub p0: usize,
    pub pressure: usize,
    pub ratio: f64,
}

#[derive(Clone, Debug)]
pub struct Problem {
    pub vars: Vec<Var>,
    pub objective: Objective,
    pub limits: Vec<Limit>,
    pub miss: Option<Miss>,
    pub mass: Option<Mass>,
    pub precharge: Option<Precharge>,
    /// The states of the energies supplied and delivered (and `e_out`), and their names.
    pub e_in: usize,
    pub energy_names: [String; 2],
    /// The energies the problem reads (supplied, delivered, the trace, those its limits'
    /// outputs are made of): under error control in every run; the others are not.
    pub watched: Vec<usize>,
    pub e_out: usize,
    pub t_end: f64,
    pub options: Options,
    /// Notes for the user (defaults that did not apply).
    pub notes: Vec<String>,
    /// What else decides every design's result: the storages held quasi-static and a
    /// digest of every other parameter's value (so `--set`, `--params` and edits to the
    /// model are part of a sweep's identity; the design variables' own values are not).
    pub model: String,
}

/// The command line's words for a problem, before they are checked against a model.
#[derive(Clone, Debug, Default)]
pub struct Spec {
    /// `NAME=LO..HI[:STEP]` with units, or `NAME` for the model's own `design NAME(…)`;
    /// empty: every design variable the model declares.
    pub vars: Vec<String>,
    /// `eta`, `ein` or `eta-mass`.
    pub objective: String,
    /// η per kg of added mass for `eta-mass`.
    pub mass_penalty: f64,
    /// `max(OUT) <= VALUE`, `min(OUT) >= VALUE`, `OUT <= VALUE`.
    pub limits: Vec<String>,
    /// Leave out the model's own `limit`s.
    pub no_default_limits: bool,
    /// RMS trace-miss bound with units (default: the model's `max_miss`).
    pub max_miss_rms: Option<String>,
    /// The added mass's rate with units (default: the model's `added_mass`); `0` turns
    /// it off.
    pub acc_mass: Option<String>,
    pub precharge_rule: bool,
}

impl Problem {
    pub fn new(
        ss: &StateSpace,
        spec: &Spec,
        t_end: f64,
        options: Options,
    ) -> Result<Problem, String> {
        let mut notes = Vec::new();
        let texts: Vec<String> = if spec.vars.is_empty() {
            if ss.graph.designs.is_empty() {
                return Err(format!(
                    "model `{}` declares no design variables: give them as `--var NAME=LO..HI:STEP` or declare them in the model, `design V_a(min = 8 L, max = 20 L, step = 1 L)`",
                    ss.name
                ));
            }
            let g = &ss.graph;
            (g.designs.iter())
                .map(|d| g.params[d.param as usize].name.clone())
                .collect()
        } else {
            spec.vars.clone()
        };
        let mut vars = Vec::new();
        for t in &texts {
            let v = if t.contains('=') {
                parse_var(ss, t)?
            } else {
                declared_var(ss, t.trim())?
            };
            if vars.iter().any(|w: &Var| w.param == v.param) {
                return Err(format!("--var {t}: `{}` is given twice", v.name));
            }
            vars.push(v);
        }
        let study = ss.graph.study.as_ref();
        let energy_state = |i: u32| {
            (ss.states.iter())
                .position(|s| matches!(s.kind, StateKind::Energy { index } if index == i))
        };
        let roles = "declare them in the model: `study(supplied = E_in, delivered = E_out)`, naming two of its `energy … = integral(…)`";
        let (e_in, e_out) = match study.map(|s| (s.supplied, s.delivered)) {
            Some((Some(i), Some(o))) => (energy_state(i), energy_state(o)),
            _ => {
                return Err(format!(
                "a study of model `{}` needs the energies supplied to it and delivered: {roles}",
                ss.name
            ))
            }
        };
        let (Some(e_in), Some(e_out)) = (e_in, e_out) else {
            return Err(format!(
                "the study's energies are not states of model `{}`",
                ss.name
            ));
        };
        let objective = match spec.objective.as_str() {
            "" | "eta" => Objective::Eta,
            "ein" => Objective::Ein,
            "eta-mass" => {
                if !(spec.mass_penalty > 0.0) {
                    return Err("--objective eta-mass needs --mass-penalty > 0 (η per kg)".into());
                }
                Objective::EtaMass {
                    per_kg: spec.mass_penalty,
                }
            }
            o => {
                return Err(format!(
                    "--objective {o}: write `eta` (maximise delivered / supplied energy), `ein` (minimise the energy supplied) or `eta-mass`"
                ))
            }
        };

        let mut limits = Vec::new();
        for t in &spec.limits {
            limits.push(parse_limit(ss, t)?);
        }
        if !spec.no_default_limits {
            limits.extend(ss.graph.limits.iter().map(Limit::from));
        }
        let miss = match (study.and_then(|s| s.trace), &spec.max_miss_rms) {
            (Some((i, bound)), over) => Some(Miss {
                state: energy_state(i).ok_or("the study's trace is not a state")?,
                bound: match over {
                    Some(t) => quantity(t, Dim::new(1, 0, -1, 0), "--max-miss-rms")?,
                    None => bound,
                },
            }),
            (None, Some(_)) => {
                return Err("--max-miss-rms needs the model's `study(trace = miss_sq, max_miss = …)`, naming an `energy miss_sq = integral((cycle.speed - v)^2 / (1 m/s))`".into())
            }
            (None, None) => {
                notes.push("no trace-miss constraint: the model's study names no `trace`".into());
                None
            }
        };
        let added = study.and_then(|s| s.added_mass.as_ref());
        let per_volume = match (&spec.acc_mass, added) {
            // `0` in any unit, or none, turns it off.
            (Some(t), _) if parse_value(t).is_ok_and(|(v, _)| v == 0.0) => 0.0,
            (Some(t), Some(a)) => {
                let per = ss.graph.params[a.per as usize].dim;
                quantity(t, Dim::new(0, 1, 0, 0).div(per), "--acc-mass")?
            }
            (Some(_), None) => return Err(
                "--acc-mass needs the model's `study(mass = m, added_mass = RATE * V)`: which parameter carries the mass a design adds, and with what it grows"
                    .into(),
            ),
            (None, Some(a)) => a.rate,
            (None, None) => 0.0,
        };
        let param = |i: u32, role: &str| {
            let name = &ss.graph.params[i as usize].name;
            ss.param_index(name).ok_or_else(|| {
                format!("the study's `{role}` is `{name}`, which the model's equations do not use")
            })
        };
        let mass = match added {
            Some(a) if per_volume > 0.0 => {
                let (volume, mass) = (param(a.per, "added_mass")?, param(a.mass, "mass")?);
                Some(Mass {
                    volume,
                    mass,
                    base: ss.params[mass].value,
                    per_volume,
                })
            }
            _ => None,
        };
        if let Some(m) = &mass {
            if vars.iter().any(|v| v.param == m.mass) {
                return Err(format!(
                    "`{}` is a design variable and also carries the added mass: give --acc-mass 0",
                    ss.params[m.mass].name
                ));
            }
        }
        let precharge = match (spec.precharge_rule, study.and_then(|s| s.precharge)) {
            (false, _) => None,
            (true, Some((p0, pressure))) => Some(Precharge {
                p0: param(p0, "precharge")?,
                pressure: pressure as usize,
                ratio: 0.9,
            }),
            (true, None) => return Err(
                "--precharge-rule needs the model's `study(precharge = P0, pressure = p_acc)`: the parameter held at most 0.9 × the lowest of the output".into(),
            ),
        };
        let mut watched = vec![e_in, e_out];
        watched.extend(miss.as_ref().map(|m| m.state));
        for l in &limits {
            let value = ss.outputs[l.output].value;
            for (i, s) in ss.states.iter().enumerate() {
                let energy = matches!(s.kind, StateKind::Energy { .. });
                let reads = || ss.dag.depends(value, |n| n == Node::State(i as u32));
                if energy && !watched.contains(&i) && reads() {
                    watched.push(i);
                }
            }
        }
        let model = model_identity(ss, &vars);
        let energy_names = [ss.states[e_in].name.clone(), ss.states[e_out].name.clone()];
        Ok(Problem {
            energy_names,
            model,
            watched,
            vars,
            objective,
            limits,
            miss,
            mass,
            precharge,
            e_in,
            e_out,
            t_end,
            options,
            notes,
        })
    }

    /// The parameters whose sensitivities a gradient needs: the variables', then the
    /// mass parameter if a design adds mass to it.
    pub fn sensitivity_params(&self) -> Vec<usize> {
        let mut p: Vec<usize> = self.vars.iter().map(|v| v.param).collect();
        if let Some(m) = &self.mass {
            p.push(m.mass);
        }
        p
    }

    /// The number of grid points (the product of the variables' levels).
    pub fn grid_len(&self) -> u64 {
        self.vars.iter().map(|v| v.levels() as u64).product()
    }

    /// The number of grid points, as a float that does not overflow (a step of 1e-12 L
    /// over 12 L is 1.2e13 points): what a sweep checks before it sets out.
    pub fn grid_size(&self) -> f64 {
        self.vars
            .iter()
            .map(|v| match v.step {
                Some(s) => ((v.hi - v.lo) / s + 1e-9).floor() + 1.0,
                None => 1.0,
            })
            .product()
    }

    /// Grid point `index` (the last variable varies fastest).
    pub fn grid_point(&self, mut index: u64) -> Vec<f64> {
        let mut x = vec![0.0; self.vars.len()];
        for (i, v) in self.vars.iter().enumerate().rev() {
            let n = v.levels() as u64;
            x[i] = v.level((index % n) as usize);
            index /= n;
        }
        x
    }

    /// A line that identifies the study (the contents of the model's files and of the
    /// tables it runs on, the grid, objective, limits, cycle end), written into sweep
    /// files so that resume and merge refuse files of another study. Paths are not in
    /// it: shards run from other folders merge, and an edited file in the same place
    /// does not.
    pub fn signature(&self, series: &[shhs_compiler::codegen::Series]) -> String {
        let vars: Vec<String> = self
            .vars
            .iter()
            .map(|v| {
                format!(
                    "{}={:e}..{:e}:{:e}",
                    v.name,
                    v.lo,
                    v.hi,
                    v.step.unwrap_or(0.0)
                )
            })
            .collect();
        let limits: Vec<&str> = self.limits.iter().map(|l| l.text.as_str()).collect();
        format!(
            "{} tables=#{} t_end={} method={} rtol={:e} atol={:e} objective={:?} vars=[{}] limits=[{}] miss={:?} acc_mass={:?} precharge={}",
            self.model,
            crate::digest::series(series),
            self.t_end,
            self.options.method.name(),
            self.options.rtol,
            self.options.atol,
            self.objective,
            vars.join(" "),
            limits.join("; "),
            self.miss.as_ref().map(|m| m.bound),
            self.mass.as_ref().map(|m| m.per_volume),
            self.precharge.is_some()
        )
    }
}

/// `quasi_static=[…] params=#…`: the quasi-static storages by name and an FNV-1a digest of
/// the name and value bits of every parameter but the design variables (stable across
/// builds, unlike `std`'s hasher).
fn model_identity(ss: &StateSpace, vars: &[Var]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (i, p) in ss.params.iter().enumerate() {
        if vars.iter().any(|v| v.param == i) {
            continue;
        }
        eat(p.name.as_bytes());
        eat(&p.value.to_bits().to_le_bytes());
    }
    let quasi: Vec<&str> = ss
        .quasi_static
        .iter()
        .map(|&e| ss.graph.elements[e as usize].name.as_str())
        .collect();
    format!(
        "files=#{} backward={} quasi_static=[{}] params=#{h:016x}",
        ss.graph.files_digest,
        ss.demand.is_some(),
        quasi.join(" ")
    )
}

fn quantity(text: &str, dim: Dim, what: &str) -> Result<f64, String> {
    let (v, d) = parse_value(text).map_err(|e| format!("{what} {text}: {e}"))?;
    match d {
        Some(d) if !d.same(dim) => Err(format!(
            "{what} {text}: expected a quantity in {dim}, got {d}"
        )),
        _ => Ok(v),
    }
}

/// `NAME=LO..HI[:STEP]`, each with an optional unit of the parameter's dimension.
fn parse_var(ss: &StateSpace, text: &str) -> Result<Var, String> {
    let bad = |why: &str| format!("--var {text}: {why}");
    let (name, range) = text
        .split_once('=')
        .ok_or_else(|| bad("write NAME=LO..HI:STEP, e.g. `--var V_a=8L..20L:1L`"))?;
    let name = name.trim();
    let param = ss.param_index(name).ok_or_else(|| {
        let names: Vec<&str> = ss.params.iter().map(|p| p.name.as_str()).collect();
        match shhs_compiler::diagnostic::did_you_mean(name, names.iter().copied()) {
            Some(s) => bad(&format!("no parameter `{name}`; did you mean `{s}`?")),
            None => bad(&format!("no parameter `{name}`")),
        }
    })?;
    let dim = ss.params[param].dim;
    let (range, step) = match range.split_once(':') {
        Some((r, s)) => (r, Some(s)),
        None => (range, None),
    };
    let (lo, hi) = range
        .split_once("..")
        .ok_or_else(|| bad("write the bounds as LO..HI"))?;
    let mut unit = (String::new(), 1.0);
    let mut value = |t: &str| -> Result<f64, String> {
        let (v, d) = parse_value(t).map_err(|e| bad(&e))?;
        if let Some(d) = d {
            // With the angle: `6cc` for a displacement in cc/rev is off by 2π.
            if !d.same_with_angle(dim) {
                return Err(bad(&format!(
                    "`{name}` is in {dim}, `{}` is in {d}{}",
                    t.trim(),
                    if d.same(dim) {
                        ": write the unit with its angle (`cc/rev`, `rpm`)"
                    } else {
                        ""
                    }
                )));
            }
            let u = t.trim().trim_start_matches(|c: char| {
                c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E')
            });
            if let Ok(u2) = shhs_compiler::units::parse_unit_text(u.trim()) {
                unit = (u.trim().to_string(), u2.factor);
            }
        }
        Ok(v)
    };
    let lo = value(lo)?;
    let hi = value(hi)?;
    let step = step.map(&mut value).transpose()?;
    if !(lo < hi) {
        return Err(bad("the lower bound must be below the upper one"));
    }
    if let Some(s) = step {
        // Within rounding: 11 L − 10 L is 0.999…9 mL in binary, and a step of 1 L fits.
        if !(s > 0.0) || s > (hi - lo) * (1.0 + 1e-9) {
            return Err(bad("the step must be positive and at most HI − LO"));
        }
    }
    Ok(Var {
        name: name.to_string(),
        param,
        lo,
        hi,
        step,
        unit,
    })
}

/// `--var NAME`: the variable as the model's `design NAME(…)` declares it.
fn declared_var(ss: &StateSpace, name: &str) -> Result<Var, String> {
    let g = &ss.graph;
    let declared: Vec<&str> = (g.designs.iter())
        .map(|d| g.params[d.param as usize].name.as_str())
        .collect();
    let Some(d) = (g.designs.iter()).find(|d| g.params[d.param as usize].name == name) else {
        let hint = match shhs_compiler::diagnostic::did_you_mean(name, declared.iter().copied()) {
            Some(s) => format!("did you mean `{s}`?"),
            None if declared.is_empty() => "it declares none".to_string(),
            None => format!("it declares {}", declared.join(", ")),
        };
        return Err(format!(
            "--var {name}: the model declares no design variable `{name}` ({hint}); give its range, `--var {name}=LO..HI:STEP`"
        ));
    };
    let param = ss.param_index(name).ok_or_else(|| {
        format!("--var {name}: the model's equations do not use `{name}`, so varying it changes nothing")
    })?;
    Ok(Var {
        name: name.to_string(),
        param,
        lo: d.lo,
        hi: d.hi,
        step: d.step,
        unit: d.unit.clone(),
    })
}

/// `max(OUT) <= VALUE`, `min(OUT) >= VALUE`, `OUT <= VALUE` (its final value).
fn parse_limit(ss: &StateSpace, text: &str) -> Result<Limit, String> {
    let bad = |why: &str| format!("--limit {text}: {why}");
    let (lhs, upper, rhs) = if let Some((a, b)) = text.split_once("<=") {
        (a, true, b)
    } else if let Some((a, b)) = text.split_once(">=") {
        (a, false, b)
    } else {
        return Err(bad(
            "write `max(OUT) <= VALUE`, `min(OUT) >= VALUE` or `OUT <= VALUE`",
        ));
    };
    let lhs = lhs.trim();
    let (agg, name) = if let Some(n) = lhs.strip_prefix("max(").and_then(|s| s.strip_suffix(')')) {
        (Agg::Max, n.trim())
    } else if let Some(n) = lhs.strip_prefix("min(").and_then(|s| s.strip_suffix(')')) {
        (Agg::Min, n.trim())
    } else {
        (Agg::Final, lhs)
    };
    let output = ss
        .outputs
        .iter()
        .position(|o| o.name == name)
        .ok_or_else(|| bad(&format!("the model has no output `{name}`")))?;
    let (bound, d) = parse_value(rhs).map_err(|e| bad(&e))?;
    let dim = ss.outputs[output].dim;
    if let Some(d) = d {
        if !d.same(dim) {
            return Err(bad(&format!("`{name}` is in {dim}, the bound in {d}")));
        }
    }
    Ok(Limit {
        text: text.trim().to_string(),
        agg,
        output,
        upper,
        bound,
    })
}
