//! The command line: summaries, DOT, exit codes.

use std::process::Command;

fn shhs(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_shhs"))
        .args(args)
        .output()
        .expect("run shhs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_prints_a_one_line_summary() {
    let (code, out, _) = shhs(&["check", "models/examples/hydrostatic.shhs"]);
    assert_eq!(code, 0);
    assert_eq!(
        out.trim(),
        "ok: models/examples/hydrostatic.shhs — model Hydrostatic: 8 elements, 9 bonds, 2 junctions, 3 states to be"
    );
}

#[test]
fn exit_codes_tell_model_errors_from_usage_errors() {
    let (code, _, err) = shhs(&["check", "tests/errors/unknown-unit.shhs"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("unknown unit `ohms`"), "{err}");
    assert!(err.contains("1 error in"), "{err}");
    let (code, _, err) = shhs(&["check", "no/such/file.shhs"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, _) = shhs(&["frobnicate"]);
    assert_eq!(code, 2);
    let (code, _, err) = shhs(&["check", "models/examples/rc.shhs", "--set", "R"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = shhs(&["check", "models/examples/rc.shhs", "--set", "R=2 furlongs"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("unknown unit `furlongs`"), "{err}");
    let (code, _, err) = shhs(&["check", "models/examples/rc.shhs", "--set", "Rx=2ohm"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("did you mean `R`"), "{err}");
    let (code, _, err) = shhs(&["check", "models/examples/rc.shhs", "--set", "R=2V"]);
    assert_eq!(code, 1, "{err}");
}

#[test]
fn graph_prints_dot_with_half_arrows() {
    let (code, out, _) = shhs(&["graph", "models/examples/rc.shhs"]);
    assert_eq!(code, 0);
    assert!(out.starts_with("digraph \"RcDischarge\" {"));
    assert!(out.contains("arrowhead=lhalf"));
    assert!(out.contains("label=\"C: cap\""));
    assert!(out.contains("e0 -> e2"), "{out}");
}
