//! One FMU instance, in safe Rust: the model loaded from the FMU's resources and compiled,
//! its parameters, its time and states, and what each FMI call does to them. `fmi2.rs`
//! and `fmi3.rs` are the C boundary around it, one per FMI version.

use shhs::error::Error;
use shhs::fmu::bundle::Bundle;
use shhs::fmu::description::{self, Kind, Layout, Role};
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Simulation};
use shhs_compiler::equations::StateSpace;
use shhs_runtime::{integrate_on, Method, Options, System};
use std::path::Path;

self_cell::self_cell!(
    /// The compiled model and the simulation that borrows it.
    struct Engine {
        owner: CompiledModel,
        #[covariant]
        dependent: Simulation,
    }
);

/// Where the instance is in FMI's state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Instantiated,
    Initialization,
    /// Model exchange: event mode or continuous-time mode; co-simulation: stepping.
    Running,
    Terminated,
    /// A step failed: the states are the last accepted ones.
    Failed,
}

pub struct Instance {
    pub kind: Kind,
    bundle: Bundle,
    engine: Engine,
    layout: Layout,
    pub phase: Phase,
    /// Parameters the importer gave values other than the exported ones (SI).
    changed: Vec<(String, f64)>,
    pub t: f64,
    x: Vec<f64>,
    dx: Vec<f64>,
    out: Vec<f64>,
    /// The event indicators (FMI 3.0 serves them as variables too).
    g: Vec<f64>,
    /// Co-simulation's relative tolerance (as the experiment is set up) and absolute one.
    rtol: f64,
    atol: f64,
    /// Co-simulation: the end of the last step that succeeded.
    pub last_successful: f64,
    /// Co-simulation: the step Rodas4 would take next, carried from one communication
    /// step to the next so that the steps are those of `shhs simulate`'s one run.
    next_step: Option<f64>,
}

/// Evaluate at the current point with `f`. In co-simulation the loops' last solution
/// (the next Newton iteration's start) is put back as the step left it, so reading
/// derivatives, outputs or event indicators between steps changes nothing of the run: it
/// is `shhs simulate`'s.
fn evaluate<R>(engine: &mut Engine, kind: Kind, f: impl FnOnce(&mut Simulation) -> R) -> R {
    engine.with_dependent_mut(|_, sim| {
        let z = (kind == Kind::CoSimulation).then(|| sim.z.clone());
        let r = f(sim);
        if let Some(z) = z {
            sim.z = z;
        }
        r
    })
}

/// A failure, in words for the importer's log.
pub type Failed = String;

fn words(e: Error) -> String {
    e.render(false).trim_end().to_string()
}

impl Instance {
    /// Load the bundle at `resources`, check that it is the FMU `guid` names, compile.
    pub fn new(resources: &Path, guid: &str, kind: Kind) -> Result<Instance, Failed> {
        // Derived and compiled on a thread whose stack holds what the model nests: the
        // importer's thread may have a small one (`shhs::stack`).
        shhs::stack::deep(|| Instance::build(resources, guid, kind))
    }

    fn build(resources: &Path, guid: &str, kind: Kind) -> Result<Instance, Failed> {
        let (bundle, manifest) = Bundle::read(resources)?;
        let ss = bundle.derive(&[]).map_err(words)?;
        let ours = description::guid(&manifest, &ss);
        if ours != guid {
            return Err(format!(
                "the GUID (instantiation token) {guid} is not that of the model in the FMU's resources ({ours}): the model description and the resources come from different exports"
            ));
        }
        let model =
            CompiledModel::new(&ss, &CompileOptions::default()).map_err(|e| e.to_string())?;
        let series = bundle.series(&ss).map_err(words)?;
        let events = model.fns.conditions.map_or(0, |f| f.outputs);
        let engine = Engine::try_new(model, |m| Simulation::new(m, series))?;
        let layout = Layout::of(&ss, events);
        let mut i = Instance {
            kind,
            bundle,
            engine,
            layout,
            phase: Phase::Instantiated,
            changed: Vec::new(),
            t: 0.0,
            x: Vec::new(),
            dx: vec![0.0; layout.states],
            out: vec![0.0; layout.outputs],
            g: vec![0.0; layout.events],
            rtol: 1e-6,
            atol: 1e-10,
            last_successful: 0.0,
            next_step: None,
        };
        i.x = i.initial();
        Ok(i)
    }

    fn ss(&self) -> &StateSpace {
        &self.engine.borrow_owner().ss
    }

    fn initial(&self) -> Vec<f64> {
        self.engine.borrow_dependent().initial()
    }

    pub fn states(&self) -> &[f64] {
        &self.x
    }

    pub fn nominals(&self) -> &[f64] {
        &self.bundle.nominals
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// `fmi2SetupExperiment`, `fmi3EnterInitializationMode`.
    pub fn setup(&mut self, tolerance: Option<f64>, start: f64) -> Result<(), Failed> {
        if let Some(tol) = tolerance {
            if !(tol > 0.0 && tol.is_finite()) {
                return Err(format!("the tolerance {tol} is not a positive number"));
            }
            self.rtol = tol;
        }
        if !start.is_finite() {
            return Err(format!("the start time {start} is not a number"));
        }
        self.t = start;
        self.last_successful = start;
        Ok(())
    }

    /// `…ExitInitializationMode`: the parameters the importer changed are checked as
    /// the model checks its own (its `require`s, positive masses), then the initial
    /// states computed from them.
    pub fn start(&mut self) -> Result<(), Failed> {
        self.validate()?;
        self.x = self.initial();
        self.next_step = None;
        self.phase = Phase::Running;
        Ok(())
    }

    fn validate(&self) -> Result<(), Failed> {
        if self.changed.is_empty() {
            return Ok(());
        }
        let derived = shhs::stack::deep(|| self.bundle.derive(&self.changed).map(|_| ()));
        derived.map_err(words)
    }

    /// `…Reset`: the exported parameter values, the instantiated state.
    pub fn reset(&mut self) {
        let exported: Vec<f64> = self.ss().params.iter().map(|p| p.value).collect();
        self.engine
            .with_dependent_mut(|_, sim| sim.set_params(&exported));
        self.changed.clear();
        self.phase = Phase::Instantiated;
        self.t = 0.0;
        self.last_successful = 0.0;
        self.x = self.initial();
    }

    pub fn set_real(&mut self, vr: u32, v: f64) -> Result<(), Failed> {
        let role = self
            .layout
            .role(vr)
            .ok_or_else(|| format!("no variable has value reference {vr}"))?;
        let Role::Parameter(k) = role else {
            let name = match role {
                Role::Time => "time".to_string(),
                Role::Event(k) => format!("event indicator {}", k + 1),
                _ => description::variables(self.ss())[vr as usize].name.clone(),
            };
            return Err(format!(
                "`{name}` is calculated by the model, not set: only parameters are (states through SetContinuousStates, time through SetTime)"
            ));
        };
        if self.phase == Phase::Terminated {
            return Err("the instance is terminated: reset it first".into());
        }
        let name = self.ss().params[k].name.clone();
        if !v.is_finite() {
            return Err(format!("`{name}` = {v} is not a number a model can use"));
        }
        let at = self.changed.iter().position(|(n, _)| *n == name);
        let was = at.map(|i| self.changed[i].1);
        match at {
            Some(i) => self.changed[i].1 = v,
            None => self.changed.push((name.clone(), v)),
        }
        // Once running, a value takes effect only if the model accepts it.
        if matches!(self.phase, Phase::Running | Phase::Failed) {
            if let Err(e) = self.validate() {
                match (at, was) {
                    (Some(i), Some(w)) => self.changed[i].1 = w,
                    _ => {
                        self.changed.pop();
                    }
                }
                return Err(e);
            }
        }
        self.engine.with_dependent_mut(|_, sim| sim.set(&name, v));
        if matches!(self.phase, Phase::Instantiated | Phase::Initialization) {
            self.x = self.initial();
        }
        Ok(())
    }

    pub fn get_real(&mut self, vr: u32) -> Result<f64, Failed> {
        let role = self
            .layout
            .role(vr)
            .ok_or_else(|| format!("no variable has value reference {vr}"))?;
        Ok(match role {
            Role::Parameter(k) => self.engine.borrow_dependent().params()[k],
            Role::State(k) => self.x[k],
            Role::Derivative(k) => {
                self.derivatives()?;
                self.dx[k]
            }
            Role::Output(k) => {
                self.outputs()?;
                self.out[k]
            }
            Role::Time => self.t,
            Role::Event(k) => {
                let mut g = std::mem::take(&mut self.g);
                let r = self.event_indicators(&mut g);
                self.g = g;
                r?;
                self.g[k]
            }
        })
    }

    /// Where a failure happened, for the log: the time, and the state most to blame.
    fn at(&self, t: f64, what: &str) -> String {
        format!("at t = {} s: {what}", shhs_compiler::graph::fmt_num(t))
    }

    fn derivatives(&mut self) -> Result<(), Failed> {
        let (t, x, dx) = (self.t, &self.x, &mut self.dx);
        let r = evaluate(&mut self.engine, self.kind, |sim| sim.rhs(t, x, dx));
        r.map_err(|e| self.at(t, &e.message))
    }

    /// The outputs at the current point.
    fn outputs(&mut self) -> Result<(), Failed> {
        let (t, x, out) = (self.t, &self.x, &mut self.out);
        let r = evaluate(&mut self.engine, self.kind, |sim| sim.outputs(t, x, out));
        r.map_err(|e| self.at(t, &e.message))
    }

    pub fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<(), Failed> {
        self.derivatives()?;
        dx.copy_from_slice(&self.dx);
        if let Some(k) = dx.iter().position(|v| !v.is_finite()) {
            let name = &self.ss().states[k].name;
            return Err(self.at(self.t, &format!("the derivative of `{name}` is {}", dx[k])));
        }
        Ok(())
    }

    /// Model exchange: the time the importer's integrator is at.
    pub fn set_time(&mut self, t: f64) -> Result<(), Failed> {
        if !t.is_finite() {
            return Err(format!("the time {t} is not a number"));
        }
        self.t = t;
        Ok(())
    }

    pub fn set_states(&mut self, x: &[f64]) {
        self.x.copy_from_slice(x);
    }

    pub fn event_indicators(&mut self, g: &mut [f64]) -> Result<(), Failed> {
        let (t, x) = (self.t, &self.x);
        let r = evaluate(&mut self.engine, self.kind, |sim| sim.conditions(t, x, g));
        r.map_err(|e| self.at(t, &e.message))
    }

    pub fn events(&self) -> usize {
        self.engine.borrow_dependent().conditions_len()
    }

    /// The next table sample after the current time: the right-hand side kinks there, so
    /// it is a time event.
    pub fn next_time_event(&self) -> Option<f64> {
        let t = self.t;
        let near = 1e-12 * t.abs().max(1.0);
        let b = self.engine.borrow_dependent().breakpoints();
        b.iter().copied().find(|&s| s > t + near)
    }

    /// Co-simulation: integrate from `t` to `t + h` with Rodas4, its stops at the table
    /// samples and its switches located. On failure the states stay the last accepted
    /// ones and the time is the failure's.
    pub fn step(&mut self, t: f64, h: f64) -> Result<(), Failed> {
        if self.kind != Kind::CoSimulation {
            return Err("the instance is one of model exchange: instantiate it for co-simulation to step it".into());
        }
        if self.phase != Phase::Running {
            return Err(match self.phase {
                Phase::Failed => "an earlier step failed: reset the instance".into(),
                p => format!("the instance is not initialised ({p:?})"),
            });
        }
        if !(h > 0.0 && h.is_finite()) {
            return Err(format!(
                "the communication step {h} is not a positive number"
            ));
        }
        if (t - self.t).abs() > 1e-9 * t.abs().max(1.0) {
            return Err(format!(
                "the step starts at t = {t} s, but the instance is at t = {} s",
                self.t
            ));
        }
        let options = Options {
            method: Method::Rodas4,
            rtol: self.rtol,
            atol: self.atol,
            ..Options::default()
        };
        let mut x = std::mem::take(&mut self.x);
        let mut reached = t;
        let next = &mut self.next_step;
        let r = self.engine.with_dependent_mut(|_, sim| {
            integrate_on(sim, t, t + h, &mut x, &options, next, &mut |t, _| {
                reached = t
            })
        });
        self.x = x;
        match r {
            Ok(_) => {
                self.t = t + h;
                self.outputs()?;
                if let Some(k) = self.out.iter().position(|v| !v.is_finite()) {
                    self.phase = Phase::Failed;
                    let name = &self.ss().outputs[k].name;
                    return Err(self.at(self.t, &format!("output `{name}` became {}", self.out[k])));
                }
                self.last_successful = self.t;
                Ok(())
            }
            Err(f) => {
                // `x` is the state at the last accepted step.
                self.phase = Phase::Failed;
                self.t = reached;
                self.last_successful = reached;
                Err(shhs::simulate::describe_failure(self.ss(), &f))
            }
        }
    }
}
