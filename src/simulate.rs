//! `shhs simulate`: compile, load the input tables, integrate, write the CSV and the
//! summary. Failures keep what was computed: the CSV is written up to the failure and
//! marked incomplete.

use crate::cycle::Cycle;
use crate::error::Error;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Series, Simulation};
use shhs_compiler::equations::{StateKind, StateSpace};
use shhs_compiler::graph::fmt_num;
use shhs_compiler::units::Dim;
use shhs_runtime::table::Table;
use shhs_runtime::{integrate, Failure, Method, Options, Stats, Time};
use std::fmt::Write as _;
use std::time::Instant;

#[derive(Default)]
pub struct Request {
    /// Draw every output against time into this SVG file.
    pub plot: Option<String>,
    /// Drive the model's `cycle` input from this table instead of the one it names.
    pub cycle: Option<Cycle>,
    /// Add the energy audit (energy into every one-port element) and report its balance.
    pub audit: bool,
    pub t_end: Option<f64>,
    pub options: Options,
    pub csv: Option<String>,
    /// Write only the rows at the input tables' samples (and the first and last) to the
    /// CSV: what `simulate` does when a table drives the model and no `--every` is given.
    /// The run, its summary and its plot still use every step.
    pub csv_at_samples: bool,
    pub json: bool,
    /// The units the plot shows quantities in, where the user chose them (`--unit`).
    pub units: Vec<crate::plot::Override>,
}

/// The integrator of a run: the one asked for, else BDF forward and the midpoint rule
/// backward. The midpoint rule is the backward evaluation's only method, and only its.
pub fn method_for(asked: Option<Method>, backward: bool) -> Result<Method, Error> {
    match (asked, backward) {
        (None | Some(Method::Midpoint), true) => Ok(Method::Midpoint),
        (None, false) => Ok(Method::Bdf),
        // Their stages fall on the samples, where the imposed speed's slope jumps.
        (Some(_), true) => Err(Error::Usage("--backward steps from sample to sample with `--method midpoint`; the other methods evaluate at the samples, where the table's slope (the vehicle's acceleration) jumps".into())),
        // No error control: right for slow states at a cycle's samples only.
        (Some(Method::Midpoint), false) => Err(Error::Usage("`--method midpoint` takes one step per table sample with no error control: it is the backward evaluation's (`--backward`); forward, use bdf, rodas4 or dopri5".into())),
        (Some(m), false) => Ok(m),
    }
}

/// A run's or a study's tolerances, checked: both positive.
pub fn tolerances(rtol: f64, atol: f64) -> Result<(f64, f64), Error> {
    if !(rtol > 0.0 && atol > 0.0) {
        return Err(Error::Usage("--rtol and --atol must be positive".into()));
    }
    // A relative error of 100 % is no accuracy at all: the run would be noise (a study's
    // check as written gave a merit of 9.9e11 at --rtol 1).
    if !(rtol < 1.0) {
        return Err(Error::Usage(format!(
            "--rtol {rtol}: a relative tolerance must be below 1 (1e-6 is the default; 1e-3 is coarse)"
        )));
    }
    Ok((rtol, atol))
}

/// The tables an input column reads, in SI; `cycle` replaces the file of the input named
/// `cycle`.
pub fn load_series(ss: &StateSpace) -> Result<Vec<Series>, Error> {
    load_series_with(ss, None)
}

pub fn load_series_with(ss: &StateSpace, cycle: Option<&Cycle>) -> Result<Vec<Series>, Error> {
    let read = |path: &str| std::fs::read_to_string(path).map_err(|e| e.to_string());
    load_series_from(ss, cycle, &read)
}

/// `load_series_with`, the tables' texts from `read` (an FMU reads its own copies).
pub fn load_series_from(
    ss: &StateSpace,
    cycle: Option<&Cycle>,
    read: &dyn Fn(&str) -> Result<String, String>,
) -> Result<Vec<Series>, Error> {
    let mut cache: Vec<(String, Table)> = Vec::new();
    let mut out = Vec::new();
    let mut replaced = cycle.is_none();
    for u in &ss.inputs {
        let mut u = u.clone();
        // The `--cycle` file's own problems are the command line's (exit 2), the model's
        // tables the model's (exit 1).
        let mut err: fn(String) -> Error = Error::Model;
        let driven = cycle.filter(|_| u.name.split('.').next() == Some("cycle"));
        if let Some(c) = driven {
            u.path = c.path.clone();
            replaced = true;
            err = Error::Usage;
        }
        if !cache.iter().any(|(p, _)| p == &u.path) {
            let text = read(&u.path).map_err(|e| err(format!("cannot read `{}`: {e}", u.path)))?;
            let t = Table::parse(&text).map_err(|e| err(format!("{}: {e}", u.path)))?;
            cache.push((u.path.clone(), t));
        }
        let t = &cache
            .iter()
            .find(|(p, _)| p == &u.path)
            .expect("just loaded")
            .1;
        if let Some(c) = driven {
            map_cycle_columns(&mut u, c, t).map_err(Error::Usage)?;
        }
        let u = &u;
        let col = |name: &str| {
            t.column(name)
                .ok_or_else(|| err(format!("{}: no column `{name}`", u.path)))
        };
        let times: Vec<f64> = col(&u.time_column)?
            .iter()
            .map(|v| v * u.time_factor)
            .collect();
        if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
            return Err(err(format!(
                "{}:{}: the time column `{}` does not increase",
                u.path,
                t.lines[k + 1],
                u.time_column
            )));
        }
        let values: Vec<f64> = col(&u.column)?.iter().map(|v| v * u.factor).collect();
        out.push(Series { times, values });
    }
    if !replaced {
        return Err(Error::Usage(
            "--cycle: the model has no table input named `cycle` to drive".into(),
        ));
    }
    Ok(out)
}

/// The columns of a `--cycle` file that stand for the model's: those named on the
/// command line, else the model's own headers where the file has them, else headers
/// recognised by name and unit (`cycle::recognise`).
fn map_cycle_columns(
    u: &mut shhs_compiler::equations::InputInfo,
    c: &Cycle,
    t: &Table,
) -> Result<(), String> {
    // A header the file has, once: two columns of one name leave the choice unsaid.
    let has = |h: &str| match t.headers.iter().filter(|x| *x == h).count() {
        0 => Ok(false),
        1 => Ok(true),
        n => Err(format!("{n} columns are named `{h}`")),
    };
    let find = |given: &Option<crate::cycle::Column>, own: &str, own_factor: f64, dim: Dim| {
        if let Some(g) = given {
            return if has(&g.header)? {
                Ok((g.header.clone(), g.factor))
            } else {
                Err(format!("no column `{}`", g.header))
            };
        }
        if has(own)? {
            return Ok((own.to_string(), own_factor));
        }
        let k = crate::cycle::recognise(&t.headers, dim)?
            .ok_or_else(|| format!("no column of {dim} the model's `{own}` could be read from"))?;
        has(&k.header)?;
        Ok((k.header, k.factor))
    };
    let what = |e: String| {
        format!(
            "--cycle {}: {e} (its columns: {}); name them, e.g. `--cycle {}:time=t[s],speed=v[km/h]`",
            c.path,
            t.headers.iter().map(|h| format!("`{h}`")).collect::<Vec<_>>().join(", "),
            c.path
        )
    };
    let time = find(&c.time, &u.time_column, u.time_factor, Dim::new(0, 0, 1, 0)).map_err(what)?;
    (u.time_column, u.time_factor) = time;
    // The cycle's speed stands for the model's speed column; another column of the
    // model's cycle input (a grade) is read by its own header. A slope input (the
    // backward evaluation's acceleration) reads a column of its dimension times time.
    let column_dim = match u.slope {
        true => u.dim.mul(Dim::new(0, 0, 1, 0)),
        false => u.dim,
    };
    let given = if column_dim.same(Dim::new(1, 0, -1, 0)) {
        &c.speed
    } else {
        &None
    };
    let value = find(given, &u.column, u.factor, column_dim).map_err(what)?;
    (u.column, u.factor) = value;
    Ok(())
}

/// The energy audit at the end of a run, by top-level instance.
pub struct Audit {
    /// (group, energy into it), largest first.
    pub groups: Vec<(String, f64)>,
    /// Energy released by the elements that gave it (sources, emptied storages): the
    /// negative audits, as a positive number.
    pub delivered: f64,
    /// The sum of every audit: zero but for integration error.
    pub residual: f64,
}

impl Audit {
    pub fn of(ss: &StateSpace, x: &[f64]) -> Option<Audit> {
        let mut groups: Vec<(String, f64)> = Vec::new();
        let (mut delivered, mut residual, mut any) = (0.0, 0.0, false);
        for (s, v) in ss.states.iter().zip(x) {
            let StateKind::Audit { element } = s.kind else {
                continue;
            };
            any = true;
            let el = &ss.graph.elements[element as usize];
            residual += v;
            delivered += (-v).max(0.0);
            let g = el.name.split('.').next().unwrap_or(&el.name).to_string();
            match groups.iter_mut().find(|(n, _)| *n == g) {
                Some((_, e)) => *e += v,
                None => groups.push((g, *v)),
            }
        }
        groups.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()).then(a.0.cmp(&b.0)));
        any.then_some(Audit {
            groups,
            delivered,
            residual,
        })
    }
    pub fn relative(&self) -> f64 {
        self.residual.abs() / self.delivered.abs().max(1e-300)
    }
}

/// A state's unit as the CSV and the summary write it: energies in J (the dimension
/// alone cannot tell J from N·m).
pub fn unit_of(s: &shhs_compiler::equations::StateInfo) -> String {
    match s.kind {
        StateKind::Energy { .. } if s.dim.same(shhs_compiler::units::Dim::new(2, 1, -2, 0)) => {
            "J".to_string()
        }
        _ => s.dim.to_string(),
    }
}

/// The CSV header: time, states and outputs with their units.
fn header(ss: &StateSpace) -> String {
    let mut h = String::from("t [s]");
    for s in &ss.states {
        let _ = write!(h, ",{} [{}]", s.name, unit_of(s));
    }
    for o in &ss.outputs {
        let _ = write!(h, ",{} [{}]", o.name, o.dim);
    }
    h
}

/// Outputs the plot draws in one panel, as the paper's figures do: the speed followed
/// with the cycle's (Figure 7), the powers in and out (Figure 8).
const OVERLAID: [&[&str]; 2] = [&["v_ref", "v"], &["P_in", "P_out", "P_regen"]];

/// The energies Figure 9 sets side by side, where the model has them.
const FIGURE9: [&str; 4] = ["E_in", "E_out", "B_E", "R_E"];

/// `simulate --plot`: Figure 9's energies as bars where the model has them, then the
/// model's own outputs against time (its components' too if it has none of its own),
/// the paper's overlays in one panel each.
fn figure(
    ss: &StateSpace,
    t: &[f64],
    series: &[Vec<f64>],
    last: &[f64],
    units: &[crate::plot::Override],
) -> Result<String, String> {
    use crate::plot::{Bars, Multi, Section};
    let top = ss.outputs.iter().any(|o| !o.name.contains('.'));
    let shown: Vec<usize> = (0..ss.outputs.len())
        .filter(|&k| !top || !ss.outputs[k].name.contains('.'))
        .collect();
    let index = |name: &str| shown.iter().copied().find(|&k| ss.outputs[k].name == name);
    let mut panels: Vec<Multi> = Vec::new();
    let mut done = vec![false; ss.outputs.len()];
    for &k in &shown {
        if done[k] {
            continue;
        }
        let o = &ss.outputs[k];
        let unit = o.dim.to_string();
        // The overlay this output leads, with its members of the same unit.
        let group: Vec<usize> = (OVERLAID.iter())
            .find(|g| g.contains(&o.name.as_str()))
            .map(|g| {
                (g.iter().filter_map(|n| index(n)))
                    .filter(|&j| ss.outputs[j].dim.to_string() == unit && !done[j])
                    .collect()
            })
            .filter(|g: &Vec<usize>| g.len() > 1)
            .unwrap_or_else(|| vec![k]);
        for &j in &group {
            done[j] = true;
        }
        let names: Vec<&str> = group.iter().map(|&j| ss.outputs[j].name.as_str()).collect();
        let legend = |j: usize| {
            if group.len() > 1 {
                ss.outputs[j].name.clone()
            } else {
                String::new()
            }
        };
        panels.push(Multi::new(
            names.join(", "),
            unit,
            group
                .iter()
                .map(|&j| (legend(j), series[j].clone()))
                .collect(),
        ));
    }
    let mut sections = Vec::new();
    let energies: Vec<(&str, f64)> = (FIGURE9.iter())
        .filter_map(|n| {
            let i = ss
                .states
                .iter()
                .position(|s| s.name == *n && matches!(s.kind, StateKind::Energy { .. }))?;
            Some((*n, *last.get(i)?))
        })
        .collect();
    if energies.len() > 1 {
        sections.push(Section::Bars(Bars {
            name: "energy over the run (Figure 9)".into(),
            unit: "J".into(),
            groups: energies.iter().map(|(n, _)| n.to_string()).collect(),
            legend: vec![ss.name.clone()],
            values: vec![energies.iter().map(|(_, v)| *v).collect()],
        }));
    }
    sections.push(Section::Panels {
        axis: ("t".into(), "s".into()),
        x: t.to_vec(),
        panels,
    });
    crate::plot::figure(
        &format!("{} — outputs against time", ss.name),
        &sections,
        units,
    )
}

/// The quantities `simulate --plot` may show (name, SI unit): what `--unit` may name.
pub fn plotted(ss: &StateSpace) -> Vec<(&str, String)> {
    (ss.outputs
        .iter()
        .map(|o| (o.name.as_str(), o.dim.to_string())))
    .chain(FIGURE9.iter().map(|n| (*n, "J".to_string())))
    .collect()
}

/// What `simulate -o OUT.csv` writes beside it as `OUT.csv.json`: the summary of
/// `--format json` with the table's columns (name, unit, what each is) and row count.
pub fn csv_sidecar(ss: &StateSpace, o: &Outcome, method: Method, csv: &str) -> String {
    // Name, unit and kind of each column, in the table's order; the headers are the
    // table's own.
    let named = std::iter::once(("t".to_string(), "s".to_string(), "time"))
        .chain(
            ss.states
                .iter()
                .map(|s| (s.name.clone(), unit_of(s), "state")),
        )
        .chain((ss.outputs.iter()).map(|o| (o.name.clone(), o.dim.to_string(), "output")));
    let headers = csv.lines().next().unwrap_or_default().split(',');
    let columns: Vec<serde_json::Value> = (named.zip(headers))
        .map(|((name, unit, kind), header)| {
            serde_json::json!({"name": name, "unit": unit, "header": header, "kind": kind})
        })
        .collect();
    let mut v = summary_json(ss, o, method);
    if let Some(m) = v.as_object_mut() {
        m.insert("command".into(), "simulate".into());
        m.insert("format".into(), "shhs simulate v1".into());
        m.insert("rows".into(), csv.lines().count().saturating_sub(1).into());
        m.insert("columns".into(), columns.into());
    }
    format!("{v:#}\n")
}

/// Why a run cannot set `name`: a value that sets a dimension is fixed when the model is
/// compiled (given when it is loaded, it is taken); anything else is no parameter.
pub fn not_settable(ss: &StateSpace, name: &str) -> String {
    if (ss.graph.params.iter()).any(|p| p.fixed && p.name == name) {
        return format!(
            "`{name}` is an exponent of a quantity with a unit, so its value sets a dimension and is fixed when model `{}` is compiled: give it when the model is loaded (`--set {name}=…`, `shhs.load(…, set={{\"{name}\": …}})`)",
            ss.name
        );
    }
    format!(
        "`{name}` is not a parameter of model `{}` that a run can set",
        ss.name
    )
}

/// The inputs whose tables begin after the run's start or end before its end, by name
/// (the backward evaluation's speed and its slope are one), with the tables' spans.
fn uncovered(ss: &StateSpace, series: &[Series], t_end: f64) -> Vec<(String, f64, f64)> {
    let mut out: Vec<(String, f64, f64)> = Vec::new();
    let slack = 1e-12 * t_end.abs().max(1.0);
    for (u, s) in ss.inputs.iter().zip(series) {
        let (Some(&first), Some(&last)) = (s.times.first(), s.times.last()) else {
            continue;
        };
        let short = first > slack || last < t_end - slack;
        if short && !out.iter().any(|(name, ..)| name == &u.name) {
            out.push((u.name.clone(), first, last));
        }
    }
    out
}

/// The end of a run when none is asked for: the end of the input tables, else 10 s. A
/// usage error where the tables end where the run starts or before (one sample at 0 s),
/// which would be a run of no time reported as complete.
pub fn default_t_end(series: &[Series]) -> Result<f64, Error> {
    let last = series
        .iter()
        .filter_map(|s| s.times.last().copied())
        .fold(f64::NEG_INFINITY, f64::max);
    if !last.is_finite() {
        return Ok(10.0);
    }
    if last <= 0.0 {
        return Err(Error::Usage(format!(
            "the input tables end at t = {} s, where a run starts (0 s) or before: give --t-end, or a table whose times go on past 0 s",
            shhs_compiler::graph::fmt_num(last)
        )));
    }
    Ok(last)
}

/// A model's `limit` read over a run.
#[derive(Clone, Debug, PartialEq)]
pub struct LimitVerdict {
    /// As written: `max(p_acc) <= 40 MPa`.
    pub text: String,
    /// What it read (SI), in `unit`, and when.
    pub value: f64,
    pub unit: String,
    pub at: f64,
    pub holds: bool,
}

pub struct Outcome {
    /// The trace miss, RMS and largest |v_ref − v| over the recorded points, where the
    /// model has outputs `v_ref` and `v` (a vehicle following a cycle).
    pub trace: Option<(f64, f64)>,
    /// The backward evaluation's samples where the powertrain fell short of the cycle.
    pub shortfall: Option<Shortfall>,
    /// The backward evaluation's held storages that settled slower than the steps
    /// (`held`); `None` where nothing is held.
    pub slow_holds: Option<Vec<crate::held::SlowHold>>,
    /// The maps read beyond their grids over the recorded run, by axis (`off_grid`).
    pub off_grid: Vec<crate::off_grid::OffGrid>,
    /// The inputs whose tables do not span the run: (name, the table's first and last
    /// time). Beyond its table an input holds its end value.
    pub uncovered: Vec<(String, f64, f64)>,
    /// The model's own `limit`s over the recorded run.
    pub limits: Vec<LimitVerdict>,
    pub stats: Stats,
    pub failure: Option<Failure>,
    pub wall: f64,
    pub compile: f64,
    pub t_end: f64,
    /// The table that drove the model's `cycle` input (`--cycle`'s, else the model's own).
    pub cycle: Option<String>,
    pub final_x: Vec<f64>,
    /// The recorded times, and each output (`ss.outputs` order) and state at them.
    pub times: Vec<f64>,
    pub outputs: Vec<Vec<f64>>,
    pub states: Vec<Vec<f64>>,
}

/// Where the backward evaluation's powertrain could not give what the cycle takes: the
/// demand saturated at the end of its range, leaving the followed junction short of
/// effort. A step at rest (the imposed flow zero at both its ends) does not count: a
/// friction law regularised about zero speed holds nothing at exactly zero, and the
/// vehicle that needs no motion misses none.
#[derive(Clone, Debug, PartialEq)]
pub struct Shortfall {
    /// The length of the steps whose evaluation inside them was short, summed.
    pub seconds: f64,
    /// Where the first of them begins.
    pub first: f64,
    /// The largest shortfall (effort, SI, signed: positive is traction missing), and the
    /// middle of its step.
    pub worst: f64,
    pub at: f64,
    /// The effort's unit.
    pub unit: String,
    /// The backward analogue of the RMS trace miss, where the study names the vehicle's
    /// `mass`: the speed a vehicle of that mass loses while short, ∫ shortfall / mass dt
    /// over each run of short steps, taken as regained when the run ends (as a driver
    /// catches up once the powertrain can give more), its RMS over the whole run (m/s).
    /// An estimate: the vehicle that falls behind needs less than the cycle asks (less
    /// drag), so over long runs it overstates the miss, and the catching up it leaves
    /// out understates it.
    pub lost_rms: Option<f64>,
}

impl Shortfall {
    /// From the recorded times, the imposed flow at them (the output `follow.flow`) and
    /// every solve's (t, shortfall) during the run (`Simulation::record_shortfalls`):
    /// each step is short where the integrator's last evaluation inside it was (the
    /// midpoint rule evaluates only there). `mass` gives `lost_rms`.
    pub fn of(
        ss: &StateSpace,
        times: &[f64],
        flow: Option<&[f64]>,
        evaluated: &[(f64, f64)],
        mass: Option<f64>,
    ) -> Shortfall {
        let moving =
            |r: usize| flow.is_none_or(|v| v[r] != 0.0 || v.get(r + 1).is_some_and(|v| *v != 0.0));
        let mut s = Shortfall {
            seconds: 0.0,
            first: f64::NAN,
            worst: 0.0,
            at: f64::NAN,
            unit: (ss.graph.backward)
                .and_then(|b| ss.graph.elements[b.source as usize].domain)
                .map(|d| d.dim(shhs_compiler::expr::Var::Effort).to_string())
                .unwrap_or_default(),
            lost_rms: None,
        };
        let (mut lost, mut lost_sq) = (0.0, 0.0);
        let mut e = evaluated.iter().peekable();
        for r in 0..times.len().saturating_sub(1) {
            let (t0, t1) = (times[r], times[r + 1]);
            let mut f = 0.0f64;
            while let Some(&&(t, v)) = e.peek() {
                if t >= t1 {
                    break;
                }
                if t > t0 && v.abs() > f.abs() {
                    f = v;
                }
                e.next();
            }
            if f == 0.0 || !moving(r) {
                lost = 0.0;
                continue;
            }
            if let Some(m) = mass {
                // f is the step's middle's: the speed lost is exact for a linear f; its
                // square by the trapezoidal rule.
                let next = lost + f * (t1 - t0) / m;
                lost_sq += 0.5 * (lost * lost + next * next) * (t1 - t0);
                lost = next;
            }
            s.seconds += t1 - t0;
            if s.first.is_nan() {
                s.first = t0;
            }
            if f.abs() > s.worst.abs() {
                (s.worst, s.at) = (f, 0.5 * (t0 + t1));
            }
        }
        let span = match (times.first(), times.last()) {
            (Some(a), Some(b)) if b > a => b - a,
            _ => f64::NAN,
        };
        s.lost_rms = mass.map(|_| (lost_sq / span).sqrt());
        s
    }

    /// The mass `lost_rms` is reckoned with: the parameter the model's
    /// `study(mass = …)` names, at its value in `params`.
    pub fn mass(ss: &StateSpace, params: &[f64]) -> Option<f64> {
        let m = ss.graph.study.as_ref()?.mass? as usize;
        let k = ss.param_index(&ss.graph.params[m].name)?;
        params.get(k).copied().filter(|m| *m > 0.0)
    }

    /// The imposed flow's output (`follow.flow`), if the model is backward.
    pub fn flow_output(ss: &StateSpace) -> Option<usize> {
        let name = format!("{}.flow", shhs_compiler::BACKWARD_SOURCE);
        ss.outputs.iter().position(|o| o.name == name)
    }
}

/// The most values (rows × columns) a run keeps for its CSV, plots and summary: 1.6 GB.
pub const MAX_VALUES: f64 = 2e8;

/// Simulate; the outcome, the CSV text (empty unless `req.csv` asks for one) and the SVG.
pub fn run(ss: &StateSpace, req: &Request) -> Result<(Outcome, String, Option<String>), Error> {
    let t0 = Instant::now();
    let model = CompiledModel::new(ss, &CompileOptions::default())
        .map_err(|e| Error::Model(e.to_string()))?;
    let compile = t0.elapsed().as_secs_f64();
    let mut ran = run_compiled(ss, &model, req, &[])?;
    ran.0.compile = compile;
    Ok(ran)
}

/// `run` on a model compiled once (from `ss`), with these parameters set first (SI, by
/// name: the independent parameters of `ss.params`), so that repeated runs do not
/// compile again.
pub fn run_compiled(
    ss: &StateSpace,
    model: &CompiledModel,
    req: &Request,
    set: &[(String, f64)],
) -> Result<(Outcome, String, Option<String>), Error> {
    let series = load_series_with(ss, req.cycle.as_ref())?;
    let t_end = match req.t_end {
        Some(t) => t,
        None => default_t_end(&series)?,
    };
    // Refused before it runs: a grid of 1e15 rows grew to 16 GB before writing one.
    if let Some(dt) = req.options.every {
        let rows = (t_end / dt).floor() + 1.0;
        let columns = (1 + ss.states.len() + ss.outputs.len()) as f64;
        if rows * columns > MAX_VALUES {
            return Err(Error::Usage(format!(
                "--every {} s over {} s is {rows:.3e} rows of {columns} values, more than the {MAX_VALUES:.0e} values a run keeps: take a coarser --every or a shorter --t-end",
                shhs_compiler::graph::fmt_num(dt),
                shhs_compiler::graph::fmt_num(t_end)
            )));
        }
    }
    let mut samples: Vec<f64> = if req.csv_at_samples {
        series
            .iter()
            .flat_map(|s| s.times.iter().copied())
            .collect()
    } else {
        Vec::new()
    };
    samples.sort_by(f64::total_cmp);
    samples.dedup();
    let uncovered = uncovered(ss, &series, t_end);
    let mut sim = Simulation::new(&model, series).map_err(Error::Model)?;
    (req.options.supported_by(&sim)).map_err(|u| Error::Usage(u.to_string()))?;
    for (name, value) in set {
        if !sim.set(name, *value) {
            return Err(Error::Usage(not_settable(ss, name)));
        }
    }
    // Values given at run time meet the model's requirements as its own do.
    if let Some(why) = ss.refusal(sim.params()) {
        return Err(Error::Model(why));
    }
    // The audit watches the run; it does not steer it.
    sim.leave_out_audit();
    let mut x = sim.initial();
    let mut rows: Vec<(f64, Vec<f64>)> = Vec::new();
    let start = Instant::now();
    sim.record_shortfalls(ss.demand.is_some());
    sim.record_settling(ss.demand.is_some());
    let result = integrate(&mut sim, 0.0, t_end, &mut x, &req.options, &mut |t, x| {
        rows.push((t, x.to_vec()))
    });
    let evaluated = sim.record_shortfalls(false);
    let settling = sim.record_settling(false);
    let wall = start.elapsed().as_secs_f64();
    let (stats, mut failure) = match result {
        Ok(s) => (s, None),
        Err(f) => (f.stats, Some(f)),
    };
    let mut out = vec![0.0; ss.outputs.len()];
    let mut series: Vec<Vec<f64>> = vec![Vec::with_capacity(rows.len()); ss.outputs.len()];
    // An output that is not a number, from the first row on (an over-filled
    // accumulator's pressure, `0/0`, a zero resistance across a source), ends the results
    // there, as a failure: the states alone may not show it when nothing reads it back.
    let mut cut = rows.len();
    let mut reach = crate::off_grid::Reach::new(model);
    let mut args = vec![0.0; reach.args()];
    for (r, (t, x)) in rows.iter().enumerate() {
        let res = sim.outputs_and_map_args(*t, x, &mut out, &mut args);
        let ok = res.is_ok();
        if ok {
            reach.observe(*t, &args);
        }
        for (k, v) in out.iter().enumerate() {
            series[k].push(if ok { *v } else { f64::NAN });
        }
        if !(ok && out.iter().all(|v| v.is_finite())) {
            let k = out.iter().position(|v| !v.is_finite()).unwrap_or(0);
            let what = match (res, ss.outputs.get(k)) {
                (Err(e), _) => format!("the outputs could not be evaluated: {}", e.message),
                (Ok(()), Some(o)) => format!("output `{}` became {}", o.name, out[k]),
                (Ok(()), None) => "the outputs could not be evaluated".to_string(),
            };
            failure = Some(Failure {
                kind: shhs_runtime::FailureKind::Invalid(what),
                t: *t,
                state: None,
                stats,
            });
            cut = r + 1;
            break;
        }
    }
    // Numbers to text cost as much as a tenth of a run: only for a CSV asked for.
    let mut csv = String::new();
    if req.csv.is_some() {
        csv = header(ss);
        csv.push('\n');
        // The rows written, at the samples if asked: the integrator stops at every
        // sample, so each is a row; a cursor walks the sorted samples beside the rows.
        let mut next_sample = 0usize;
        let mut written = |r: usize, t: f64| {
            if samples.is_empty() || r == 0 || r + 1 == cut {
                return true;
            }
            while next_sample < samples.len() && samples[next_sample] < t {
                next_sample += 1;
            }
            let hit = next_sample < samples.len() && samples[next_sample] == t;
            next_sample += usize::from(hit); // one row per sample
            hit
        };
        for (r, (t, x)) in rows[..cut].iter().enumerate() {
            if !written(r, *t) {
                continue;
            }
            let _ = write!(csv, "{t}");
            for v in x {
                let _ = write!(csv, ",{v}");
            }
            for column in &series {
                let _ = write!(csv, ",{}", column[r]);
            }
            csv.push('\n');
        }
    }
    // The trace miss, from the speeds the model's `study(speed = …, reference = …)` names.
    let roles = ss.graph.study.as_ref();
    let speeds = roles.and_then(|s| Some((s.reference? as usize, s.speed? as usize)));
    let trace = match speeds {
        Some((r, v)) if cut > 1 => {
            let e: Vec<f64> = (0..cut).map(|k| series[r][k] - series[v][k]).collect();
            let (mut sq, mut worst) = (0.0, 0.0f64);
            for k in 1..cut {
                let dt = rows[k].0 - rows[k - 1].0;
                sq += 0.5 * dt * (e[k] * e[k] + e[k - 1] * e[k - 1]);
                worst = worst.max(e[k].abs());
            }
            let span = (rows[cut - 1].0 - rows[0].0).max(1e-300);
            Some(((sq / span).sqrt(), worst))
        }
        _ => None,
    };
    let times: Vec<f64> = rows[..cut].iter().map(|(t, _)| *t).collect();
    let shortfall = ss.demand.map(|_| {
        let flow = Shortfall::flow_output(ss).map(|k| &series[k][..]);
        let mass = Shortfall::mass(ss, sim.params());
        Shortfall::of(ss, &times, flow, &evaluated, mass)
    });
    let limits = (ss.graph.limits.iter())
        .filter_map(|l| {
            let l = crate::design::problem::Limit::from(l);
            let (value, k) = l.read(&series[l.output][..cut])?;
            Some(LimitVerdict {
                holds: l.holds(value),
                unit: ss.outputs[l.output].dim.to_string(),
                text: l.text,
                value,
                at: times[k],
            })
        })
        .collect();
    let held = ss.unknowns.iter().any(|u| u.held.is_some());
    let slow_holds =
        (ss.demand.is_some() && held).then(|| crate::held::slow_holds(ss, &times, &settling));
    let states: Vec<Vec<f64>> = (0..ss.states.len())
        .map(|i| rows[..cut].iter().map(|(_, x)| x[i]).collect())
        .collect();
    let plot = (req.plot.as_ref())
        .map(|_| {
            figure(
                ss,
                &times,
                &series,
                &rows[cut.saturating_sub(1)].1,
                &req.units,
            )
        })
        .transpose()
        .map_err(Error::Model)?;
    Ok((
        Outcome {
            // Zero by construction when the speed is imposed.
            trace: trace.filter(|_| ss.graph.backward.is_none()),
            shortfall,
            slow_holds,
            off_grid: reach.off_grid(),
            uncovered,
            limits,
            stats,
            failure,
            wall,
            compile: 0.0,
            t_end,
            cycle: (req.cycle.as_ref().map(|c| c.path.clone())).or_else(|| {
                (ss.inputs.iter())
                    .find(|u| u.name.split('.').next() == Some("cycle"))
                    .map(|u| u.path.clone())
            }),
            // The summary's energies are the last valid row's.
            final_x: if cut < rows.len() {
                rows[cut - 1].1.clone()
            } else {
                x
            },
            times,
            outputs: series,
            states,
        },
        csv,
        plot,
    ))
}

/// The failure in words, naming the state and the element it belongs to.
pub fn describe_failure(ss: &StateSpace, f: &Failure) -> String {
    let mut s = f.to_string();
    if let shhs_runtime::FailureKind::Chattering(k) = f.kind {
        // Which switch: its zero-crossing function, in the model's names.
        let mut ss = ss.clone();
        if let Some(&g) = ss.conditions().get(k) {
            let _ = write!(s, "; the switch is where `{}` crosses 0", ss.show(g));
        }
    }
    let n = ss.states.len().max(1);
    if let Some((i, st)) = f.state.and_then(|i| Some((i, ss.states.get(i % n)?))) {
        // Beyond the states: a forward sensitivity of state i mod n (`Sensitivity`).
        if i < n {
            let _ = write!(s, "; state `{}` ({})", st.name, st.meaning);
        } else {
            let _ = write!(
                s,
                "; the sensitivity of state `{}` to design parameter {}",
                st.name,
                i / n
            );
        }
    }
    s
}

/// Fuel over a run, from a model's `fuel` integral (a mass) and `distance` (a length).
/// The fuel's density and CO2 per mass are the parameters `rho_fuel` and `co2_fuel` if the
/// model has them, else gasoline's: 0.745 kg/L, and 3.17 kg CO2 per kg (86.5 % carbon by
/// mass, all burnt to CO2: 0.865 · 44/12).
#[derive(Clone, Copy, Debug)]
pub struct Fuel {
    pub kg: f64,
    pub l_per_100km: f64,
    pub co2_g_per_km: f64,
    /// Fuel over the prime mover's work `E_in`, where the model has it.
    pub bsfc_g_per_kwh: Option<f64>,
}

/// The value in `x` of the model's integral (`energy`) `name`, with its dimension.
pub fn integral(ss: &StateSpace, x: &[f64], name: &str) -> Option<(f64, Dim)> {
    ss.states
        .iter()
        .zip(x)
        .find(|(s, _)| s.name == name && matches!(s.kind, StateKind::Energy { .. }))
        .map(|(s, v)| (*v, s.dim))
}

impl Fuel {
    pub fn of(ss: &StateSpace, x: &[f64]) -> Option<Fuel> {
        let integral = |name: &str, dim: Dim| {
            integral(ss, x, name)
                .filter(|(_, d)| d.same(dim))
                .map(|(v, _)| v)
        };
        let kg = integral("fuel", Dim::new(0, 1, 0, 0))?;
        let metres = integral("distance", Dim::new(1, 0, 0, 0))?;
        let param = |name: &str, default: f64| {
            ss.params
                .iter()
                .find(|p| p.name == name)
                .map_or(default, |p| p.value)
        };
        let rho = param("rho_fuel", 745.0);
        let co2 = param("co2_fuel", 3.17);
        let km = metres.max(1e-9) / 1e3;
        let e_in = integral("E_in", Dim::new(2, 1, -2, 0));
        Some(Fuel {
            kg,
            l_per_100km: kg / rho * 1e3 / km * 100.0,
            co2_g_per_km: kg * co2 * 1e3 / km,
            bsfc_g_per_kwh: e_in.filter(|e| *e > 0.0).map(|e| kg * 1e3 / (e / 3.6e6)),
        })
    }
}

/// A run's summary in JSON, the one record of every command's `--format json` that
/// reports simulations (`simulate` prints it, `compare` lists one per model and cycle):
/// the run's settings, counts and results.
pub fn summary_json(ss: &StateSpace, o: &Outcome, method: Method) -> serde_json::Value {
    let fuel = Fuel::of(ss, &o.final_x);
    let audit = Audit::of(ss, &o.final_x);
    let energies = final_integrals(ss, o);
    let ratios = figure9_ratios(&energies);
    let mut e = serde_json::Map::new();
    for (n, v, _) in &energies {
        e.insert(n.clone(), serde_json::json!(v));
    }
    let mut r = serde_json::Map::new();
    for (n, v) in &ratios {
        r.insert(
            n.split(' ').next().unwrap_or(n).to_string(),
            serde_json::json!(v),
        );
    }
    serde_json::json!({
        "model": ss.name,
        "cycle": o.cycle,
        "method": method.name(),
        "t_end": o.t_end,
        "complete": o.failure.is_none(),
        "failure": o.failure.as_ref().map(|f| describe_failure(ss, f)),
        "steps": o.stats.steps,
        "rejected_steps": o.stats.rejected,
        "rhs_evaluations": o.stats.rhs,
        "jacobian_evaluations": o.stats.jacobians,
        "factorizations": o.stats.factorizations,
        "compile_seconds": o.compile,
        "wall_seconds": o.wall,
        "final_integrals_SI": e,
        "ratios": r,
        "fuel": fuel.map(|f| serde_json::json!({
            "kg": f.kg,
            "l_per_100km": f.l_per_100km,
            "co2_g_per_km": f.co2_g_per_km,
            "mean_bsfc_g_per_kwh": f.bsfc_g_per_kwh,
        })),
        "trace_miss_m_per_s": o.trace.map(|(rms, max)| serde_json::json!({"rms": rms, "max": max})),
        "shortfall": o.shortfall.as_ref().map(|f| serde_json::json!({
            "seconds": f.seconds,
            "first_s": (f.seconds > 0.0).then_some(f.first),
            "worst": f.worst,
            "worst_at_s": (f.seconds > 0.0).then_some(f.at),
            "unit": f.unit,
            "speed_lost_rms_m_per_s": f.lost_rms,
        })),
        "limits": o.limits.iter().map(|l| serde_json::json!({
            "limit": l.text,
            "holds": l.holds,
            "value_SI": l.value,
            "at_s": l.at,
        })).collect::<Vec<_>>(),
        "inputs_beyond_their_tables": o.uncovered.iter().map(|(name, first, last)| serde_json::json!({
            "input": name,
            "table_s": [first, last],
        })).collect::<Vec<_>>(),
        "maps_off_grid": o.off_grid.iter().map(|g| serde_json::json!({
            "map": g.map,
            "axis": g.axis,
            "unit": g.dim.to_string(),
            "grid_SI": [g.grid.0, g.grid.1],
            "seconds": g.seconds,
            "furthest_SI": g.furthest,
            "at_s": g.at,
        })).collect::<Vec<_>>(),
        "held_too_slow": o.slow_holds.as_ref().map(|list| list.iter().map(|h| serde_json::json!({
            "element": h.element,
            "seconds": h.seconds,
            "longest_settling_s": h.longest,
            "at_s": h.at,
        })).collect::<Vec<_>>()),
        "audit": audit.as_ref().map(|a| serde_json::json!({
            "groups_J": a.groups.iter().map(|(g, v)| (g.clone(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
            "delivered_J": a.delivered,
            "residual_J": a.residual,
            "residual_relative": a.relative(),
        })),
    })
}

/// The energies (and other integrals) at the end: name, value, unit.
fn final_integrals(ss: &StateSpace, o: &Outcome) -> Vec<(String, f64, String)> {
    (ss.states.iter().zip(&o.final_x))
        .filter(|(s, _)| matches!(s.kind, StateKind::Energy { .. }))
        .map(|(s, v)| (s.name.clone(), *v, unit_of(s)))
        .collect()
}

/// Figure 9's ratios, where the model has its energies: `eta_EE = E_out/E_in`, ….
fn figure9_ratios(energies: &[(String, f64, String)]) -> Vec<(&'static str, f64)> {
    let energy = |name: &str| energies.iter().find(|(n, _, _)| n == name).map(|e| e.1);
    let mut ratios = Vec::new();
    if let (Some(i), Some(o)) = (energy("E_in"), energy("E_out")) {
        ratios.push(("eta_EE = E_out/E_in", o / i));
    }
    if let (Some(r), Some(b)) = (energy("R_E"), energy("B_E")) {
        ratios.push(("eta_RE = R_E/B_E", r / b));
    }
    ratios
}

pub fn summary(ss: &StateSpace, o: &Outcome, method: Method, json: bool) -> String {
    if json {
        let mut v = summary_json(ss, o, method);
        if let Some(m) = v.as_object_mut() {
            m.insert("command".into(), "simulate".into());
        }
        return format!("{v:#}\n");
    }
    let fuel = Fuel::of(ss, &o.final_x);
    let audit = Audit::of(ss, &o.final_x);
    let energies = final_integrals(ss, o);
    let ratios = figure9_ratios(&energies);
    let mut s = String::new();
    let status = match &o.failure {
        None => "complete".to_string(),
        Some(f) => format!("FAILED — {}", describe_failure(ss, f)),
    };
    match &o.failure {
        None => {
            let _ = writeln!(
                s,
                "{}: simulated to t = {} s with {} ({status})",
                ss.name,
                Time(o.t_end),
                method.name()
            );
        }
        Some(f) => {
            let _ = writeln!(
                s,
                "{}: stopped at t = {} s of {} s with {} ({status})",
                ss.name,
                Time(f.t),
                Time(o.t_end),
                method.name()
            );
        }
    }
    let st = &o.stats;
    let _ = writeln!(
        s,
        "  steps {} (rejected {}), rhs evaluations {}, Jacobians {}, factorizations {}",
        st.steps, st.rejected, st.rhs, st.jacobians, st.factorizations
    );
    let _ = writeln!(
        s,
        "  compile {:.1} ms, integrate {:.1} ms",
        o.compile * 1e3,
        o.wall * 1e3
    );
    for (n, v, unit) in &energies {
        let _ = writeln!(s, "  {n} = {v:.6e} {unit}");
    }
    for (n, v) in &ratios {
        let _ = writeln!(s, "  {n} = {:.2} %", 100.0 * v);
    }
    if let Some(f) = fuel {
        let bsfc = f
            .bsfc_g_per_kwh
            .map_or(String::new(), |b| format!("; mean BSFC {b:.0} g/kWh"));
        let _ = writeln!(
            s,
            "  fuel {:.1} g: {:.2} L/100 km, {:.0} g CO2/km{bsfc}",
            f.kg * 1e3,
            f.l_per_100km,
            f.co2_g_per_km
        );
    }
    if let Some((rms, max)) = o.trace {
        // EPA's tolerance for following a cycle is ±2 mph (0.894 m/s).
        let _ = writeln!(
            s,
            "  trace miss: RMS {rms:.3} m/s, largest {max:.3} m/s (EPA's tolerance ±0.894 m/s)"
        );
    }
    if let Some(f) = &o.shortfall {
        let _ = if f.seconds > 0.0 {
            writeln!(
                s,
                "  short of the cycle for {} s from t = {} s: the demand saturated; the largest shortfall {:.4e} {} at t = {} s",
                fmt_num(f.seconds),
                fmt_num(f.first),
                f.worst,
                f.unit,
                fmt_num(f.at)
            )
        } else {
            writeln!(
                s,
                "  follows the cycle throughout: the demand stayed inside its range"
            )
        };
    }
    for (name, first, last) in &o.uncovered {
        let _ = writeln!(
            s,
            "  note: `{name}`'s table spans {} to {} s of the run's 0 to {} s; outside it, it holds its end value",
            fmt_num(*first),
            fmt_num(*last),
            fmt_num(o.t_end)
        );
    }
    for g in &o.off_grid {
        let _ = writeln!(
            s,
            "  warning: {g}: the figures that read it there are the edge's, not the component's; extend the map's data, or keep the design inside it"
        );
    }
    let broken: Vec<&LimitVerdict> = o.limits.iter().filter(|l| !l.holds).collect();
    let _ = match o.limits.len() {
        0 => Ok(()),
        _ if !broken.is_empty() => Ok(()),
        1 => writeln!(s, "  the model's limit holds"),
        n => writeln!(s, "  the model's {n} limits hold"),
    };
    for l in broken {
        let _ = writeln!(
            s,
            "  limit {} does not hold: {:.4e} {} at t = {} s",
            l.text,
            l.value,
            l.unit,
            fmt_num(format!("{:.5e}", l.at).parse().unwrap_or(l.at))
        );
    }
    for h in o.slow_holds.iter().flatten() {
        let _ = writeln!(
            s,
            "  warning: {h}: there it would not reach the equilibrium it is given, and the backward figures that depend on it do not hold; run the model as written (without --backward) for them"
        );
    }
    if let Some(a) = audit {
        let _ = writeln!(
            s,
            "energy audit (into each group; negative where it was given out):"
        );
        for (g, v) in &a.groups {
            let _ = writeln!(
                s,
                "  {g:<16} {:>14.1} J  {:>6.2} %",
                v,
                100.0 * v / a.delivered.max(1e-300)
            );
        }
        let _ = writeln!(
            s,
            "  balance: delivered {:.1} J, residual {:.3e} J ({:.2e} of delivered)",
            a.delivered,
            a.residual,
            a.relative()
        );
    }
    s
}
