//! The FMI 3.0 functions: model exchange and co-simulation over the same `Instance` as
//! FMI 2.0, through `boundary::with`. Every function FMI 3.0 defines is exported (an
//! importer binds them all); those of features the model description does not offer
//! (other variable types, clocks, FMU states, derivatives, configuration and
//! scheduled execution) log why and return `fmi3Error`.

use crate::boundary::*;
use crate::instance::{Instance, Phase};
use crate::shared;
use shhs::fmu::description::Kind;
use std::ffi::{c_char, c_void, CString};

/// `fmi3Boolean` is C's `bool`: one byte, taken as `u8` so that any byte is valid.
type Bool = u8;
type Vr = u32;

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// The importer's logger, as an instantiation's arguments give it.
///
/// # Safety
/// `instance_name` is null or a C string; `logger` FMI 3.0's logger.
unsafe fn sink(
    instance_name: *const c_char,
    logging_on: Bool,
    environment: *mut c_void,
    logger: Option<Logger3>,
) -> Sink {
    Sink {
        logger: logger.map_or(Logger::None, Logger::Fmi3),
        environment,
        name: CString::new(string(instance_name).unwrap_or_default()).unwrap_or_default(),
        logging: logging_on != 0,
    }
}

/// What both instantiations share: the instance from the token and the native resource
/// path FMI 3.0 passes.
///
/// # Safety
/// `token` and `resource_path` are null or C strings.
unsafe fn instantiate3(
    what: &str,
    kind: Kind,
    sink: Sink,
    token: *const c_char,
    resource_path: *const c_char,
) -> *mut c_void {
    let (token, path) = (string(token), string(resource_path));
    instantiate(sink, what, || {
        let (Some(token), Some(path)) = (token, path) else {
            return Err("no instantiation token or no resource path given".into());
        };
        Instance::new(std::path::Path::new(&path), &token, kind)
    })
}

/// # Safety
/// The arguments are those FMI 3.0 defines for `fmi3InstantiateModelExchange`.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    _visible: Bool,
    logging_on: Bool,
    environment: *mut c_void,
    logger: Option<Logger3>,
) -> *mut c_void {
    let sink = sink(instance_name, logging_on, environment, logger);
    let what = "fmi3InstantiateModelExchange";
    instantiate3(what, Kind::ModelExchange, sink, token, resource_path)
}

/// # Safety
/// The arguments are those FMI 3.0 defines for `fmi3InstantiateCoSimulation`.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    _visible: Bool,
    logging_on: Bool,
    event_mode_used: Bool,
    _early_return_allowed: Bool,
    _required_intermediate: *const Vr,
    _n_required_intermediate: usize,
    environment: *mut c_void,
    logger: Option<Logger3>,
    _intermediate_update: *mut c_void,
) -> *mut c_void {
    let what = "fmi3InstantiateCoSimulation";
    let sink = sink(instance_name, logging_on, environment, logger);
    if event_mode_used != 0 {
        sink.log(
            ERROR,
            &format!("{what}: event mode is not offered in co-simulation (hasEventMode is false): instantiate with eventModeUsed false"),
        );
        return std::ptr::null_mut();
    }
    instantiate3(what, Kind::CoSimulation, sink, token, resource_path)
}

/// # Safety
/// `logger` is null or FMI 3.0's logger; the other arguments are not read.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: Bool,
    _logging_on: Bool,
    environment: *mut c_void,
    logger: Option<Logger3>,
    _clock_update: *mut c_void,
    _lock_preemption: *mut c_void,
    _unlock_preemption: *mut c_void,
) -> *mut c_void {
    sink(instance_name, 0, environment, logger).log(
        ERROR,
        "fmi3InstantiateScheduledExecution: scheduled execution is not offered by shhs FMUs: instantiate for model exchange or co-simulation",
    );
    std::ptr::null_mut()
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`, not used after this call.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(c: *mut c_void) {
    free(c)
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: *mut c_void,
    on: Bool,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    shared::set_debug_logging(c, "fmi3SetDebugLogging", on != 0)
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: *mut c_void,
    tolerance_defined: Bool,
    tolerance: f64,
    start: f64,
    _stop_defined: Bool,
    _stop: f64,
) -> Status {
    with(c, "fmi3EnterInitializationMode", |comp| {
        let tol = (tolerance_defined != 0).then_some(tolerance);
        comp.instance.setup(tol, start)?;
        comp.instance.phase = Phase::Initialization;
        Ok(OK)
    })
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: *mut c_void) -> Status {
    shared::exit_initialization_mode(c, "fmi3ExitInitializationMode")
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterEventMode(c: *mut c_void) -> Status {
    with(c, "fmi3EnterEventMode", |_| Ok(OK))
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(c: *mut c_void) -> Status {
    shared::terminate(c, "fmi3Terminate")
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(c: *mut c_void) -> Status {
    shared::reset(c, "fmi3Reset")
}

/// # Safety
/// `vr` holds `n` value references, `value` room for `n_values` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    c: *mut c_void,
    vr: *const Vr,
    n: usize,
    value: *mut f64,
    n_values: usize,
) -> Status {
    shared::get_reals(c, "fmi3GetFloat64", vr, n, value, n_values)
}

/// # Safety
/// `vr` holds `n` value references, `value` `n_values` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    c: *mut c_void,
    vr: *const Vr,
    n: usize,
    value: *const f64,
    n_values: usize,
) -> Status {
    shared::set_reals(c, "fmi3SetFloat64", vr, n, value, n_values)
}

/// The getters and setters of the types the model has no variable of: any value
/// reference is an error, none is fine.
macro_rules! no_variables_of_this_type {
    ($($name:ident),* $(,)?) => {$(
        /// # Safety
        /// `c` is an instance from an `fmi3Instantiate…`.
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            c: *mut c_void,
            _vr: *const Vr,
            n: usize,
            _values: *mut c_void,
            _n_values: usize,
        ) -> Status {
            with(c, stringify!($name), |_| none(n))
        }
    )*};
}

no_variables_of_this_type!(
    fmi3GetFloat32,
    fmi3GetInt8,
    fmi3GetUInt8,
    fmi3GetInt16,
    fmi3GetUInt16,
    fmi3GetInt32,
    fmi3GetUInt32,
    fmi3GetInt64,
    fmi3GetUInt64,
    fmi3GetBoolean,
    fmi3GetString,
    fmi3SetFloat32,
    fmi3SetInt8,
    fmi3SetUInt8,
    fmi3SetInt16,
    fmi3SetUInt16,
    fmi3SetInt32,
    fmi3SetUInt32,
    fmi3SetInt64,
    fmi3SetUInt64,
    fmi3SetBoolean,
    fmi3SetString,
);

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    c: *mut c_void,
    _vr: *const Vr,
    n: usize,
    _sizes: *mut usize,
    _values: *mut c_void,
    _n_values: usize,
) -> Status {
    with(c, "fmi3GetBinary", |_| none(n))
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    c: *mut c_void,
    _vr: *const Vr,
    n: usize,
    _sizes: *const usize,
    _values: *const c_void,
    _n_values: usize,
) -> Status {
    with(c, "fmi3SetBinary", |_| none(n))
}

/// Functions of features the model description does not offer, by their arguments
/// after the instance (which are not read).
macro_rules! not_offered {
    ($($name:ident ($($arg:ident : $ty:ty),*) => $what:literal;)*) => {$(
        /// # Safety
        /// `c` is an instance from an `fmi3Instantiate…`.
        #[no_mangle]
        pub unsafe extern "C" fn $name(c: *mut c_void, $($arg: $ty),*) -> Status {
            $(let _ = $arg;)*
            with(c, stringify!($name), |_| unsupported($what))
        }
    )*};
}

not_offered! {
    fmi3GetClock(vr: *const Vr, n: usize, v: *mut Bool) => "clocks";
    fmi3SetClock(vr: *const Vr, n: usize, v: *const Bool) => "clocks";
    fmi3GetIntervalDecimal(vr: *const Vr, n: usize, v: *mut f64, q: *mut i32) => "clocks";
    fmi3GetIntervalFraction(vr: *const Vr, n: usize, a: *mut u64, b: *mut u64, q: *mut i32) => "clocks";
    fmi3GetShiftDecimal(vr: *const Vr, n: usize, v: *mut f64) => "clocks";
    fmi3GetShiftFraction(vr: *const Vr, n: usize, a: *mut u64, b: *mut u64) => "clocks";
    fmi3SetIntervalDecimal(vr: *const Vr, n: usize, v: *const f64) => "clocks";
    fmi3SetIntervalFraction(vr: *const Vr, n: usize, a: *const u64, b: *const u64) => "clocks";
    fmi3SetShiftDecimal(vr: *const Vr, n: usize, v: *const f64) => "clocks";
    fmi3SetShiftFraction(vr: *const Vr, n: usize, a: *const u64, b: *const u64) => "clocks";
    fmi3ActivateModelPartition(clock: Vr, t: f64) => "scheduled execution";
    fmi3EnterConfigurationMode() => "configuration mode (the model has no structural parameters)";
    fmi3ExitConfigurationMode() => "configuration mode (the model has no structural parameters)";
    fmi3GetNumberOfVariableDependencies(vr: Vr, n: *mut usize) => "listing variable dependencies (the model structure lists none)";
    fmi3GetVariableDependencies(vr: Vr, a: *mut usize, b: *mut Vr, d: *mut usize, k: *mut i32, n: usize) => "listing variable dependencies (the model structure lists none)";
    fmi3GetFMUState(s: *mut *mut c_void) => "getting the FMU state";
    fmi3SetFMUState(s: *mut c_void) => "setting the FMU state";
    fmi3FreeFMUState(s: *mut *mut c_void) => "freeing an FMU state";
    fmi3SerializedFMUStateSize(s: *mut c_void, n: *mut usize) => "serialising the FMU state";
    fmi3SerializeFMUState(s: *mut c_void, b: *mut u8, n: usize) => "serialising the FMU state";
    fmi3DeserializeFMUState(b: *const u8, n: usize, s: *mut *mut c_void) => "restoring a serialised FMU state";
    fmi3GetDirectionalDerivative(u: *const Vr, nu: usize, k: *const Vr, nk: usize, s: *const f64, ns: usize, d: *mut f64, nd: usize) => "directional derivatives";
    fmi3GetAdjointDerivative(u: *const Vr, nu: usize, k: *const Vr, nk: usize, s: *const f64, ns: usize, d: *mut f64, nd: usize) => "adjoint derivatives";
    fmi3GetOutputDerivatives(vr: *const Vr, n: usize, o: *const i32, v: *mut f64, nv: usize) => "output derivatives (maxOutputDerivativeOrder is 0)";
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(c: *mut c_void) -> Status {
    // No discrete states: nothing to evaluate.
    with(c, "fmi3EvaluateDiscreteStates", |_| Ok(OK))
}

/// # Safety
/// The six results point to writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
    c: *mut c_void,
    discrete_states_need_update: *mut Bool,
    terminate: *mut Bool,
    nominals_changed: *mut Bool,
    values_changed: *mut Bool,
    next_event_time_defined: *mut Bool,
    next_event_time: *mut f64,
) -> Status {
    with(c, "fmi3UpdateDiscreteStates", |comp| {
        // The model has no discrete states: its switches select a branch by their
        // condition's sign, so an event only restarts the importer's integrator.
        let next = comp.instance.next_time_event();
        put(discrete_states_need_update, 0)?;
        put(terminate, 0)?;
        put(nominals_changed, 0)?;
        put(values_changed, 0)?;
        put(next_event_time_defined, Bool::from(next.is_some()))?;
        put(next_event_time, next.unwrap_or(0.0))?;
        Ok(OK)
    })
}

// ---- Model exchange ----

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(c: *mut c_void) -> Status {
    with(c, "fmi3EnterContinuousTimeMode", |_| Ok(OK))
}

/// # Safety
/// The two results point to writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
    c: *mut c_void,
    _no_set_prior: Bool,
    enter_event_mode: *mut Bool,
    terminate: *mut Bool,
) -> Status {
    with(c, "fmi3CompletedIntegratorStep", |_| {
        put(enter_event_mode, 0)?;
        put(terminate, 0)?;
        Ok(OK)
    })
}

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetTime(c: *mut c_void, t: f64) -> Status {
    shared::set_time(c, "fmi3SetTime", t)
}

/// # Safety
/// `x` holds `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetContinuousStates(
    c: *mut c_void,
    x: *const f64,
    nx: usize,
) -> Status {
    shared::set_continuous_states(c, "fmi3SetContinuousStates", x, nx)
}

/// # Safety
/// `dx` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
    c: *mut c_void,
    dx: *mut f64,
    nx: usize,
) -> Status {
    shared::get_derivatives(c, "fmi3GetContinuousStateDerivatives", dx, nx)
}

/// # Safety
/// `g` has room for `ni` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetEventIndicators(c: *mut c_void, g: *mut f64, ni: usize) -> Status {
    shared::get_event_indicators(c, "fmi3GetEventIndicators", g, ni)
}

/// # Safety
/// `x` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStates(c: *mut c_void, x: *mut f64, nx: usize) -> Status {
    shared::get_continuous_states(c, "fmi3GetContinuousStates", x, nx)
}

/// # Safety
/// `x` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
    c: *mut c_void,
    x: *mut f64,
    nx: usize,
) -> Status {
    shared::get_nominals(c, "fmi3GetNominalsOfContinuousStates", x, nx)
}

/// # Safety
/// `n` points to a writable `size_t`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(c: *mut c_void, n: *mut usize) -> Status {
    with(c, "fmi3GetNumberOfEventIndicators", |comp| {
        put(n, comp.instance.events())?;
        Ok(OK)
    })
}

/// # Safety
/// `n` points to a writable `size_t`.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(c: *mut c_void, n: *mut usize) -> Status {
    with(c, "fmi3GetNumberOfContinuousStates", |comp| {
        put(n, comp.instance.layout().states)?;
        Ok(OK)
    })
}

// ---- Co-simulation ----

/// # Safety
/// `c` is an instance from an `fmi3Instantiate…`.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(c: *mut c_void) -> Status {
    // Only reachable with event mode, which instantiation refuses.
    with(c, "fmi3EnterStepMode", |_| {
        unsupported("event mode in co-simulation")
    })
}

/// # Safety
/// The four results point to writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    c: *mut c_void,
    t: f64,
    h: f64,
    _no_set_prior: Bool,
    event_handling_needed: *mut Bool,
    terminate: *mut Bool,
    early_return: *mut Bool,
    last_successful_time: *mut f64,
) -> Status {
    with(c, "fmi3DoStep", |comp| {
        put(event_handling_needed, 0)?;
        put(terminate, 0)?;
        put(early_return, 0)?;
        let r = comp.instance.step(t, h);
        put(last_successful_time, comp.instance.last_successful)?;
        r.map(|()| OK)
    })
}
