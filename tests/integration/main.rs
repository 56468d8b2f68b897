//! The one integration-test binary of `shhs`.

mod cli;
mod design;
mod equations;
mod frontend;
mod fuzz;
mod library;
mod mutate;
mod simulate;

/// Every `.shhs` file directly in `dir`, sorted.
pub fn shhs_files(dir: &str) -> Vec<String> {
    let mut out: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "shhs"))
        .map(|p| p.to_string_lossy().replace('\\', "/"))
        .collect();
    out.sort();
    out
}

/// The name of a snapshot for a file: its stem.
pub fn stem(path: &str) -> String {
    std::path::Path::new(path)
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned()
}
