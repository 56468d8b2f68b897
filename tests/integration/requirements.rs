//! A `require` holds wherever a value enters: the model's own, `--set`, a study's
//! `--var` ranges and its search, Python's keyword values (issue 31, item 1). A study
//! reports a design that breaks one as refused, with the requirement, and never runs it.

use crate::{shhs, temp};

const REQUIRED: &str = "tests/models/required-cart.shhs";

#[test]
fn check_refuses_values_that_break_a_requirement() {
    // The README's own example: `check` said ok where `simulate` refused.
    let (code, _, err) = shhs(&["check", "models/shhs.shhs", "--set", "V_a=-1L"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("`acc` requires `V_a > 0 m^3`"), "{err}");
    let (code, _, err) = shhs(&["check", REQUIRED, "--set", "F_max=100N"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("requires `F_max >= 170 N`"), "{err}");
    assert!(err.contains("`F_max` = 100 N"), "{err}");
    let (code, out, err) = shhs(&["check", REQUIRED, "--set", "F_max=170N"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.starts_with("ok: "), "{out}");
}

/// Every grid point below 170 N is refused, not scored; the rest run as before.
#[test]
fn a_sweep_refuses_the_designs_a_requirement_excludes_and_runs_none_of_them() {
    let csv = temp("required-sweep.csv");
    let (code, out, err) = shhs(&["sweep", REQUIRED, "--backward", "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    let mut refused = 0;
    for row in rows.lines().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        let force: f64 = f[1].parse().unwrap();
        let status = f[f.len() - 1];
        if force < 170.0 {
            refused += 1;
            assert!(
                status.starts_with("refused: the model requires `F_max >= 170 N`"),
                "{row}"
            );
            assert_eq!(f[2], "0", "a refused design is not feasible: {row}");
            assert_eq!(f[3], "NaN", "a refused design has no score: {row}");
        } else {
            assert_eq!(status, "ok", "{row}");
        }
    }
    assert_eq!(refused, 4, "{rows}");
    assert!(
        out.contains("7 of 11 feasible, 4 refused by the model's requirements and not run"),
        "{out}"
    );
}

/// The search stays where the requirement allows: without it the optimum is near 148 N.
#[test]
fn an_optimum_meets_the_requirements_of_the_model() {
    let (code, out, err) = shhs(&["optimize", REQUIRED, "--backward", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).expect("json");
    let best = (j["designs"].as_array().unwrap().iter())
        .find(|d| d["name"] == "BFGS optimum")
        .expect("the optimum");
    let f = best["design"]["F_max"].as_f64().unwrap();
    assert!((170.0..171.0).contains(&f), "{best}");
    assert_eq!(best["feasible"], true, "{best}");
    assert_eq!(best["refused"], serde_json::Value::Null, "{best}");
    // A start the model refuses is said to be refused, not to fail.
    let (code, out, err) = shhs(&[
        "optimize",
        REQUIRED,
        "--backward",
        "--set",
        "F_max=150N",
        "--format",
        "json",
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("requires `F_max >= 170 N`"), "{err}");
}

/// A negative or zero mass in a `--var` range: refused as `--set` refuses it.
#[test]
fn a_sweep_refuses_a_mass_that_is_not_positive() {
    let csv = temp("negative-mass.csv");
    let (code, _, err) = shhs(&[
        "sweep",
        "tests/models/sized-cart.shhs",
        "--backward",
        "--var",
        "m=-100kg..100kg:100kg",
        "--no-default-limits",
        "--acc-mass",
        "0",
        "-o",
        &csv,
    ]);
    assert_eq!(code, 0, "{err}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = rows.lines().collect();
    assert_eq!(lines.len(), 4, "{rows}");
    for row in &lines[1..3] {
        assert!(
            row.contains(",refused: the inertance `i` of I `body`"),
            "{row}"
        );
    }
    assert!(!lines[3].contains("refused"), "{}", lines[3]);
}
