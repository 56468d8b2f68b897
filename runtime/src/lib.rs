//! The `shhs` runtime: tables and drive cycles (and, as the project grows, the `System`
//! trait, integrators, energy accounting and optimisers).
//!
//! The runtime never depends on the compiler: it can be tested and benchmarked with
//! hand-written systems.

pub mod table;
