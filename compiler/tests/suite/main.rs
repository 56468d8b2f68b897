//! The compiler's own suites: the front end (every model's graph, every wrong model's
//! diagnostics) and causality with the state equations (every listing, and the derived
//! right-hand sides against equations written by hand). Files come through a
//! `MemoryLoader`, as the compiler takes them: the workspace's `models/` and `tests/`
//! trees, read once, under the paths the models are known by (`models/examples/rc.shhs`).

mod equations;
mod frontend;
mod rng;

use shhs_compiler::MemoryLoader;
use std::path::Path;
use std::sync::OnceLock;

/// Every model, parameter file and table of the workspace's `models/` and `tests/`.
pub fn corpus() -> &'static MemoryLoader {
    static CORPUS: OnceLock<MemoryLoader> = OnceLock::new();
    CORPUS.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut loader = MemoryLoader::default();
        for dir in ["models", "tests"] {
            add_tree(&mut loader, &root, Path::new(dir));
        }
        loader
    })
}

fn add_tree(loader: &mut MemoryLoader, root: &Path, dir: &Path) {
    let entries = std::fs::read_dir(root.join(dir)).unwrap_or_else(|e| panic!("{dir:?}: {e}"));
    for entry in entries {
        let path = dir.join(entry.unwrap().file_name());
        let full = root.join(&path);
        if full.is_dir() {
            add_tree(loader, root, &path);
        } else if path
            .extension()
            .is_some_and(|x| ["shhs", "params", "csv"].iter().any(|e| x == *e))
        {
            let text = std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("{full:?}: {e}"));
            let key = path.to_string_lossy().replace('\\', "/");
            loader.files.insert(key, text);
        }
    }
}

/// The text of a corpus file.
pub fn text(path: &str) -> &'static str {
    (corpus().files.get(path)).unwrap_or_else(|| panic!("{path} is not in the corpus"))
}

/// Every `.shhs` file directly in `dir`, sorted.
pub fn shhs_files(dir: &str) -> Vec<String> {
    let prefix = format!("{}/", dir.trim_end_matches('/'));
    let files: Vec<String> = (corpus().files.keys())
        .filter(|p| {
            p.strip_prefix(&prefix)
                .is_some_and(|rest| !rest.contains('/'))
        })
        .filter(|p| p.ends_with(".shhs"))
        .cloned()
        .collect();
    assert!(!files.is_empty(), "no model in {dir}");
    files
}

/// The name of a snapshot for a file: its stem.
pub fn stem(path: &str) -> String {
    Path::new(path)
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned()
}
