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
mod requirements;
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

/// The longest any one `shhs` command of the tests may run: a command that hangs (as
/// `equations` once did on a deeply shared expression) fails its test, not the whole run.
const COMMAND_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(300);

/// Run the `shhs` binary: exit code, stdout, stderr. Killed, and the test failed, past
/// `COMMAND_TIMEOUT`.
pub fn shhs(args: &[&str]) -> (i32, String, String) {
    use std::io::Read;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_shhs"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run shhs");
    // Both pipes drained while it runs, so that a full one cannot stall it.
    let drain = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_end(&mut bytes);
            }
            String::from_utf8_lossy(&bytes).into_owned()
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|p| Box::new(p) as Box<dyn Read + Send>),
    );
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for shhs") {
            break status;
        }
        if start.elapsed() > COMMAND_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("`shhs {}` ran past {COMMAND_TIMEOUT:?}", args.join(" "));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    (
        status.code().unwrap_or(-1),
        out.join().expect("stdout"),
        err.join().expect("stderr"),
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
