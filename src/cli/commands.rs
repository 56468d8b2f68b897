//! One function per command: read its options, call the library, print what it returns.
//! Errors go back to `cli::run`, which prints them and picks the exit code.

use super::args::{
    Emit, Format, MethodArg, ModelArgs, OptMethod, StudyArgs, SweepMethod, Tolerances,
};
use crate::error::{count, Error};
use crate::files::refuse_sources;
use crate::model;

/// Standard output that a closed pipe (`shhs equations m.shhs | head`) ends quietly
/// instead of panicking; other write errors are reported on stderr.
/// A study's report on standard output: its text, or its JSON (`--format json`).
pub fn print_report(r: &crate::study::Report, json: bool) {
    if json {
        print(&format!("{:#}\n", r.json));
    } else {
        print(&r.text);
    }
}

pub fn print(text: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: cannot write to standard output: {e}");
        }
    }
}

pub fn check(file: &str, emit: Option<Emit>, m: &ModelArgs) -> Result<(), Error> {
    let load = m.load_options();
    let r = model::load(file, &load)?;
    let g = &r.graph;
    match emit {
        Some(Emit::Graph) => print(&g.to_string()),
        None => {
            let mut out = format!(
                "ok: {file} — model {}: {}, {}, {}, {} (`shhs equations` says which keep a state)\n",
                g.name,
                count(g.elements.len() - g.junction_count(), "element"),
                count(g.bonds.len(), "bond"),
                count(g.junction_count(), "junction"),
                count(g.storage_count(), "storage"),
            );
            out.push_str(&overridden(file, &load, g));
            print(&out);
        }
    }
    Ok(())
}

/// What `--params` and `--set` changed, a line each, beside the model's own value: so
/// that a check says which values a run would take.
fn overridden(
    file: &str,
    load: &model::LoadOptions,
    g: &shhs_compiler::graph::BondGraph,
) -> String {
    if load.params.is_none() && load.set.is_empty() {
        return String::new();
    }
    let own = model::LoadOptions {
        params: None,
        set: Vec::new(),
        ..load.clone()
    };
    let Ok(plain) = model::load(file, &own) else {
        return String::new();
    };
    let mut out = String::new();
    for (p, q) in g.params.iter().zip(&plain.graph.params) {
        let (now, was) = (
            g.show(&p.value).to_string(),
            plain.graph.show(&q.value).to_string(),
        );
        // A value shows as `(4 ohm)`: the parentheses say nothing on a line of its own.
        let bare = |s: &str| {
            let inner = s.strip_prefix('(').and_then(|s| s.strip_suffix(')'));
            inner
                .filter(|i| !i.contains(['(', ')']))
                .unwrap_or(s)
                .to_string()
        };
        if p.name == q.name && now != was {
            out.push_str(&format!(
                "  set {} = {} (the model's: {})\n",
                p.name,
                bare(&now),
                bare(&was)
            ));
        }
    }
    out
}

pub fn equations(file: &str, m: &ModelArgs) -> Result<(), Error> {
    let r = model::load(file, &m.load_options())?;
    print(&model::derive(&r, false)?.to_string());
    Ok(())
}

/// The DOT with causal strokes; without them, and the diagnostics, where causality
/// cannot be assigned.
pub fn graph(file: &str, m: &ModelArgs) -> Result<(), Error> {
    let r = model::load(file, &m.load_options())?;
    match shhs_compiler::causality::assign(&r.graph) {
        Ok(c) => {
            print(&shhs_compiler::dot::to_dot(&r.graph, Some(&c)));
            Ok(())
        }
        Err(diagnostics) => {
            print(&shhs_compiler::dot::to_dot(&r.graph, None));
            Err(Error::Diagnostics {
                file: file.to_string(),
                failure: shhs_compiler::Failure {
                    sources: r.sources.clone(),
                    diagnostics,
                },
                usage: false,
            })
        }
    }
}

#[derive(clap::Args)]
pub struct SimulateArgs {
    file: String,
    /// End time (units accepted; default: the end of the input tables, else 10 s).
    #[arg(long, value_name = "TIME")]
    t_end: Option<String>,
    #[command(flatten)]
    model: ModelArgs,
    #[command(flatten)]
    tolerances: Tolerances,
    /// `bdf` (diffsol's BDF, stiff, the default: the faster at this accuracy), `rodas4`
    /// (stiff, our Rosenbrock: the more accurate at a given rtol), `dopri5` (explicit)
    /// or `midpoint` (one implicit midpoint step per table sample, no error control:
    /// the default with `--backward`, and its only method).
    #[arg(long)]
    method: Option<MethodArg>,
    /// Write time, states and outputs to this CSV file.
    #[arg(short = 'o', long = "output", value_name = "CSV")]
    output: Option<String>,
    /// Record on this time grid (units accepted), or `step` for every step. Default:
    /// the CSV holds the input tables' samples (the cycle's seconds) where a table
    /// drives the model, else every step; the summary and the plot use every step.
    #[arg(long, value_name = "DT|step")]
    every: Option<String>,
    /// The summary as `text` or `json`.
    #[arg(long, default_value = "text")]
    format: Format,
    /// Account for the energy into every element, by group, and its balance.
    #[arg(long)]
    audit: bool,
    /// Draw every output against time into this SVG file.
    #[arg(long, value_name = "SVG")]
    plot: Option<String>,
    /// The unit the plot shows a quantity in: an output's name or an SI unit (all
    /// quantities in it), then the unit: `--unit p_acc=bar`, `--unit m^3/s=L/s`.
    #[arg(long = "unit", value_name = "NAME=UNIT")]
    units: Vec<String>,
    /// Drive the model's `cycle` input with `udds`, `hwfet`, `us06`, `wltc` or a CSV file.
    #[arg(long, value_name = "NAME|PATH")]
    cycle: Option<String>,
}

impl SimulateArgs {
    /// The request, with every option checked before the model is read.
    fn request(&self) -> Result<crate::simulate::Request, Error> {
        let usage = Error::Usage;
        let every_step = self.every.as_deref() == Some("step");
        let every = (self.every.as_deref()).filter(|_| !every_step);
        let t_end = crate::value::positive_time("t-end", self.t_end.as_deref()).map_err(usage)?;
        let every = crate::value::positive_time("every", every).map_err(usage)?;
        let (rtol, atol) = self.tolerances.checked()?;
        let backward = self.model.backward;
        let method = crate::simulate::method_for(self.method.map(Into::into), backward)?;
        let cycle = (self.cycle.as_ref())
            .map(|c| crate::cycle::parse(&self.file, c))
            .transpose()
            .map_err(usage)?;
        Ok(crate::simulate::Request {
            plot: self.plot.clone(),
            units: crate::plot::units::parse_overrides(&self.units).map_err(usage)?,
            cycle,
            audit: self.audit,
            t_end,
            options: shhs_runtime::Options {
                method,
                rtol,
                atol,
                every,
                ..Default::default()
            },
            csv: self.output.clone(),
            csv_at_samples: !every_step && every.is_none(),
            json: self.format == Format::Json,
        })
    }
}

/// Simulate; the summary printed, the CSV and the SVG written, even after a numerical
/// failure (then up to it, and the error says so).
pub fn simulate(a: &SimulateArgs) -> Result<(), Error> {
    let req = a.request()?;
    if !req.units.is_empty() && req.plot.is_none() {
        return Err(Error::Usage(
            "--unit chooses the plot's units: give --plot too".into(),
        ));
    }
    let r = model::load(&a.file, &a.model.load_options())?;
    let ss = model::derive(&r, req.audit)?;
    crate::plot::units::check(&req.units, &crate::simulate::plotted(&ss)).map_err(Error::Usage)?;
    // Beside a CSV file, what run it is of (none beside a device: `-o /dev/stdout`).
    let sidecar = (req.csv.as_deref())
        .filter(|p| crate::output::is_regular(p))
        .map(|p| format!("{p}.json"));
    let outs = [req.csv.as_deref(), req.plot.as_deref(), sidecar.as_deref()];
    refuse_sources(
        &r,
        &ss,
        &[
            req.cycle.as_ref().map(|c| c.path.as_str()),
            a.model.params.as_deref(),
        ],
        &outs,
    )?;
    if let (Some(side), Some(csv)) = (&sidecar, &req.csv) {
        crate::files::refuse_foreign_sidecar(side, csv)?;
    }
    let (outcome, csv, svg) = crate::simulate::run(&ss, &req)?;
    let about = (sidecar.as_ref())
        .map(|_| crate::simulate::csv_sidecar(&ss, &outcome, req.options.method, &csv));
    let files = [
        (&req.csv, Some(&csv)),
        (&sidecar, about.as_ref()),
        (&req.plot, svg.as_ref()),
    ];
    for (path, text) in files {
        if let (Some(path), Some(text)) = (path, text) {
            crate::output::write(path, text).map_err(Error::Usage)?;
        }
    }
    print(&crate::simulate::summary(
        &ss,
        &outcome,
        req.options.method,
        req.json,
    ));
    if let (Some(path), false) = (&req.csv, req.json) {
        let rows = csv.lines().count() - 1;
        if rows < outcome.times.len() {
            print(&format!(
                "  {path}: {rows} rows at the input tables' samples (`--every step` for all {})\n",
                outcome.times.len()
            ));
        }
    }
    match &outcome.failure {
        None => Ok(()),
        Some(f) => {
            let mut why = crate::simulate::describe_failure(&ss, f);
            if let Some(path) = &req.csv {
                let about = match &sidecar {
                    Some(s) => format!(" (`{s}` says `\"complete\": false`)"),
                    None => String::new(),
                };
                why += &format!("\n  the results up to the failure are in {path}{about}");
            }
            Err(Error::Numerical(why))
        }
    }
}

/// `shhs optimize`'s words.
#[derive(clap::Args)]
pub struct OptimizeArgs {
    pub file: String,
    #[command(flatten)]
    pub study: StudyArgs,
    /// `bfgs`, `nelder-mead` or `both` (to compare).
    #[arg(long, default_value = "bfgs")]
    pub method: OptMethod,
    /// The most evaluations the optimiser may make, at least 1: BFGS's of the objective
    /// with its gradient (its line-search trials of the objective alone are counted
    /// beside them), Nelder–Mead's iterations.
    #[arg(long, default_value_t = 60)]
    pub max_evals: usize,
    /// BFGS from this many starts (1 to 10,000), on all cores: the model's design, then
    /// points of a Halton sequence over the box; the best feasible end is the optimum.
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
    /// Draw the convergence (Figure 10) and energies before/after (Figure 11) as SVG.
    #[arg(long, value_name = "SVG")]
    pub plot: Option<String>,
    /// Write the iteration history as CSV.
    #[arg(long, value_name = "CSV")]
    pub history: Option<String>,
    /// Set beside the start and the optimum the design a parameter file gives its
    /// variables (`models/shhs-table5.params`: the paper's optimum); repeatable.
    #[arg(long, value_name = "PARAMS")]
    pub compare_with: Vec<String>,
    /// `text`, or `json`: one object, as every command's `--format json` (see the README).
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

pub fn optimize(a: &OptimizeArgs) -> Result<(), Error> {
    let (file, study) = (a.file.as_str(), &a.study);
    let req = crate::study::OptimizeRequest {
        common: study.common(file)?,
        method: a.method.into(),
        max_evaluations: a.max_evals,
        starts: a.starts,
        plot: a.plot.clone(),
        history: a.history.clone(),
        compare_with: a.compare_with.clone(),
        stop: None,
        on_iterate: None,
    };
    let json = a.format == Format::Json;
    let load = study.model.load_options();
    let r = model::load(file, &load)?;
    let ss = model::derive(&r, false)?;
    let outs = [req.plot.as_deref(), req.history.as_deref()];
    let cycle = req.common.cycle.as_ref().map(|c| c.path.as_str());
    let reads = [cycle, study.model.params.as_deref()];
    refuse_sources(&r, &ss, &reads, &outs)?;
    let (report, _) = crate::study::optimize_verified(&ss, &req, file, &load)?;
    print_report(&report, json);
    Ok(())
}

/// `shhs sweep`'s words.
#[derive(clap::Args)]
pub struct SweepArgs {
    pub file: String,
    #[command(flatten)]
    pub study: StudyArgs,
    /// The result file (written when the sweep completes; `OUT.partial` until then).
    #[arg(short = 'o', long = "output", value_name = "CSV")]
    pub output: String,
    /// Go on with an interrupted sweep (`OUT.partial`).
    #[arg(long)]
    pub resume: bool,
    /// Take the grid points ≡ K (mod N): one array job of a cluster.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// The integrator of every design's run: `rodas4` (the optimiser's, so the two
    /// compare like with like) or `bdf` (diffsol's, faster at rtol 1e-6 here); with
    /// `--backward`, of the runs as written that `--verify` makes (the backward
    /// evaluation steps from sample to sample).
    #[arg(long, value_enum, default_value = "rodas4")]
    pub method: SweepMethod,
    /// With `--quasi-static` or `--backward`: simulate the N best designs again with the
    /// model as written (forward, no storage held), and report both verdicts (default:
    /// 10 with `--backward`, none with `--quasi-static`).
    #[arg(long, value_name = "N")]
    pub verify: Option<usize>,
    /// `text`, or `json`: one object, as every command's `--format json` (see the README).
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

pub fn sweep(a: &SweepArgs) -> Result<(), Error> {
    let (file, study) = (a.file.as_str(), &a.study);
    let load = study.model.load_options();
    let mut common = study.common(file)?;
    common.options.method = a.method.into();
    let shard = (a.shard.as_deref())
        .map(crate::design::sweep::Shard::parse)
        .transpose()
        .map_err(Error::Usage)?
        .unwrap_or(crate::design::sweep::Shard::WHOLE);
    let req = crate::study::SweepRequest {
        common,
        out: a.output.clone(),
        resume: a.resume,
        shard,
        threads: a.threads,
        model_path: file.to_string(),
        on_design: None,
        stop: None,
    };
    let r = model::load(file, &load)?;
    let ss = model::derive(&r, false)?;
    let cycle = req.common.cycle.as_ref().map(|c| c.path.as_str());
    let reads = [cycle, study.model.params.as_deref()];
    let sidecar = crate::design::sweep::sidecar(&req.out);
    refuse_sources(&r, &ss, &reads, &[Some(&req.out), Some(&sidecar)])?;
    let (report, _, _) = crate::study::sweep_verified(&ss, &req, &load, a.verify)?;
    print_report(&report, a.format == Format::Json);
    Ok(())
}

/// Every model over every cycle: the table (or JSON) printed and the SVG written even
/// when a run failed (its row says where); that is then the error.
pub fn compare(req: &crate::compare::Request, json: bool) -> Result<(), Error> {
    let (plot, cycles) = (req.plot, req.cycles);
    let c = crate::compare::run(req, &mut |note| eprintln!("{note}"))?;
    if let Some(path) = plot {
        let svg = crate::compare::svg(&c.rows, &c.names, cycles).map_err(Error::Model)?;
        crate::output::write(path, &svg).map_err(Error::Usage)?;
    }
    print(&if json {
        crate::compare::json(&c.rows)
    } else {
        crate::compare::table(&c.rows)
    });
    match c.failures() {
        0 => Ok(()),
        n => Err(Error::Numerical(format!(
            "{} of {} failed: the table says where, with what each computed",
            count(n, "run"),
            c.rows.len()
        ))),
    }
}

/// The FMI version and interface types of `shhs fmu`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum FmuKind {
    /// Model exchange: the importer integrates the derivatives.
    Me,
    /// Co-simulation: the FMU integrates (Rodas4) between communication points.
    Cs,
    Both,
}

#[derive(clap::Args)]
pub struct FmuArgs {
    pub file: String,
    /// The FMU to write.
    #[arg(short = 'o', long = "output", value_name = "FMU")]
    pub output: String,
    /// The FMI version: 2 or 3.
    #[arg(long, default_value_t = 2)]
    pub fmi: u8,
    #[arg(long, value_enum, default_value = "both")]
    pub kind: FmuKind,
    #[command(flatten)]
    pub model: ModelArgs,
}

pub fn fmu(a: &FmuArgs) -> Result<(), Error> {
    use crate::fmu::description::{Kind, Version};
    let version = match a.fmi {
        2 => Version::Fmi2,
        3 => Version::Fmi3,
        v => return Err(Error::Usage(format!("--fmi {v}: FMI versions are 2 and 3"))),
    };
    let kind = match a.kind {
        FmuKind::Me => Kind::ModelExchange,
        FmuKind::Cs => Kind::CoSimulation,
        FmuKind::Both => Kind::Both,
    };
    let req = crate::fmu::export::Request {
        out: a.output.clone(),
        version,
        kind,
        load: a.model.load_options(),
    };
    let e = crate::fmu::export::export(&a.file, &req)?;
    for w in &e.warnings {
        eprintln!("warning: {w}");
    }
    let kinds = match kind {
        Kind::ModelExchange => "model exchange",
        Kind::CoSimulation => "co-simulation",
        Kind::Both => "model exchange and co-simulation",
    };
    print(&format!(
        "wrote {} ({:.1} MB): FMI {}.0 {kinds}, model identifier {}; {}, {}, {}, {}; {} of the model in resources/; default experiment 0 to {} s\n",
        a.output,
        e.bytes as f64 / 1e6,
        a.fmi,
        e.identifier,
        count(e.layout.params, "parameter"),
        count(e.layout.states, "state"),
        count(e.layout.outputs, "output"),
        count(e.events, "event indicator"),
        count(e.files, "file"),
        shhs_compiler::graph::fmt_num(e.stop),
    ));
    Ok(())
}
