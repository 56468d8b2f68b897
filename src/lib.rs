//! `shhs` as a library: load a model as the commands do (`model::load`, `model::derive`),
//! simulate it (`simulate::run`), study its design (`study`), compare powertrains
//! (`compare::run`); every failure one [`Error`], whose exit code the command line uses.
//! This is the only crate that touches the file system and prints.

pub mod cli;
pub mod compare;
pub mod cycle;
pub mod design;
pub mod digest;
pub mod error;
pub mod files;
pub mod fmu;
pub mod generate;
pub mod held;
pub mod model;
pub mod off_grid;
pub mod output;
pub mod params;
pub mod plot;
pub mod simulate;
pub mod stack;
pub mod study;
pub mod value;

pub use error::Error;
pub use files::FsLoader;
pub use model::LoadOptions;
