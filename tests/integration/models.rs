//! The models the suites run, derived through the command line's loader.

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
