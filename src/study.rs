//! `shhs optimize`, `shhs sweep` and `shhs merge`: design studies on the command line.

use crate::design::problem::{Problem, Spec};
use crate::design::{bfgs, report, simplex, sweep, Evaluator};
use crate::error::Error;
use rayon::prelude::*;
use shhs_compiler::codegen::{CompileOptions, CompiledModel};
use shhs_compiler::equations::StateSpace;
use std::time::{Duration, Instant};

fn usage(e: String) -> Error {
    Error::Usage(e)
}

fn failed(e: String) -> Error {
    Error::Model(e)
}

/// What both studies need: the problem's words and the simulation settings.
pub struct Common {
    pub spec: Spec,
    pub cycle: Option<crate::cycle::Cycle>,
    pub t_end: Option<f64>,
    pub options: shhs_runtime::Options,
}

impl Common {
    /// The settings of a study of the model at `file`: the problem's words, the cycle
    /// (`--cycle`'s forms) and end time as written, the tolerances. The integrator is
    /// Rodas4: the forward sensitivities need its block-triangular solve, and plain and
    /// gradient runs must share one integrator for the line searches.
    pub fn new(
        file: &str,
        spec: Spec,
        cycle: Option<&str>,
        t_end: Option<&str>,
        (rtol, atol): (f64, f64),
    ) -> Result<Common, Error> {
        let t_end = crate::value::positive_time("t-end", t_end).map_err(Error::Usage)?;
        let (rtol, atol) = crate::simulate::tolerances(rtol, atol)?;
        let cycle = (cycle.map(|c| crate::cycle::parse(file, c)))
            .transpose()
            .map_err(Error::Usage)?;
        Ok(Common {
            spec,
            cycle,
            t_end,
            options: shhs_runtime::Options {
                method: shhs_runtime::Method::Rodas4,
                rtol,
                atol,
                ..Default::default()
            },
        })
    }
}

pub enum Method {
    Bfgs,
    NelderMead,
    Both,
}

pub struct OptimizeRequest {
    pub common: Common,
    pub method: Method,
    pub max_evaluations: usize,
    /// BFGS runs from this many starts (the model's design first).
    pub starts: usize,
    pub plot: Option<String>,
    pub history: Option<String>,
    /// Parameter files whose designs are set beside the start and the optimum.
    pub compare_with: Vec<String>,
    /// Set by the caller to stop the searches at their next iterate (Python's Ctrl-C).
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// The caller's own progress report (the Python package's callback), told every
    /// iterate instead of the lines on stderr.
    pub on_iterate: Option<OnIterate>,
}

/// Where an iterate told to [`OnIterate`] comes from.
#[derive(Clone, Copy, Debug)]
pub struct Origin {
    /// `"bfgs"` or `"nelder-mead"`.
    pub method: &'static str,
    /// Which start (0 for the model's design), for BFGS from several starts.
    pub start: usize,
}

/// Told after every iterate of a search (from the searches' threads, one at a time per
/// search), with the problem that names its design variables; returns whether to go on.
/// A search stopped so ends at that iterate, as by `stop`.
pub type OnIterate = std::sync::Arc<dyn Fn(Origin, &Problem, &bfgs::Iterate) -> bool + Send + Sync>;

pub struct SweepRequest {
    pub common: Common,
    pub out: String,
    pub resume: bool,
    pub shard: sweep::Shard,
    pub threads: Option<usize>,
    pub model_path: String,
    /// Progress told to the caller instead of printed on stderr.
    pub on_design: Option<sweep::OnDesign>,
    /// Set by the caller to stop the sweep.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

struct Setup {
    problem: Problem,
    series: Vec<shhs_compiler::codegen::Series>,
    cycle: String,
}

fn setup(ss: &StateSpace, c: &Common) -> Result<Setup, Error> {
    let series = crate::simulate::load_series_with(ss, c.cycle.as_ref())?;
    let t_end = match c.t_end {
        Some(t) => t,
        None => crate::simulate::default_t_end(&series)?,
    };
    // The backward evaluation steps from sample to sample (its only method).
    let mut options = c.options.clone();
    if ss.demand.is_some() {
        options.method = shhs_runtime::Method::Midpoint;
    }
    let problem = Problem::new(ss, &c.spec, t_end, options).map_err(Error::Usage)?;
    for n in &problem.notes {
        eprintln!("note: {n}");
    }
    let cycle = (c.cycle.as_ref())
        .map(|c| c.to_string())
        .or_else(|| ss.inputs.first().map(|u| u.path.clone()))
        .unwrap_or_default();
    Ok(Setup {
        problem,
        series,
        cycle,
    })
}

/// The model's current values of the design variables (the start).
fn start(ss: &StateSpace, p: &Problem) -> Vec<f64> {
    p.vars.iter().map(|v| ss.params[v.param].value).collect()
}

/// The designs parameter files give the variables (`--compare-with`), each titled by
/// its file's name: every variable must have a value there, in its own dimension.
fn compared(
    ss: &StateSpace,
    p: &Problem,
    files: &[String],
) -> Result<Vec<(String, Vec<f64>)>, Error> {
    let mut out = Vec::new();
    for path in files {
        let text = std::fs::read_to_string(path)
            .map_err(|e| usage(format!("--compare-with {path}: {e}")))?;
        let items = crate::params::parse_file(path, &text).map_err(usage)?;
        let values = crate::params::overrides(&items).map_err(usage)?.values;
        let mut design = Vec::new();
        for v in &p.vars {
            let Some(&(x, dim)) = values.get(&v.name) else {
                return Err(usage(format!(
                    "--compare-with {path}: the file gives no value for the design variable `{}`",
                    v.name
                )));
            };
            let want = ss.params[v.param].dim;
            if let Some(d) = dim.filter(|d| !d.same(want)) {
                return Err(usage(format!(
                    "--compare-with {path}: `{}` is in {want}, the file's value in {d}",
                    v.name
                )));
            }
            design.push(x);
        }
        let title = std::path::Path::new(path)
            .file_stem()
            .map_or(path.clone(), |s| s.to_string_lossy().into_owned());
        out.push((title, design));
    }
    Ok(out)
}

/// The most threads a sweep runs on.
const MAX_THREADS: usize = 1024;

/// The most BFGS starts one optimisation takes.
const MAX_STARTS: usize = 10_000;

/// `n` starts: `x0`, then the points 1, 2, … of a Halton sequence (one prime base per
/// variable) over the box: spread evenly, and the same on every run.
fn starts(p: &Problem, x0: &[f64], n: usize) -> Vec<Vec<f64>> {
    const PRIMES: [u64; 12] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
    let radical_inverse = |mut i: u64, base: u64| {
        let (mut f, mut r) = (1.0, 0.0);
        while i > 0 {
            f /= base as f64;
            r += f * (i % base) as f64;
            i /= base;
        }
        r
    };
    let mut out = vec![x0.to_vec()];
    for i in 1..n as u64 {
        out.push(
            (p.vars.iter().enumerate())
                .map(|(k, v)| v.lo + radical_inverse(i, PRIMES[k % PRIMES.len()]) * (v.hi - v.lo))
                .collect(),
        );
    }
    out
}

/// A study's report: the text it prints, and the same as `--format json` prints it.
pub struct Report {
    pub text: String,
    pub json: serde_json::Value,
}

impl Report {
    /// The verdicts of the model as written on what the search found, after the rest
    /// (`verified` in the JSON).
    pub fn add_verified(&mut self, v: &Verified) {
        self.text += &v.text;
        if let Some(m) = self.json.as_object_mut() {
            m.insert("verified".into(), v.json.clone());
        }
    }
}

/// A design's record in a study's JSON: its variables (SI, by name) and how it scored.
pub fn design_json(p: &Problem, e: &crate::design::Evaluation) -> serde_json::Value {
    serde_json::json!({
        "design": by_name(p, &e.design),
        "objective": e.objective,
        "eta_EE": e.eta,
        "E_in_J": e.e_in,
        "E_out_J": e.e_out,
        "miss_rms_m_per_s": e.miss_rms,
        "short_s": e.short_seconds,
        "feasible": e.feasible(),
        "violations": e.violations,
        "failure": e.failure,
        "refused": e.refused,
    })
}

/// Design values (SI) keyed by their variables' names.
fn by_name(p: &Problem, x: &[f64]) -> serde_json::Map<String, serde_json::Value> {
    (p.vars.iter().zip(x))
        .map(|(v, x)| (v.name.clone(), serde_json::json!(x)))
        .collect()
}

/// What a study's JSON says of its problem: the objective, the variables and limits.
fn study_json(ss: &StateSpace, p: &Problem, cycle: &str) -> serde_json::Value {
    let vars: Vec<serde_json::Value> = (p.vars.iter())
        .map(|v| serde_json::json!({"name": v.name, "min": v.lo, "max": v.hi, "step": v.step}))
        .collect();
    serde_json::json!({
        "model": ss.name,
        "cycle": (!cycle.is_empty()).then_some(cycle),
        "t_end": p.t_end,
        "objective": p.objective.to_string(),
        "variables": vars,
        "limits": p.limits.iter().map(|l| l.text.clone()).collect::<Vec<_>>(),
    })
}

/// The optimisation's report, and the optima its searches found (to simulate again as
/// written, when they searched a reduced evaluation: `optimize_verified`).
pub fn optimize(ss: &StateSpace, req: &OptimizeRequest) -> Result<(Report, Vec<Candidate>), Error> {
    // Refused before anything runs: 1e8 starts were drawn into memory, which ran out.
    if !(1..=MAX_STARTS).contains(&req.starts) {
        return Err(Error::Usage(format!(
            "--starts {}: give 1 to {MAX_STARTS} starts (each a BFGS search of up to --max-evals simulations)",
            req.starts
        )));
    }
    if req.max_evaluations == 0 {
        return Err(Error::Usage(
            "--max-evals 0: an optimisation runs at least one simulation".into(),
        ));
    }
    let s = setup(ss, &req.common)?;
    let p = &s.problem;
    let t0 = Instant::now();
    // The backward evaluation's gradients are differenced (`Evaluator::evaluate`).
    let backward = ss.demand.is_some();
    let model = compile(
        ss,
        if backward {
            Vec::new()
        } else {
            p.sensitivity_params()
        },
    )?;
    let ev = Evaluator {
        problem: p,
        model: &model,
        series: &s.series,
    };
    let x0 = start(ss, p);
    for v in &p.vars {
        let x = ss.params[v.param].value;
        if !(v.lo..=v.hi).contains(&x) {
            eprintln!(
                "note: the start {} = {} is outside [{}, {}]; the search starts at the nearest bound",
                v.name,
                v.show(x),
                v.show(v.lo),
                v.show(v.hi)
            );
        }
    }
    let mut out = String::new();
    let over = if s.cycle.is_empty() {
        String::new()
    } else {
        format!(" of {}", s.cycle)
    };
    let n = p.vars.len();
    out.push_str(&format!(
        "{}: {} over {} s{over}, {n} design variable{}\n",
        ss.name,
        p.objective,
        p.t_end,
        if n == 1 { "" } else { "s" }
    ));
    if let Some(m) = &p.mass {
        let (mass, per) = (&ss.params[m.mass], &ss.params[m.volume]);
        out.push_str(&format!(
            "  the design adds mass: {} = {:.0} kg + {} kg/({}) × {}\n",
            mass.name,
            m.base,
            shhs_compiler::graph::fmt_num(m.per_volume),
            per.dim,
            per.name
        ));
    }
    if let Some(m) = &p.miss {
        out.push_str(&format!(
            "  trace miss: RMS speed error ≤ {:.3} m/s\n",
            m.bound
        ));
    }
    for l in &p.limits {
        out.push_str(&format!("  limit: {}\n", l.text));
    }
    let before = ev.evaluate(&x0, false, true);
    let mut columns: Vec<(String, crate::design::Evaluation)> = vec![("start".into(), before)];
    // The designs the caller compares with (`--compare-with FILE`).
    for (title, design) in compared(ss, p, &req.compare_with)? {
        columns.push((title, ev.evaluate(&design, false, false)));
    }
    let mut best_hist: Option<Vec<bfgs::Iterate>> = None;
    let mut searches: Vec<serde_json::Value> = Vec::new();
    let mut timing = String::new();
    let quiet = req.on_iterate.is_some();
    if matches!(req.method, Method::Bfgs | Method::Both) {
        if !quiet {
            eprintln!(
                "BFGS ({}):",
                if backward {
                    "the backward evaluation, gradients by central differences"
                } else {
                    "exact gradients from forward sensitivities"
                }
            );
            eprintln!("{}", report::history(p, &[]).trim_end());
        }
        let t = Instant::now();
        let o = bfgs::Options {
            max_evaluations: req.max_evaluations,
            stop: req.stop.clone(),
            ..Default::default()
        };
        let starts = starts(p, &x0, req.starts);
        let several = starts.len() > 1;
        // One search per start, on all cores; each line says which start it is from.
        let outcomes: Vec<bfgs::Outcome> = starts
            .par_iter()
            .enumerate()
            .map(|(k, x)| {
                let origin = Origin {
                    method: "bfgs",
                    start: k,
                };
                bfgs::minimise(&ev, x, &o, &mut |it| {
                    if quiet {
                        tell(req, p, origin, it);
                    } else if several {
                        eprintln!("[start {}] {}", k + 1, report::line(p, it));
                    } else {
                        eprintln!("{}", report::line(p, it));
                    }
                })
            })
            .collect();
        let wall = t.elapsed().as_secs_f64();
        // The best feasible end (an infeasible one only if no search ended feasible).
        let rank = |o: &bfgs::Outcome| {
            let b = o.best();
            (!b.eval.feasible(), b.merit)
        };
        let k_best = (0..outcomes.len())
            .min_by(|&a, &b| {
                rank(&outcomes[a])
                    .partial_cmp(&rank(&outcomes[b]))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .expect("one start at least");
        let (evals, trials): (usize, usize) =
            (outcomes.iter()).fold((0, 0), |(e, t), o| (e + o.evaluations, t + o.trials));
        if several {
            out.push_str(&format!("\nBFGS from {} starts\n", starts.len()));
            out.push_str(&report::starts(p, &starts, &outcomes, k_best));
            timing.push_str(&format!(
                "BFGS, {} starts: {evals} evaluations (objective and gradient) and {trials} line-search trials of the objective alone, {wall:.1} s on {} threads\n",
                starts.len(),
                rayon::current_num_threads()
            ));
        }
        for (k, o) in outcomes.iter().enumerate() {
            searches.push(serde_json::json!({
                "method": "bfgs",
                "start": k,
                "from": by_name(p, &starts[k]),
                "reason": o.reason,
                "evaluations": o.evaluations,
                "trials": o.trials,
                "best": k == k_best,
                "iterations": iterations_json(p, &o.history),
            }));
        }
        let outcome = outcomes.into_iter().nth(k_best).expect("in range");
        if !several {
            timing.push_str(&format!(
                "BFGS: {}; {} evaluations (objective and gradient) and {} line-search trials of the objective alone, {:.1} s\n",
                outcome.reason, outcome.evaluations, outcome.trials, wall
            ));
        }
        out.push_str("\nBFGS iterations\n");
        out.push_str(&report::history(p, &outcome.history));
        let best = outcome.best().eval.clone();
        let full = ev.evaluate(&best.design, false, true);
        columns.push(("BFGS optimum".into(), full));
        best_hist = Some(outcome.history);
    }
    if matches!(req.method, Method::NelderMead | Method::Both) {
        if !quiet {
            eprintln!("Nelder–Mead (derivative-free):");
        }
        let t = Instant::now();
        let origin = Origin {
            method: "nelder-mead",
            start: 0,
        };
        let (hist, n) = simplex::minimise(
            &ev,
            &x0,
            req.max_evaluations.max(4 * p.vars.len()),
            1.0,
            req.stop.as_deref(),
            &mut |it| {
                if quiet {
                    tell(req, p, origin, it);
                } else {
                    eprintln!("{}", report::line(p, it));
                }
            },
        )
        .map_err(failed)?;
        let wall = t.elapsed().as_secs_f64();
        timing.push_str(&format!(
            "Nelder–Mead: {n} evaluations (objective only), {wall:.1} s\n"
        ));
        searches.push(serde_json::json!({
            "method": "nelder-mead",
            "start": 0,
            "from": by_name(p, &x0),
            "evaluations": n,
            "iterations": iterations_json(p, &hist),
        }));
        out.push_str("\nNelder–Mead improvements\n");
        out.push_str(&report::history(p, &hist));
        if let Some(b) = hist.last() {
            columns.push((
                "Nelder–Mead".into(),
                ev.evaluate(&b.eval.design, false, true),
            ));
        }
        if best_hist.is_none() {
            best_hist = Some(hist);
        }
    }
    out.push('\n');
    let cols: Vec<(&str, &crate::design::Evaluation)> =
        columns.iter().map(|(n, e)| (n.as_str(), e)).collect();
    out.push_str(&report::table(p, &cols));
    out.push('\n');
    out.push_str(&timing);
    out.push_str(&format!("total {:.1} s\n", t0.elapsed().as_secs_f64()));
    if let (Some(path), Some(hist)) = (&req.plot, &best_hist) {
        let after = columns.last().map(|c| &c.1).unwrap_or(&columns[0].1);
        let svg = report::svg(p, hist, &columns[0].1, after).map_err(failed)?;
        crate::output::write(path, &svg).map_err(failed)?;
    }
    if let (Some(path), Some(hist)) = (&req.history, &best_hist) {
        let mut csv = String::from("iteration,evaluations,trials,merit,eta_EE,miss_rms");
        for v in &p.vars {
            csv.push_str(&format!(",{} [SI]", v.name));
        }
        csv.push('\n');
        for it in hist {
            csv.push_str(&format!(
                "{},{},{},{},{},{}",
                it.iteration, it.evaluations, it.trials, it.merit, it.eval.eta, it.eval.miss_rms
            ));
            for x in &it.eval.design {
                csv.push_str(&format!(",{x}"));
            }
            csv.push('\n');
        }
        crate::output::write(path, &csv).map_err(failed)?;
    }
    let designs: Vec<serde_json::Value> = (columns.iter())
        .map(|(name, e)| {
            let mut d = design_json(p, e);
            if let Some(m) = d.as_object_mut() {
                m.insert("name".into(), name.as_str().into());
            }
            d
        })
        .collect();
    let json = serde_json::json!({
        "command": "optimize",
        "study": study_json(ss, p, &s.cycle),
        "searches": searches,
        "designs": designs,
        "wall_seconds": t0.elapsed().as_secs_f64(),
    });
    // The searches' ends: the columns after the start and the compared designs.
    let found = (columns.iter().skip(1 + req.compare_with.len()))
        .map(|(name, e)| Candidate {
            label: name.clone(),
            index: None,
            design: e.design.clone(),
            objective: e.objective,
        })
        .collect();
    Ok((Report { text: out, json }, found))
}

/// A search's iterates in JSON.
fn iterations_json(p: &Problem, hist: &[bfgs::Iterate]) -> Vec<serde_json::Value> {
    hist.iter().map(|it| iterate_json(p, it)).collect()
}

/// An iterate in JSON: its design's record, with the iteration, the counts so far and
/// the merit (what `optimize --format json` lists, and Python's `progress` is told).
pub fn iterate_json(p: &Problem, it: &bfgs::Iterate) -> serde_json::Value {
    let mut d = design_json(p, &it.eval);
    if let Some(m) = d.as_object_mut() {
        m.insert("iteration".into(), it.iteration.into());
        m.insert("evaluations".into(), it.evaluations.into());
        m.insert("trials".into(), it.trials.into());
        m.insert("merit".into(), serde_json::json!(it.merit));
    }
    d
}

/// An iterate told to the caller's `on_iterate`; a refusal stops the searches as `stop`
/// does (so `stop` must be given with `on_iterate`).
fn tell(req: &OptimizeRequest, p: &Problem, origin: Origin, it: &bfgs::Iterate) {
    if let Some(f) = &req.on_iterate {
        if !f(origin, p, it) {
            if let Some(stop) = &req.stop {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }
}

/// The model compiled, with the sensitivities to these parameters.
fn compile(ss: &StateSpace, sensitivities: Vec<usize>) -> Result<CompiledModel, Error> {
    CompiledModel::new(
        ss,
        &CompileOptions {
            sensitivities,
            ..Default::default()
        },
    )
    .map_err(|e| failed(e.to_string()))
}

/// How many of a sweep's best rows are simulated again as written when it searched
/// the backward evaluation and `verify` is not given.
pub const VERIFY_BACKWARD: usize = 10;

/// `run_sweep` on the model as loaded with `load` (`ss`), then, when that is a reduced
/// evaluation (`LoadOptions::reduced`), its `verify` best rows again with the model as
/// written (default: `VERIFY_BACKWARD` backward, none quasi-static), their verdicts in
/// the report. `verify` without a reduced evaluation is a usage error.
pub fn sweep_verified(
    ss: &StateSpace,
    req: &SweepRequest,
    load: &crate::model::LoadOptions,
    verify: Option<usize>,
) -> Result<(Report, Vec<Best>, Option<Verified>), Error> {
    if verify.is_some_and(|n| n > 0) && !load.reduced() {
        return Err(usage(
            "verify re-scores the best designs with the model as written: it needs --quasi-static or --backward (Python: quasi_static or backward=True)".into(),
        ));
    }
    let verify = verify.unwrap_or(if load.backward { VERIFY_BACKWARD } else { 0 });
    let (mut report, best) = run_sweep(ss, req)?;
    if verify == 0 || best.is_empty() {
        return Ok((report, best, None));
    }
    let written = as_written(&req.model_path, load)?;
    let found: Vec<Candidate> = best.iter().take(verify).map(Into::into).collect();
    let verified = self::verify(&written, &req.common, req.on_design.is_some(), &found)?;
    report.add_verified(&verified);
    Ok((report, best, Some(verified)))
}

/// `optimize` on the model as loaded with `load` (`ss`, from `file`), then, when that is
/// a reduced evaluation, its optima again with the model as written, their verdicts in
/// the report.
pub fn optimize_verified(
    ss: &StateSpace,
    req: &OptimizeRequest,
    file: &str,
    load: &crate::model::LoadOptions,
) -> Result<(Report, Option<Verified>), Error> {
    let (mut report, found) = optimize(ss, req)?;
    if !load.reduced() || found.is_empty() {
        return Ok((report, None));
    }
    let written = as_written(file, load)?;
    let verified = verify(&written, &req.common, req.on_iterate.is_some(), &found)?;
    report.add_verified(&verified);
    Ok((report, Some(verified)))
}

/// The model at `file` as written: forward, no storage held, `load`'s parameters.
fn as_written(file: &str, load: &crate::model::LoadOptions) -> Result<StateSpace, Error> {
    crate::model::derive(&crate::model::load(file, &load.as_written())?, false)
}

/// A sweep's report, and its best feasible designs (SI values, best first).
pub fn run_sweep(ss: &StateSpace, req: &SweepRequest) -> Result<(Report, Vec<Best>), Error> {
    let s = setup(ss, &req.common)?;
    let p = &s.problem;
    if let Some(v) = p.vars.iter().find(|v| v.step.is_none()) {
        return Err(usage(format!(
            "--var {}: a sweep needs a grid step (`NAME=LO..HI:STEP`)",
            v.name
        )));
    }
    let model = compile(ss, Vec::new())?;
    let ev = Evaluator {
        problem: p,
        model: &model,
        series: &s.series,
    };
    let signature = p.signature(&s.series);
    let total = p.grid_len();
    let mine = (total + req.shard.n - 1 - req.shard.k) / req.shard.n;
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = req.threads {
        // 100,000 idle workers spun on two cores for minutes before the first design.
        if !(1..=MAX_THREADS).contains(&n) {
            return Err(usage(format!(
                "--threads {n}: give 1 to {MAX_THREADS} threads (the machine has {})",
                std::thread::available_parallelism().map_or(1, |n| n.get())
            )));
        }
        // No more workers than designs to give them.
        b = b.num_threads(n.min(mine.max(1) as usize));
    }
    let pool = b.build().map_err(|e| failed(e.to_string()))?;
    eprintln!(
        "sweep: {} designs in the grid, {} in shard {}/{}, on {} threads",
        total,
        mine,
        req.shard.k,
        req.shard.n,
        pool.current_num_threads()
    );
    let o = sweep::Options {
        out: req.out.clone(),
        resume: req.resume,
        shard: req.shard,
        log_every: Duration::from_secs(10),
        on_design: req.on_design.clone(),
        stop: req.stop.clone(),
    };
    // Its failures are of files and sizes the command line named: usage, not the model.
    let sum = sweep::run(&ev, &signature, &o, &pool).map_err(usage)?;
    let mut out = format!(
        "{}: {} designs simulated in {:.1} s ({:.2} designs/s){}; {} of {} feasible{}; results in {}\n",
        ss.name,
        sum.simulated,
        sum.wall,
        sum.simulated as f64 / sum.wall.max(1e-9),
        if sum.resumed > 0 {
            format!(", {} resumed", sum.resumed)
        } else {
            String::new()
        },
        sum.feasible,
        sum.total,
        if sum.refused > 0 {
            format!(
                ", {} refused by the model's requirements and not run",
                sum.refused
            )
        } else {
            String::new()
        },
        req.out
    );
    let best: Vec<Best> = (sum.best.iter())
        .map(|(obj, i, row)| {
            let f: Vec<&str> = row.split(',').collect();
            let field = |k: usize| f.get(k).and_then(|x| x.parse().ok()).unwrap_or(f64::NAN);
            Best {
                index: *i,
                objective: *obj,
                design: (1..=p.vars.len()).map(field).collect(),
                eta: field(3 + p.vars.len()),
            }
        })
        .collect();
    out.push_str(&best_table(p, &best));
    let json = serde_json::json!({
        "command": "sweep",
        "study": study_json(ss, p, &s.cycle),
        "output": req.out,
        "designs_simulated": sum.simulated,
        "designs_resumed": sum.resumed,
        "designs": sum.total,
        "feasible": sum.feasible,
        "wall_seconds": sum.wall,
        "best": best.iter().map(|b| serde_json::json!({
            "index": b.index,
            "design": by_name(p, &b.design),
            "objective": b.objective,
            "eta_EE": b.eta,
        })).collect::<Vec<_>>(),
    });
    Ok((Report { text: out, json }, best))
}

/// A design a sweep found among its best.
#[derive(Clone, Debug)]
pub struct Best {
    pub index: u64,
    pub objective: f64,
    pub design: Vec<f64>,
    pub eta: f64,
}

/// A design a reduced evaluation found, to be simulated again as written: what it is
/// called in the report (`#123` for a sweep's row, `BFGS optimum`), its variables (SI)
/// and the reduced evaluation's objective.
pub struct Candidate {
    pub label: String,
    pub index: Option<u64>,
    pub design: Vec<f64>,
    pub objective: f64,
}

impl From<&Best> for Candidate {
    fn from(b: &Best) -> Candidate {
        Candidate {
            label: format!("#{}", b.index),
            index: Some(b.index),
            design: b.design.clone(),
            objective: b.objective,
        }
    }
}

/// The designs a reduced evaluation found (`sweep --quasi-static …` or `--backward`,
/// `optimize --backward`) simulated again with the model as written (`ss`: forward, no
/// storage held), beside the reduced evaluation's objective: the reduced one is for the
/// search, the model as written for the verdict, with the study's method and tolerances.
pub fn verify(
    ss: &StateSpace,
    common: &Common,
    quiet: bool,
    found: &[Candidate],
) -> Result<Verified, Error> {
    let s = setup(ss, common)?;
    let p = &s.problem;
    let model = compile(ss, Vec::new())?;
    let ev = Evaluator {
        problem: p,
        model: &model,
        series: &s.series,
    };
    let mut out = format!(
        "{} again with the model as written (forward, no storage held), {}:\n",
        match found.len() {
            1 => "the design found".to_string(),
            n => format!("the {n} best designs"),
        },
        common.options.method.name()
    );
    let mut full = Vec::with_capacity(found.len());
    let mut json = Vec::with_capacity(found.len());
    for c in found {
        if !quiet {
            eprintln!("verify: {}", c.label);
        }
        let e = ev.evaluate(&c.design, false, false);
        let mut line = format!(
            "  {:<12} searched {:.6}  as written {:.6}  ({:+.2e})",
            c.label,
            c.objective,
            e.objective,
            e.objective - c.objective
        );
        if e.feasible() {
            line.push_str("  feasible");
        } else {
            let why: Vec<&str> = (e.violations.iter().map(String::as_str))
                .chain(e.unusable())
                .collect();
            line.push_str(&format!("  infeasible: {}", why.join("; ")));
        }
        out.push_str(&line);
        out.push('\n');
        json.push(serde_json::json!({
            "label": c.label,
            "index": c.index,
            "searched_objective": c.objective,
            "as_written": design_json(p, &e),
        }));
        full.push(e);
    }
    Ok(Verified {
        text: out,
        full,
        json: json.into(),
    })
}

/// `verify`'s report: its text, each design's evaluation as written (in `found`'s
/// order), and the same in a study's JSON (`verified`: each design's label and index,
/// the reduced evaluation's objective and the record as written).
pub struct Verified {
    pub text: String,
    pub full: Vec<crate::design::Evaluation>,
    pub json: serde_json::Value,
}

fn best_table(p: &Problem, best: &[Best]) -> String {
    if best.is_empty() {
        return "no feasible design\n".into();
    }
    let mut s = String::from("best designs:\n");
    for b in best {
        let mut line = format!("  #{:<8} objective {:.6}", b.index, b.objective);
        for (v, &x) in p.vars.iter().zip(&b.design) {
            if !x.is_nan() {
                line.push_str(&format!("  {} = {}", v.name, v.show(x)));
            }
        }
        if !b.eta.is_nan() {
            line.push_str(&format!("  η_EE {:.2} %", 100.0 * b.eta));
        }
        s.push_str(&line);
        s.push('\n');
    }
    s
}

pub fn merge(inputs: &[String], out: &str) -> Result<Report, Error> {
    // Its failures are of the files the command line named: usage (exit 2), as a
    // sweep's are.
    let (n, best) = sweep::merge(inputs, out).map_err(usage)?;
    let json = serde_json::json!({
        "command": "merge",
        "inputs": inputs,
        "output": out,
        "designs": n,
        "best": best.iter().map(|(obj, i, _)| serde_json::json!({"index": i, "objective": obj})).collect::<Vec<_>>(),
    });
    let mut s = format!("merged {} files: {n} designs into {out}\n", inputs.len());
    if best.is_empty() {
        s.push_str("no feasible design\n");
    } else {
        s.push_str("best designs (index, objective):\n");
        for (obj, i, _) in best {
            s.push_str(&format!("  #{i:<8} {obj:.6}\n"));
        }
    }
    Ok(Report { text: s, json })
}
