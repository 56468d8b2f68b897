//! The `shhs` command-line program as a library: the commands, and the file loader the
//! compiler reads through. This is the only crate that touches the file system and prints.

pub mod cli;
pub mod compare;
pub mod design;
pub mod generate;
pub mod output;
pub mod plot;
pub mod simulate;
pub mod study;

pub use cli::FsLoader;
