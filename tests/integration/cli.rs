//! The command line: summaries, DOT, exit codes.

use crate::{read_csv, shhs, temp};
use std::process::Command;

#[test]
fn check_prints_a_one_line_summary() {
    let (code, out, _) = shhs(&["check", "models/examples/hydrostatic.shhs"]);
    assert_eq!(code, 0);
    assert_eq!(
        out.trim(),
        "ok: models/examples/hydrostatic.shhs — model Hydrostatic: 8 elements, 9 bonds, 2 junctions, 3 storages (`shhs equations` says which keep a state)"
    );
}

/// `check` with `--params` and `--set` says which values it took, beside the model's;
/// a value given that equals the model's is no change and not listed.
#[test]
fn check_echoes_what_it_overrode() {
    let params = temp("echo.params");
    std::fs::write(&params, "C = 500 mF\nR = 2 ohm\n").unwrap();
    let (code, out, err) = shhs(&[
        "check",
        "models/examples/rc.shhs",
        "--params",
        &params,
        "--set",
        "R=4ohm",
    ]);
    assert_eq!(code, 0, "{err}");
    let echoed: Vec<&str> = out.lines().skip(1).collect();
    assert_eq!(
        echoed,
        [
            "  set R = 4 ohm (the model's: 2 ohm)",
            "  set C = 0.5 F (the model's: 1 F)"
        ]
    );
    let (_, out, _) = shhs(&["check", "models/examples/rc.shhs", "--set", "R=2ohm"]);
    assert_eq!(out.lines().count(), 1, "{out}");
}

/// `shhs completions bash` is a script bash reads, and it completes the commands and
/// their options.
#[test]
fn the_bash_completions_complete_commands_and_options() {
    let (code, script, err) = shhs(&["completions", "bash"]);
    assert_eq!(code, 0, "{err}");
    let path = temp("shhs.bash");
    std::fs::write(&path, &script).unwrap();
    let complete = |words: &str, cword: usize| {
        let line = format!(
            "source {path}; COMP_WORDS=({words}); COMP_CWORD={cword}; set -- ${{COMP_WORDS[@]:0:1}} ${{COMP_WORDS[$COMP_CWORD]}} ${{COMP_WORDS[$((COMP_CWORD-1))]}}; _shhs \"$@\"; echo \"${{COMPREPLY[@]}}\""
        );
        let out = Command::new("bash").arg("-c").arg(line).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    };
    assert_eq!(complete("shhs sim", 1), "simulate");
    assert_eq!(complete("shhs fmu m.shhs --ki", 3), "--kind");
    let (code, _, err) = shhs(&["completions", "tcsh"]);
    assert_eq!(code, 2, "{err}");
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
    // A value the model's parameter does not take is a usage error (exit 2), as the
    // command line's own mistakes are.
    let (code, _, err) = shhs(&["check", "models/examples/rc.shhs", "--set", "Rx=2ohm"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("did you mean `R`"), "{err}");
    let (code, _, err) = shhs(&["check", "models/examples/rc.shhs", "--set", "R=2V"]);
    assert_eq!(code, 2, "{err}");
    // A folder given as the model: usage, as a missing file is.
    let (code, _, err) = shhs(&["check", "models"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is a folder"), "{err}");
}

/// A displacement without its angle (`14cc` for cc/rev, off by 2π) is refused wherever a
/// value gets in: `--set`, a `--params` file (named by its line, a byte-order mark
/// ignored) and `--var` (issue 16, items 5 and 16).
#[test]
fn values_from_outside_the_model_keep_their_angle() {
    let (code, _, err) = shhs(&["check", "models/shhs.shhs", "--set", "D_mp=14cc"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("`--set D_mp=14cc`") && err.contains("off by 2π"),
        "{err}"
    );
    let (code, _, err) = shhs(&["check", "models/shhs.shhs", "--set", "D_mp=14cc/rev"]);
    assert_eq!(code, 0, "{err}");
    let params = temp("bom.params");
    std::fs::write(&params, "\u{feff}// sizes\nD_mp = 14 cc\n").unwrap();
    let (code, _, err) = shhs(&["check", "models/shhs.shhs", "--params", &params]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(&format!("{params}:2: `D_mp = 14 cc`")),
        "{err}"
    );
    std::fs::write(&params, "\u{feff}D_mp = 14 cc/rev\n").unwrap();
    let (code, _, err) = shhs(&["check", "models/shhs.shhs", "--params", &params]);
    assert_eq!(code, 0, "the mark is no part of the name: {err}");
    let grid = temp("angle-grid.csv");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "--var",
        "D_mp=6cc..8cc:1cc",
        "-o",
        &grid,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("with its angle"), "{err}");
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

#[test]
fn simulate_writes_a_csv_with_units_and_a_summary() {
    let csv = temp("rc.csv");
    let (code, out, err) = shhs(&[
        "simulate",
        "models/examples/rc.shhs",
        "--t-end",
        "4s",
        "--every",
        "0.5 s",
        "-o",
        &csv,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("RcDischarge: simulated to t = 4 s with bdf (complete)"),
        "{out}"
    );
    assert!(out.contains("E_heat = "), "{out}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t [s],cap.q [C],E_heat [J],v [V],i [A]"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 9, "t = 0, 0.5, …, 4");
    let last: Vec<f64> = rows[8].split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(last[0], 4.0);
    assert!(
        (last[1] - (-2.0f64).exp()).abs() < 1e-5,
        "q(4) = {}",
        last[1]
    );
}

#[test]
fn simulate_summary_as_json_and_parameters_with_units() {
    let (code, out, err) = shhs(&[
        "simulate",
        "models/examples/rc.shhs",
        "--set",
        "R=4ohm",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["complete"], true);
    assert!(v["steps"].as_u64().unwrap() > 0);
    assert!(v["final_integrals_SI"]["E_heat"].as_f64().unwrap() > 0.4);
    let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "--set", "R=4V"]);
    assert_eq!(code, 2, "a voltage is not a resistance: {err}");
    let (code, _, _) = shhs(&["simulate", "models/examples/rc.shhs", "--t-end", "-1"]);
    assert_eq!(code, 2);
    let (code, _, _) = shhs(&["simulate", "models/examples/rc.shhs", "--t-end", "3 m"]);
    assert_eq!(code, 2, "a length is not a time");
    let (code, _, _) = shhs(&["simulate", "models/examples/rc.shhs", "--method", "euler"]);
    assert_eq!(code, 2);
}

#[test]
fn a_numerical_failure_names_time_and_state_and_keeps_the_partial_csv() {
    let csv = temp("blow-up.csv");
    let (code, out, err) = shhs(&[
        "simulate",
        "tests/models/blow-up.shhs",
        "--t-end",
        "2",
        "-o",
        &csv,
    ]);
    assert_eq!(code, 3, "{out}\n{err}");
    assert!(err.contains("mass.p"), "{err}");
    assert!(
        err.contains("at t = 0.99") || err.contains("at t = 1"),
        "{err}"
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.lines().count() > 3, "the computed part is kept");
    assert_plain_table(&text);
    let about = incomplete(&csv);
    assert!(about.contains("mass.p"), "{about}");
}

/// `simulate -o` writes a plain table and, beside it, what run it is of: the summary of
/// `--format json`, the rows, and each column's name, unit and header, in the table's order.
#[test]
fn a_simulations_csv_is_a_plain_table_and_its_json_says_what_it_is() {
    let csv = temp("plain-rc.csv");
    let (code, out, err) = shhs(&["simulate", "models/examples/rc.shhs", "-o", &csv]);
    assert_eq!(code, 0, "{out}{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_plain_table(&text);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{csv}.json")).unwrap()).unwrap();
    assert_eq!(v["complete"], true, "{v}");
    assert_eq!(v["model"], "RcDischarge", "{v}");
    assert_eq!(v["rows"].as_u64(), Some(text.lines().count() as u64 - 1));
    let headers: Vec<&str> = (v["columns"].as_array().unwrap().iter())
        .map(|c| c["header"].as_str().unwrap())
        .collect();
    assert_eq!(headers.join(","), text.lines().next().unwrap());
    // The summary's keys are those `--format json` prints.
    let (_, json, _) = shhs(&["simulate", "models/examples/rc.shhs", "--format", "json"]);
    let printed: serde_json::Value = serde_json::from_str(&json).unwrap();
    for key in printed.as_object().unwrap().keys() {
        assert!(v.get(key).is_some(), "{key}");
    }
    // Beside a device, nothing: `-o /dev/null` writes no `/dev/null.json`.
    let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "-o", "/dev/null"]);
    assert_eq!(code, 0, "{err}");
    assert!(!std::path::Path::new("/dev/null.json").exists());
}

/// A CSV as any reader takes it: a header, then rows of as many fields, all numbers.
fn assert_plain_table(text: &str) {
    let mut lines = text.lines();
    let n = lines.next().unwrap().split(',').count();
    for l in lines {
        let fields: Vec<&str> = l.split(',').collect();
        assert_eq!(fields.len(), n, "{l}");
        assert!(fields.iter().all(|f| f.parse::<f64>().is_ok()), "{l}");
    }
}

/// The failure that `OUT.csv.json` says a run ended with (`complete` false).
fn incomplete(csv: &str) -> String {
    let text = std::fs::read_to_string(format!("{csv}.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["complete"], false, "{v}");
    assert_eq!(v["format"], "shhs simulate v1", "{v}");
    let rows = std::fs::read_to_string(csv).unwrap().lines().count() - 1;
    assert_eq!(v["rows"].as_u64(), Some(rows as u64), "{v}");
    v["failure"].as_str().unwrap().to_string()
}

#[test]
fn every_example_simulates_with_its_defaults() {
    for path in crate::shhs_files("models/examples") {
        let (code, out, err) = shhs(&["simulate", &path]);
        assert_eq!(code, 0, "{path}: {out}\n{err}");
        assert!(out.contains("(complete)"), "{path}: {out}");
    }
}

/// `simulate ARGS --format json` of the flagship, which must succeed: its summary.
fn flagship_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["simulate", "models/shhs.shhs", "--format", "json"];
    all.extend(args);
    let (code, out, err) = shhs(&all);
    assert_eq!(code, 0, "{err}");
    serde_json::from_str(&out).expect("json")
}

/// The energy audit of the series hybrid over a full UDDS: the energy into every element
/// sums to zero (junctions and two-ports conserve power, so anything else is a sign or a
/// term missing in the equations), and the model's own accounts agree with it.
#[test]
fn the_hybrids_energy_balance_closes_over_a_udds() {
    let (code, out, err) = shhs(&[
        "simulate",
        "models/shhs.shhs",
        "--audit",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    let a = &v["audit"];
    let delivered = a["delivered_J"].as_f64().unwrap();
    let e_in = v["final_integrals_SI"]["E_in"].as_f64().unwrap();
    assert!(a["residual_relative"].as_f64().unwrap() <= 0.005, "{a}");
    // The prime mover delivered what the model counts as E_in.
    let pm = a["groups_J"]["prime_mover"].as_f64().unwrap();
    assert!(
        (pm + e_in).abs() <= 1e-6 * e_in,
        "prime mover {pm} J, E_in {e_in} J"
    );
    assert!(delivered >= e_in, "{delivered} < {e_in}");
    // Road and brake losses are the vehicle's; they are most of the output.
    let car = a["groups_J"]["car"].as_f64().unwrap();
    let road = v["final_integrals_SI"]["E_road"].as_f64().unwrap()
        + v["final_integrals_SI"]["E_brake"].as_f64().unwrap();
    assert!(
        (car - road).abs() <= 0.01 * car,
        "car {car} J vs road + brake {road} J (the rest is kinetic)"
    );
    // Figure 9's ratios and the trace miss are in the summary, consistent with the
    // energies and with the model's own RMS output.
    let eta = v["ratios"]["eta_EE"].as_f64().unwrap();
    let e_out = v["final_integrals_SI"]["E_out"].as_f64().unwrap();
    assert!((eta - e_out / e_in).abs() <= 1e-12, "{eta}");
    let rms = v["trace_miss_m_per_s"]["rms"].as_f64().unwrap();
    let miss_sq = v["final_integrals_SI"]["miss_sq"].as_f64().unwrap();
    let exact = (miss_sq / 1369.0).sqrt();
    assert!(
        (rms - exact).abs() <= 0.02 * exact,
        "sampled {rms} vs integrated {exact}"
    );
    assert!(v["trace_miss_m_per_s"]["max"].as_f64().unwrap() >= rms);
    // The audit watches the run without steering it (its states are read by nothing):
    // with Rodas4 and with BDF (the default), the very steps and energies of the run
    // without it. (BDF's steps nearly doubled with the audit while its states were under
    // error control: 159,893 against 85,983; then 86,034 while they were in its Newton
    // matrix and its first step's norm.)
    for method in ["rodas4", "bdf"] {
        let (v, p) = (
            flagship_json(&["--method", method, "--audit"]),
            flagship_json(&["--method", method]),
        );
        assert_eq!(v["steps"], p["steps"], "{method}: steps audited, and not");
        assert_eq!(v["rejected_steps"], p["rejected_steps"], "{method}");
        let plain = p["final_integrals_SI"].as_object().unwrap();
        for (name, value) in plain {
            assert_eq!(
                &v["final_integrals_SI"][name], value,
                "{method}: {name} audited, and not"
            );
        }
        let closes = v["audit"]["residual_relative"].as_f64().unwrap();
        assert!(
            closes.abs() <= 1e-12,
            "{method}: the audit closes to {closes}"
        );
    }
}

/// The hybrid with its three machines' oil volumes held quasi-static (`--quasi-static
/// '*.oil'`): their states are gone, the energy balance still closes, and the cycle's
/// figures stay within 1 % of the full model's, R_E within 1.5 % (the oil springs' mode is what is left
/// out, and the energy it held is a few joules).
#[test]
fn quasi_static_oil_keeps_the_hybrids_figures() {
    let (full, qs) = (
        flagship_json(&["--audit"]),
        flagship_json(&["--audit", "--quasi-static", "*.oil"]),
    );
    assert!(
        qs["audit"]["residual_relative"].as_f64().unwrap() <= 0.005,
        "{}",
        qs["audit"]
    );
    // R_E, the energy regenerated into the accumulator, is the one the oil's springs
    // move most: 0.99 % apart at rtol 1e-9 with Rodas4 (595,076 J full, 589,186 J held),
    // 1.03 % with BDF at rtol 1e-6.
    for (name, within) in [
        ("E_in", 0.01),
        ("E_out", 0.01),
        ("R_E", 0.015),
        ("fuel", 0.01),
        ("distance", 0.01),
    ] {
        let (a, b) = (
            full["final_integrals_SI"][name].as_f64().unwrap(),
            qs["final_integrals_SI"][name].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() <= within * a.abs(),
            "{name}: full {a}, quasi-static {b}"
        );
    }
    let steps = |v: &serde_json::Value| v["steps"].as_f64().unwrap();
    assert!(
        steps(&qs) < steps(&full),
        "{} vs {}",
        steps(&qs),
        steps(&full)
    );
    // A pattern that selects nothing: a diagnostic, and a usage error.
    let (code, _, err) = shhs(&["simulate", "models/shhs.shhs", "--quasi-static", "tm.oli"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("`--quasi-static tm.oli`") && err.contains("did you mean `tm.oil`"),
        "{err}"
    );
}

/// `compare --quasi-static` holds the storages in the models that have them (the hybrid's
/// row is `simulate --quasi-static`'s, the conventional car's is unchanged); a name that
/// selects nothing in any model is refused.
#[test]
fn compare_holds_storages_where_the_models_have_them() {
    let json = |args: &[&str]| {
        let (code, out, err) = shhs(args);
        assert_eq!(code, 0, "{err}");
        serde_json::from_str::<serde_json::Value>(&out).expect("json")
    };
    let rows = json(&[
        "compare",
        "models/conventional.shhs",
        "models/shhs.shhs",
        "--quasi-static",
        "*.oil",
        "--format",
        "json",
    ]);
    let row = |model: &str| {
        let r = rows["runs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["model"] == model);
        r.unwrap()["final_integrals_SI"]["E_in"].as_f64().unwrap()
    };
    let alone = |extra: &[&str]| {
        let v = json(&[&["simulate", "--format", "json"], extra].concat());
        v["final_integrals_SI"]["E_in"].as_f64().unwrap()
    };
    let held = alone(&["models/shhs.shhs", "--quasi-static", "*.oil"]);
    assert_eq!(row("Shhs"), held);
    assert_ne!(row("Shhs"), alone(&["models/shhs.shhs"]));
    assert_eq!(row("Conventional"), alone(&["models/conventional.shhs"]));
    let (code, _, err) = shhs(&["compare", "models/shhs.shhs", "--quasi-static", "tm.oli"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("did you mean `tm.oil`"), "{err}");
}

#[test]
fn cycles_by_name_and_by_path() {
    // WLTC's file starts with a byte-order mark.
    let (code, out, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        "wltc",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["t_end"], 1800.0);
    let (code, out, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        "models/cycles/hwfet.csv",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["t_end"], 765.0);
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        "nope",
    ]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "--cycle", "udds"]);
    assert_eq!(code, 2, "a model without a cycle input: {err}");
}

#[test]
fn a_malformed_cycle_row_is_reported_by_its_line() {
    let bad = temp("bad-cycle.csv");
    std::fs::write(
        &bad,
        "cycSecs,cycMps,cycGrade,cycRoadType\n0,0,0,0\n1,0.5,0,0\n2,fast,0,0\n",
    )
    .unwrap();
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        &bad,
    ]);
    // The `--cycle` file is the command line's: a usage error.
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("line 4") && err.contains("`fast`"), "{err}");
    // A time that goes back is named by the file's line, comments counted (it said
    // "row 3" for line 5).
    std::fs::write(&bad, "cycSecs,cycMps\n# a comment\n0,0\n2,0.5\n1,0\n").unwrap();
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        &bad,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&format!("{bad}:5: the time column")), "{err}");
}

#[test]
fn plot_draws_the_models_outputs() {
    let svg = temp("rc.svg");
    let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "--plot", &svg]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..40]);
    // The axes and ticks are black lines; the data, in the first series' colour.
    assert_eq!(
        text.matches(r##"<polyline fill="none" opacity="1" stroke="#1F5FA8""##)
            .count(),
        2,
        "one panel per output of the model: v and i\n{text}"
    );
    assert!(text.contains("v [V]") && text.contains("i [A]"));
    assert!(text.contains("t [s]"), "the time axis is named");
    // Ticks at round numbers on the time axis (rc runs to 10 s), with their labels.
    let labels: Vec<&str> = (text.split("<text").skip(1))
        .filter_map(|t| {
            t.split_once('>')?
                .1
                .split_once("</text>")
                .map(|(l, _)| l.trim())
        })
        .collect();
    for t in ["0", "2", "4", "6", "8", "10", "0.4", "0.10"] {
        assert!(labels.contains(&t), "no tick {t}: {labels:?}");
    }
}

/// The same command twice writes byte-identical results.
#[test]
fn simulations_are_deterministic() {
    let (a, b) = (temp("det-a.csv"), temp("det-b.csv"));
    for path in [&a, &b] {
        let (code, _, err) = shhs(&[
            "simulate",
            "models/examples/hydrostatic-udds.shhs",
            "-o",
            path,
        ]);
        assert_eq!(code, 0, "{err}");
    }
    let (x, y) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(x.len() > 100_000, "a real run: {} bytes", x.len());
    assert!(x == y, "two runs of one command differ");
}

/// A reader that closes the pipe early (`shhs equations m.shhs | head -1`) ends the
/// listing quietly: no panic, exit 0.
#[test]
fn a_closed_pipe_is_not_a_panic() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_shhs"))
        .args(["equations", "models/shhs.shhs"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run shhs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// A parameter-set file is the same as its `--set`s, and a `--set` overrides it.
#[test]
fn a_parameter_file_is_its_sets() {
    let (a, b) = (temp("params-file.csv"), temp("params-set.csv"));
    let common = ["simulate", "models/shhs.shhs", "--t-end", "30s"];
    let mut args = common.to_vec();
    args.extend([
        "--params",
        "models/shhs-table5.params",
        "--set",
        "P0=10MPa",
        "-o",
        &a,
    ]);
    let (code, _, err) = shhs(&args);
    assert_eq!(code, 0, "{err}");
    let mut args = common.to_vec();
    args.extend([
        "--set",
        "V_a=8L",
        "--set",
        "D_mp=14cc/rev",
        "--set",
        "D_tm=8cc/rev",
        "--set",
        "P0=10MPa",
        "-o",
        &b,
    ]);
    let (code, _, err) = shhs(&args);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&b).unwrap()
    );
    let bad = temp("bad.params");
    std::fs::write(&bad, "// a comment\nV_a 8 L\n").unwrap();
    let (code, _, err) = shhs(&["check", "models/shhs.shhs", "--params", &bad]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.params:2: write `NAME = VALUE`"), "{err}");
}

/// Every model of `tests/failures/` checks but fails numerically: exit 3, a message that
/// says when and where (snapshotted), and a CSV that keeps the rows before the failure,
/// its JSON beside it saying the run is incomplete.
#[test]
fn numerical_failures_say_when_and_where_and_keep_the_results() {
    let files = crate::shhs_files("tests/failures");
    assert!(files.len() >= 4, "{files:?}");
    for path in files {
        let csv = temp(&format!("{}.csv", crate::stem(&path)));
        let (code, _, err) = shhs(&["simulate", &path, "-o", &csv]);
        assert_eq!(code, 3, "{path}: {err}");
        assert!(err.contains(" at t = "), "{path}: {err}");
        let text = std::fs::read_to_string(&csv).unwrap();
        assert_plain_table(&text);
        assert!(incomplete(&csv).contains(" at t = "), "{path}");
        assert!(
            text.lines().count() >= 2,
            "{path}: the rows before the failure are kept (the first at least)"
        );
        let message = err.replace(&csv, "OUT.csv");
        insta::with_settings!({ snapshot_path => "snapshots/failures", prepend_module_to_snapshot => false, omit_expression => true, description => path.clone() }, {
            insta::assert_snapshot!(crate::stem(&path), message);
        });
    }
}

/// Results never overwrite what the run reads: the model, its imports, its tables.
#[test]
fn outputs_never_overwrite_the_model_or_its_inputs() {
    let model = temp("own.shhs");
    let text = std::fs::read_to_string("models/examples/rc.shhs").unwrap();
    std::fs::write(&model, &text).unwrap();
    for args in [
        vec!["simulate", model.as_str(), "-o", model.as_str()],
        vec!["simulate", model.as_str(), "--plot", model.as_str()],
    ] {
        let (code, _, err) = shhs(&args);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("a file this run reads"), "{err}");
        assert_eq!(std::fs::read_to_string(&model).unwrap(), text);
    }
    let (code, _, err) = shhs(&[
        "simulate",
        "models/shhs.shhs",
        "--t-end",
        "1s",
        "-o",
        "models/cycles/udds.csv",
    ]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = shhs(&[
        "merge",
        "-o",
        "models/cycles/udds.csv",
        "models/cycles/udds.csv",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("write the merged file elsewhere"), "{err}");
}

/// The other powertrains (issue 8) over a full UDDS: each one's energy balance closes, its
/// engine delivers what it counts as E_in, and the fuel figures follow from its fuel and
/// distance integrals (gasoline: 0.745 kg/L, 3.17 kg CO2/kg).
#[test]
fn the_other_powertrains_balance_and_burn_fuel_consistently() {
    for (path, source) in [
        ("models/conventional.shhs", "engine"),
        ("models/phhs.shhs", "engine"),
        ("models/series-4q.shhs", "prime_mover"),
    ] {
        let (code, out, err) = shhs(&["simulate", path, "--audit", "--format", "json"]);
        assert_eq!(code, 0, "{path}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).expect("json");
        let a = &v["audit"];
        assert!(
            a["residual_relative"].as_f64().unwrap() <= 0.005,
            "{path}: {a}"
        );
        let e = &v["final_integrals_SI"];
        let e_in = e["E_in"].as_f64().unwrap();
        let engine = a["groups_J"][source].as_f64().unwrap();
        assert!(
            (engine + e_in).abs() <= 1e-6 * e_in,
            "{path}: {engine} J vs E_in {e_in} J"
        );
        let (kg, m) = (e["fuel"].as_f64().unwrap(), e["distance"].as_f64().unwrap());
        // About 12 km; a small car burns 3–10 L/100 km in town.
        assert!((11.5e3..12.5e3).contains(&m), "{path}: {m} m");
        let f = &v["fuel"];
        let l100 = f["l_per_100km"].as_f64().unwrap();
        assert!(
            (l100 - kg / 0.745 / (m / 1e5)).abs() <= 1e-9 * l100,
            "{path}: {f}"
        );
        assert!((3.0..10.0).contains(&l100), "{path}: {l100} L/100 km");
        let co2 = f["co2_g_per_km"].as_f64().unwrap();
        assert!(
            (co2 - kg * 3.17e3 / (m / 1e3)).abs() <= 1e-9 * co2,
            "{path}: {f}"
        );
        // Mean BSFC no better than the map's best point (255 g/kWh).
        assert!(
            f["mean_bsfc_g_per_kwh"].as_f64().unwrap() >= 255.0,
            "{path}: {f}"
        );
        // The cycle is followed within EPA's ±2 mph most of the time.
        assert!(
            v["trace_miss_m_per_s"]["rms"].as_f64().unwrap() < 0.5,
            "{path}"
        );
    }
}

/// A `--format json` summary of `command` that lists runs: its `runs`.
fn runs(out: &str, command: &str) -> Vec<serde_json::Value> {
    let v: serde_json::Value = serde_json::from_str(out).expect("json");
    assert_eq!(v["command"], command, "{v}");
    v["runs"].as_array().expect("runs").clone()
}

/// `shhs compare`: the table holds, for every model and cycle, the numbers `simulate`
/// gives for that model on that cycle, and the SVG names every model and cycle.
#[test]
fn compare_tabulates_what_simulate_computes() {
    let svg = temp("compare.svg");
    let (code, out, err) = shhs(&[
        "compare",
        "models/conventional.shhs",
        "models/phhs.shhs",
        "--cycle",
        "udds",
        "--cycle",
        "hwfet",
        "--plot",
        &svg,
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("[4/4] Phhs over hwfet"), "progress: {err}");
    let rows = runs(&out, "compare");
    assert_eq!(rows.len(), 4);
    let (code, alone, _) = shhs(&[
        "simulate",
        "models/phhs.shhs",
        "--cycle",
        "hwfet",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0);
    let alone: serde_json::Value = serde_json::from_str(&alone).unwrap();
    let row = rows
        .iter()
        .find(|r| r["model"] == "Phhs" && r["cycle"] == "models/cycles/hwfet.csv")
        .expect("a row for Phhs on hwfet");
    // The same record as `simulate` prints, but for the wall times and the command.
    let untimed = |v: &serde_json::Value| {
        let mut v = v.clone();
        let m = v.as_object_mut().unwrap();
        for k in ["wall_seconds", "compile_seconds", "command"] {
            m.remove(k);
        }
        v
    };
    assert_eq!(untimed(row), untimed(&alone));
    assert_eq!(alone["command"], "simulate");
    // The conventional car regenerates nothing: it has no η_RE.
    assert!(rows
        .iter()
        .any(|r| r["model"] == "Conventional" && r["ratios"].get("eta_RE").is_none()));
    let text = std::fs::read_to_string(&svg).unwrap();
    for name in [
        "Conventional",
        "Phhs",
        "udds",
        "hwfet",
        "output power over hwfet",
        "P_out, Phhs",
    ] {
        assert!(text.contains(name), "the SVG lacks {name}");
    }
    // Bad input: a model that does not check (exit 1), an unknown cycle (exit 2).
    let (code, _, err) = shhs(&[
        "compare",
        "models/phhs.shhs",
        "tests/errors/map-misused.shhs",
    ]);
    assert_eq!(code, 1, "{err}");
    let (code, _, err) = shhs(&["compare", "models/phhs.shhs", "--cycle", "nedc"]);
    assert_eq!(code, 2, "{err}");
}

/// `compare` puts a baseline beside an optimum of the same model: a parameter file per
/// model (`-` for none), a label per model, the integrator chosen; each row is what
/// `simulate` gives with the same file and integrator.
#[test]
fn compare_tells_two_parameter_sets_of_one_model_apart() {
    let (code, out, err) = shhs(&[
        "compare",
        "models/shhs.shhs",
        "models/shhs.shhs",
        "--params",
        "-",
        "--params",
        "models/shhs-table5.params",
        "--label",
        "sound",
        "--label",
        "Table 5",
        "--method",
        "rodas4",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let rows = runs(&out, "compare");
    let models: Vec<&str> = rows.iter().map(|r| r["model"].as_str().unwrap()).collect();
    assert_eq!(models, ["sound", "Table 5"]);
    let (code, alone, err) = shhs(&[
        "simulate",
        "models/shhs.shhs",
        "--params",
        "models/shhs-table5.params",
        "--method",
        "rodas4",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let alone: serde_json::Value = serde_json::from_str(&alone).unwrap();
    let e_in = |r: &serde_json::Value| r["final_integrals_SI"]["E_in"].clone();
    assert_eq!(e_in(&rows[1]), e_in(&alone));
    assert_ne!(e_in(&rows[0]), e_in(&rows[1]));
    // A label or parameter file short of one per model is a usage error, before any run.
    let (code, _, err) = shhs(&[
        "compare",
        "models/shhs.shhs",
        "models/phhs.shhs",
        "--label",
        "a",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("1 --label given for 2 models"), "{err}");
    let (code, _, err) = shhs(&[
        "compare",
        "models/shhs.shhs",
        "models/phhs.shhs",
        "models/conventional.shhs",
        "--params",
        "-",
        "--params",
        "-",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(!err.contains("[1/"), "ran before refusing: {err}");
}

/// A `--params` file, a map's table and a second output of the same run are not written
/// over either (issue 16, item 12): exit 2, every file as it was.
#[test]
fn outputs_never_overwrite_the_parameter_file_a_map_or_each_other() {
    let params = temp("own.params");
    std::fs::write(&params, "V_a = 12 L\n").unwrap();
    let map = "models/maps/si65-fuel.csv";
    let before = std::fs::read_to_string(map).unwrap();
    for args in [
        vec![
            "simulate",
            "models/shhs.shhs",
            "--params",
            &params,
            "--t-end",
            "1s",
            "-o",
            &params,
        ],
        vec!["simulate", "models/shhs.shhs", "--t-end", "1s", "-o", map],
    ] {
        let (code, _, err) = shhs(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("a file this run reads"), "{err}");
    }
    assert_eq!(std::fs::read_to_string(&params).unwrap(), "V_a = 12 L\n");
    assert_eq!(std::fs::read_to_string(map).unwrap(), before);
    let both = temp("both.out");
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/rc.shhs",
        "-o",
        &both,
        "--plot",
        &both,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("are one file"), "{err}");
    assert!(std::fs::metadata(&both).is_err(), "nothing written");
}

/// The description written beside a result (`OUT.json`) is not asked for by name: where
/// a file that shhs did not write is there, simulate, sweep and merge refuse before
/// writing anything (exit 2; merge's file errors are 1), and leave it as it was.
#[test]
fn a_results_description_never_replaces_a_file_shhs_did_not_write() {
    let csv = temp("described.csv");
    let side = format!("{csv}.json");
    let theirs = "{\"format\": \"someone else's\"}\n";
    let _ = std::fs::remove_file(&csv);
    std::fs::write(&side, theirs).unwrap();
    let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "-o", &csv]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a file shhs wrote"), "{err}");
    assert!(std::fs::metadata(&csv).is_err(), "nothing written");
    let sweep = [
        "sweep",
        "models/shhs.shhs",
        "--t-end",
        "5s",
        "--var",
        "V_a=8L..12L:4L",
        "-o",
        &csv,
    ];
    let (code, _, err) = shhs(&sweep);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a file shhs wrote"), "{err}");
    assert!(std::fs::metadata(&csv).is_err(), "nothing written");
    assert_eq!(std::fs::read_to_string(&side).unwrap(), theirs);
    // Its own description is replaced as before: a second run over the first.
    let own = temp("described-own.csv");
    let _ = std::fs::remove_file(format!("{own}.json"));
    for _ in 0..2 {
        let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "-o", &own]);
        assert_eq!(code, 0, "{err}");
    }
    let shard = temp("described-shard.csv");
    let _ = std::fs::remove_file(format!("{shard}.json"));
    let (code, _, err) = shhs(&[&sweep[..6], &["-o", &shard]].concat());
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = shhs(&["merge", "-o", &csv, &shard]);
    // Merge's refusals are of the files it was given: usage, exit 2 (issue 31, item 17).
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a file shhs wrote"), "{err}");
    assert!(std::fs::metadata(&csv).is_err(), "nothing written");
    assert_eq!(std::fs::read_to_string(&side).unwrap(), theirs);
}

/// A cycle file with a header and no rows is refused (it read as zeros, and `compare`
/// printed 146 billion L/100 km). A cycle of one sample spans no time: the run asks for
/// `--t-end` (it ran 0 s and said complete), and with it runs on every method, the
/// sample held.
#[test]
fn a_cycle_without_rows_is_refused_and_one_of_one_row_needs_an_end() {
    let empty = temp("header-only.csv");
    std::fs::write(&empty, "cycSecs,cycMps\n").unwrap();
    let (code, _, err) = shhs(&["simulate", "models/shhs.shhs", "--cycle", &empty]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no rows"), "{err}");
    let one = temp("one-row.csv");
    std::fs::write(&one, "cycSecs,cycMps\n0,0\n").unwrap();
    let (code, _, err) = shhs(&["simulate", "models/shhs.shhs", "--cycle", &one]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("give --t-end"), "{err}");
    for method in ["bdf", "rodas4", "dopri5"] {
        let csv = temp(&format!("one-row-{method}.csv"));
        let (code, out, err) = shhs(&[
            "simulate",
            "models/shhs.shhs",
            "--cycle",
            &one,
            "--method",
            method,
            "--t-end",
            "1s",
            "-o",
            &csv,
        ]);
        assert_eq!(code, 0, "{method}: {err}");
        assert!(out.contains("simulated to t = 1 s"), "{method}: {out}");
        let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
        assert_eq!(rows, 3, "{method}: the header, the sample and the end");
    }
}

/// `simulate ARGS -o CSV` of the flagship, which must succeed: the summary, the CSV's
/// header and its rows of numbers.
fn flagship_csv(name: &str, args: &[&str]) -> (String, Vec<String>, Vec<Vec<f64>>) {
    let csv = temp(name);
    let mut all = vec!["simulate", "models/shhs.shhs", "-o", &csv];
    all.extend(args);
    let (code, out, err) = shhs(&all);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (out, header, rows)
}

/// A shaft's power and energy are W and J and a ratio of energies is a number: the
/// angle of the bookkeeping cancels in display as in SI (issue 16, item 6).
#[test]
fn units_in_the_csv_header_are_the_ones_an_engineer_writes() {
    let (_, header, _) = flagship_csv("units.csv", &["--t-end", "1s", "--audit"]);
    let header = header.join(",");
    for column in [
        "eta_RE [1]",
        "eta_EE [1]",
        "E_in [J]",
        "B_E [J]",
        "audit.tm.friction [J]",
        "car.E_kinetic [J]",
        "acc.E_gas [J]",
        "tm.torque [N*m]",
        "P_in [W]",
        "omega_pm [rad/s]",
    ] {
        assert!(
            header.split(',').any(|c| c == column),
            "{column} in {header}"
        );
    }
    assert!(
        !header.contains("rad]") && !header.contains("rad^"),
        "{header}"
    );
}

/// Times and values as a person reads them: `--t-end NaN` names what is wrong, and a
/// time of 1e300 s prints as such, not as three hundred digits (issue 16, item 16).
#[test]
fn times_and_bad_numbers_read_as_a_person_writes_them() {
    let (code, _, err) = shhs(&["simulate", "models/examples/rc.shhs", "--t-end", "NaN"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("`NaN` is not a number"), "{err}");
    let (code, out, err) = shhs(&["simulate", "models/examples/rc.shhs", "--t-end", "1e300s"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("simulated to t = 1e300 s"), "{out}");
}

/// A parameter set that breaks what a component requires of it is refused wherever the
/// value comes from (issue 16, item 4: `--set V_a=-1L` ran, η_RE −355,883 %).
#[test]
fn requirements_hold_for_values_given_on_the_command_line() {
    let (code, _, err) = shhs(&["simulate", "models/shhs.shhs", "--set", "V_a=-1L"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("`acc` requires `V_a > 0 m^3`"), "{err}");
    assert!(err.contains("`acc.V_a` = -1e-3 m^3"), "{err}");
    let (code, _, err) = shhs(&["equations", "models/shhs.shhs", "--set", "D_tm=0cc/rev"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("`tm` requires `D > 0 m^3/rad`"), "{err}");
}

/// Over the whole UDDS no line of the flagship falls below the oil's cavitation floor
/// (0.3 bar absolute): its check valves pass nothing below cracking, and its make-up
/// valve feeds the motor's suction (the pump side fell to −2.08 bar gauge, the motor
/// inlet to −1.25 bar, below vacuum for 224 s; issue 16, item 3).
#[test]
fn the_flagship_never_pulls_its_oil_below_the_cavitation_floor() {
    let (out, header, rows) =
        flagship_csv("cavitation.csv", &["--method", "rodas4", "--every", "step"]);
    let col = |name: &str| {
        (header.iter())
            .position(|h| h.starts_with(&format!("{name} [")))
            .unwrap()
    };
    let (p_low, p_pump) = (col("p_low"), col("p_pump"));
    let mut lowest = f64::INFINITY;
    for r in &rows {
        assert!(r[p_pump] >= r[p_low], "{r:?}");
        lowest = lowest.min(r[p_low]);
    }
    assert!(
        (-0.7e5..0.0).contains(&lowest),
        "lowest gauge pressure {lowest} Pa"
    );
    assert!(out.contains("t_cavitation = "), "{out}");
}

/// A model file that is not UTF-8 is a usage error naming the place, as a missing one
/// is (it was exit 1, `import-missing`); lone carriage returns end lines, so a `//`
/// comment does not swallow the model (a CR-only file "defined no model").
#[test]
fn model_files_not_utf8_or_with_cr_line_ends() {
    let bad = temp("latin1.shhs");
    std::fs::write(&bad, b"model M {\n    param R = 5 ohm \xff\n}\n").unwrap();
    let (code, _, err) = shhs(&["check", &bad]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not UTF-8") && err.contains("line 2"), "{err}");
    let cr = temp("classic-mac.shhs");
    std::fs::write(&cr, "// an RC circuit\rmodel M {\r    param R = 2 ohm\r    element c: C(electrical, c = 1 F)\r    element r: R(r = R)\r    junction j: 1\r    bond c -> j -> r\r}\r").unwrap();
    let (code, out, err) = shhs(&["check", &cr]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("model M"), "{out}");
}

/// Where a cycle drives the model, the CSV holds its samples, not every step (the main
/// command wrote 110,722 rows, 181 MB); the run and its summary are the same, and
/// `--every step` writes every step (issue 18, item 1).
#[test]
fn a_cycle_driven_csv_holds_the_cycles_samples() {
    let (out, _, rows) = flagship_csv("samples.csv", &["--t-end", "20s"]);
    let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    assert_eq!(times, (0..=20).map(f64::from).collect::<Vec<_>>());
    assert!(
        out.contains("21 rows at the input tables' samples"),
        "{out}"
    );
    let (all, _, every) = flagship_csv("steps.csv", &["--t-end", "20s", "--every", "step"]);
    assert!(every.len() > 100, "{} rows", every.len());
    let summary = |s: &str| -> String {
        s.lines()
            .filter(|l| l.contains(" = ") || l.contains("trace miss"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(summary(&out), summary(&all));
    // Each sample's row is the step's: the same states at the same times.
    for r in &rows {
        let same = every
            .iter()
            .find(|e| e[0] == r[0])
            .expect("the sample is a step");
        assert_eq!(same, r);
    }
}

/// An exponent that is a parameter, on a quantity with a unit (`c * f ^ n`): its value is
/// known when the model is compiled, so the law's dimension is checked with it and the
/// run follows the closed form v0 / (1 + c·v0·t / m). The parameter is then a constant of
/// the compiled model: given at load (`--set n=…`) it is checked again, and no run may
/// set it.
#[test]
fn a_parameter_exponent_on_a_quantity_with_a_unit_is_a_compile_time_number() {
    let csv = temp("drag.csv");
    let (code, out, err) = shhs(&[
        "simulate",
        "tests/models/quadratic-drag.shhs",
        "--t-end",
        "10",
        "--method",
        "rodas4",
        "--rtol",
        "1e-10",
        "--atol",
        "1e-12",
        "-o",
        &csv,
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == "speed [m/s]")
        .expect("speed");
    let last: Vec<f64> = (text.lines().last().unwrap().split(','))
        .map(|f| f.parse().unwrap())
        .collect();
    let exact = 20.0 / (1.0 + 0.4 * 20.0 * last[0] / 1000.0);
    assert!((last[0] - 10.0).abs() < 1e-12);
    assert!(
        (last[k] / exact - 1.0).abs() < 1e-8,
        "{} vs {exact}",
        last[k]
    );
    // n = 3 makes the drag law N·m/s, not a force: a model error at the law.
    let (code, _, err) = shhs(&["check", "tests/models/quadratic-drag.shhs", "--set", "n=3"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("drag"), "{err}");
    // n is no parameter of the compiled model, and a run that sets it is told why.
    let ss = crate::models::state_space("tests/models/quadratic-drag.shhs");
    assert!(ss.params.iter().all(|p| p.name != "n"));
    assert!(ss.params.iter().any(|p| p.name == "c"));
    let why = shhs::simulate::not_settable(&ss, "n");
    assert!(
        why.contains("fixed when model `QuadraticDrag` is compiled"),
        "{why}"
    );
    // A power that leaves a fractional dimension says how to write it.
    let (code, _, err) = shhs(&[
        "check",
        "tests/models/quadratic-drag.shhs",
        "--set",
        "n=1.5",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("fractional dimension"), "{err}");
}

/// A two-port's sides are named on it: `gear.e1`, `gear.f1` (the bond into it) and
/// `gear.e2`, `gear.f2` (the bond out of it). With ratio 1/n the TF's laws hold between
/// them, the power is the same on both sides, and the motor's shaft turns as the one
/// equivalent inertia J1 + J2/n² does; `gear.e` alone says which names there are.
#[test]
fn a_two_ports_sides_are_its_bonds_variables() {
    let csv = temp("gear-sides.csv");
    let (code, out, err) = shhs(&[
        "simulate",
        "tests/models/gear-sides.shhs",
        "--t-end",
        "1",
        "--method",
        "rodas4",
        "--rtol",
        "1e-10",
        "-o",
        &csv,
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let (header, rows) = crate::read_csv(&csv);
    let last = rows.last().unwrap();
    let col = |n: &str| last[header.iter().position(|h| h == n).expect(n)];
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
    assert!(close(col("speed_out"), col("speed_in") / 4.0));
    assert!(close(col("torque_in"), col("torque_out") / 4.0));
    assert!(close(col("power_in"), col("power_out")));
    let omega = 5.0 * col("t") / (0.1 + 2.0 / 16.0);
    assert!(
        (col("speed_in") / omega - 1.0).abs() < 1e-9,
        "{} vs {omega}",
        col("speed_in")
    );
    // `gear.e` names no side: the help lists the four.
    let bad = temp("gear-e.shhs");
    let model = std::fs::read_to_string("tests/models/gear-sides.shhs")
        .unwrap()
        .replace("output torque_in = gear.e1", "output torque_in = gear.e");
    std::fs::write(&bad, model).unwrap();
    let (code, _, err) = shhs(&["check", &bad]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("`gear.e1`, `gear.f1` of the bond into it"),
        "{err}"
    );
}

/// A road that steps up by h under a wheel on a spring and a damper (a displacement
/// source, `Sq`): the spring is compressed at once, the damper gives the wheel the
/// impulse b·h, and the wheel then rings about h as the closed form says, with every
/// method. (Written as a speed, the step was a pulse no integrator could take.)
#[test]
fn a_road_step_is_a_displacement_source() {
    let (m, k, b, h, t0) = (40.0f64, 16000.0f64, 400.0f64, 0.05f64, 0.1f64);
    let (a, wd) = (b / (2.0 * m), (k / m - (b / (2.0 * m)).powi(2)).sqrt());
    let wheel = |t: f64| {
        let s = t - t0;
        match s < 0.0 {
            true => 0.0,
            false => h + (-a * s).exp() * (-h * (wd * s).cos() + a * h / wd * (wd * s).sin()),
        }
    };
    for method in ["rodas4", "bdf", "dopri5"] {
        let csv = temp(&format!("road-step-{method}.csv"));
        let (code, out, err) = shhs(&[
            "simulate",
            "tests/models/road-step.shhs",
            "--t-end",
            "1",
            "--every",
            "0.01",
            "--method",
            method,
            "--rtol",
            "1e-9",
            "--atol",
            "1e-12",
            "-o",
            &csv,
        ]);
        assert_eq!(code, 0, "{out}{err}");
        let (header, rows) = crate::read_csv(&csv);
        let col = |n: &str| header.iter().position(|h| h == n).expect(n);
        let (x, deflection, road) = (col("x"), col("deflection"), col("road_height"));
        for v in &rows {
            let t = v[0];
            assert!(
                (v[x] - wheel(t)).abs() < 1e-6 * h,
                "{method}: wheel at {} m at t = {t} s, closed form {}",
                v[x],
                wheel(t)
            );
            // The spring takes the road's height less the wheel's.
            assert!(
                (v[deflection] - (v[road] - v[x])).abs() < 1e-9 * h,
                "{method}: {v:?}"
            );
        }
    }
}

/// The same wheel over a road read from a table (`tests/models/road-ramp.shhs`: at 2 cm,
/// then up 5 cm over 50 ms) and over that road written as an expression of time: the
/// table's states follow its displacement (their initial values less the table's value at
/// t = 0), the expression's rate is taken symbolically, and the two runs agree.
#[test]
fn a_road_from_a_table_is_followed_as_its_expression_is() {
    let model = std::fs::read_to_string("tests/models/road-ramp.shhs").unwrap();
    let smooth = temp("road-ramp-expression.shhs");
    let written = (model.lines())
        .filter(|l| !l.contains("input road_profile"))
        .collect::<Vec<_>>()
        .join("\n")
        .replace(
            "road_profile.height",
            "2 cm + 5 cm * min(max((t - 0.1 s) / 0.05 s, 0), 1)",
        );
    std::fs::write(&smooth, written).unwrap();
    let run = |file: &str| {
        let csv = temp(&format!("{}.csv", file.replace('/', "_")));
        let (code, out, err) = shhs(&[
            "simulate", file, "--t-end", "1", "--every", "0.01", "--rtol", "1e-10", "--atol",
            "1e-13", "-o", &csv,
        ]);
        assert_eq!(code, 0, "{out}{err}");
        let (header, rows) = crate::read_csv(&csv);
        let col = |n: &str| header.iter().position(|h| h == n).unwrap();
        let (x, d) = (col("x"), col("deflection"));
        (rows.iter().map(|v| (v[0], v[x], v[d]))).collect::<Vec<_>>()
    };
    let (table, expression) = (run("tests/models/road-ramp.shhs"), run(&smooth));
    assert_eq!(table.len(), expression.len());
    for (a, b) in table.iter().zip(&expression) {
        assert_eq!(a.0, b.0);
        assert!(
            (a.1 - b.1).abs() < 1e-8 && (a.2 - b.2).abs() < 1e-8,
            "t = {} s: wheel {} and {}, deflection {} and {}",
            a.0,
            a.1,
            b.1,
            a.2,
            b.2
        );
    }
    // Settled on the upper road: the wheel 5 cm up, the spring free.
    let last = table.last().unwrap();
    assert!(
        (last.1 - 0.05).abs() < 1e-3 && last.2.abs() < 1e-3,
        "{last:?}"
    );
}

/// A map read beyond its grid holds its edge value, and the run says so: the 2-D map of
/// `models/examples/maps.shhs` (x over 0–10 s) read at x = t to 13 s is beyond it for the
/// last 3 s, up to 13 s, and its energy is the held edge's (7·10 + 5·10² + 107·3 J = 891 J,
/// not 936 J). A study counts a design that takes a map beyond its data infeasible: the
/// flagship's pump at 30 cc/rev asks its engine for more torque than its map has.
#[test]
fn a_map_read_beyond_its_grid_is_reported() {
    let args = ["simulate", "models/examples/maps.shhs", "--t-end", "13s"];
    let (code, out, err) = shhs(&[&args[..], &["--format", "json"]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let off = v["maps_off_grid"].as_array().unwrap();
    assert_eq!(off.len(), 1, "{off:?}");
    let g = &off[0];
    assert_eq!(
        (g["map"].as_str(), g["axis"].as_str()),
        (Some("f"), Some("x"))
    );
    assert_eq!(g["grid_SI"], serde_json::json!([0.0, 10.0]));
    assert_eq!(
        (g["furthest_SI"].as_f64(), g["at_s"].as_f64()),
        (Some(13.0), Some(13.0))
    );
    // The steps that end beyond it: the last 3 s, and the one across x = 10 s.
    let seconds = g["seconds"].as_f64().unwrap();
    assert!((3.0..3.01).contains(&seconds), "{seconds}");
    let e = v["final_integrals_SI"]["E"].as_f64().unwrap();
    assert!((e - 891.0).abs() < 1e-2, "{e}");
    let (_, text, _) = shhs(&args);
    assert!(
        text.contains("warning: map `f` is read beyond its grid in `x`"),
        "{text}"
    );
    // Inside its grid to 10 s, and the shipped models over the UDDS: nothing said.
    for args in [
        vec!["simulate", "models/examples/maps.shhs"],
        vec!["simulate", "models/shhs.shhs"],
        vec!["simulate", "models/conventional.shhs"],
    ] {
        let (code, text, err) = shhs(&args);
        assert_eq!(code, 0, "{err}");
        assert!(!text.contains("beyond its grid"), "{args:?}: {text}");
    }
    let (code, _, err) = shhs(&["compare", "models/shhs.shhs", "--set", "D_mp=30cc/rev"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains(
            "warning: Shhs over udds: map `fuel_rate` is read beyond its grid in `torque`"
        ),
        "{err}"
    );
    let sweep = temp("beyond-the-map.csv");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "--t-end",
        "200s",
        "--var",
        "D_mp=29cc/rev..30cc/rev:1cc/rev",
        "-o",
        &sweep,
    ]);
    assert_eq!(code, 0, "{err}");
    let table = std::fs::read_to_string(&sweep).unwrap();
    let rows: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(rows.len(), 2, "{table}");
    for r in rows {
        assert!(
            r.contains("map `fuel_rate` is read beyond its grid in `torque`")
                && r.contains("the design takes it beyond its data"),
            "{r}"
        );
    }
}

/// Options a run or a study cannot carry out are usage errors before anything runs: a
/// relative tolerance of 100 % (a study's check as written gave a merit of 9.9e11), no
/// starts or evaluations, and 1e8 starts (drawn into memory, which ran out: an abort).
#[test]
fn tolerances_and_study_budgets_out_of_range_are_refused() {
    let rc = "models/examples/rc.shhs";
    let flagship = "models/shhs.shhs";
    for (args, says) in [
        (vec!["simulate", rc, "--rtol", "1"], "must be below 1"),
        (vec!["simulate", rc, "--rtol", "nan"], "must be positive"),
        (
            vec!["optimize", flagship, "--starts", "0"],
            "give 1 to 10000 starts",
        ),
        (
            vec!["optimize", flagship, "--starts", "100000000"],
            "give 1 to 10000 starts",
        ),
        (
            vec!["optimize", flagship, "--max-evals", "0"],
            "at least one simulation",
        ),
        (vec!["optimize", flagship, "--rtol", "2"], "must be below 1"),
        (
            vec!["sweep", flagship, "--threads", "0", "-o", "/dev/null"],
            "give 1 to 1024 threads",
        ),
        (
            vec!["sweep", flagship, "--threads", "100000", "-o", "/dev/null"],
            "give 1 to 1024 threads",
        ),
    ] {
        let (code, out, err) = shhs(&args);
        assert_eq!(code, 2, "{args:?}: {out}{err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    // More threads than designs: a worker per design (100,000 idle workers had spun for
    // minutes on two cores).
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "--t-end",
        "5s",
        "--var",
        "V_a=8L..12L:4L",
        "--threads",
        "1000",
        "-o",
        &temp("many-threads.csv"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("on 2 threads"), "{err}");
}

/// An expression that shares a sub-expression at every level (`s ← s·s + s`, forty deep:
/// 2⁴⁰ nodes printed in full) is listed with what it shares named, in a few kB; it ran
/// for ever.
#[test]
fn equations_of_a_deeply_shared_expression_are_listed_in_bounded_size() {
    let model = "tests/regressions/shared-chain.shhs";
    let (code, out, err) = shhs(&["equations", model]);
    assert_eq!(code, 0, "{err}");
    assert!(out.len() < 20_000, "{} bytes", out.len());
    assert!(out.contains("y = $39 + $39 * $39 where $1 = "), "{out}");
    let (code, _, err) = shhs(&["simulate", model, "--t-end", "1s"]);
    assert_eq!(code, 0, "{err}");
}

/// A model that nests as deep as it is long: 20,000 signals, each the one before it
/// halved plus one (one expression 60,000 deep once they are inlined), and a junction of
/// 20,000 bonds (a sum of 20,000 terms). Every command ran out of the main thread's stack
/// on one of them and aborted; they now run on a thread with a stack for it (`stack`).
/// The chain from s0 = 0 is 2·(1 − 2⁻²⁰⁰⁰⁰) = 2.
#[test]
fn a_model_that_nests_20000_deep_checks_lists_and_simulates() {
    let n = 20_000;
    let mut chain = String::from(
        "model Long {\n    param R = 1 ohm\n    param Cc = 1 F\n    element c: C(electrical, c = Cc)\n    element r: R(electrical, r = R)\n    junction j: 0\n    bond c -> j -> r\n    controller k {\n        signal s0 = c.e / 1 V\n",
    );
    for i in 1..=n {
        chain += &format!("        signal s{i} = s{} * 0.5 + 1\n", i - 1);
    }
    chain += &format!("    }}\n    output y = k.s{n}\n}}\n");
    let long = temp("nests-deep.shhs");
    std::fs::write(&long, chain).unwrap();
    let mut wide = String::from(
        "model Wide {\n    param R = 1 ohm\n    element c: C(electrical, c = 1 F)\n    junction j: 1\n    bond c -> j\n    initial c.q = 1 C\n    output v = c.e\n",
    );
    for i in 0..n {
        wide += &format!("    element r{i}: R(electrical, r = R)\n    bond j -> r{i}\n");
    }
    wide += "}\n";
    let wide_path = temp("wide-junction.shhs");
    std::fs::write(&wide_path, wide).unwrap();
    for model in [&long, &wide_path] {
        for args in [vec!["check", model], vec!["equations", model]] {
            let (code, _, err) = shhs(&args);
            assert_eq!(code, 0, "{args:?}: {err}");
        }
    }
    let csv = temp("nests-deep.csv");
    let (code, _, err) = shhs(&["simulate", &long, "--t-end", "1s", "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    let (names, rows) = read_csv(&csv);
    let y = names.iter().position(|h| h == "y").unwrap();
    assert!(rows.iter().all(|r| r[y] == 2.0), "{:?}", rows.last());
    // Its FMU, which needs the runtime library built, is exported and run by FMPy in
    // `python/tests/test_fmu.py`.
}
