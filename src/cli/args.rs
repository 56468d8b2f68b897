//! The options several commands share, each group validated in one place.

use crate::error::Error;
use crate::model::LoadOptions;

/// How to load the model: parameter values, storages held, the backward evaluation.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Override a parameter: `--set D_mp=14cc/rev` (units accepted; SI if none).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// A parameter set: a file of `NAME = VALUE` lines (`//` comments), applied before
    /// any `--set`.
    #[arg(long = "params", value_name = "FILE")]
    pub params: Option<String>,
    /// Hold storages in equilibrium: `--quasi-static '*.oil'` (names, an instance for all
    /// its storages, `*` patterns; comma-separated). Each loses its state: its pressure
    /// (or force) follows from the flows at every instant, so the fast mode it made is
    /// gone.
    #[arg(long = "quasi-static", value_name = "STORAGES", value_delimiter = ',')]
    pub quasi_static: Vec<String>,
    /// The backward-facing evaluation, derived from the model's `follow` statement: the
    /// vehicle's speed is the cycle's, the driver's demand is solved at every instant so
    /// that the powertrain gives the force that takes, and the storages it names are
    /// held quasi-static. `simulate` then steps from sample to sample (`midpoint`).
    /// `sweep` and `optimize` search with it, the trace miss their limit estimates from
    /// the speed lost while short, and they finish by simulating what they found with
    /// the model as written (`--verify`).
    #[arg(long)]
    pub backward: bool,
}

impl ModelArgs {
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            params: self.params.clone(),
            set: self.set.clone(),
            quasi_static: self.quasi_static.clone(),
            quasi_static_optional: false,
            backward: self.backward,
        }
    }
}

/// The integrator's tolerances.
#[derive(clap::Args)]
pub struct Tolerances {
    /// Relative tolerance of the integrator's error control.
    #[arg(long, default_value_t = 1e-6)]
    pub rtol: f64,
    /// Absolute tolerance (SI, every state).
    #[arg(long, default_value_t = 1e-10)]
    pub atol: f64,
}

impl Tolerances {
    pub fn checked(&self) -> Result<(f64, f64), Error> {
        crate::simulate::tolerances(self.rtol, self.atol)
    }
}

/// The design problem and the simulation settings of `optimize` and `sweep`.
#[derive(clap::Args)]
pub struct StudyArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// A design variable `NAME=LO..HI:STEP` (units accepted), or `NAME` for the range the
    /// model's `design NAME(…)` declares; default: every design variable the model
    /// declares (the hybrid's: Table 4's V_a, D_mp, D_tm, P0).
    #[arg(long = "var", value_name = "NAME=LO..HI:STEP")]
    pub vars: Vec<String>,
    /// `eta` (maximise the energy delivered over the energy supplied, as the model's
    /// `study(supplied = …, delivered = …)` names them), `ein` (minimise the energy
    /// supplied), `eta-mass` (η minus a penalty per kg the design adds).
    #[arg(long, default_value = "eta")]
    pub objective: String,
    /// For `eta-mass`: η given up per kg the design adds.
    #[arg(long, default_value_t = 1e-4)]
    pub mass_penalty: f64,
    /// A constraint on an output, beside the model's own `limit`s: `max(p_acc) <= 40 MPa`,
    /// `min(V_oil_acc) >= 1 mL`.
    #[arg(long = "limit", value_name = "CONSTRAINT")]
    pub limits: Vec<String>,
    /// Leave out the model's own `limit` statements.
    #[arg(long)]
    pub no_default_limits: bool,
    /// The largest RMS speed error allowed (default: the model's `study(max_miss = …)`).
    #[arg(long, value_name = "SPEED")]
    pub max_miss_rms: Option<String>,
    /// The rate of the mass a design adds (default: the model's `study(added_mass = RATE
    /// * …)`, 1.5 kg/L of accumulator in the hybrids; 0: none).
    #[arg(long, value_name = "RATE")]
    pub acc_mass: Option<String>,
    /// The model's `study(precharge = …, pressure = …)` parameter at most 0.9 × the lowest
    /// of the output (the paper's constraint 2).
    #[arg(long)]
    pub precharge_rule: bool,
    /// Drive the model's `cycle` input with `udds`, `hwfet`, `us06`, `wltc` or a CSV file.
    #[arg(long, value_name = "NAME|PATH")]
    pub cycle: Option<String>,
    /// End time (units accepted; default: the end of the cycle).
    #[arg(long, value_name = "TIME")]
    pub t_end: Option<String>,
    #[command(flatten)]
    pub tolerances: Tolerances,
}

impl StudyArgs {
    /// The study's settings (`study::Common::new`).
    pub fn common(&self, file: &str) -> Result<crate::study::Common, Error> {
        let (rtol, atol) = self.tolerances.checked()?;
        let spec = crate::design::problem::Spec {
            vars: self.vars.clone(),
            objective: self.objective.clone(),
            mass_penalty: self.mass_penalty,
            limits: self.limits.clone(),
            no_default_limits: self.no_default_limits,
            max_miss_rms: self.max_miss_rms.clone(),
            acc_mass: self.acc_mass.clone(),
            precharge_rule: self.precharge_rule,
        };
        crate::study::Common::new(
            file,
            spec,
            self.cycle.as_deref(),
            self.t_end.as_deref(),
            (rtol, atol),
        )
    }
}

/// The integrators `simulate` offers, by their command-line names.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    Rodas4,
    Dopri5,
    Bdf,
    Midpoint,
}

impl From<MethodArg> for shhs_runtime::Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Rodas4 => shhs_runtime::Method::Rodas4,
            MethodArg::Dopri5 => shhs_runtime::Method::Dopri5,
            MethodArg::Bdf => shhs_runtime::Method::Bdf,
            MethodArg::Midpoint => shhs_runtime::Method::Midpoint,
        }
    }
}

/// The integrators a sweep's designs may run with.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum SweepMethod {
    Rodas4,
    Bdf,
}

impl From<SweepMethod> for shhs_runtime::Method {
    fn from(m: SweepMethod) -> Self {
        match m {
            SweepMethod::Rodas4 => shhs_runtime::Method::Rodas4,
            SweepMethod::Bdf => shhs_runtime::Method::Bdf,
        }
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum OptMethod {
    Bfgs,
    NelderMead,
    Both,
}

impl From<OptMethod> for crate::study::Method {
    fn from(m: OptMethod) -> Self {
        match m {
            OptMethod::Bfgs => crate::study::Method::Bfgs,
            OptMethod::NelderMead => crate::study::Method::NelderMead,
            OptMethod::Both => crate::study::Method::Both,
        }
    }
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
pub enum Format {
    Text,
    Json,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Emit {
    Graph,
}
