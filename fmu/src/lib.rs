//! The FMI 2.0 functions of an shhs FMU (model exchange and co-simulation in one
//! library). Each checks its pointers, calls `Instance` inside `catch_unwind` (a panic
//! never crosses into the importer: it is `fmi2Fatal` with a logged message), and logs
//! every failure through the importer's logger before returning `fmi2Error`.
//!
//! Not supported, and said so by the model description: getting and setting the FMU
//! state, directional derivatives, input derivatives, asynchronous steps.

mod instance;

use instance::{Instance, Phase};
use shhs::fmu::description::Kind;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

type Status = c_int;
const OK: Status = 0;
const WARNING: Status = 1;
const DISCARD: Status = 2;
const ERROR: Status = 3;
const FATAL: Status = 4;

type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

#[repr(C)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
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

/// What `fmi2Instantiate` hands out: the instance and how to talk to the importer.
struct Component {
    name: CString,
    logger: Option<Logger>,
    environment: *mut c_void,
    logging: bool,
    instance: Instance,
}

impl Component {
    fn log(&self, status: Status, message: &str) {
        log(
            self.logger,
            self.environment,
            &self.name,
            status,
            message,
            self.logging,
        );
    }
}

/// The message goes to the importer as a printf format (FMI's contract): `%` doubled.
fn log(
    logger: Option<Logger>,
    env: *mut c_void,
    name: &CStr,
    status: Status,
    message: &str,
    logging: bool,
) {
    let Some(logger) = logger else { return };
    if status == OK && !logging {
        return;
    }
    let category = match status {
        OK => c"logAll",
        WARNING => c"logStatusWarning",
        _ => c"logStatusError",
    };
    let text = CString::new(message.replace('%', "%%").replace('\0', " ")).unwrap_or_default();
    // SAFETY: the importer's logger, called with C strings that live across the call.
    unsafe { logger(env, name.as_ptr(), status, category.as_ptr(), text.as_ptr()) };
}

/// Run `f` on the component behind `c`; a failure is logged and returned as `fmi2Error`
/// (`fmi2Fatal` for a panic), a null or foreign pointer is `fmi2Error`.
fn with(
    c: *mut c_void,
    what: &str,
    f: impl FnOnce(&mut Component) -> Result<Status, String>,
) -> Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: the importer passes back the pointer fmi2Instantiate returned, not yet freed.
    let comp = unsafe { &mut *(c as *mut Component) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(Ok(s)) => s,
        Ok(Err(message)) => {
            comp.log(ERROR, &format!("{what}: {message}"));
            ERROR
        }
        Err(panic) => {
            let why = (panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            comp.instance.phase = Phase::Failed;
            comp.log(
                FATAL,
                &format!(
                    "{what}: an internal error in shhs ({why}); please report it with the FMU"
                ),
            );
            FATAL
        }
    }
}

/// `n` values at `p` as a slice (empty when `n` is 0, whatever `p` is).
///
/// # Safety
/// `p` points to `n` valid values when `n > 0`.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err("a null array".into());
    }
    Ok(std::slice::from_raw_parts(p, n))
}

/// # Safety
/// `p` points to `n` writable values when `n > 0`.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err("a null array".into());
    }
    Ok(std::slice::from_raw_parts_mut(p, n))
}

fn expect(n: usize, want: usize, what: &str) -> Result<(), String> {
    if n == want {
        Ok(())
    } else {
        Err(format!("{n} {what} given, the model has {want}"))
    }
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
    let string =
        |p: *const c_char| (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned());
    let name = CString::new(string(instance_name).unwrap_or_default()).unwrap_or_default();
    let (logger, env) = match functions.as_ref() {
        Some(f) => (f.logger, f.component_environment),
        None => (None, std::ptr::null_mut()),
    };
    let fail = |message: String| {
        log(
            logger,
            env,
            &name,
            ERROR,
            &format!("fmi2Instantiate: {message}"),
            true,
        );
        std::ptr::null_mut()
    };
    let kind = match fmu_type {
        0 => Kind::ModelExchange,
        1 => Kind::CoSimulation,
        k => {
            return fail(format!(
                "{k} is neither model exchange (0) nor co-simulation (1)"
            ))
        }
    };
    let (Some(guid), Some(location)) = (string(guid), string(resource_location)) else {
        return fail("no GUID or no resource location given".into());
    };
    let made = catch_unwind(AssertUnwindSafe(|| {
        let folder = shhs::fmu::resource_folder(&location)?;
        Instance::new(&folder, &guid, kind)
    }));
    match made {
        Ok(Ok(instance)) => Box::into_raw(Box::new(Component {
            name,
            logger,
            environment: env,
            logging: logging_on != 0,
            instance,
        })) as *mut c_void,
        Ok(Err(message)) => fail(message),
        Err(_) => fail(
            "an internal error in shhs while loading the model; please report it with the FMU"
                .into(),
        ),
    }
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`, not used after this call.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            drop(Box::from_raw(c as *mut Component))
        }));
    }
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
    with(c, "fmi2SetDebugLogging", |comp| {
        comp.logging = on != 0;
        Ok(OK)
    })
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
    with(c, "fmi2ExitInitializationMode", |comp| {
        comp.instance.start().map(|()| OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Status {
    with(c, "fmi2Terminate", |comp| {
        comp.instance.phase = Phase::Terminated;
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    with(c, "fmi2Reset", |comp| {
        comp.instance.reset();
        Ok(OK)
    })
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
    with(c, "fmi2GetReal", |comp| {
        let (vr, value) = (slice(vr, n)?, slice_mut(value, n)?);
        for (r, v) in vr.iter().zip(value.iter_mut()) {
            *v = comp.instance.get_real(*r)?;
        }
        Ok(OK)
    })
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
    with(c, "fmi2SetReal", |comp| {
        let (vr, value) = (slice(vr, n)?, slice(value, n)?);
        for (r, v) in vr.iter().zip(value) {
            comp.instance.set_real(*r, *v)?;
        }
        Ok(OK)
    })
}

/// The model has only real variables: any other type's value reference is no variable.
fn none(n: usize) -> Result<Status, String> {
    if n == 0 {
        Ok(OK)
    } else {
        Err("the model has only real variables".into())
    }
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

fn unsupported(what: &str) -> Result<Status, String> {
    Err(format!(
        "{what} is not supported by shhs FMUs (the model description says so)"
    ))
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
        *enter_event_mode.as_mut().ok_or("a null flag")? = 0;
        *terminate.as_mut().ok_or("a null flag")? = 0;
        Ok(OK)
    })
}

/// # Safety
/// `c` is a component from `fmi2Instantiate`.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetTime(c: *mut c_void, t: f64) -> Status {
    with(c, "fmi2SetTime", |comp| {
        if !t.is_finite() {
            return Err(format!("the time {t} is not a number"));
        }
        comp.instance.t = t;
        Ok(OK)
    })
}

/// # Safety
/// `x` holds `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetContinuousStates(
    c: *mut c_void,
    x: *const f64,
    nx: usize,
) -> Status {
    with(c, "fmi2SetContinuousStates", |comp| {
        expect(nx, comp.instance.layout().states, "states")?;
        comp.instance.set_states(slice(x, nx)?);
        Ok(OK)
    })
}

/// # Safety
/// `dx` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDerivatives(c: *mut c_void, dx: *mut f64, nx: usize) -> Status {
    with(c, "fmi2GetDerivatives", |comp| {
        expect(nx, comp.instance.layout().states, "derivatives")?;
        comp.instance
            .get_derivatives(slice_mut(dx, nx)?)
            .map(|()| OK)
    })
}

/// # Safety
/// `g` has room for `ni` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetEventIndicators(c: *mut c_void, g: *mut f64, ni: usize) -> Status {
    with(c, "fmi2GetEventIndicators", |comp| {
        expect(ni, comp.instance.events(), "event indicators")?;
        comp.instance
            .event_indicators(slice_mut(g, ni)?)
            .map(|()| OK)
    })
}

/// # Safety
/// `x` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetContinuousStates(c: *mut c_void, x: *mut f64, nx: usize) -> Status {
    with(c, "fmi2GetContinuousStates", |comp| {
        expect(nx, comp.instance.layout().states, "states")?;
        slice_mut(x, nx)?.copy_from_slice(comp.instance.states());
        Ok(OK)
    })
}

/// # Safety
/// `x` has room for `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
    c: *mut c_void,
    x: *mut f64,
    nx: usize,
) -> Status {
    with(c, "fmi2GetNominalsOfContinuousStates", |comp| {
        expect(nx, comp.instance.layout().states, "states")?;
        slice_mut(x, nx)?.copy_from_slice(comp.instance.nominals());
        Ok(OK)
    })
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
        if comp.instance.kind != Kind::CoSimulation {
            return Err("the instance is one of model exchange: instantiate it for co-simulation to step it".into());
        }
        if comp.instance.phase != Phase::Running {
            return Err(match comp.instance.phase {
                Phase::Failed => "an earlier step failed: reset the instance".into(),
                p => format!("the instance is not initialised ({p:?})"),
            });
        }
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
