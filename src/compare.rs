//! `shhs compare MODEL… --cycle udds --cycle hwfet`: every model over every cycle, one
//! table of what each powertrain spends and delivers (energies, efficiencies, fuel, trace
//! miss) and one SVG: the fuel and the input energy as bars per cycle and model, and the
//! output power against time (the paper's Figure 2 comparison) per cycle.

use crate::error::Error;
use crate::simulate::{Fuel, Outcome};
use shhs_compiler::equations::StateSpace;
use std::fmt::Write as _;

/// One model over one cycle.
pub struct Row {
    pub model: String,
    pub cycle: String,
    pub e_in: Option<f64>,
    pub e_out: Option<f64>,
    pub eta_ee: Option<f64>,
    pub eta_re: Option<f64>,
    pub fuel: Option<Fuel>,
    pub trace: Option<(f64, f64)>,
    /// Where the simulation stopped, if it did not finish; the numbers are then up to there.
    pub failure: Option<String>,
    /// `P_out` (or, where a model has none, nothing) against time.
    pub power: Option<(Vec<f64>, Vec<f64>)>,
    /// The run's record, as `simulate --format json` prints it.
    pub run: serde_json::Value,
}

impl Row {
    pub fn of(
        ss: &StateSpace,
        cycle: &str,
        o: &Outcome,
        method: shhs_runtime::Method,
        failure: Option<String>,
    ) -> Row {
        let integral = |name: &str| crate::simulate::integral(ss, &o.final_x, name).map(|(v, _)| v);
        let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) if b > 0.0 => Some(a / b),
            _ => None,
        };
        let (e_in, e_out) = (integral("E_in"), integral("E_out"));
        let power = ss
            .outputs
            .iter()
            .position(|o| o.name == "P_out")
            .map(|k| (o.times.clone(), o.outputs[k].clone()));
        Row {
            model: ss.name.clone(),
            cycle: cycle.to_string(),
            e_in,
            e_out,
            eta_ee: ratio(e_out, e_in),
            eta_re: ratio(integral("R_E"), integral("B_E")),
            fuel: Fuel::of(ss, &o.final_x),
            trace: o.trace,
            failure,
            power,
            run: crate::simulate::summary_json(ss, o, method),
        }
    }
}

/// What `compare` runs: every model over every cycle, with one integrator's settings.
pub struct Request<'a> {
    pub files: &'a [String],
    /// The names the rows and the SVG give the models, one per file; empty: the models'
    /// own names.
    pub labels: &'a [String],
    /// A parameter file for every model (one), or one per model (`-`: none).
    pub params: &'a [String],
    /// `NAME=VALUE` items every model takes.
    pub set: &'a [String],
    pub method: shhs_runtime::Method,
    pub cycles: &'a [String],
    pub rtol: f64,
    pub atol: f64,
    /// Storages to hold, in every model that has them; each name must select one in at
    /// least one model.
    pub quasi_static: &'a [String],
    /// An SVG to be written after the runs: refused up front if it names a source.
    pub plot: Option<&'a str>,
}

/// The runs, model by model within each cycle, and the models' names.
pub struct Comparison {
    pub rows: Vec<Row>,
    pub names: Vec<String>,
}

impl Comparison {
    /// The runs that failed (their rows hold what they computed).
    pub fn failures(&self) -> usize {
        self.rows.iter().filter(|r| r.failure.is_some()).count()
    }
}

/// Check every model, then simulate each over each cycle. A model that does not check
/// ends it before anything is simulated; a run that fails numerically is a row that says
/// so. `note` hears the progress and what each model holds quasi-static.
pub fn run(req: &Request, note: &mut dyn FnMut(&str)) -> Result<Comparison, Error> {
    let n = req.files.len();
    let per_model = |given: &[String], what: &str| -> Result<(), Error> {
        match given.len() {
            0 => Ok(()),
            k if k == n || (k == 1 && what == "--params") => Ok(()),
            k => Err(Error::Usage(format!(
                "{k} {what} given for {}: give {}one per model, in the models' order",
                crate::error::count(n, "model"),
                if what == "--params" {
                    "one for all of them or "
                } else {
                    ""
                }
            ))),
        }
    };
    per_model(req.labels, "--label")?;
    per_model(req.params, "--params")?;
    let mut models = Vec::new();
    for (k, file) in req.files.iter().enumerate() {
        let params = match req.params {
            [] => None,
            [all] => Some(all),
            each => Some(&each[k]),
        };
        let load = crate::model::LoadOptions {
            params: params.filter(|p| *p != "-").cloned(),
            set: req.set.to_vec(),
            quasi_static: req.quasi_static.to_vec(),
            quasi_static_optional: true,
            ..Default::default()
        };
        let r = crate::model::load(file, &load)?;
        let mut ss = crate::model::derive(&r, false)?;
        crate::files::refuse_sources(&r, &ss, &[load.params.as_deref()], &[req.plot])?;
        if let Some(label) = req.labels.get(k) {
            ss.name = label.clone();
        }
        models.push((file.clone(), ss));
    }
    quasi_static_somewhere(req.quasi_static, &models, note).map_err(Error::Usage)?;
    let mut paths = Vec::new();
    for c in req.cycles {
        let per_model: Result<Vec<crate::cycle::Cycle>, String> = (models.iter())
            .map(|(file, _)| crate::cycle::parse(file, c))
            .collect();
        paths.push(per_model.map_err(Error::Usage)?);
    }
    let mut rows = Vec::new();
    let total = models.len() * req.cycles.len();
    for (ci, c) in req.cycles.iter().enumerate() {
        for (mi, (_, ss)) in models.iter().enumerate() {
            let k = ci * models.len() + mi + 1;
            note(&format!("[{k}/{total}] {} over {c}", ss.name));
            let sim = crate::simulate::Request {
                plot: None,
                cycle: Some(paths[ci][mi].clone()),
                audit: false,
                t_end: None,
                options: shhs_runtime::Options {
                    method: req.method,
                    rtol: req.rtol,
                    atol: req.atol,
                    ..Default::default()
                },
                csv: None,
                csv_at_samples: false,
                json: false,
                units: Vec::new(),
            };
            let (o, _, _) = crate::simulate::run(ss, &sim)
                .map_err(|e| Error::Model(format!("{} over {c}: {e}", ss.name)))?;
            // What a run's summary warns of, which the table has no column for.
            for g in &o.off_grid {
                note(&format!("warning: {} over {c}: {g}", ss.name));
            }
            let why = (o.failure.as_ref()).map(|f| crate::simulate::describe_failure(ss, f));
            rows.push(Row::of(ss, c, &o, req.method, why));
        }
    }
    let names = models.iter().map(|(_, ss)| ss.name.clone()).collect();
    Ok(Comparison { rows, names })
}

/// Every `--quasi-static` name selects a storage in one of the models at least (a typo
/// is not silently nothing); what each model holds is said.
fn quasi_static_somewhere(
    names: &[String],
    models: &[(String, StateSpace)],
    note: &mut dyn FnMut(&str),
) -> Result<(), String> {
    let names = crate::model::storage_names(names);
    if names.is_empty() {
        return Ok(());
    }
    let storages = || {
        (models.iter())
            .flat_map(|(_, ss)| ss.graph.elements.iter())
            .filter(|e| e.kind().is_storage())
    };
    for name in &names {
        if !storages().any(|e| shhs_compiler::selects_storage(name, &e.name)) {
            let all = storages().map(|e| e.name.as_str());
            let hint = match shhs_compiler::diagnostic::did_you_mean(name, all) {
                Some(s) => format!("; did you mean `{s}`?"),
                None => String::new(),
            };
            return Err(format!(
                "--quasi-static {name}: no C or I element of any of the models is `{name}` or inside it{hint}"
            ));
        }
    }
    for (file, ss) in models {
        let held: Vec<&str> = (ss.quasi_static.iter())
            .map(|&e| ss.graph.elements[e as usize].name.as_str())
            .collect();
        let what = if held.is_empty() {
            "none".to_string()
        } else {
            held.join(", ")
        };
        note(&format!("quasi-static in {file}: {what}"));
    }
    Ok(())
}

fn cell(v: Option<f64>, scale: f64, digits: usize) -> String {
    v.map_or("—".to_string(), |v| format!("{:.*}", digits, v * scale))
}

/// The table, one line per model and cycle.
pub fn table(rows: &[Row]) -> String {
    let head = [
        "cycle",
        "model",
        "E_in MJ",
        "E_out MJ",
        "η_EE %",
        "η_RE %",
        "L/100km",
        "gCO2/km",
        "BSFC g/kWh",
        "miss RMS m/s",
        "miss max m/s",
    ];
    let mut cells: Vec<Vec<String>> = vec![head.iter().map(|s| s.to_string()).collect()];
    for r in rows {
        let mut c = vec![
            r.cycle.clone(),
            r.model.clone(),
            cell(r.e_in, 1e-6, 3),
            cell(r.e_out, 1e-6, 3),
            cell(r.eta_ee, 100.0, 1),
            cell(r.eta_re, 100.0, 1),
            cell(r.fuel.map(|f| f.l_per_100km), 1.0, 2),
            cell(r.fuel.map(|f| f.co2_g_per_km), 1.0, 0),
            cell(r.fuel.and_then(|f| f.bsfc_g_per_kwh), 1.0, 0),
            cell(r.trace.map(|t| t.0), 1.0, 3),
            cell(r.trace.map(|t| t.1), 1.0, 2),
        ];
        if r.failure.is_some() {
            c[1] += " (stopped)";
        }
        cells.push(c);
    }
    let widths: Vec<usize> = (0..head.len())
        .map(|k| {
            cells
                .iter()
                .map(|c| c[k].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut s = String::new();
    for c in &cells {
        for (k, v) in c.iter().enumerate() {
            let pad = widths[k] - v.chars().count();
            if k < 2 {
                let _ = write!(s, "{v}{}  ", " ".repeat(pad));
            } else {
                let _ = write!(s, "{}{v}  ", " ".repeat(pad));
            }
        }
        s = s.trim_end().to_string();
        s.push('\n');
    }
    for r in rows.iter().filter(|r| r.failure.is_some()) {
        let _ = writeln!(
            s,
            "{} on {} stopped: {}",
            r.model,
            r.cycle,
            r.failure.as_deref().unwrap_or("")
        );
    }
    s
}

/// `--format json`: `{"command": "compare", "runs": [...]}`, a run's record per model and
/// cycle (cycles outer, models inner), each as `simulate --format json` prints it.
pub fn json(rows: &[Row]) -> String {
    let runs: Vec<serde_json::Value> = rows.iter().map(|r| r.run.clone()).collect();
    let v = serde_json::json!({"command": "compare", "runs": runs});
    format!("{v:#}\n")
}

/// `values` at `t` by linear interpolation in `times` (NaN outside).
fn resample(times: &[f64], values: &[f64], grid: &[f64]) -> Vec<f64> {
    grid.iter()
        .map(|&t| {
            let k = times.partition_point(|&s| s < t);
            if k == 0 {
                return if times.first() == Some(&t) {
                    values[0]
                } else {
                    f64::NAN
                };
            }
            if k >= times.len() {
                return f64::NAN;
            }
            let (t0, t1) = (times[k - 1], times[k]);
            let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
            values[k - 1] + w * (values[k] - values[k - 1])
        })
        .collect()
}

/// Bars of fuel, E_in and η_EE per cycle and model; then, per cycle on its own time
/// axis, `P_out` of every model in a panel of its own.
pub fn svg(rows: &[Row], models: &[String], cycles: &[String]) -> Result<String, String> {
    use crate::plot::{Bars, Multi, Section};
    let pick = |m: &str, c: &str, f: &dyn Fn(&Row) -> Option<f64>| {
        rows.iter()
            .find(|r| r.model == m && r.cycle == c)
            .and_then(f)
            .unwrap_or(f64::NAN)
    };
    let bar = |name: &str, unit: &str, f: &dyn Fn(&Row) -> Option<f64>| {
        Section::Bars(Bars {
            name: name.to_string(),
            unit: unit.to_string(),
            groups: cycles.to_vec(),
            legend: models.to_vec(),
            values: (models.iter())
                .map(|m| cycles.iter().map(|c| pick(m, c, f)).collect())
                .collect(),
        })
    };
    let mut sections = vec![
        bar("fuel", "L/100 km", &|r| r.fuel.map(|f| f.l_per_100km)),
        bar("E_in", "J", &|r| r.e_in),
        bar("eta_EE", "1", &|r| r.eta_ee),
    ];
    for c in cycles {
        let of_cycle = || rows.iter().filter(|r| &r.cycle == c);
        // This cycle's own time axis: 1 s steps over its longest run.
        let t_end = of_cycle()
            .filter_map(|r| r.power.as_ref().and_then(|(t, _)| t.last().copied()))
            .fold(0.0f64, f64::max);
        let grid: Vec<f64> = (0..=(t_end.ceil() as usize)).map(|k| k as f64).collect();
        let panels: Vec<Multi> = (models.iter())
            .filter_map(|m| {
                let r = of_cycle().find(|r| &r.model == m)?;
                let (t, p) = r.power.as_ref()?;
                Some(Multi::new(
                    format!("P_out, {m}"),
                    "W",
                    vec![(String::new(), resample(t, p, &grid))],
                ))
            })
            .collect();
        if panels.is_empty() {
            continue;
        }
        sections.push(Section::Heading(format!("output power over {c}")));
        sections.push(Section::Panels {
            axis: ("t".into(), "s".into()),
            x: grid,
            panels,
        });
    }
    crate::plot::figure(
        "shhs compare: fuel, input energy and efficiency per cycle; output power against time",
        &sections,
        &[],
    )
}

#[cfg(test)]
mod tests {
    use super::resample;

    #[test]
    fn resampling_interpolates_and_leaves_the_outside_empty() {
        let v = resample(&[0.0, 2.0, 4.0], &[0.0, 4.0, 0.0], &[0.0, 1.0, 3.0, 5.0]);
        assert_eq!(v[..3], [0.0, 2.0, 2.0]);
        assert!(v[3].is_nan());
    }
}
