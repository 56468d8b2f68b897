//! The functions FMI 2.0 and 3.0 both define with one meaning: each version's export is a
//! one-line call of these with its own name (`what`), which failures are logged under.

use crate::boundary::*;
use crate::instance::Phase;
use std::ffi::c_void;

pub fn exit_initialization_mode(c: *mut c_void, what: &str) -> Status {
    with(c, what, |comp| comp.instance.start().map(|()| OK))
}

pub fn terminate(c: *mut c_void, what: &str) -> Status {
    with(c, what, |comp| {
        comp.instance.phase = Phase::Terminated;
        Ok(OK)
    })
}

pub fn reset(c: *mut c_void, what: &str) -> Status {
    with(c, what, |comp| {
        comp.instance.reset();
        Ok(OK)
    })
}

pub fn set_debug_logging(c: *mut c_void, what: &str, on: bool) -> Status {
    with(c, what, |comp| {
        comp.sink.logging = on;
        Ok(OK)
    })
}

/// `n_values`: how many values the importer passes for the `n` value references (FMI
/// 3.0's arrays; every variable here is a scalar, so `n`).
///
/// # Safety
/// `vr` holds `n` value references and `value` room for `n_values` values.
pub unsafe fn get_reals(
    c: *mut c_void,
    what: &str,
    vr: *const u32,
    n: usize,
    value: *mut f64,
    n_values: usize,
) -> Status {
    with(c, what, |comp| {
        expect(n_values, n, SCALARS)?;
        let (vr, value) = (slice(vr, n)?, slice_mut(value, n)?);
        for (r, v) in vr.iter().zip(value.iter_mut()) {
            *v = comp.instance.get_real(*r)?;
        }
        Ok(OK)
    })
}

/// # Safety
/// `vr` holds `n` value references and `value` `n_values` values.
pub unsafe fn set_reals(
    c: *mut c_void,
    what: &str,
    vr: *const u32,
    n: usize,
    value: *const f64,
    n_values: usize,
) -> Status {
    with(c, what, |comp| {
        expect(n_values, n, SCALARS)?;
        let (vr, value) = (slice(vr, n)?, slice(value, n)?);
        for (r, v) in vr.iter().zip(value) {
            comp.instance.set_real(*r, *v)?;
        }
        Ok(OK)
    })
}

const SCALARS: &str = "values for the value references (every variable is a scalar)";

pub fn set_time(c: *mut c_void, what: &str, t: f64) -> Status {
    with(c, what, |comp| comp.instance.set_time(t).map(|()| OK))
}

/// # Safety
/// `x` holds `nx` values.
pub unsafe fn set_continuous_states(
    c: *mut c_void,
    what: &str,
    x: *const f64,
    nx: usize,
) -> Status {
    with(c, what, |comp| {
        expect(nx, comp.instance.layout().states, "states")?;
        comp.instance.set_states(slice(x, nx)?);
        Ok(OK)
    })
}

/// # Safety
/// `dx` has room for `nx` values.
pub unsafe fn get_derivatives(c: *mut c_void, what: &str, dx: *mut f64, nx: usize) -> Status {
    with(c, what, |comp| {
        expect(nx, comp.instance.layout().states, "derivatives")?;
        comp.instance
            .get_derivatives(slice_mut(dx, nx)?)
            .map(|()| OK)
    })
}

/// # Safety
/// `g` has room for `ni` values.
pub unsafe fn get_event_indicators(c: *mut c_void, what: &str, g: *mut f64, ni: usize) -> Status {
    with(c, what, |comp| {
        expect(ni, comp.instance.events(), "event indicators")?;
        comp.instance
            .event_indicators(slice_mut(g, ni)?)
            .map(|()| OK)
    })
}

/// # Safety
/// `x` has room for `nx` values.
pub unsafe fn get_continuous_states(c: *mut c_void, what: &str, x: *mut f64, nx: usize) -> Status {
    with(c, what, |comp| {
        expect(nx, comp.instance.layout().states, "states")?;
        slice_mut(x, nx)?.copy_from_slice(comp.instance.states());
        Ok(OK)
    })
}

/// # Safety
/// `x` has room for `nx` values.
pub unsafe fn get_nominals(c: *mut c_void, what: &str, x: *mut f64, nx: usize) -> Status {
    with(c, what, |comp| {
        expect(nx, comp.instance.layout().states, "states")?;
        slice_mut(x, nx)?.copy_from_slice(comp.instance.nominals());
        Ok(OK)
    })
}
