//! Design studies on a compiled model: the problem (design variables with bounds and
//! grid steps, an objective, constraints), its evaluation by simulation (with exact
//! gradients from forward sensitivities), a bounded quasi-Newton optimiser beside a
//! derivative-free one, and exhaustive grid sweeps that shard and resume.
//!
//! One stage per file: `problem` (what is asked, parsed from the command line),
//! `evaluate` (one design → its numbers), `bfgs` and `simplex` (optimisers), `sweep`
//! (the grid, shards, resume, merge), `report` (summaries and SVG).

pub mod bfgs;
pub mod evaluate;
pub mod problem;
pub mod report;
pub mod simplex;
pub mod sweep;

pub use evaluate::{Evaluation, Evaluator};
pub use problem::{Limit, Objective, Problem, Var};
