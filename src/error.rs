//! The one error type of the library's commands, and the one place it becomes an exit
//! code: 0 success, 1 the model (or a file it reads) has errors, 2 a usage error (the
//! command line, or a request that cannot be carried out), 3 a numerical failure (the
//! results up to it kept).

use shhs_compiler::diagnostic;

pub const EXIT_MODEL: i32 = 1;
pub const EXIT_USAGE: i32 = 2;
pub const EXIT_NUMERICAL: i32 = 3;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A request that cannot be carried out as asked: a bad option, an output that would
    /// replace a file the run reads.
    #[error("{0}")]
    Usage(String),
    /// The compiler's diagnostics, with the sources they point into. `usage`: every one
    /// of them is about a value given on the command line (`--set`, `--params`,
    /// `--quasi-static`), so the model itself is sound.
    #[error("{} in {}", count(.failure.diagnostics.len(), "error"), .file)]
    Diagnostics {
        file: String,
        failure: shhs_compiler::Failure,
        usage: bool,
    },
    /// The model cannot be run, for a reason without a place in its text (a table that
    /// does not load, code generation refused).
    #[error("{0}")]
    Model(String),
    /// The integration failed; the message says when and where, and what was kept.
    #[error("{0}")]
    Numerical(String),
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Usage(_) | Error::Diagnostics { usage: true, .. } => EXIT_USAGE,
            Error::Diagnostics { .. } | Error::Model(_) => EXIT_MODEL,
            Error::Numerical(_) => EXIT_NUMERICAL,
        }
    }

    /// The error as a person reads it: diagnostics as miette reports (`color` picks the
    /// theme) and their count; any other error on one `error:` line.
    pub fn render(&self, color: bool) -> String {
        match self {
            Error::Diagnostics { failure, .. } => format!(
                "{}{self}\n",
                diagnostic::render(&failure.sources, &failure.diagnostics, color, 100)
            ),
            _ => format!("error: {self}\n"),
        }
    }
}

pub(crate) fn count(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}
