//! A model loaded from disk as every command loads it: the file checked to be text, the
//! parameter file and `--set` items applied, the storages to hold chosen, the front end
//! run; then its state equations derived.

use crate::error::Error;
use crate::files::{io_reason, FsLoader};
use crate::params::{self, ParamItem};
use shhs_compiler::diagnostic::Code;
use shhs_compiler::equations::{DeriveOptions, StateSpace};
use shhs_compiler::{Loader, Overrides, Resolved};

/// How to load a model: the values and choices given beside its file.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// A parameter file of `NAME = VALUE` lines, applied before `set`.
    pub params: Option<String>,
    /// `NAME=VALUE` items (units accepted); each replaces a value of the file.
    pub set: Vec<String>,
    /// Storages to hold in equilibrium: names, instances, `*` patterns.
    pub quasi_static: Vec<String>,
    /// A `quasi_static` name that selects nothing is no error (`compare` gives the same
    /// names to every model and checks each selects something somewhere).
    pub quasi_static_optional: bool,
    /// The backward-facing evaluation, from the model's `follow` statement.
    pub backward: bool,
}

impl LoadOptions {
    /// Whether the model loaded so is a reduced evaluation of the one written (storages
    /// held quasi-static, or the backward-facing evaluation), whose studies' best designs
    /// are then simulated again as written.
    pub fn reduced(&self) -> bool {
        self.backward || !storage_names(&self.quasi_static).is_empty()
    }

    /// The same parameters, the model as written: forward, no storage held.
    pub fn as_written(&self) -> LoadOptions {
        LoadOptions {
            quasi_static: Vec::new(),
            backward: false,
            ..self.clone()
        }
    }
}

/// Check the model at `file`; its diagnostics, or a reason it cannot be read, are the
/// error.
pub fn load(file: &str, o: &LoadOptions) -> Result<Resolved, Error> {
    load_with(file, o, &FsLoader)
}

/// `load`, reading the model's imports, maps and tables through `loader` (the FMU export
/// records what a model reads through it).
pub fn load_with(file: &str, o: &LoadOptions, loader: &dyn Loader) -> Result<Resolved, Error> {
    match std::fs::metadata(file) {
        Err(e) => {
            return Err(Error::Usage(format!(
                "cannot read `{file}`: {}",
                io_reason(&e)
            )))
        }
        Ok(m) if m.is_dir() => {
            return Err(Error::Usage(format!(
                "`{file}` is a folder: name a `.shhs` file"
            )))
        }
        Ok(_) => {}
    }
    // The file named must be text, as it must exist (usage errors both); an import that
    // is not is the model's error.
    if let Ok(bytes) = std::fs::read(file) {
        if let Err(e) = std::str::from_utf8(&bytes) {
            let before = &bytes[..e.valid_up_to()];
            let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
            let col = before.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
            return Err(Error::Usage(format!(
                "`{file}` is not UTF-8 text: the first byte that is not is at line {line}, byte {col} of it"
            )));
        }
    }
    let overrides = overrides(o).map_err(Error::Usage)?;
    shhs_compiler::check(file, loader, &overrides).map_err(|failure| {
        // Mistakes in the values given beside the model alone are usage errors.
        let usage = (failure.diagnostics.iter()).all(|d| d.code == Code::BadOverride);
        Error::Diagnostics {
            file: file.to_string(),
            failure,
            usage,
        }
    })
}

/// The compiler's overrides of these options: the parameter file's items, then `set`'s.
pub fn overrides(o: &LoadOptions) -> Result<Overrides, String> {
    let mut items = Vec::new();
    if let Some(path) = &o.params {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("--params: cannot read `{path}`: {}", io_reason(&e)))?;
        items = params::parse_file(path, &text)?;
    }
    items.extend(o.set.iter().map(ParamItem::set));
    Ok(Overrides {
        quasi_static: storage_names(&o.quasi_static),
        quasi_static_optional: o.quasi_static_optional,
        backward: o.backward,
        ..params::overrides(&items)?
    })
}

/// The storage names as given, trimmed; a stray comma (`tm.oil,`) names nothing.
pub fn storage_names(names: &[String]) -> Vec<String> {
    (names.iter().map(|n| n.trim()))
        .filter(|n| !n.is_empty())
        .map(str::to_string)
        .collect()
}

/// Assign causality and derive the state equations (with the energy audit's states if
/// `audit`).
pub fn derive(r: &Resolved, audit: bool) -> Result<StateSpace, Error> {
    let opts = DeriveOptions { audit };
    shhs_compiler::equations::derive_with(&r.graph, &opts).map_err(|diagnostics| {
        Error::Diagnostics {
            file: r.sources.paths().next().unwrap_or_default().to_string(),
            failure: shhs_compiler::Failure {
                sources: r.sources.clone(),
                diagnostics,
            },
            usage: false,
        }
    })
}
