//! The `shhs` compiler: from `.shhs` text to a checked bond graph (and, stage by stage,
//! to causality, state equations and native code).
//!
//! The compiler does no I/O and never prints: files come through a [`source::Loader`],
//! problems go out as [`diagnostic::Diagnostic`]s.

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
            $($(#[$doc])* $variant),*
        }

        impl $ty {
            /// Every variant, in the order written.
            pub const ALL: &'static [$ty] = &[$($ty::$variant),*];

            pub fn $method(self) -> &'static str {
                match self {
                    $($ty::$variant => $name),*
                }
            }
        }
    };
}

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
