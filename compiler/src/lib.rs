//! The `shhs` compiler: from `.shhs` text to a checked bond graph (and, stage by stage,
//! to causality, state equations and native code).
//!
//! The compiler does no I/O and never prints: files come through a [`source::Loader`],
//! problems go out as [`diagnostic::Diagnostic`]s.

pub mod ast;
pub mod backward;
pub mod causality;
pub mod dag;
pub mod diagnostic;
pub mod dot;
pub mod equations;
pub mod expr;
pub mod graph;
pub mod interp;
pub mod resolve;
pub mod source;
pub mod syntax;
pub mod units;

pub use diagnostic::{Diagnostic, Failure};
pub use graph::BondGraph;
pub use resolve::{Overrides, Resolved};
pub use source::{Loader, MemoryLoader};

/// The front end: load `root` and its imports, parse, resolve, flatten and check.
pub fn check(root: &str, loader: &dyn Loader, overrides: &Overrides) -> Result<Resolved, Failure> {
    resolve::resolve(root, loader, overrides)
}
pub mod codegen;
