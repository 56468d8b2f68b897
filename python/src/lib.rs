//! `shhs._shhs`: the compiled core of the Python package. A `CompiledModel` is a model
//! loaded, derived and compiled once (as `shhs simulate` would); `simulate` runs it with
//! the GIL released and hands back the recorded solution as one buffer of f64. The
//! Python layer (`python/shhs/__init__.py`) turns that into numpy and pandas objects and
//! raises the package's exceptions.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use shhs::error::Error;
use shhs::model::{self, LoadOptions};
use shhs::simulate::{self, Request};
use shhs_compiler::codegen::{CompileOptions, CompiledModel};
use shhs_compiler::equations::StateSpace;
use shhs_compiler::Resolved;
use shhs_runtime::{Method, Options};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// A model and its compiled code; with the energy audit's states compiled on first use.
#[pyclass(frozen, name = "CompiledModel", module = "shhs._shhs")]
struct PyModel {
    file: String,
    /// How it was loaded (its parameter file, which a study's output may not replace;
    /// `sweep`'s `verify` loads it again without the storages held).
    load: LoadOptions,
    resolved: Resolved,
    plain: Compiled,
    audited: OnceLock<Result<Compiled, String>>,
}

struct Compiled {
    ss: StateSpace,
    code: CompiledModel,
}

impl Compiled {
    fn new(resolved: &Resolved, audit: bool) -> Result<Compiled, Error> {
        let ss = model::derive(resolved, audit)?;
        let code = CompiledModel::new(&ss, &CompileOptions::default())
            .map_err(|e| Error::Model(e.to_string()))?;
        Ok(Compiled { ss, code })
    }
}

/// The Python exception of a library error: a model's errors are `shhs.ModelError` with
/// the rendered text and one dict per diagnostic; a usage error is `ValueError`.
fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let errors = match py.import("shhs.errors") {
        Ok(m) => m,
        Err(err) => return err,
    };
    let raise = |class: &str, args: (String, Vec<Py<PyAny>>)| -> PyErr {
        match errors.getattr(class).and_then(|c| c.call1(args)) {
            Ok(v) => PyErr::from_value(v),
            Err(err) => err,
        }
    };
    match &e {
        Error::Usage(m) => PyValueError::new_err(m.clone()),
        Error::Diagnostics {
            failure,
            usage: true,
            ..
        } => PyValueError::new_err(
            shhs_compiler::diagnostic::render(&failure.sources, &failure.diagnostics, false, 100)
                + &e.to_string(),
        ),
        Error::Diagnostics { failure, .. } => {
            let mut list = Vec::new();
            for d in &failure.diagnostics {
                let dict = PyDict::new(py);
                let place = d.span().map(|s| failure.sources.locate(s));
                let set = || -> PyResult<()> {
                    dict.set_item("code", d.code.as_str())?;
                    dict.set_item("message", &d.message)?;
                    dict.set_item("file", place.as_ref().map(|p| p.path))?;
                    dict.set_item("line", place.as_ref().map(|p| p.line))?;
                    dict.set_item("column", place.as_ref().map(|p| p.col))?;
                    dict.set_item("help", d.help.as_deref())?;
                    Ok(())
                };
                if let Err(err) = set() {
                    return err;
                }
                list.push(dict.into_any().unbind());
            }
            raise("ModelError", (e.render(false), list))
        }
        Error::Model(m) => raise("ModelError", (m.clone(), Vec::new())),
        Error::Numerical(m) => raise("SimulationError", (m.clone(), Vec::new())),
    }
}

#[pymethods]
impl PyModel {
    /// The model's name.
    #[getter]
    fn name(&self) -> &str {
        &self.plain.ss.name
    }

    /// The file it was loaded from.
    #[getter]
    fn file(&self) -> &str {
        &self.file
    }

    /// The independent parameters: name, SI value, unit, and the `design` range where
    /// the model declares one (`(lo, hi, step)` in SI, step None for none).
    #[getter]
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let g = &self.plain.ss.graph;
        let list = PyList::empty(py);
        for p in &self.plain.ss.params {
            let design = (g.designs.iter())
                .find(|d| g.params[d.param as usize].name == p.name)
                .map(|d| (d.lo, d.hi, d.step));
            let d = PyDict::new(py);
            d.set_item("name", &p.name)?;
            d.set_item("value", p.value)?;
            d.set_item("unit", p.dim.to_string())?;
            d.set_item("design", design)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The states: name, unit, and what each is, in words.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for s in &self.plain.ss.states {
            let d = PyDict::new(py);
            d.set_item("name", &s.name)?;
            d.set_item("unit", simulate::unit_of(s))?;
            d.set_item("meaning", &s.meaning)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The outputs: name and unit.
    #[getter]
    fn outputs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for o in &self.plain.ss.outputs {
            let d = PyDict::new(py);
            d.set_item("name", &o.name)?;
            d.set_item("unit", o.dim.to_string())?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// The state equations, as `shhs equations` prints them.
    fn equations(&self) -> String {
        shhs::stack::deep(|| self.plain.ss.to_string())
    }

    /// The bond graph as Graphviz DOT with its causal strokes, as `shhs graph` prints it.
    fn graph(&self) -> String {
        shhs_compiler::dot::to_dot(&self.plain.ss.graph, Some(&self.plain.ss.causality))
    }

    /// Simulate. Times are strings with units or numbers of seconds; `set` maps
    /// parameter names to values (strings with units, or SI numbers). Returns a dict:
    /// `columns` and `units` (time, states, outputs), `data` (row-major f64 bytes),
    /// `summary` (the JSON of `shhs simulate --format json`), and `failure` (None, or
    /// the message, time and state of a numerical failure; the data then ends there).
    #[pyo3(signature = (cycle=None, t_end=None, every=None, method=None, rtol=1e-6, atol=1e-10, audit=false, set=None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        cycle: Option<String>,
        t_end: Option<String>,
        every: Option<String>,
        method: Option<String>,
        rtol: f64,
        atol: f64,
        audit: bool,
        set: Option<Vec<(String, String)>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let compiled = if audit {
            let got = self.audited.get_or_init(|| {
                let built = shhs::stack::deep(|| Compiled::new(&self.resolved, true));
                built.map_err(|e| e.render(false))
            });
            got.as_ref()
                .map_err(|m| to_py(py, Error::Model(m.clone())))?
        } else {
            &self.plain
        };
        let ss = &compiled.ss;
        let req = request(
            ss, &self.file, cycle, t_end, every, method, rtol, atol, audit,
        )
        .map_err(|e| to_py(py, e))?;
        let set = parameters(ss, set.unwrap_or_default()).map_err(|e| to_py(py, e))?;
        let code = &compiled.code;
        let ran = py.detach(|| simulate::run_compiled(ss, code, &req, &set));
        let (outcome, _, _) = ran.map_err(|e| to_py(py, e))?;
        let width = 1 + ss.states.len() + ss.outputs.len();
        let mut data = Vec::with_capacity(outcome.times.len() * width * 8);
        for (r, t) in outcome.times.iter().enumerate() {
            data.extend_from_slice(&t.to_ne_bytes());
            for column in outcome.states.iter().chain(&outcome.outputs) {
                data.extend_from_slice(&column[r].to_ne_bytes());
            }
        }
        let mut columns = vec!["t".to_string()];
        let mut units = vec!["s".to_string()];
        for s in &ss.states {
            columns.push(s.name.clone());
            units.push(simulate::unit_of(s));
        }
        for o in &ss.outputs {
            columns.push(o.name.clone());
            units.push(o.dim.to_string());
        }
        let out = PyDict::new(py);
        out.set_item("columns", columns)?;
        out.set_item("units", units)?;
        out.set_item("data", PyBytes::new(py, &data))?;
        out.set_item(
            "summary",
            simulate::summary(ss, &outcome, req.options.method, true),
        )?;
        let failure = outcome.failure.as_ref().map(|f| {
            let state = f
                .state
                .and_then(|i| ss.states.get(i))
                .map(|s| s.name.clone());
            (simulate::describe_failure(ss, f), f.t, state)
        });
        out.set_item("failure", failure)?;
        Ok(out)
    }

    /// `shhs sweep`: every design of the grid, the rows written to `output` (resumable,
    /// shardable); the report. `progress(done, total)`, if given, is called after every
    /// design (from the sweep's threads, holding the GIL) instead of printing progress;
    /// an exception it raises stops the sweep (the designs being simulated finish, their
    /// rows stay in the `.partial` file) and is raised. When the model was loaded reduced
    /// (`quasi_static`, `backward`), `verify` of the best designs (default: 10 backward,
    /// none quasi-static) are simulated again with the model as written; the report, and
    /// one dict per design verified.
    #[pyo3(signature = (words, output, method, resume, shard, threads, progress=None, verify=None))]
    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &self,
        py: Python<'_>,
        words: StudyWords,
        output: String,
        method: String,
        resume: bool,
        shard: Option<String>,
        threads: Option<usize>,
        progress: Option<Py<PyAny>>,
        verify: Option<usize>,
    ) -> PyResult<(String, Vec<Verified>)> {
        // The designs told so far (counted here, under the lock, so that the calls see
        // them in order) and the callback's first exception.
        let told: Arc<Mutex<(u64, Option<PyErr>)>> = Arc::default();
        let on_design = progress.map(|f| {
            let told = told.clone();
            Arc::new(move |_: u64, total: u64| {
                let mut t = told.lock().unwrap_or_else(|p| p.into_inner());
                t.0 += 1;
                if t.1.is_none() {
                    let done = t.0;
                    t.1 = Python::attach(|py| f.call1(py, (done, total)).err());
                }
                t.1.is_none()
            }) as shhs::design::sweep::OnDesign
        });
        let stop = Arc::new(AtomicBool::new(false));
        let interrupted: Mutex<Option<PyErr>> = Mutex::new(None);
        let run = || -> Result<(String, Vec<Verified>), Error> {
            let mut common = self.common(words)?;
            common.options.method = match method.as_str() {
                "rodas4" => Method::Rodas4,
                "bdf" => Method::Bdf,
                m => return Err(Error::Usage(format!("method `{m}`: use `rodas4` or `bdf`"))),
            };
            let shard = (shard.as_deref())
                .map(shhs::design::sweep::Shard::parse)
                .transpose()
                .map_err(Error::Usage)?
                .unwrap_or(shhs::design::sweep::Shard::WHOLE);
            let sidecar = shhs::design::sweep::sidecar(&output);
            self.refuse(&common, &[Some(&output), Some(&sidecar)])?;
            let req = shhs::study::SweepRequest {
                common,
                out: output.clone(),
                resume,
                shard,
                threads,
                model_path: self.file.clone(),
                on_design,
                stop: Some(stop.clone()),
            };
            let (ss, load) = (&self.plain.ss, &self.load);
            let (r, interrupt) = py.detach(|| {
                interruptible(&stop, || {
                    shhs::study::sweep_verified(ss, &req, load, verify)
                })
            });
            *interrupted.lock().unwrap_or_else(|p| p.into_inner()) = interrupt;
            let (report, best, checked) = r?;
            let rows = match checked {
                Some(c) => (best.iter().zip(&c.full))
                    .map(|(b, e)| Verified::new(b, e))
                    .collect(),
                None => Vec::new(),
            };
            Ok((report.text, rows))
        };
        let report = run().map_err(|e| to_py(py, e));
        // Ctrl-C first, then the callback's exception: either is why the sweep stopped.
        if let Some(e) = interrupted.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(e);
        }
        if let Some(e) = told.lock().unwrap_or_else(|p| p.into_inner()).1.take() {
            return Err(e);
        }
        report
    }

    /// `shhs optimize`: the report, as text and as `--format json`'s JSON; the iterations
    /// are written to `history` (CSV). Ctrl-C
    /// stops the searches at their next iterate and is raised. `progress(iterate)`, if
    /// given, is called with a dict for every iterate (from the searches' threads,
    /// holding the GIL) instead of printing them; an exception it raises stops the
    /// searches at that iterate and is raised.
    #[pyo3(signature = (words, method, max_evals, starts, history, plot, progress=None, compare_with=Vec::new()))]
    #[allow(clippy::too_many_arguments)]
    fn optimize(
        &self,
        py: Python<'_>,
        words: StudyWords,
        method: String,
        max_evals: usize,
        starts: usize,
        history: String,
        plot: Option<String>,
        progress: Option<Py<PyAny>>,
        compare_with: Vec<String>,
    ) -> PyResult<(String, String)> {
        let raised: Arc<Mutex<Option<PyErr>>> = Arc::default();
        let on_iterate = progress.map(|f| {
            let raised = raised.clone();
            Arc::new(
                move |o: shhs::study::Origin,
                      p: &shhs::design::Problem,
                      it: &shhs::design::bfgs::Iterate| {
                    let mut first = raised.lock().unwrap_or_else(|p| p.into_inner());
                    if first.is_none() {
                        *first = Python::attach(|py| {
                            let told = iterate(py, o, p, it)?;
                            f.call1(py, (told,)).map(drop)
                        })
                        .err();
                    }
                    first.is_none()
                },
            ) as shhs::study::OnIterate
        });
        let stop = Arc::new(AtomicBool::new(false));
        let interrupted: Mutex<Option<PyErr>> = Mutex::new(None);
        let run = || -> Result<(String, String), Error> {
            let common = self.common(words)?;
            let method = match method.as_str() {
                "bfgs" => shhs::study::Method::Bfgs,
                "nelder-mead" => shhs::study::Method::NelderMead,
                "both" => shhs::study::Method::Both,
                m => {
                    return Err(Error::Usage(format!(
                        "method `{m}`: use `bfgs`, `nelder-mead` or `both`"
                    )))
                }
            };
            self.refuse(&common, &[Some(&history), plot.as_deref()])?;
            let req = shhs::study::OptimizeRequest {
                common,
                method,
                max_evaluations: max_evals,
                starts,
                plot,
                history: Some(history.clone()),
                compare_with,
                stop: Some(stop.clone()),
                on_iterate,
            };
            let (ss, file, load) = (&self.plain.ss, &self.file, &self.load);
            let (r, interrupt) = py.detach(|| {
                interruptible(&stop, || {
                    shhs::study::optimize_verified(ss, &req, file, load)
                })
            });
            *interrupted.lock().unwrap_or_else(|p| p.into_inner()) = interrupt;
            r.map(|(r, _)| (r.text, r.json.to_string()))
        };
        let report = run().map_err(|e| to_py(py, e));
        if let Some(e) = interrupted.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(e);
        }
        if let Some(e) = raised.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Err(e);
        }
        report
    }
}

/// An iterate of a search as `optimize`'s `progress` gets it: its record in
/// `optimize --format json` (design by name, objective, eta_EE, counts, merit, …) with
/// where it comes from (`method`, `start`), as a dict.
fn iterate<'py>(
    py: Python<'py>,
    o: shhs::study::Origin,
    p: &shhs::design::Problem,
    it: &shhs::design::bfgs::Iterate,
) -> PyResult<Bound<'py, PyAny>> {
    let mut record = shhs::study::iterate_json(p, it);
    if let Some(m) = record.as_object_mut() {
        m.insert("method".into(), o.method.into());
        m.insert("start".into(), o.start.into());
    }
    py.import("json")?
        .call_method1("loads", (record.to_string(),))
}

/// Run `f` on a thread of its own while this one, the caller's (Python's main thread, where
/// Ctrl-C is seen), checks for signals every 100 ms without holding the GIL. A
/// `KeyboardInterrupt` sets `stop`, waits for `f` to wind down (no new design starts) and
/// is returned beside `f`'s result.
fn interruptible<T: Send>(stop: &AtomicBool, f: impl FnOnce() -> T + Send) -> (T, Option<PyErr>) {
    let caller = std::thread::current();
    std::thread::scope(|s| {
        let worker = s.spawn(move || {
            let r = f();
            caller.unpark();
            r
        });
        let mut raised = None;
        while !worker.is_finished() {
            std::thread::park_timeout(std::time::Duration::from_millis(100));
            if raised.is_none() {
                if let Err(e) = Python::attach(|py| py.check_signals()) {
                    stop.store(true, Ordering::Relaxed);
                    raised = Some(e);
                }
            }
        }
        match worker.join() {
            Ok(r) => (r, raised),
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// A design of a sweep's best simulated again with the model as written: a dict in Python.
#[derive(IntoPyObject)]
struct Verified {
    /// The design's index in the grid (the row's `index`).
    index: u64,
    /// The objective found with the storages held, and with the model as written.
    quasi_static: f64,
    full: f64,
    /// η_EE with the model as written.
    eta: f64,
    feasible: bool,
    /// What makes it infeasible: violated limits, or the simulation's failure.
    why: Vec<String>,
}

impl Verified {
    fn new(b: &shhs::study::Best, e: &shhs::design::Evaluation) -> Verified {
        Verified {
            index: b.index,
            quasi_static: b.objective,
            full: e.objective,
            eta: e.eta,
            feasible: e.feasible(),
            why: (e.violations.iter().cloned())
                .chain(e.failure.clone())
                .collect(),
        }
    }
}

/// A design study's words, as `optimize` and `sweep` take them on the command line.
#[derive(FromPyObject)]
struct StudyWords {
    vars: Vec<String>,
    objective: String,
    mass_penalty: f64,
    limits: Vec<String>,
    no_default_limits: bool,
    max_miss_rms: Option<String>,
    acc_mass: Option<String>,
    precharge_rule: bool,
    cycle: Option<String>,
    t_end: Option<String>,
    rtol: f64,
    atol: f64,
}

impl PyModel {
    /// The study's settings.
    fn common(&self, w: StudyWords) -> Result<shhs::study::Common, Error> {
        let spec = shhs::design::problem::Spec {
            vars: w.vars,
            objective: w.objective,
            mass_penalty: w.mass_penalty,
            limits: w.limits,
            no_default_limits: w.no_default_limits,
            max_miss_rms: w.max_miss_rms,
            acc_mass: w.acc_mass,
            precharge_rule: w.precharge_rule,
        };
        let (cycle, t_end) = (w.cycle.as_deref(), w.t_end.as_deref());
        shhs::study::Common::new(&self.file, spec, cycle, t_end, (w.rtol, w.atol))
    }

    /// Refuse outputs that would replace what the study reads, or each other.
    fn refuse(&self, common: &shhs::study::Common, outputs: &[Option<&str>]) -> Result<(), Error> {
        let cycle = common.cycle.as_ref().map(|c| c.path.as_str());
        let reads = [cycle, self.load.params.as_deref()];
        shhs::files::refuse_sources(&self.resolved, &self.plain.ss, &reads, outputs)
    }
}

/// The run's request, checked as the command line checks its options.
#[allow(clippy::too_many_arguments)]
fn request(
    ss: &StateSpace,
    file: &str,
    cycle: Option<String>,
    t_end: Option<String>,
    every: Option<String>,
    method: Option<String>,
    rtol: f64,
    atol: f64,
    audit: bool,
) -> Result<Request, Error> {
    let usage = Error::Usage;
    let t_end = shhs::value::positive_time("t_end", t_end.as_deref()).map_err(usage)?;
    let every = shhs::value::positive_time("every", every.as_deref()).map_err(usage)?;
    let (rtol, atol) = simulate::tolerances(rtol, atol)?;
    let asked = match method.as_deref() {
        None => None,
        Some("bdf") => Some(Method::Bdf),
        Some("rodas4") => Some(Method::Rodas4),
        Some("dopri5") => Some(Method::Dopri5),
        Some("midpoint") => Some(Method::Midpoint),
        Some(m) => {
            return Err(usage(format!(
                "method `{m}`: use `bdf`, `rodas4`, `dopri5` or (backward) `midpoint`"
            )))
        }
    };
    let method = simulate::method_for(asked, ss.graph.backward.is_some())?;
    let cycle = cycle
        .map(|c| shhs::cycle::parse(file, &c))
        .transpose()
        .map_err(usage)?;
    Ok(Request {
        plot: None,
        cycle,
        audit,
        t_end,
        options: Options {
            method,
            rtol,
            atol,
            every,
            ..Options::default()
        },
        csv: None,
        csv_at_samples: false,
        json: true,
        units: Vec::new(),
    })
}

/// `set`'s values in SI, each checked against its parameter's unit.
fn parameters(ss: &StateSpace, set: Vec<(String, String)>) -> Result<Vec<(String, f64)>, Error> {
    let mut out = Vec::new();
    for (name, text) in set {
        let Some(p) = ss.params.iter().find(|p| p.name == name) else {
            if (ss.graph.params.iter()).any(|p| p.fixed && p.name == name) {
                return Err(Error::Usage(simulate::not_settable(ss, &name)));
            }
            let names = ss.params.iter().map(|p| p.name.as_str());
            let hint = shhs_compiler::diagnostic::did_you_mean(&name, names)
                .map(|n| format!("; did you mean `{n}`?"))
                .unwrap_or_default();
            return Err(Error::Usage(format!(
                "set: model `{}` has no parameter `{name}` a run can set{hint}",
                ss.name
            )));
        };
        let (v, dim) = shhs::value::parse_value(&text)
            .map_err(|e| Error::Usage(format!("set {name}: {e}")))?;
        if let Some(d) = dim {
            if !d.same(p.dim) {
                return Err(Error::Usage(format!(
                    "set {name} = {text}: `{name}` is in {}, not {d}",
                    p.dim
                )));
            }
        }
        out.push((name, v));
    }
    Ok(out)
}

/// Load, check, derive and compile a model, as `shhs simulate` does before it runs.
#[pyfunction]
#[pyo3(signature = (path, params=None, set=None, quasi_static=None, backward=false))]
fn load(
    py: Python<'_>,
    path: String,
    params: Option<String>,
    set: Option<Vec<String>>,
    quasi_static: Option<Vec<String>>,
    backward: bool,
) -> PyResult<PyModel> {
    let o = LoadOptions {
        params,
        set: set.unwrap_or_default(),
        quasi_static: quasi_static.unwrap_or_default(),
        quasi_static_optional: false,
        backward,
    };
    // On a thread whose stack holds what the model nests (`shhs::stack`).
    let built = py.detach(|| {
        shhs::stack::deep(|| -> Result<(Resolved, Compiled), Error> {
            let resolved = model::load(&path, &o)?;
            let plain = Compiled::new(&resolved, false)?;
            Ok((resolved, plain))
        })
    });
    let (resolved, plain) = built.map_err(|e| to_py(py, e))?;
    Ok(PyModel {
        file: path,
        load: o,
        resolved,
        plain,
        audited: OnceLock::new(),
    })
}

#[pymodule]
fn _shhs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_class::<PyModel>()?;
    Ok(())
}
