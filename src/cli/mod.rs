//! Commands, their options and exit codes: 0 success, 1 the model has errors, 2 usage.

/// Standard output that a closed pipe (`shhs equations m.shhs | head`) ends quietly
/// instead of panicking; other write errors are reported on stderr.
macro_rules! out {
    ($($a:tt)*) => { write_stdout(&format!($($a)*)) };
}
macro_rules! outln {
    ($($a:tt)*) => { write_stdout(&format!("{}\n", format!($($a)*))) };
}

fn write_stdout(text: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    if let Err(e) = o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            eprintln!("error: cannot write to standard output: {e}");
        }
    }
}

use clap::{Parser, Subcommand};
use shhs_compiler::{diagnostic, units, Loader, Overrides};
use std::io::IsTerminal;

pub const EXIT_MODEL: i32 = 1;
pub const EXIT_USAGE: i32 = 2;

#[derive(Parser)]
#[command(
    name = "shhs",
    version,
    about = "Compile and simulate power bond graph models of hydraulic powertrains"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a model: parse, resolve, flatten, check units and domains.
    Check {
        file: String,
        /// Print an intermediate form: `graph` (the flattened bond graph).
        #[arg(long, value_name = "FORM")]
        emit: Option<Emit>,
        #[command(flatten)]
        set: SetArgs,
    },
    /// Assign causality and derive the state equations; print them.
    Equations {
        file: String,
        #[command(flatten)]
        set: SetArgs,
    },
    /// Compile to native code and integrate; write a CSV and print a summary.
    Simulate {
        file: String,
        /// End time (units accepted; default: the end of the input tables, else 10 s).
        #[arg(long, value_name = "TIME")]
        t_end: Option<String>,
        #[command(flatten)]
        set: SetArgs,
        #[arg(long, default_value_t = 1e-6)]
        rtol: f64,
        #[arg(long, default_value_t = 1e-10)]
        atol: f64,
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
        /// Drive the model's `cycle` input with `udds`, `hwfet`, `us06`, `wltc` or a CSV file.
        #[arg(long, value_name = "NAME|PATH")]
        cycle: Option<String>,
    },
    /// Optimise the design: projected BFGS with exact gradients (forward sensitivities)
    /// and/or Nelder–Mead, over the design variables' bounds.
    Optimize {
        file: String,
        #[command(flatten)]
        study: StudyArgs,
        /// `bfgs`, `nelder-mead` or `both` (to compare).
        #[arg(long, default_value = "bfgs")]
        method: OptMethod,
        /// The most simulations the optimiser may run.
        #[arg(long, default_value_t = 60)]
        max_evals: usize,
        /// BFGS from this many starts, on all cores: the model's design, then points of a
        /// Halton sequence over the box; the best feasible end is the optimum.
        #[arg(long, default_value_t = 1)]
        starts: usize,
        /// Draw the convergence (Figure 10) and energies before/after (Figure 11) as SVG.
        #[arg(long, value_name = "SVG")]
        plot: Option<String>,
        /// Write the iteration history as CSV.
        #[arg(long, value_name = "CSV")]
        history: Option<String>,
    },
    /// Simulate every design of the variables' grid on all cores, streaming results to CSV.
    Sweep {
        file: String,
        #[command(flatten)]
        study: StudyArgs,
        /// The result file (written when the sweep completes; `OUT.partial` until then).
        #[arg(short = 'o', long = "output", value_name = "CSV")]
        output: String,
        /// Go on with an interrupted sweep (`OUT.partial`).
        #[arg(long)]
        resume: bool,
        /// Take the grid points ≡ K (mod N): one array job of a cluster.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// The integrator of every design's run: `rodas4` (the optimiser's, so the two
        /// compare like with like) or `bdf` (diffsol's, faster at rtol 1e-6 here).
        #[arg(long, value_enum, default_value = "rodas4")]
        method: SweepMethod,
        /// With `--quasi-static`: simulate the N best designs again with the model as
        /// written (no storage held), and report both verdicts (at most 5).
        #[arg(long, value_name = "N", default_value_t = 0)]
        verify: usize,
    },
    /// Simulate several models over the same cycles; one table and one SVG across them.
    Compare {
        /// The models (each with a `cycle` input).
        #[arg(required = true)]
        files: Vec<String>,
        /// A cycle (`udds`, `hwfet`, `us06`, `wltc` or a CSV path); repeat for several.
        #[arg(long = "cycle", value_name = "CYCLE", default_value = "udds")]
        cycles: Vec<String>,
        /// Bars of fuel, E_in and η_EE, and the output power against time, as SVG.
        #[arg(long, value_name = "SVG")]
        plot: Option<String>,
        /// Tolerances as for `simulate`.
        #[arg(long, default_value_t = 1e-6)]
        rtol: f64,
        #[arg(long, default_value_t = 1e-10)]
        atol: f64,
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
        /// Hold storages in equilibrium, as for `simulate`, in every model that has them:
        /// each name must select a storage in at least one of the models.
        #[arg(long = "quasi-static", value_name = "STORAGES", value_delimiter = ',')]
        quasi_static: Vec<String>,
    },
    /// Join the result files of a sharded sweep into the file of one whole run.
    Merge {
        /// The shard files.
        #[arg(required = true)]
        inputs: Vec<String>,
        #[arg(short = 'o', long = "output", value_name = "CSV")]
        output: String,
    },
    /// Print the flattened bond graph as Graphviz DOT.
    Graph {
        file: String,
        #[command(flatten)]
        set: SetArgs,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum OptMethod {
    Bfgs,
    NelderMead,
    Both,
}

/// The design problem and the simulation settings of `optimize` and `sweep`.
#[derive(clap::Args)]
struct StudyArgs {
    #[command(flatten)]
    set: SetArgs,
    /// A design variable `NAME=LO..HI:STEP` (units accepted), or `NAME` for the range the
    /// model's `design NAME(…)` declares; default: every design variable the model
    /// declares (the hybrid's: Table 4's V_a, D_mp, D_tm, P0).
    #[arg(long = "var", value_name = "NAME=LO..HI:STEP")]
    vars: Vec<String>,
    /// `eta` (maximise E_out/E_in), `ein` (minimise E_in), `eta-mass` (η minus a
    /// penalty per kg of accumulator).
    #[arg(long, default_value = "eta")]
    objective: String,
    /// For `eta-mass`: η given up per kg of accumulator.
    #[arg(long, default_value_t = 1e-4)]
    mass_penalty: f64,
    /// A constraint on an output: `max(p_acc) <= 40 MPa`, `min(V_oil_acc) >= 1 mL`.
    #[arg(long = "limit", value_name = "CONSTRAINT")]
    limits: Vec<String>,
    /// Leave out the series hybrid's default limits.
    #[arg(long)]
    no_default_limits: bool,
    /// The largest RMS speed error allowed (default 2 mph).
    #[arg(long, value_name = "SPEED")]
    max_miss_rms: Option<String>,
    /// Accumulator mass per volume carried by the vehicle (default 1.5 kg/L; 0: none).
    #[arg(long, value_name = "DENSITY")]
    acc_mass: Option<String>,
    /// The precharge at most 0.9 × the lowest working pressure (the paper's constraint 2).
    #[arg(long)]
    precharge_rule: bool,
    /// Drive the model's `cycle` input with `udds`, `hwfet`, `us06`, `wltc` or a CSV file.
    #[arg(long, value_name = "NAME|PATH")]
    cycle: Option<String>,
    /// End time (units accepted; default: the end of the cycle).
    #[arg(long, value_name = "TIME")]
    t_end: Option<String>,
    #[arg(long, default_value_t = 1e-6)]
    rtol: f64,
    #[arg(long, default_value_t = 1e-10)]
    atol: f64,
}

impl StudyArgs {
    fn common(&self, file: &str) -> Result<crate::study::Common, String> {
        let t_end = self
            .t_end
            .as_ref()
            .map(|s| {
                quantity(s, units::Dim::new(0, 0, 1, 0)).map_err(|e| format!("--t-end {s}: {e}"))
            })
            .transpose()?;
        if !(self.rtol > 0.0 && self.atol > 0.0) || t_end.is_some_and(|t| !(t > 0.0)) {
            return Err("--rtol, --atol and --t-end must be positive".into());
        }
        if self.set.backward {
            // Its sensitivities and the studies' integrators are not yet the backward
            // evaluation's (issue 15): refused rather than run as something else.
            return Err("--backward: the design studies run the forward model only, so far; screen designs with `simulate --backward --set …`".into());
        }
        let cycle = self
            .cycle
            .as_ref()
            .map(|c| crate::simulate::cycle_path(file, c))
            .transpose()?;
        Ok(crate::study::Common {
            spec: crate::design::problem::Spec {
                vars: self.vars.clone(),
                objective: self.objective.clone(),
                mass_penalty: self.mass_penalty,
                limits: self.limits.clone(),
                no_default_limits: self.no_default_limits,
                max_miss_rms: self.max_miss_rms.clone(),
                acc_mass: self.acc_mass.clone(),
                precharge_rule: self.precharge_rule,
            },
            cycle,
            t_end,
            // Rodas4: the forward sensitivities need its block-triangular solve, and plain
            // and gradient runs must share one integrator for the line searches.
            options: shhs_runtime::Options {
                method: shhs_runtime::Method::Rodas4,
                rtol: self.rtol,
                atol: self.atol,
                ..Default::default()
            },
        })
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Emit {
    Graph,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SweepMethod {
    Rodas4,
    Bdf,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Rodas4,
    Dopri5,
    Bdf,
    Midpoint,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum Format {
    Text,
    Json,
}

#[derive(clap::Args)]
struct SetArgs {
    /// Override a parameter: `--set D_mp=14cc/rev` (units accepted; SI if none).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
    /// A parameter set: a file of `NAME = VALUE` lines (`//` comments), applied before
    /// any `--set`.
    #[arg(long = "params", value_name = "FILE")]
    params: Option<String>,
    /// Hold storages in equilibrium: `--quasi-static '*.oil'` (names, an instance for all
    /// its storages, `*` patterns; comma-separated). Each loses its state: its pressure
    /// (or force) follows from the flows at every instant, so the fast mode it made is
    /// gone.
    #[arg(long = "quasi-static", value_name = "STORAGES", value_delimiter = ',')]
    quasi_static: Vec<String>,
    /// A name that selects nothing in this model is no error (`compare`).
    #[arg(skip)]
    quasi_static_optional: bool,
    /// The backward-facing evaluation, derived from the model's `follow` statement: the
    /// vehicle's speed is the cycle's, the driver's demand is solved at every instant so
    /// that the powertrain gives the force that takes, and the storages it names are
    /// held quasi-static. `simulate` then steps from sample to sample (`midpoint`).
    #[arg(long)]
    backward: bool,
}

/// Reads models and tables from disk.
pub struct FsLoader;

impl Loader for FsLoader {
    fn load(&self, path: &str) -> Result<String, String> {
        std::fs::read_to_string(path).map_err(|e| io_reason(&e))
    }
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String> {
        let text = self.load(path)?;
        shhs_runtime::table::header(&text).map_err(|e| e.to_string())
    }
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::InvalidData => "it is not UTF-8 text".into(),
        _ => e.to_string(),
    }
}

pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_USAGE } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match cli.command {
        Command::Check { file, emit, set } => with_model(&file, &set, |r| {
            let g = &r.graph;
            match emit {
                Some(Emit::Graph) => out!("{g}"),
                None => outln!(
                    "ok: {file} — model {}: {}, {}, {}, {}",
                    g.name,
                    count(g.elements.len() - g.junction_count(), "element"),
                    count(g.bonds.len(), "bond"),
                    count(g.junction_count(), "junction"),
                    count(g.storage_count(), "storage")
                        + " (`shhs equations` says which keep a state)"
                ),
            }
            0
        }),
        Command::Equations { file, set } => with_model(&file, &set, |r| match derive(r) {
            Ok(ss) => {
                out!("{ss}");
                0
            }
            Err(code) => code,
        }),
        Command::Simulate {
            file,
            t_end,
            set,
            rtol,
            atol,
            method,
            output,
            every,
            format,
            audit,
            cycle,
            plot,
        } => {
            let parse_time = |what: &str, v: &Option<String>| -> Result<Option<f64>, String> {
                v.as_ref()
                    .map(|s| {
                        quantity(s, units::Dim::new(0, 0, 1, 0))
                            .map_err(|e| format!("--{what} {s}: {e}"))
                    })
                    .transpose()
            };
            let every_step = every.as_deref() == Some("step");
            let every = if every_step { None } else { every };
            let (t_end, every) = match (parse_time("t-end", &t_end), parse_time("every", &every)) {
                (Ok(a), Ok(b)) => (a, b),
                (Err(e), _) | (_, Err(e)) => {
                    eprintln!("error: {e}");
                    return EXIT_USAGE;
                }
            };
            if !(rtol > 0.0 && atol > 0.0)
                || t_end.is_some_and(|t| !(t > 0.0))
                || every.is_some_and(|d| !(d > 0.0))
            {
                eprintln!("error: --rtol, --atol, --t-end and --every must be positive");
                return EXIT_USAGE;
            }
            let default = if set.backward {
                MethodArg::Midpoint
            } else {
                MethodArg::Bdf
            };
            if set.backward && !matches!(method, None | Some(MethodArg::Midpoint)) {
                // Their stages fall on the samples, where the imposed speed's slope jumps.
                eprintln!("error: --backward steps from sample to sample with `--method midpoint`; the other methods evaluate at the samples, where the table's slope (the vehicle's acceleration) jumps");
                return EXIT_USAGE;
            }
            if !set.backward && matches!(method, Some(MethodArg::Midpoint)) {
                // No error control: right for slow states at a cycle's samples only.
                eprintln!("error: `--method midpoint` takes one step per table sample with no error control: it is the backward evaluation's (`--backward`); forward, use bdf, rodas4 or dopri5");
                return EXIT_USAGE;
            }
            let method = match method.unwrap_or(default) {
                MethodArg::Rodas4 => shhs_runtime::Method::Rodas4,
                MethodArg::Dopri5 => shhs_runtime::Method::Dopri5,
                MethodArg::Bdf => shhs_runtime::Method::Bdf,
                MethodArg::Midpoint => shhs_runtime::Method::Midpoint,
            };
            let options = shhs_runtime::Options {
                method,
                rtol,
                atol,
                every,
                ..Default::default()
            };
            let cycle = match cycle
                .map(|c| crate::simulate::cycle_path(&file, &c))
                .transpose()
            {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return EXIT_USAGE;
                }
            };
            let req = crate::simulate::Request {
                plot,
                cycle,
                audit,
                t_end,
                options,
                csv: output,
                csv_at_samples: !every_step && every.is_none(),
                json: format == Format::Json,
            };
            with_model(&file, &set, |r| simulate(r, &req, set.params.as_deref()))
        }
        Command::Optimize {
            file,
            study,
            method,
            max_evals,
            starts,
            plot,
            history,
        } => {
            let common = match study.common(&file) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return EXIT_USAGE;
                }
            };
            let req = crate::study::OptimizeRequest {
                common,
                method: match method {
                    OptMethod::Bfgs => crate::study::Method::Bfgs,
                    OptMethod::NelderMead => crate::study::Method::NelderMead,
                    OptMethod::Both => crate::study::Method::Both,
                },
                max_evaluations: max_evals.max(1),
                starts: starts.max(1),
                plot,
                history,
            };
            with_model(&file, &study.set, |r| match derive(r) {
                Ok(ss) => {
                    let outs = [req.plot.as_deref(), req.history.as_deref()];
                    let cycle = req.common.cycle.as_deref();
                    let reads = [cycle, study.set.params.as_deref()];
                    match refuse_sources(r, &ss, &reads, &outs) {
                        Ok(()) => report(crate::study::optimize(&ss, &req)),
                        Err(code) => code,
                    }
                }
                Err(code) => code,
            })
        }
        Command::Sweep {
            file,
            study,
            output,
            resume,
            shard,
            threads,
            method,
            verify,
        } => {
            let held = !storage_names(&study.set.quasi_static).is_empty();
            if verify > 0 && !held {
                eprintln!("error: --verify re-scores the best designs with the full model: it needs --quasi-static");
                return EXIT_USAGE;
            }
            let parsed = study.common(&file).and_then(|mut c| {
                c.options.method = match method {
                    SweepMethod::Rodas4 => shhs_runtime::Method::Rodas4,
                    SweepMethod::Bdf => shhs_runtime::Method::Bdf,
                };
                let shard = shard
                    .as_deref()
                    .map(crate::design::sweep::Shard::parse)
                    .transpose()?
                    .unwrap_or(crate::design::sweep::Shard::WHOLE);
                if threads == Some(0) {
                    return Err("--threads must be at least 1".into());
                }
                Ok((c, shard))
            });
            let (common, shard) = match parsed {
                Ok(x) => x,
                Err(e) => {
                    eprintln!("error: {e}");
                    return EXIT_USAGE;
                }
            };
            let req = crate::study::SweepRequest {
                common,
                out: output,
                resume,
                shard,
                threads,
                model_path: file.clone(),
            };
            let mut best = Vec::new();
            let code = with_model(&file, &study.set, |r| match derive(r) {
                Ok(ss) => {
                    let cycle = req.common.cycle.as_deref();
                    let reads = [cycle, study.set.params.as_deref()];
                    match refuse_sources(r, &ss, &reads, &[Some(&req.out)]) {
                        Ok(()) => report(crate::study::run_sweep(&ss, &req).map(|(text, b)| {
                            best = b;
                            text
                        })),
                        Err(code) => code,
                    }
                }
                Err(code) => code,
            });
            if code != 0 || verify == 0 || best.is_empty() {
                return code;
            }
            // The same study on the model as written.
            let full = SetArgs {
                set: study.set.set.clone(),
                params: study.set.params.clone(),
                quasi_static: Vec::new(),
                quasi_static_optional: false,
                backward: false,
            };
            best.truncate(verify);
            with_model(&file, &full, |r| match derive(r) {
                Ok(ss) => report(crate::study::verify(&ss, &req, &best)),
                Err(code) => code,
            })
        }
        Command::Compare {
            files,
            cycles,
            plot,
            rtol,
            atol,
            format,
            quasi_static,
        } => compare(
            &files,
            &cycles,
            plot.as_deref(),
            (rtol, atol),
            &quasi_static,
            format == Format::Json,
        ),
        Command::Merge { inputs, output } => report(crate::study::merge(&inputs, &output)),
        Command::Graph { file, set } => with_model(&file, &set, |r| {
            match shhs_compiler::causality::assign(&r.graph) {
                Ok(c) => {
                    out!("{}", shhs_compiler::dot::to_dot(&r.graph, Some(&c)));
                    0
                }
                Err(diags) => {
                    out!("{}", shhs_compiler::dot::to_dot(&r.graph, None));
                    let color = std::io::stderr().is_terminal();
                    eprint!("{}", diagnostic::render(&r.sources, &diags, color, 100));
                    EXIT_MODEL
                }
            }
        }),
    }
}

/// An output path that names a file the run reads (the model, an import, a table, a
/// map, the `--cycle` or `--params` file) or another output of the same run is refused
/// before anything is written: results never overwrite their sources or each other.
/// `Err` holds the exit code, the message printed.
fn refuse_sources(
    r: &shhs_compiler::Resolved,
    ss: &shhs_compiler::equations::StateSpace,
    reads: &[Option<&str>],
    outputs: &[Option<&str>],
) -> Result<(), i32> {
    let sources: Vec<&str> = r
        .sources
        .paths()
        .chain(ss.inputs.iter().map(|u| u.path.as_str()))
        .chain(ss.graph.maps.iter().map(|m| m.path.as_str()))
        .chain(reads.iter().flatten().copied())
        .collect();
    let outs: Vec<&str> = outputs.iter().flatten().copied().collect();
    for (k, out) in outs.iter().enumerate() {
        if let Some(src) = sources.iter().find(|src| same_file(out, src)) {
            eprintln!(
                "error: `{out}` is a file this run reads (`{src}`): write the results to another file"
            );
            return Err(EXIT_USAGE);
        }
        // A device is written to, not replaced: two outputs may share `/dev/null`.
        let device = std::fs::metadata(out).is_ok_and(|m| !m.is_file());
        if let Some(other) = outs[..k].iter().find(|o| !device && same_file(out, o)) {
            eprintln!(
                "error: `{out}` and `{other}` are one file: give each output a path of its own"
            );
            return Err(EXIT_USAGE);
        }
    }
    Ok(())
}

/// Whether two paths name one file, existing or to be written (then by its folder).
fn same_file(a: &str, b: &str) -> bool {
    let identity = |p: &str| {
        let p = std::path::Path::new(p);
        std::fs::canonicalize(p).ok().or_else(|| {
            let parent = match p.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => std::path::Path::new("."),
            };
            Some(std::fs::canonicalize(parent).ok()?.join(p.file_name()?))
        })
    };
    match (identity(a), identity(b)) {
        (Some(x), Some(y)) => x == y,
        _ => false,
    }
}

/// Print a study's report, or its error with its exit code.
fn report(result: Result<String, crate::study::Failed>) -> i32 {
    match result {
        Ok(text) => {
            out!("{text}");
            0
        }
        Err((code, e)) => {
            eprintln!("error: {e}");
            code
        }
    }
}

/// `shhs compare`: every model over every cycle. A model that does not check ends the
/// command (exit 1) before anything is simulated; a run that fails is reported in the
/// table with what it computed, and the command exits 3.
fn compare(
    files: &[String],
    cycles: &[String],
    plot: Option<&str>,
    (rtol, atol): (f64, f64),
    quasi_static: &[String],
    json: bool,
) -> i32 {
    if !(rtol > 0.0 && atol > 0.0) {
        eprintln!("error: --rtol and --atol must be positive");
        return EXIT_USAGE;
    }
    let set = SetArgs {
        set: Vec::new(),
        params: None,
        quasi_static: quasi_static.to_vec(),
        quasi_static_optional: true,
        backward: false,
    };
    let mut models = Vec::new();
    for file in files {
        let mut got = None;
        let code = with_model(file, &set, |r| match derive(r) {
            Ok(ss) => {
                if let Some(out) = plot {
                    if let Err(code) = refuse_sources(r, &ss, &[], &[Some(out)]) {
                        return code;
                    }
                }
                got = Some(ss);
                0
            }
            Err(code) => code,
        });
        match got {
            Some(ss) if code == 0 => models.push((file.clone(), ss)),
            _ => return code,
        }
    }
    if let Err(e) = quasi_static_somewhere(quasi_static, &models) {
        eprintln!("error: {e}");
        return EXIT_USAGE;
    }
    let mut paths = Vec::new();
    for c in cycles {
        let mut per_model = Vec::new();
        for (file, _) in &models {
            match crate::simulate::cycle_path(file, c) {
                Ok(p) => per_model.push(p),
                Err(e) => {
                    eprintln!("error: {e}");
                    return EXIT_USAGE;
                }
            }
        }
        paths.push(per_model);
    }
    let mut rows = Vec::new();
    let mut failed = false;
    let total = models.len() * cycles.len();
    for (ci, c) in cycles.iter().enumerate() {
        for (mi, (_, ss)) in models.iter().enumerate() {
            eprintln!(
                "[{}/{total}] {} over {c}",
                ci * models.len() + mi + 1,
                ss.name
            );
            let req = crate::simulate::Request {
                plot: None,
                cycle: Some(paths[ci][mi].clone()),
                audit: false,
                t_end: None,
                options: shhs_runtime::Options {
                    method: shhs_runtime::Method::Bdf,
                    rtol,
                    atol,
                    ..Default::default()
                },
                csv: None,
                csv_at_samples: false,
                json: false,
            };
            match crate::simulate::run(ss, &req) {
                Ok((o, _, _)) => {
                    let why = o
                        .failure
                        .as_ref()
                        .map(|f| crate::simulate::describe_failure(ss, f));
                    failed |= why.is_some();
                    rows.push(crate::compare::Row::of(ss, c, &o, why));
                }
                Err(e) => {
                    eprintln!("error: {} over {c}: {e}", ss.name);
                    return EXIT_MODEL;
                }
            }
        }
    }
    if let Some(path) = plot {
        let names: Vec<String> = models.iter().map(|(_, ss)| ss.name.clone()).collect();
        let svg = crate::compare::svg(&rows, &names, cycles);
        if let Err(e) = crate::output::write(path, &svg) {
            eprintln!("error: {e}");
            return EXIT_USAGE;
        }
    }
    if json {
        out!("{}", crate::compare::json(&rows));
    } else {
        out!("{}", crate::compare::table(&rows));
    }
    if failed {
        crate::simulate::EXIT_NUMERICAL
    } else {
        0
    }
}

/// The `--quasi-static` names as given, trimmed; a stray comma (`tm.oil,`) names nothing.
fn storage_names(names: &[String]) -> Vec<String> {
    (names.iter().map(|n| n.trim()))
        .filter(|n| !n.is_empty())
        .map(str::to_string)
        .collect()
}

/// Every `--quasi-static` name of `compare` selects a storage in one of the models at
/// least (a typo is not silently nothing); what each model holds is said.
fn quasi_static_somewhere(
    names: &[String],
    models: &[(String, shhs_compiler::equations::StateSpace)],
) -> Result<(), String> {
    let names = storage_names(names);
    if names.is_empty() {
        return Ok(());
    }
    for name in &names {
        let found = models.iter().any(|(_, ss)| {
            (ss.graph.elements.iter()).any(|e| {
                e.kind.is_storage() && shhs_compiler::resolve::selects_storage(name, &e.name)
            })
        });
        if !found {
            let storages: Vec<&str> = (models.iter())
                .flat_map(|(_, ss)| ss.graph.elements.iter())
                .filter(|e| e.kind.is_storage())
                .map(|e| e.name.as_str())
                .collect();
            let hint = match shhs_compiler::diagnostic::did_you_mean(name, storages.into_iter()) {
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
        eprintln!("quasi-static in {file}: {what}");
    }
    Ok(())
}

fn simulate(
    r: &shhs_compiler::Resolved,
    req: &crate::simulate::Request,
    params: Option<&str>,
) -> i32 {
    let ss = match derive_with(r, req.audit) {
        Ok(ss) => ss,
        Err(code) => return code,
    };
    let outs = [req.csv.as_deref(), req.plot.as_deref()];
    if let Err(code) = refuse_sources(r, &ss, &[req.cycle.as_deref(), params], &outs) {
        return code;
    }
    let (outcome, csv, svg) = match crate::simulate::run(&ss, req) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return match e {
                crate::simulate::Refused::Model(_) => EXIT_MODEL,
                crate::simulate::Refused::Usage(_) => EXIT_USAGE,
            };
        }
    };
    for (path, text) in [(&req.csv, Some(&csv)), (&req.plot, svg.as_ref())] {
        if let (Some(path), Some(text)) = (path, text) {
            if let Err(e) = crate::output::write(path, text) {
                eprintln!("error: {e}");
                return EXIT_USAGE;
            }
        }
    }
    out!(
        "{}",
        crate::simulate::summary(&ss, &outcome, req.options.method, req.json)
    );
    if let (Some(path), false) = (&req.csv, req.json) {
        let rows = csv.lines().filter(|l| !l.starts_with('#')).count() - 1;
        if rows < outcome.times.len() {
            outln!(
                "  {path}: {rows} rows at the input tables' samples (`--every step` for all {})",
                outcome.times.len()
            );
        }
    }
    match &outcome.failure {
        None => 0,
        Some(f) => {
            eprintln!("error: {}", crate::simulate::describe_failure(&ss, f));
            if let Some(path) = &req.csv {
                eprintln!("  the results up to the failure are in {path}, marked incomplete");
            }
            crate::simulate::EXIT_NUMERICAL
        }
    }
}

/// A quantity with an optional unit (`1369`, `20min`, `0.5 s`), in SI, of dimension `dim`.
fn quantity(text: &str, dim: units::Dim) -> Result<f64, String> {
    let (v, d) = parse_value(text)?;
    if let Some(d) = d {
        if !d.same(dim) {
            return Err(format!("expected a quantity in {dim}, got {d}"));
        }
    }
    Ok(v)
}

/// `12.5`, `11cc/rev`, `2 bar`: the SI value and the dimension of its unit, if written.
pub(crate) fn parse_value(value: &str) -> Result<(f64, Option<units::Dim>), String> {
    let value = value.trim();
    let split = value
        .char_indices()
        .find(|&(i, c)| {
            c.is_alphabetic()
                && !((c == 'e' || c == 'E')
                    && value[i + 1..]
                        .starts_with(|d: char| d.is_ascii_digit() || d == '-' || d == '+'))
        })
        .map_or(value.len(), |(i, _)| i);
    let (num, unit) = value.split_at(split);
    if num.trim().is_empty() {
        return Err(format!(
            "`{value}` is not a number: write a number and its unit, e.g. `20 s`, `10 L`"
        ));
    }
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{}` is not a number", num.trim()))?;
    let (factor, dim) = if unit.trim().is_empty() {
        (1.0, None)
    } else {
        let u = units::parse_unit_text(unit.trim())?;
        (u.factor, Some(u.dim))
    };
    let si = v * factor;
    if !si.is_finite() {
        return Err("the value is not finite".into());
    }
    Ok((si, dim))
}

/// Derive the state equations, rendering any diagnostic; `Err` holds the exit code.
fn derive(r: &shhs_compiler::Resolved) -> Result<shhs_compiler::equations::StateSpace, i32> {
    derive_with(r, false)
}

fn derive_with(
    r: &shhs_compiler::Resolved,
    audit: bool,
) -> Result<shhs_compiler::equations::StateSpace, i32> {
    let opts = shhs_compiler::equations::DeriveOptions { audit };
    shhs_compiler::equations::derive_with(&r.graph, &opts).map_err(|diags| {
        let color = std::io::stderr().is_terminal();
        eprint!("{}", diagnostic::render(&r.sources, &diags, color, 100));
        eprintln!(
            "{} error{}",
            diags.len(),
            if diags.len() == 1 { "" } else { "s" }
        );
        EXIT_MODEL
    })
}

/// Check the model, render its diagnostics or hand the result on.
fn with_model(
    file: &str,
    set: &SetArgs,
    then: impl FnOnce(&shhs_compiler::Resolved) -> i32,
) -> i32 {
    match std::fs::metadata(file) {
        Err(e) => {
            eprintln!("error: cannot read `{file}`: {}", io_reason(&e));
            return EXIT_USAGE;
        }
        Ok(m) if m.is_dir() => {
            eprintln!("error: `{file}` is a folder: name a `.shhs` file");
            return EXIT_USAGE;
        }
        Ok(_) => {}
    }
    // The file named on the command line must be text, as it must exist (exit 2 for
    // both); an import that is not is the model's error.
    if let Ok(bytes) = std::fs::read(file) {
        if let Err(e) = std::str::from_utf8(&bytes) {
            let before = &bytes[..e.valid_up_to()];
            let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
            let col = before.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
            eprintln!(
                "error: `{file}` is not UTF-8 text: the first byte that is not is at line {line}, byte {col} of it"
            );
            return EXIT_USAGE;
        }
    }
    let mut items = Vec::new();
    if let Some(path) = &set.params {
        match read_params(path) {
            Ok(lines) => items = lines,
            Err(msg) => {
                eprintln!("error: {msg}");
                return EXIT_USAGE;
            }
        }
    }
    // `--set` wins over the file: later entries replace earlier ones.
    let from_file = items.len();
    items.extend(set.set.iter().cloned());
    let overrides = match parse_overrides(&items, from_file) {
        Ok(o) => Overrides {
            quasi_static: storage_names(&set.quasi_static),
            quasi_static_optional: set.quasi_static_optional,
            backward: set.backward,
            ..o
        },
        Err(msg) => {
            eprintln!("error: {msg}");
            return EXIT_USAGE;
        }
    };
    match shhs_compiler::check(file, &FsLoader, &overrides) {
        Ok(r) => then(&r),
        Err(f) => {
            let color = std::io::stderr().is_terminal();
            eprint!(
                "{}",
                diagnostic::render(&f.sources, &f.diagnostics, color, 100)
            );
            let n = f.diagnostics.len();
            eprintln!("{n} error{} in {file}", if n == 1 { "" } else { "s" });
            // Mistakes in the command line's values alone (`--set`, `--params`,
            // `--quasi-static`) are usage errors: the model itself is sound.
            let usage = f
                .diagnostics
                .iter()
                .all(|d| d.code == diagnostic::Code::BadOverride);
            if usage {
                EXIT_USAGE
            } else {
                EXIT_MODEL
            }
        }
    }
}

/// The `NAME = VALUE` lines of a parameter-set file, each tagged with its place.
fn read_params(path: &str) -> Result<Vec<String>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("--params: cannot read `{path}`: {}", io_reason(&e)))?;
    let mut out = Vec::new();
    // A byte-order mark would become part of the first name, invisibly.
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    for (k, line) in text.lines().enumerate() {
        let body = line.split("//").next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        if !body.contains('=') {
            return Err(format!(
                "{path}:{}: write `NAME = VALUE`, e.g. `V_a = 8 L`",
                k + 1
            ));
        }
        out.push(format!("{body}\u{0}{path}:{}", k + 1));
    }
    Ok(out)
}

/// `NAME=VALUE[unit]`, e.g. `V_a=10L`, `mp.D=11cc/rev`, `P0=9e6`. The first `from_file`
/// items come from a parameter file (tagged `item\0place`); a later item may replace one
/// of those, not another `--set`.
fn parse_overrides(items: &[String], from_file: usize) -> Result<Overrides, String> {
    let mut o = Overrides::default();
    let mut from_set = std::collections::BTreeSet::new();
    for (n, tagged) in items.iter().enumerate() {
        let (item, place) = match tagged.split_once('\u{0}') {
            Some((i, p)) => (i, Some(p)),
            None => (tagged.as_str(), None),
        };
        let what = match place {
            Some(p) => format!("{p}: `{item}`"),
            None => format!("`--set {item}`"),
        };
        let Some((name, value)) = item.split_once('=') else {
            return Err(format!("{what}: write NAME=VALUE, e.g. `--set V_a=10L`"));
        };
        let name = name.trim();
        let (si, dim) = parse_value(value).map_err(|e| format!("{what}: {e}"))?;
        let twice = o.values.insert(name.to_string(), (si, dim)).is_some();
        let origin = match place {
            Some(p) => format!("{p}: `{}`", item.trim()),
            None => format!("`--set {}`", item.trim()),
        };
        o.origins.insert(name.to_string(), origin);
        if n >= from_file && !from_set.insert(name.to_string()) {
            return Err(format!("`--set {name}` is given twice"));
        }
        if twice && n < from_file {
            return Err(format!("{what}: `{name}` is given twice in the file"));
        }
    }
    Ok(o)
}

fn count(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}
