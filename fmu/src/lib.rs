//! The FMI functions of an shhs FMU: FMI 2.0 (`fmi2`) and 3.0 (`fmi3`), model exchange
//! and co-simulation in one library, over one `Instance` (`instance`: safe Rust), through
//! one C boundary (`boundary`: pointers checked, every call inside `catch_unwind`, every
//! failure logged through the importer's logger and returned as an error status); what
//! the two versions define alike is written once (`shared`).
//!
//! Not supported, and said so by the model description: getting and setting the FMU
//! state, directional and adjoint derivatives, input and output derivatives, clocks,
//! asynchronous or early-returning steps, scheduled execution.

mod boundary;
mod fmi2;
mod fmi3;
mod instance;
mod shared;
