//! The file system: the loader the compiler reads models and tables through, and the
//! rule that a run's results never replace the files it reads or each other.

use crate::error::Error;
use shhs_compiler::equations::StateSpace;
use shhs_compiler::{Loader, Resolved};

/// Reads models and tables from disk.
pub struct FsLoader;

impl Loader for FsLoader {
    fn load(&self, path: &str) -> Result<String, String> {
        std::fs::read_to_string(path).map_err(|e| io_reason(&e))
    }
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String> {
        let text = self.load(path)?;
        shhs_runtime::table::header(&text).map_err(|e| e.to_string())
    }
}

/// Why a file could not be read, in a few words.
pub fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::InvalidData => "it is not UTF-8 text".into(),
        _ => e.to_string(),
    }
}

/// An output path that names a file the run reads (the model, an import, a table, a
/// map, the `--cycle` or `--params` file) or another output of the same run is refused
/// before anything is written: results never overwrite their sources or each other.
pub fn refuse_sources(
    r: &Resolved,
    ss: &StateSpace,
    reads: &[Option<&str>],
    outputs: &[Option<&str>],
) -> Result<(), Error> {
    let sources: Vec<&str> = r
        .sources
        .paths()
        .chain(ss.inputs.iter().map(|u| u.path.as_str()))
        .chain(ss.graph.maps.iter().map(|m| m.path.as_str()))
        .chain(reads.iter().flatten().copied())
        .collect();
    let outs: Vec<&str> = outputs.iter().flatten().copied().collect();
    for (k, out) in outs.iter().enumerate() {
        if let Some(src) = sources.iter().find(|src| same_file(out, src)) {
            return Err(Error::Usage(format!(
                "`{out}` is a file this run reads (`{src}`): write the results to another file"
            )));
        }
        // A device is written to, not replaced: two outputs may share `/dev/null`.
        let device = std::fs::metadata(out).is_ok_and(|m| !m.is_file());
        if let Some(other) = outs[..k].iter().find(|o| !device && same_file(out, o)) {
            return Err(Error::Usage(format!(
                "`{out}` and `{other}` are one file: give each output a path of its own"
            )));
        }
    }
    Ok(())
}

/// A file written beside a result without being named (its `OUT.json`) is refused where
/// something is there already that shhs did not write (its JSON's `format` does not say
/// `shhs …`): the run would replace it unasked. Checked before anything is written.
pub fn refuse_foreign_sidecar(sidecar: &str, of: &str) -> Result<(), Error> {
    // Larger than any description shhs writes: not read to be told it is not one.
    const LARGEST: u64 = 64 << 20;
    let Ok(meta) = std::fs::metadata(sidecar) else {
        return Ok(());
    };
    let ours = meta.is_file()
        && meta.len() <= LARGEST
        && (std::fs::read_to_string(sidecar).ok())
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .is_some_and(|v| v["format"].as_str().is_some_and(|f| f.starts_with("shhs ")));
    if ours {
        return Ok(());
    }
    Err(Error::Usage(format!(
        "`{sidecar}` is there and is not a file shhs wrote: the results in `{of}` are described in `{sidecar}`, which would replace it; move it, or write the results elsewhere"
    )))
}

/// Whether two paths name one file, existing or to be written (then by its folder).
fn same_file(a: &str, b: &str) -> bool {
    let identity = |p: &str| {
        let p = std::path::Path::new(p);
        std::fs::canonicalize(p).ok().or_else(|| {
            let parent = match p.parent() {
                Some(d) if !d.as_os_str().is_empty() => d,
                _ => std::path::Path::new("."),
            };
            Some(std::fs::canonicalize(parent).ok()?.join(p.file_name()?))
        })
    };
    match (identity(a), identity(b)) {
        (Some(x), Some(y)) => x == y,
        _ => false,
    }
}
