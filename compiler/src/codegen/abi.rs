//! The one ABI of generated code, and the `unsafe` of calling it (the one other `unsafe`
//! of the compiler wraps each finalised pointer as a `Function`, in `CompiledModel::new`).
//!
//! Every generated function has the C signature
//!
//! ```text
//! extern "C" fn(t: f64, x: *const f64, p: *const f64, u: *const f64, z: *const f64, out: *mut f64)
//! ```
//!
//! reading the states `x`, parameters `p`, inputs `u` and run-time unknowns `z`, and
//! writing its results to `out`. `p` holds the parameters followed by the values of the
//! parameter-only sub-expressions (`Lens::derived`), which `CompiledModel::params`
//! computes once per parameter set so that no call recomputes them. Math the ISA has no instruction for is imported from the
//! `extern "C"` functions below, by the names in [`SYMBOLS`].
//!
//! # Safety
//!
//! A generated function reads exactly `StateSpace::states.len()` values from `x`,
//! `params.len() + derived` from `p`, `inputs.len()` from `u`, `unknowns.len()` from `z`, and writes
//! exactly as many values to `out` as the function has results. [`Function::call`] checks
//! those lengths before it calls, and the `JITModule` that owns the code outlives every
//! `Function` (both live in `CompiledModel`). Generated code never stores a pointer and
//! never calls back into Rust except the pure math functions here and the map lookups, which
//! read a map the `CompiledModel` owns through the address baked into the code.

use shhs_runtime::map::{Map, Part};

/// Owns the JIT module whose code the `Function`s point into, and only owns it: nothing
/// reads or changes the module after finalisation, it is kept to be dropped last.
pub(crate) struct CodeOwner(#[allow(dead_code)] cranelift_jit::JITModule);

impl CodeOwner {
    pub(crate) fn new(module: cranelift_jit::JITModule) -> CodeOwner {
        CodeOwner(module)
    }
}

// SAFETY: a shared `&CodeOwner` gives no access to the module (the field is private and
// no method reads it), so sharing one between threads shares nothing; the finalised code
// it keeps alive is immutable and is only executed. `JITModule` itself is `Send`.
unsafe impl Sync for CodeOwner {}

/// The signature of generated code.
pub type RawFn =
    unsafe extern "C" fn(f64, *const f64, *const f64, *const f64, *const f64, *mut f64);

/// A generated function with the lengths it was compiled for.
#[derive(Clone, Copy)]
pub struct Function {
    raw: RawFn,
    /// The lengths of the argument arrays it reads.
    pub lens: Lens,
    /// How many values it writes.
    pub outputs: usize,
    /// Some results are constant zeros the code does not store: `call` fills them.
    zeros: bool,
}

/// How many values each argument array holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Lens {
    /// States.
    pub x: usize,
    /// Parameters (independent ones, then `derived`).
    pub p: usize,
    /// Table inputs' values at the current time.
    pub u: usize,
    /// Run-time unknowns.
    pub z: usize,
    /// Parameter-only sub-expressions stored after the parameters in `p`.
    pub derived: usize,
}

impl Function {
    /// # Safety
    /// `code` must be generated code with the ABI above for these lengths, alive for as
    /// long as the `Function` is used.
    pub(crate) unsafe fn new(code: *const u8, lens: Lens, outputs: usize, zeros: bool) -> Function {
        // SAFETY: the caller promises `code` has the `RawFn` signature.
        let raw = unsafe { std::mem::transmute::<*const u8, RawFn>(code) };
        Function {
            raw,
            lens,
            outputs,
            zeros,
        }
    }

    /// Run it. Panics if a slice has the wrong length (a bug in the caller, never input).
    pub fn call(&self, t: f64, x: &[f64], p: &[f64], u: &[f64], z: &[f64], out: &mut [f64]) {
        assert_eq!(x.len(), self.lens.x, "states");
        assert_eq!(
            p.len(),
            self.lens.p + self.lens.derived,
            "parameters and derived values (CompiledModel::params)"
        );
        assert_eq!(u.len(), self.lens.u, "inputs");
        assert_eq!(z.len(), self.lens.z, "unknowns");
        assert_eq!(out.len(), self.outputs, "results");
        if self.zeros {
            out.fill(0.0);
        }
        // SAFETY: the lengths match what the code was generated for (checked above), and
        // the code is alive (see the module's Safety section).
        unsafe {
            (self.raw)(
                t,
                x.as_ptr(),
                p.as_ptr(),
                u.as_ptr(),
                z.as_ptr(),
                out.as_mut_ptr(),
            )
        }
    }
}

macro_rules! unary {
    ($($name:ident => $f:expr),* $(,)?) => {
        $(extern "C" fn $name(x: f64) -> f64 { $f(x) })*
    };
}

unary! {
    shhs_exp => exp,
    shhs_ln => f64::ln,
    shhs_log10 => f64::log10,
    shhs_sin => f64::sin,
    shhs_cos => f64::cos,
    shhs_tan => f64::tan,
    shhs_tanh => f64::tanh,
    shhs_atan => f64::atan,
}

/// eˣ, with the arguments whose value is +0 answered here: libm takes its slow
/// underflow path (errno) for them, five times a plain call, and a closed valve's smooth
/// step (exp(−1/max(1e-3, s))) asks for e⁻¹⁰⁰⁰ at every evaluation. Below −745.14 the
/// correctly rounded eˣ is +0, so this is libm's value bit for bit.
fn exp(x: f64) -> f64 {
    if x < -746.0 {
        0.0
    } else {
        x.exp()
    }
}

extern "C" fn shhs_pow(a: f64, b: f64) -> f64 {
    a.powf(b)
}

macro_rules! map_part {
    ($($name:ident => $part:expr),* $(,)?) => {
        $(
            /// # Safety
            /// `map` is the address of a map the `CompiledModel` holds (its `StateSpace`'s
            /// `Dag::maps`), baked into the code, so it is valid while the code is.
            extern "C" fn $name(map: *const Map, x: f64, y: f64) -> f64 {
                // SAFETY: see above; maps are never changed after the model is built.
                unsafe { (*map).eval($part, x, y) }
            }
        )*
    };
}

map_part! {
    shhs_map_value => Part::Value,
    shhs_map_dx => Part::Dx,
    shhs_map_dy => Part::Dy,
    shhs_map_dxy => Part::Dxy,
}

/// Map lookups, `f(map: *const Map, x, y) -> f64`: symbol name, address, what it gives.
pub const MAP_SYMBOLS: [(&str, *const u8, Part); 4] = [
    ("shhs_map_value", shhs_map_value as *const u8, Part::Value),
    ("shhs_map_dx", shhs_map_dx as *const u8, Part::Dx),
    ("shhs_map_dy", shhs_map_dy as *const u8, Part::Dy),
    ("shhs_map_dxy", shhs_map_dxy as *const u8, Part::Dxy),
];

/// The address generated code passes to a map lookup.
pub fn map_address(map: &std::sync::Arc<Map>) -> i64 {
    std::sync::Arc::as_ptr(map) as i64
}

/// Imported math: symbol name, address, arity.
pub const SYMBOLS: [(&str, *const u8, usize); 9] = [
    ("shhs_exp", shhs_exp as *const u8, 1),
    ("shhs_ln", shhs_ln as *const u8, 1),
    ("shhs_log10", shhs_log10 as *const u8, 1),
    ("shhs_sin", shhs_sin as *const u8, 1),
    ("shhs_cos", shhs_cos as *const u8, 1),
    ("shhs_tan", shhs_tan as *const u8, 1),
    ("shhs_tanh", shhs_tanh as *const u8, 1),
    ("shhs_atan", shhs_atan as *const u8, 1),
    ("shhs_pow", shhs_pow as *const u8, 2),
];

#[cfg(test)]
mod tests {
    /// The shortcut answers only where libm's eˣ is +0, and libm's value everywhere.
    #[test]
    fn exp_is_libm_s_bit_for_bit() {
        let near = [
            -1e300, -1000.0, -746.5, -746.0, -745.2, -745.1, -708.5, -1.0, 0.0, 1.0,
        ];
        for x in near
            .into_iter()
            .chain((0..4000).map(|k| -760.0 + 0.01 * k as f64))
        {
            assert_eq!(super::exp(x).to_bits(), x.exp().to_bits(), "e^{x}");
        }
        assert!(super::exp(f64::NAN).is_nan());
    }
}
