//! The `shhs` runtime: the `System` trait, integrators, tables and drive cycles.
//!
//! The runtime never depends on the compiler: it can be tested and benchmarked with
//! hand-written systems.

pub mod integrate;
pub mod linalg;
pub mod map;
pub mod system;
pub mod table;

pub use integrate::{
    integrate, integrate_on, Failure, FailureKind, Method, Options, Stats, Time, Unsupported,
};
pub use system::{RhsError, System};
