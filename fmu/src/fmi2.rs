//! The FMI 2.0 functions: model exchange and co-simulation in one library, over
//! `Instance`, through `boundary::with`.

use crate::boundary::*;
use crate::instance::{Instance, Phase};
use crate::shared;
use shhs::fmu::description::Kind;
use std::ffi::{c_char, c_int, c_void, CString};

#[repr(C)]
pub struct CallbackFunctions {
    logger: Option<Logger2>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    component_environment: *mut c_void,
}

#[repr(C)]
pub struct EventInfo {
    new_discrete_states_needed: c_int,
    terminate_simulation: c_int,
    nominals_of_continuous_states_changed: c_int,
    values_of_continuous_states_changed: c_int,
    next_event_time_defined: c_int,
    next_event_time: f64,
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// The arguments are those FMI 2.0 defines for `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let (logger, environment) = match functions.as_ref() {
        Some(f) => (
            f.logger.map_or(Logger::None, Logger::Fmi2),
            f.component_environment,
        ),
        None => (Logger::None, std::ptr::null_mut()),
    };
    let sink = Sink {
        logger,
        environment,
        name: CString::new(string(instance_name).unwrap_or_default()).unwrap_or_default(),
        logging: flag(logging_on),
    };
    let (guid, location) = (string(guid), string(resource_location));
    instantiate(sink, "fmi2Instantiate", || {
        let kind = match fmu_type {
            0 => Kind::ModelExchange,
            1 => Kind::CoSimulation,
            k => {
                return Err(format!(
                    "{k} is neither model exchange (0) nor co-simulation (1)"
                ))
            }
        };
        let (Some(guid), Some(location)) = (guid, location) else {
            return Err("no GUID or no resource location given".into());
        };
        let folder = shhs::fmu::resource_folder(&location)?;
        Instance::new(&folder, &guid, kind)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`, not used after this call.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    free(c)
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    on: c_int,
    _n: usize,
    _categories: *const *const c_char,
) -> Status {
    shared::set_debug_logging(c, "fmi2SetDebugLogging", on != 0)
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    tolerance_defined: c_int,
    tolerance: f64,
    start: f64,
    _stop_defined: c_int,
    _stop: f64,
) -> Status {
    with(c, "fmi2SetupExperiment", |comp| {
        let tol = (tolerance_defined != 0).then_some(tolerance);
        comp.instance.setup(tol, start).map(|()| OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Status {
    with(c, "fmi2EnterInitializationMode", |comp| {
        comp.instance.phase = Phase::Initialization;
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Status {
    shared::exit_initialization_mode(c, "fmi2ExitInitializationMode")
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Status {
    shared::terminate(c, "fmi2Terminate")
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    shared::reset(c, "fmi2Reset")
}

/// # Safety
/// `vr` holds `n` value references and `value` room for `n` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *mut f64,
) -> Status {
    shared::get_reals(c, "fmi2GetReal", vr, n, value, n)
}

/// # Safety
/// `vr` and `value` hold `n` values each.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: *mut c_void,
    vr: *const u32,
    n: usize,
    value: *const f64,
) -> Status {
    shared::set_reals(c, "fmi2SetReal", vr, n, value, n)
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *mut c_int,
) -> Status {
    with(c, "fmi2GetInteger", |_| none(n))
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *mut c_int,
) -> Status {
    with(c, "fmi2GetBoolean", |_| none(n))
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *mut *const c_char,
) -> Status {
    with(c, "fmi2GetString", |_| none(n))
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *const c_int,
) -> Status {
    with(c, "fmi2SetInteger", |_| none(n))
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *const c_int,
) -> Status {
    with(c, "fmi2SetBoolean", |_| none(n))
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *const *const c_char,
) -> Status {
    with(c, "fmi2SetString", |_| none(n))
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, _s: *mut *mut c_void) -> Status {
    with(c, "fmi2GetFMUstate", |_| {
        unsupported("getting the FMU state")
    })
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, _s: *mut c_void) -> Status {
    with(c, "fmi2SetFMUstate", |_| {
        unsupported("setting the FMU state")
    })
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, _s: *mut *mut c_void) -> Status {
    with(c, "fmi2FreeFMUstate", |_| {
        unsupported("freeing an FMU state")
    })
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: *mut c_void,
    _s: *mut c_void,
    _n: *mut usize,
) -> Status {
    with(c, "fmi2SerializedFMUstateSize", |_| {
        unsupported("serialising the FMU state")
    })
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: *mut c_void,
    _s: *mut c_void,
    _b: *mut c_char,
    _n: usize,
) -> Status {
    with(c, "fmi2SerializeFMUstate", |_| {
        unsupported("serialising the FMU state")
    })
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    _b: *const c_char,
    _n: usize,
    _s: *mut *mut c_void,
) -> Status {
    with(c, "fmi2DeSerializeFMUstate", |_| {
        unsupported("restoring a serialised FMU state")
    })
}
/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _u: *const u32,
    _nu: usize,
    _z: *const u32,
    _nz: usize,
    _du: *const f64,
    _dz: *mut f64,
) -> Status {
    with(c, "fmi2GetDirectionalDerivative", |_| {
        unsupported("directional derivatives")
    })
}

// ---- Model exchange ----

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterEventMode(c: *mut c_void) -> Status {
    with(c, "fmi2EnterEventMode", |_| Ok(OK))
}

/// # Safety
/// `info` points to an `fmi2EventInfo`.
#[no_mangle]
pub unsafe extern "C" fn fmi2NewDiscreteStates(c: *mut c_void, info: *mut EventInfo) -> Status {
    with(c, "fmi2NewDiscreteStates", |comp| {
        let info = info.as_mut().ok_or("a null event info")?;
        // The model has no discrete states: its switches select a branch by their
        // condition's sign, so an event only restarts the importer's integrator.
        let next = comp.instance.next_time_event();
        *info = EventInfo {
            new_discrete_states_needed: 0,
            terminate_simulation: 0,
            nominals_of_continuous_states_changed: 0,
            values_of_continuous_states_changed: 0,
            next_event_time_defined: c_int::from(next.is_some()),
            next_event_time: next.unwrap_or(0.0),
        };
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: *mut c_void) -> Status {
    with(c, "fmi2EnterContinuousTimeMode", |_| Ok(OK))
}

/// # Safety
/// The two flags point to writable `fmi2Boolean`s.
#[no_mangle]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    c: *mut c_void,
    _no_set_prior: c_int,
    enter_event_mode: *mut c_int,
    terminate: *mut c_int,
) -> Status {
    with(c, "fmi2CompletedIntegratorStep", |_| {
        put(enter_event_mode, 0)?;
        put(terminate, 0)?;
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetTime(c: *mut c_void, t: f64) -> Status {
    shared::set_time(c, "fmi2SetTime", t)
}

/// # Safety
/// `x` holds `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetContinuousStates(
    c: *mut c_void,
    x: *const f64,
    nx: usize,
) -> Status {
    shared::set_continuous_states(c, "fmi2SetContinuousStates", x, nx)
}

/// # Safety
/// `dx` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDerivatives(c: *mut c_void, dx: *mut f64, nx: usize) -> Status {
    shared::get_derivatives(c, "fmi2GetDerivatives", dx, nx)
}

/// # Safety
/// `g` has room for `ni` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetEventIndicators(c: *mut c_void, g: *mut f64, ni: usize) -> Status {
    shared::get_event_indicators(c, "fmi2GetEventIndicators", g, ni)
}

/// # Safety
/// `x` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetContinuousStates(c: *mut c_void, x: *mut f64, nx: usize) -> Status {
    shared::get_continuous_states(c, "fmi2GetContinuousStates", x, nx)
}

/// # Safety
/// `x` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
    c: *mut c_void,
    x: *mut f64,
    nx: usize,
) -> Status {
    shared::get_nominals(c, "fmi2GetNominalsOfContinuousStates", x, nx)
}

// ---- Co-simulation ----

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: *mut c_void,
    t: f64,
    h: f64,
    _no_set_prior: c_int,
) -> Status {
    with(c, "fmi2DoStep", |comp| {
        comp.instance.step(t, h).map(|()| OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Status {
    with(c, "fmi2CancelStep", |_| {
        unsupported("cancelling a step (steps are not asynchronous)")
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _order: *const c_int,
    _v: *const f64,
) -> Status {
    with(c, "fmi2SetRealInputDerivatives", |_| {
        if n == 0 {
            Ok(OK)
        } else {
            Err("the model has no inputs".into())
        }
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _order: *const c_int,
    _v: *mut f64,
) -> Status {
    with(c, "fmi2GetRealOutputDerivatives", |_| {
        if n == 0 {
            Ok(OK)
        } else {
            unsupported("output derivatives (maxOutputDerivativeOrder is 0)")
        }
    })
}

/// # Safety
/// `value` points to a writable `fmi2Status`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, _kind: c_int, value: *mut Status) -> Status {
    with(c, "fmi2GetStatus", |comp| {
        *value.as_mut().ok_or("a null status")? = if comp.instance.phase == Phase::Failed {
            ERROR
        } else {
            OK
        };
        Ok(OK)
    })
}

/// # Safety
/// `value` points to a writable `fmi2Real`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, value: *mut f64) -> Status {
    with(c, "fmi2GetRealStatus", |comp| {
        const LAST_SUCCESSFUL_TIME: c_int = 2;
        if kind != LAST_SUCCESSFUL_TIME {
            return Ok(DISCARD);
        }
        *value.as_mut().ok_or("a null value")? = comp.instance.last_successful;
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: *mut c_void,
    _kind: c_int,
    _v: *mut c_int,
) -> Status {
    with(c, "fmi2GetIntegerStatus", |_| Ok(DISCARD))
}

/// # Safety
/// `value` points to a writable `fmi2Boolean`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut c_int,
) -> Status {
    with(c, "fmi2GetBooleanStatus", |comp| {
        const TERMINATED: c_int = 3;
        if kind != TERMINATED {
            return Ok(DISCARD);
        }
        *value.as_mut().ok_or("a null value")? =
            c_int::from(comp.instance.phase == Phase::Terminated);
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: *mut c_void,
    _kind: c_int,
    _v: *mut *const c_char,
) -> Status {
    with(c, "fmi2GetStringStatus", |_| Ok(DISCARD))
}
