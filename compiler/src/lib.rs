//! The `shhs` compiler: from `.shhs` text to a checked bond graph (and, stage by stage,
//! to causality, state equations and native code).
//!
//! The compiler does no I/O and never prints: files come through a [`source::Loader`],
//! problems go out as [`diagnostic::Diagnostic`]s.

#![warn(missing_docs)]

/// Declares a fieldless enum, `ALL` (every variant, in the order written) and a method
/// giving each variant's name, from one list, so that a new variant is in all three or in
/// none (`diagnostic::Code`, `graph::Kind`).
macro_rules! named_enum {
    (
        $(#[$meta:meta])* $vis:vis enum $ty:ident, fn $method:ident {
            $($(#[$doc:meta])* $variant:ident => $name:literal),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        $vis enum $ty {
            $($(#[$doc])* #[doc = concat!("`", $name, "`")] $variant),*
        }

        impl $ty {
            /// Every variant, in the order written.
            pub const ALL: &'static [$ty] = &[$($ty::$variant),*];

            /// Its name, as the language or a report writes it.
            pub fn $method(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),*
                }
            }
        }
    };
}

// The stages (a model goes through syntax, resolve, backward, causality, equations, then
// codegen or interp). The parser's and the resolver's forms are their own; each later
// stage's form is public, with its `Display`.
mod ast;
mod backward;
pub mod causality;
pub mod codegen;
pub mod equations;
pub mod interp;
mod resolve;
mod syntax;
// What the stages share and hand on.
pub mod dag;
pub mod diagnostic;
pub mod dot;
pub mod expr;
pub mod graph;
pub mod source;
pub mod units;

/// The name of the flow source the backward-facing evaluation adds on the followed
/// junction, and the prefix of what it records (`follow.flow`).
pub use backward::SOURCE as BACKWARD_SOURCE;
pub use causality::Causality;
pub use codegen::{CompileOptions, CompiledModel, Simulation};
pub use diagnostic::{Diagnostic, Failure};
pub use equations::StateSpace;
pub use graph::BondGraph;
pub use interp::Interp;
/// Whether a `--quasi-static` pattern selects a storage by its name.
pub use resolve::quasi_static::selects as selects_storage;
pub use resolve::{Overrides, Resolved};
pub use source::{Loader, MemoryLoader};

/// The front end: load `root` and its imports, parse, resolve, flatten and check.
pub fn check(root: &str, loader: &dyn Loader, overrides: &Overrides) -> Result<Resolved, Failure> {
    resolve::resolve(root, loader, overrides)
}
