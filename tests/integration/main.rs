//! The one integration-test binary of `shhs`. The compiler's own suites (front end,
//! causality, equations) are `shhs-compiler`'s, in `compiler/tests/suite`.

mod api;
mod backward;
mod cli;
mod cycles;
mod design;
mod fmu;
mod fuzz;
mod library;
mod models;
mod mutate;
#[path = "../../compiler/tests/suite/rng.rs"]
mod rng;
mod scale;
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

/// Run the `shhs` binary: exit code, stdout, stderr.
pub fn shhs(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_shhs"))
        .args(args)
        .output()
        .expect("run shhs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A CSV that `simulate -o` wrote: its column names (units left off: `t`, `x`) and its rows.
pub fn read_csv(path: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names = (lines.next().unwrap().split(','))
        .map(|h| h.split(" [").next().unwrap().to_string())
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    (names, rows)
}

/// A path for `name` in this test run's own temporary directory.
pub fn temp(name: &str) -> String {
    let dir = std::env::temp_dir().join(format!("shhs-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name).to_string_lossy().into_owned()
}
