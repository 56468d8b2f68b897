//! What the FMI 2.0 and 3.0 functions share at the C boundary: the status codes (the same
//! numbers in both), the component an instantiation hands out, the importer's logger, and
//! `with`, which every function goes through: the pointer checked, the call inside
//! `catch_unwind` (a panic never crosses into the importer: it is `Fatal`, logged), a
//! failure logged with the function's name and returned as `Error`.

use crate::instance::{Instance, Phase};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

pub type Status = c_int;
pub const OK: Status = 0;
pub const WARNING: Status = 1;
pub const DISCARD: Status = 2;
pub const ERROR: Status = 3;
pub const FATAL: Status = 4;

/// FMI 2.0's logger: a printf format and its arguments.
pub type Logger2 =
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);
/// FMI 3.0's logger: the message as it is.
pub type Logger3 = unsafe extern "C" fn(*mut c_void, Status, *const c_char, *const c_char);

/// How to tell the importer something.
#[derive(Clone, Copy)]
pub enum Logger {
    None,
    Fmi2(Logger2),
    Fmi3(Logger3),
}

pub struct Sink {
    pub logger: Logger,
    pub environment: *mut c_void,
    pub name: CString,
    pub logging: bool,
}

impl Sink {
    /// Errors and warnings always; other messages only with debug logging on.
    pub fn log(&self, status: Status, message: &str) {
        if status == OK && !self.logging {
            return;
        }
        let category = match status {
            OK => c"logAll",
            WARNING => c"logStatusWarning",
            _ => c"logStatusError",
        };
        let clean = |m: String| CString::new(m.replace('\0', " ")).unwrap_or_default();
        // SAFETY: the importer's logger, called with C strings that live across the call.
        match self.logger {
            Logger::None => {}
            // A printf format (FMI 2.0's contract): `%` doubled.
            Logger::Fmi2(f) => unsafe {
                let text = clean(message.replace('%', "%%"));
                f(
                    self.environment,
                    self.name.as_ptr(),
                    status,
                    category.as_ptr(),
                    text.as_ptr(),
                )
            },
            Logger::Fmi3(f) => unsafe {
                let text = clean(message.to_string());
                f(self.environment, status, category.as_ptr(), text.as_ptr())
            },
        }
    }
}

/// What `fmi2Instantiate` and `fmi3Instantiate…` hand out.
pub struct Component {
    pub sink: Sink,
    pub instance: Instance,
}

/// Make a component from an instantiation's arguments; a failure is logged and null.
pub fn instantiate(
    sink: Sink,
    what: &str,
    make: impl FnOnce() -> Result<Instance, String>,
) -> *mut c_void {
    match catch_unwind(AssertUnwindSafe(make)) {
        Ok(Ok(instance)) => Box::into_raw(Box::new(Component { sink, instance })) as *mut c_void,
        Ok(Err(message)) => {
            sink.log(ERROR, &format!("{what}: {message}"));
            std::ptr::null_mut()
        }
        Err(_) => {
            sink.log(
                FATAL,
                &format!("{what}: an internal error in shhs while loading the model; please report it with the FMU"),
            );
            std::ptr::null_mut()
        }
    }
}

/// # Safety
/// `c` is null or a component from an instantiation, not used after this call.
pub unsafe fn free(c: *mut c_void) {
    if !c.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            drop(Box::from_raw(c as *mut Component))
        }));
    }
}

/// A C string argument, or `None` for null.
///
/// # Safety
/// `p` is null or a NUL-terminated string.
pub unsafe fn string(p: *const c_char) -> Option<String> {
    (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned())
}

/// Run `f` on the component behind `c`; a failure is logged and returned as `Error`
/// (`Fatal` for a panic), a null pointer is `Error`.
pub fn with(
    c: *mut c_void,
    what: &str,
    f: impl FnOnce(&mut Component) -> Result<Status, String>,
) -> Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: the importer passes back the pointer an instantiation returned, not yet freed.
    let comp = unsafe { &mut *(c as *mut Component) };
    match catch_unwind(AssertUnwindSafe(|| f(comp))) {
        Ok(Ok(s)) => s,
        Ok(Err(message)) => {
            comp.sink.log(ERROR, &format!("{what}: {message}"));
            ERROR
        }
        Err(panic) => {
            let why = (panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            comp.instance.phase = Phase::Failed;
            comp.sink.log(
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
pub unsafe fn slice<'a, T>(p: *const T, n: usize) -> Result<&'a [T], String> {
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
pub unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err("a null array".into());
    }
    Ok(std::slice::from_raw_parts_mut(p, n))
}

/// Write `v` through an out-pointer of the importer's.
///
/// # Safety
/// `p` is null or points to a writable `T`.
pub unsafe fn put<T>(p: *mut T, v: T) -> Result<(), String> {
    *p.as_mut().ok_or("a null pointer for a result")? = v;
    Ok(())
}

pub fn expect(n: usize, want: usize, what: &str) -> Result<(), String> {
    if n == want {
        Ok(())
    } else {
        Err(format!("{n} {what} given, the model has {want}"))
    }
}

/// The model has only Float64 (FMI 2.0: Real) variables: any other type's value
/// reference is no variable.
pub fn none(n: usize) -> Result<Status, String> {
    if n == 0 {
        Ok(OK)
    } else {
        Err("the model has only real (Float64) variables".into())
    }
}

pub fn unsupported(what: &str) -> Result<Status, String> {
    Err(format!(
        "{what} is not supported by shhs FMUs (the model description says so)"
    ))
}

/// Turn a C `int`-sized flag into Rust's.
pub fn flag(v: c_int) -> bool {
    v != 0
}
