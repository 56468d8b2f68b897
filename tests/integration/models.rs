//! The models the suites run, derived through the command line's loader, and the
//! random numbers they draw.

use shhs::FsLoader;
use shhs_compiler::equations::{derive, StateSpace};
use shhs_compiler::{check, diagnostic, Overrides};

/// The state-space form of the model at `path`, its parameters as written.
pub fn state_space(path: &str) -> StateSpace {
    state_space_with(path, &Overrides::default())
}

/// The same, with `overrides`.
pub fn state_space_with(path: &str, overrides: &Overrides) -> StateSpace {
    let r = check(path, &FsLoader, overrides).unwrap_or_else(|f| panic!("{path}:\n{f:?}"));
    derive(&r.graph)
        .unwrap_or_else(|d| panic!("{path}: {}", diagnostic::render(&r.sources, &d, false, 100)))
}

/// A small deterministic generator (xorshift64*), so the points are the same every run.
pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.max(1))
    }
    pub fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545F4914F6CDD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b].
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
}
