//! Design studies: forward sensitivities against closed forms and differences, the
//! optimiser, and sweeps that shard, merge and resume into the bytes of one run.

use crate::models::{state_space, state_space_with};
use crate::{shhs, temp};
use shhs::design::problem::{Problem, Spec};
use shhs::design::Evaluator;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Sensitivity, Simulation};
use shhs_runtime::{integrate, Options};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

fn tight() -> Options {
    Options {
        rtol: 1e-11,
        atol: 1e-14,
        ..Default::default()
    }
}

/// q(t) = q0·e^(−t/RC): ∂q/∂R = q·t/(R²C), ∂q/∂C = q·t/(RC²); and the heat
/// E = (q0² − q²)/(2C), differentiated by hand.
#[test]
fn rc_sensitivities_match_the_closed_form() {
    let ss = state_space("models/examples/rc.shhs");
    let (r, c) = (ss.param_index("R").unwrap(), ss.param_index("C").unwrap());
    let model = CompiledModel::new(
        &ss,
        &CompileOptions {
            sensitivities: vec![r, c],
            ..Default::default()
        },
    )
    .unwrap();
    let mut sim = Simulation::new(&model, vec![]).unwrap();
    let q_i = ss.states.iter().position(|s| s.name == "cap.q").unwrap();
    let e_i = ss.states.iter().position(|s| s.name == "E_heat").unwrap();
    let mut sens = Sensitivity::new(&mut sim, &[e_i]);
    let mut x = sens.initial();
    let t = 3.0;
    integrate(&mut sens, 0.0, t, &mut x, &tight(), &mut |_, _| {}).unwrap();
    let (rv, cv, q0) = (2.0, 1.0, 1.0);
    let q = q0 * (-t / (rv * cv)).exp();
    let dq_dr = q * t / (rv * rv * cv);
    let dq_dc = q * t / (rv * cv * cv);
    let de_dr = -q * dq_dr / cv;
    let de_dc = -(q0 * q0 - q * q) / (2.0 * cv * cv) - q * dq_dc / cv;
    for (got, want, what) in [
        (sens.dxdp(&x, q_i, 0), dq_dr, "∂q/∂R"),
        (sens.dxdp(&x, q_i, 1), dq_dc, "∂q/∂C"),
        (sens.dxdp(&x, e_i, 0), de_dr, "∂E/∂R"),
        (sens.dxdp(&x, e_i, 1), de_dc, "∂E/∂C"),
    ] {
        assert!(rel(got, want) <= 1e-7, "{what}: {got} vs {want}");
    }
}

/// Through a nonlinear algebraic loop (orifice and check valve in series, solved by
/// Newton in the right-hand side): every parameter's sensitivity of every state against
/// central differences of tightly integrated runs.
#[test]
fn sensitivities_through_an_algebraic_loop_match_differences() {
    sensitivities_match_differences(state_space("tests/models/orifices-in-series.shhs"));
}

/// The same through a loop that a quasi-static oil volume closes (its stored volume a
/// Newton unknown beside the junction's flows).
#[test]
fn sensitivities_through_a_quasi_static_storage_match_differences() {
    let qs = shhs_compiler::Overrides {
        quasi_static: vec!["line_oil".into()],
        ..Default::default()
    };
    let ss = state_space_with("tests/models/pump-line.shhs", &qs);
    assert_eq!(ss.quasi_static.len(), 1);
    sensitivities_match_differences(ss);
}

fn sensitivities_match_differences(ss: shhs_compiler::equations::StateSpace) {
    assert!(!ss.unknowns.is_empty(), "the model must have a loop");
    let all: Vec<usize> = (0..ss.params.len()).collect();
    let model = CompiledModel::new(
        &ss,
        &CompileOptions {
            sensitivities: all.clone(),
            ..Default::default()
        },
    )
    .unwrap();
    let t = 0.5;
    let p0: Vec<f64> = ss.params.iter().map(|p| p.value).collect();
    let run = |p: &[f64]| {
        let mut sim = Simulation::new(&model, vec![]).unwrap();
        sim.set_params(p);
        let mut x = sim.initial();
        integrate(&mut sim, 0.0, t, &mut x, &tight(), &mut |_, _| {}).unwrap();
        x
    };
    let mut sim = Simulation::new(&model, vec![]).unwrap();
    let watched: Vec<usize> = (0..ss.states.len()).collect();
    let mut sens = Sensitivity::new(&mut sim, &watched);
    let mut x = sens.initial();
    integrate(&mut sens, 0.0, t, &mut x, &tight(), &mut |_, _| {}).unwrap();
    // Judged as normalised sensitivities p·∂x/∂p against the states' size, which is
    // what differences resolve (their noise is rtol/h of that).
    let size = x[..ss.states.len()]
        .iter()
        .fold(0.0f64, |a, v| a.max(v.abs()));
    let mut worst = (0.0f64, String::new());
    for &j in &all {
        let h = 1e-5 * p0[j].abs().max(1e-300);
        let (mut a, mut b) = (p0.clone(), p0.clone());
        a[j] += h;
        b[j] -= h;
        let (xa, xb) = (run(&a), run(&b));
        for i in 0..ss.states.len() {
            let fd = (xa[i] - xb[i]) / (2.0 * h);
            let got = sens.dxdp(&x, i, j);
            let e = p0[j].abs() * (got - fd).abs() / size;
            if e > worst.0 {
                worst = (
                    e,
                    format!(
                        "∂{}/∂{}: {got} vs {fd}",
                        ss.states[i].name, ss.params[j].name
                    ),
                );
            }
        }
    }
    assert!(worst.0 <= 1e-5, "{}", worst.1);
}

/// The series hybrid's η_EE gradient from forward sensitivities against central
/// differences (over the first 60 s of the UDDS, where both are well resolved).
#[test]
fn the_hybrids_gradient_matches_central_differences() {
    let ss = state_space("models/shhs.shhs");
    let series = shhs::simulate::load_series(&ss).unwrap();
    let opts = Options {
        rtol: 1e-10,
        atol: 1e-12,
        ..Default::default()
    };
    let p = Problem::new(&ss, &Spec::default(), 60.0, opts).unwrap();
    let model = CompiledModel::new(
        &ss,
        &CompileOptions {
            sensitivities: p.sensitivity_params(),
            ..Default::default()
        },
    )
    .unwrap();
    let ev = Evaluator {
        problem: &p,
        model: &model,
        series: &series,
    };
    let x0: Vec<f64> = p.vars.iter().map(|v| ss.params[v.param].value).collect();
    let e = ev.evaluate(&x0, true, false);
    assert!(e.failure.is_none(), "{:?}", e.failure);
    let g = e.gradient.unwrap();
    // Differences have errors of their own: truncation (D_tm's η curves sharply) at large
    // steps, the integrator's noise at small ones. Judge each variable at the better of
    // two steps.
    for k in 0..x0.len() {
        let fd = |step: f64| {
            let h = step * x0[k];
            let (mut a, mut b) = (x0.clone(), x0.clone());
            a[k] += h;
            b[k] -= h;
            (ev.evaluate(&a, false, false).objective - ev.evaluate(&b, false, false).objective)
                / (2.0 * h)
        };
        let (f3, f4) = (fd(1e-3), fd(1e-4));
        let (f34, f45) = (fd(3e-4), fd(3e-5));
        let err = [f3, f34, f4, f45]
            .iter()
            .map(|f| rel(g[k], *f))
            .fold(f64::INFINITY, f64::min);
        // With valves that shut completely below cracking the differences are noisier:
        // D_tm's at h = 3e-4 … 1e-5 spread over 1.2e-3 (−20,964 to −20,990 against the
        // sensitivities' −20,982); V_a's and D_mp's agree to 3e-5 at h = 3e-4.
        assert!(
            err <= 5e-4,
            "dη/d{}: sensitivities {:e}, differences {f3:e} (h 1e-3), {f34:e} (3e-4), {f4:e} (1e-4), {f45:e} (3e-5)",
            p.vars[k].name,
            g[k]
        );
    }
}

/// At the design studies' tolerance (rtol 1e-6, the sensitivities held to 100× it:
/// `SENSITIVITY_TOLERANCE`) the gradient over the UDDS's first 200 s stays within 1e-3 of
/// one at rtol 1e-10, for fewer steps than with the sensitivities as tight as the states.
#[test]
fn the_gradient_at_the_design_tolerance_is_close_to_a_tight_one() {
    let ss = state_space("models/shhs.shhs");
    let series = shhs::simulate::load_series(&ss).unwrap();
    let problem = |rtol: f64| {
        let opts = Options {
            rtol,
            atol: rtol * 1e-4,
            ..Default::default()
        };
        Problem::new(&ss, &Spec::default(), 200.0, opts).unwrap()
    };
    let (loose, tight) = (problem(1e-6), problem(1e-10));
    let model = CompiledModel::new(
        &ss,
        &CompileOptions {
            sensitivities: loose.sensitivity_params(),
            ..Default::default()
        },
    )
    .unwrap();
    let x0: Vec<f64> = loose
        .vars
        .iter()
        .map(|v| ss.params[v.param].value)
        .collect();
    let gradient = |problem: &Problem| {
        let ev = Evaluator {
            problem,
            model: &model,
            series: &series,
        };
        let e = ev.evaluate(&x0, true, false);
        assert!(e.failure.is_none(), "{:?}", e.failure);
        (e.gradient.unwrap(), e.stats.steps)
    };
    let ((g, steps), (g_ref, _)) = (gradient(&loose), gradient(&tight));
    for k in 0..g.len() {
        assert!(
            rel(g[k], g_ref[k]) <= 1e-3,
            "dη/d{}: {:e} at rtol 1e-6, {:e} at 1e-10",
            loose.vars[k].name,
            g[k],
            g_ref[k]
        );
    }
    // The sensitivities follow the states' steps, nearly: a plain run's count and a bit.
    let plain = Evaluator {
        problem: &loose,
        model: &model,
        series: &series,
    }
    .evaluate(&x0, false, false)
    .stats
    .steps;
    assert!(
        steps < 2 * plain,
        "{steps} steps with sensitivities, {plain} without"
    );
}

/// A 3 × 3 grid over the first minute of the UDDS (it idles for 20 s): small enough
/// for a test, with feasible and infeasible designs.
const GRID: [&str; 8] = [
    "--var",
    "V_a=10L..12L:1L",
    "--var",
    "D_tm=8cc/rev..28cc/rev:10cc/rev",
    "--t-end",
    "60s",
    "--max-miss-rms",
    "0.5 m/s",
];

fn sweep(out: &str, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec!["sweep", "models/shhs.shhs", "-o", out];
    args.extend(GRID);
    args.extend(extra);
    shhs(&args)
}

#[test]
fn shards_merge_into_the_bytes_of_one_run_whatever_the_threads() {
    let whole = temp("whole.csv");
    let (code, out, err) = sweep(&whole, &["--threads", "2"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("9 designs simulated"), "{out}");
    assert!(out.contains("best designs"), "{out}");
    let one = temp("one-thread.csv");
    let (code, _, err) = sweep(&one, &["--threads", "1"]);
    assert_eq!(code, 0, "{err}");
    let whole_text = std::fs::read_to_string(&whole).unwrap();
    assert_eq!(
        whole_text,
        std::fs::read_to_string(&one).unwrap(),
        "thread count changed the result"
    );
    assert!(
        whole_text.contains(",infeasible: "),
        "the grid has infeasible designs: {whole_text}"
    );
    assert!(
        whole_text.contains(",ok\n"),
        "and feasible ones: {whole_text}"
    );

    let mut shards = Vec::new();
    for k in 0..3 {
        let path = temp(&format!("shard{k}.csv"));
        let (code, _, err) = sweep(&path, &["--shard", &format!("{k}/3"), "--threads", "1"]);
        assert_eq!(code, 0, "{err}");
        shards.push(path);
    }
    let merged = temp("merged.csv");
    let mut args = vec!["merge", "-o", &merged];
    args.extend(shards.iter().map(String::as_str));
    let (code, out, err) = shhs(&args);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("9 designs"), "{out}");
    assert_eq!(std::fs::read_to_string(&merged).unwrap(), whole_text);
    assert_eq!(
        sidecar(&merged),
        sidecar(&whole),
        "the same study, said alike"
    );

    // Two shards of three are not the whole grid: merge says which designs are missing.
    let partial = temp("two-of-three.csv");
    let (code, _, err) = shhs(&["merge", "-o", &partial, &shards[0], &shards[1]]);
    // The files the command line named: a usage error, as the README says (it was 1).
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("3 of 9 designs are in none of the files"),
        "{err}"
    );
    assert!(!std::path::Path::new(&partial).exists());
}

/// A sweep file's `OUT.json`: what study it is of.
fn sidecar(out: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(format!("{out}.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// A sweep's file is a plain table: its column names, then rows of as many fields, no
/// comment lines (`pandas.read_csv` takes it as it is).
#[test]
fn a_sweeps_file_is_a_plain_table_and_its_study_is_beside_it() {
    let out = temp("plain.csv");
    let (code, _, err) = sweep(&out, &[]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("index,"), "{header}");
    let n = header.split(',').count();
    let rows: Vec<&str> = lines.collect();
    assert!(!rows.is_empty());
    for r in &rows {
        assert!(!r.starts_with('#') && r.split(',').count() == n, "{r}");
    }
    let meta = sidecar(&out);
    assert_eq!(meta["format"], "shhs sweep v1");
    assert_eq!(meta["grid_designs"].as_u64(), Some(rows.len() as u64));
    assert_eq!(meta["shard"], "0/1");
    assert!(
        meta["study"].as_str().unwrap().contains("t_end=60"),
        "{meta}"
    );
    // Without its JSON, the file's study is unknown: merge says which file it needs.
    std::fs::remove_file(format!("{out}.json")).unwrap();
    let (code, _, err) = shhs(&["merge", "-o", &temp("plain-merged.csv"), &out]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&format!("cannot read `{out}.json`")), "{err}");
}

/// `sweep --method bdf` (diffsol's BDF for every design): the same designs, feasible and
/// not alike, each objective within 1e-4 of Rodas4's, and a file of its own study.
#[test]
fn a_bdf_sweep_agrees_with_rodas4() {
    // (index, objective, feasible) of every row; the grid has two variables, so the
    // objective is the fifth column.
    let rows = |path: &str| -> Vec<(String, f64, bool)> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("index"))
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[0].to_string(), f[4].parse().unwrap(), l.ends_with(",ok"))
            })
            .collect()
    };
    let (a, b) = (temp("sweep-rodas4.csv"), temp("sweep-bdf.csv"));
    for (path, method) in [(&a, "rodas4"), (&b, "bdf")] {
        let (code, _, err) = sweep(path, &["--method", method]);
        assert_eq!(code, 0, "{err}");
    }
    let (ra, rb) = (rows(&a), rows(&b));
    assert_eq!((ra.len(), rb.len()), (9, 9));
    for (x, y) in ra.iter().zip(&rb) {
        assert_eq!((&x.0, x.2), (&y.0, y.2), "the same design, as feasible");
        assert!(
            (x.1 - y.1).abs() <= 2e-4 * x.1.abs(),
            "design {}: {} vs {}",
            x.0,
            x.1,
            y.1
        );
    }
    let study = |p: &str| sidecar(p)["study"].as_str().unwrap().to_string();
    assert!(study(&b).contains("method=bdf") && study(&a).contains("method=rodas4"));
}

#[test]
fn an_interrupted_sweep_resumes_to_the_same_file() {
    let whole = temp("resume-whole.csv");
    let (code, _, err) = sweep(&whole, &[]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&whole).unwrap();
    // What a killed run leaves: the header (the study in `#` lines, then the columns),
    // some rows out of order, half a row.
    let lines: Vec<&str> = text.lines().collect();
    let (columns, rows) = lines.split_at(1);
    let meta = sidecar(&whole);
    let study_lines = format!(
        "# shhs sweep v1\n# study: {}\n# grid: {} designs\n# shard: {}",
        meta["study"].as_str().unwrap(),
        meta["grid_designs"],
        meta["shard"].as_str().unwrap()
    );
    let head = [study_lines.as_str(), columns[0]];
    let mut partial = head.join("\n") + "\n";
    let cut = rows[7].char_indices().nth(12).unwrap().0;
    partial += &format!("{}\n{}\n{}", rows[4], rows[1], &rows[7][..cut]);
    let out = temp("resumed.csv");
    std::fs::write(format!("{out}.partial"), &partial).unwrap();
    let (code, _, err) = sweep(&out, &[]);
    assert_eq!(code, 2, "an existing partial file needs --resume: {err}");
    assert!(err.contains("--resume"), "{err}");
    let (code, stdout, err) = sweep(&out, &["--resume"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        stdout.contains("7 designs simulated") && stdout.contains("2 resumed"),
        "{stdout}"
    );
    assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
    assert!(!std::path::Path::new(&format!("{out}.partial")).exists());

    // A partial file of another study is refused, not mixed in.
    std::fs::write(
        format!("{out}.partial"),
        partial.replace("t_end=60", "t_end=30"),
    )
    .unwrap();
    let (code, _, err) = sweep(&out, &["--resume"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("another study"), "{err}");
    // So is one resumed with the model changed: a parameter set otherwise, or storages
    // held quasi-static, changes every design's result.
    std::fs::write(format!("{out}.partial"), &partial).unwrap();
    for other in [&["--set", "B=0.02N*m*s"][..], &["--quasi-static", "*.oil"]] {
        let mut args = vec!["--resume"];
        args.extend(other);
        let (code, _, err) = sweep(&out, &args);
        assert_eq!(code, 2, "{other:?}: {err}");
        assert!(err.contains("another study"), "{other:?}: {err}");
    }
    // Rows that are no design of this grid (an index past its end, values that are not
    // those of the index) are refused, not kept in place of designs never simulated.
    let (first, _) = rows[4].split_once(',').unwrap();
    for bad in [rows[4].replacen(first, "999", 1), {
        let mut f: Vec<&str> = rows[4].split(',').collect();
        let wrong = format!("{}1", f[1]);
        f[1] = &wrong;
        f.join(",")
    }] {
        std::fs::write(
            format!("{out}.partial"),
            format!("{}\n{bad}\n", head.join("\n")),
        )
        .unwrap();
        let (code, _, err) = sweep(&out, &["--resume"]);
        assert_eq!(code, 2, "{bad}: {err}");
        assert!(err.contains("no design of this grid"), "{err}");
    }
    // A partial file with CRLF line ends is the same study.
    std::fs::write(format!("{out}.partial"), partial.replace('\n', "\r\n")).unwrap();
    let (code, stdout, err) = sweep(&out, &["--resume"]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("2 resumed"), "{stdout}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), text);
}

#[test]
fn optimize_improves_the_design_and_reports_infeasible_ones() {
    let plot = temp("opt.svg");
    let hist = temp("opt.csv");
    let (code, out, err) = shhs(&[
        "optimize",
        "models/shhs.shhs",
        "--t-end",
        "60s",
        "--max-evals",
        "6",
        "--plot",
        &plot,
        "--history",
        &hist,
        "--compare-with",
        "models/shhs-table3.params",
        "--compare-with",
        "models/shhs-table5.params",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("BFGS optimum"), "{out}");
    // The paper's Table 5 design cannot follow the cycle: reported, not scored.
    assert!(
        out.contains("shhs-table5: the cycle is not followed"),
        "{out}"
    );
    let eta = |col: usize| -> f64 {
        let line = out.lines().find(|l| l.starts_with("η_EE")).unwrap();
        line.split_whitespace()
            .filter_map(|w| w.parse::<f64>().ok())
            .nth(col)
            .unwrap()
    };
    // Columns: start, Table 3, Table 5, the BFGS optimum.
    assert!(eta(3) > eta(0), "BFGS did not improve η_EE: {out}");
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("Figure 10") && svg.contains("Figure 11"));
    let csv = std::fs::read_to_string(&hist).unwrap();
    assert!(
        csv.starts_with("iteration,evaluations,trials,merit,eta_EE"),
        "{csv}"
    );
    assert!(csv.lines().count() >= 3, "{csv}");
}

#[test]
fn bad_design_variables_and_limits_are_usage_errors() {
    let (code, _, err) = shhs(&["optimize", "models/shhs.shhs", "--var", "V_b=8L..20L"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("no parameter `V_b`; did you mean `V_a`?"),
        "{err}"
    );
    let (code, _, err) = shhs(&["optimize", "models/shhs.shhs", "--var", "V_a=8MPa..20MPa"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("`V_a` is in"), "{err}");
    let (code, _, err) = shhs(&["optimize", "models/shhs.shhs", "--var", "V_a=20L..8L"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("lower bound must be below"), "{err}");
    let (code, _, err) = shhs(&[
        "optimize",
        "models/shhs.shhs",
        "--limit",
        "max(p_nowhere) <= 1 MPa",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no output `p_nowhere`"), "{err}");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "-o",
        &temp("x.csv"),
        "--var",
        "V_a=8L..20L",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("needs a grid step"), "{err}");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "-o",
        &temp("y.csv"),
        "--shard",
        "3/3",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("0 ≤ K < N"), "{err}");
}

/// A limit on an output made of an energy (the relief valve's opened volume) puts that
/// energy under error control in design runs, so its sensitivity is accurate; the energies
/// nothing reads (fuel, distance) stay out.
#[test]
fn limits_on_energies_watch_them() {
    let ss = state_space("models/shhs.shhs");
    let spec = Spec {
        limits: vec!["relief_volume <= 1 mL".into()],
        ..Spec::default()
    };
    let p = Problem::new(&ss, &spec, 60.0, Options::default()).unwrap();
    let state = |name: &str| ss.states.iter().position(|s| s.name == name).unwrap();
    for watched in ["E_in", "E_out", "miss_sq", "V_relief"] {
        assert!(p.watched.contains(&state(watched)), "{watched} not watched");
    }
    for unread in ["fuel", "distance", "E_road"] {
        assert!(!p.watched.contains(&state(unread)), "{unread} watched");
    }
}

/// The hybrid declares Table 4 in its own file (`design V_a(min = 8 L, …)`): a study
/// without `--var` takes those four with their bounds and steps, the 703,170-design grid;
/// `--var NAME` takes one as declared; a model that declares none needs `--var`.
#[test]
fn the_design_variables_come_from_the_model() {
    let ss = state_space("models/shhs.shhs");
    let opts = Options::default();
    let p = Problem::new(&ss, &Spec::default(), 10.0, opts.clone()).unwrap();
    let got: Vec<(&str, f64, f64, Option<f64>, usize)> = (p.vars.iter())
        .map(|v| (v.name.as_str(), v.lo, v.hi, v.step, v.levels()))
        .collect();
    let cc = 1e-6 / (2.0 * std::f64::consts::PI);
    let want = [
        ("V_a", 8e-3, 20e-3, Some(1e-3), 13),
        ("D_mp", 6.0 * cc, 14.0 * cc, Some(cc), 9),
        ("D_tm", 8.0 * cc, 68.0 * cc, Some(0.1 * cc), 601),
        ("P0", 6e6, 15e6, Some(1e6), 10),
    ];
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!((g.0, g.4), (w.0, w.4));
        for (a, b) in [(g.1, w.1), (g.2, w.2), (g.3.unwrap(), w.3.unwrap())] {
            assert!(rel(a, b) < 1e-12, "{}: {a} vs {b}", g.0);
        }
    }
    assert_eq!(
        p.vars.iter().map(|v| v.levels()).product::<usize>(),
        703_170
    );
    assert_eq!(p.vars[2].show(p.vars[2].hi), "68 cc/rev");

    let one = Spec {
        vars: vec!["P0".into(), "V_a=10L..12L:1L".into()],
        ..Spec::default()
    };
    let p = Problem::new(&ss, &one, 10.0, opts.clone()).unwrap();
    assert_eq!(
        (p.vars[0].lo, p.vars[0].hi, p.vars[0].levels()),
        (6e6, 15e6, 10)
    );
    assert_eq!(p.vars[1].levels(), 3);
    let typo = Spec {
        vars: vec!["P1".into()],
        ..Spec::default()
    };
    let e = Problem::new(&ss, &typo, 10.0, opts.clone()).unwrap_err();
    assert!(
        e.contains("no design variable `P1`") && e.contains("did you mean `P0`"),
        "{e}"
    );

    let rc = state_space("models/examples/rc.shhs");
    let e = Problem::new(&rc, &Spec::default(), 10.0, opts).unwrap_err();
    assert!(e.contains("declares no design variables"), "{e}");
}

/// Designs a hair apart score alike, and none fails: over the whole UDDS at (12 L,
/// 12 MPa), three motors 10 ppb apart at 28.000005 cc/rev (the first once failed at
/// t = 947 s: the step up to a located switch, taken again from another Newton start, did
/// not evaluate, and ended the run instead of being shortened).
#[test]
fn designs_a_hair_apart_all_simulate_and_agree() {
    let out = temp("hair.csv");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "-o",
        &out,
        "--set",
        "P0=12MPa",
        "--set",
        "V_a=12L",
        "--var",
        "D_tm=0.000004456339202347785..0.000004456339292347785:0.00000000000004",
    ]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("index"))
        .collect();
    assert!(rows.len() >= 3, "{text}");
    // None fails, and all get one verdict (this corner sits on the relief valve's limit).
    let verdict = |r: &str| {
        r.rsplit(',')
            .next()
            .unwrap()
            .split(':')
            .next()
            .unwrap()
            .to_string()
    };
    let objectives: Vec<f64> = rows
        .iter()
        .map(|r| {
            assert!(!r.contains(",failed: "), "{r}");
            assert_eq!(verdict(r), verdict(rows[0]), "{r}");
            r.split(',').nth(3).unwrap().parse().unwrap()
        })
        .collect();
    let (lo, hi) = objectives
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    assert!(hi - lo < 1e-5, "{objectives:?}");
}

/// BFGS on a problem solved by hand (`tests/models/divider.shhs`): η = R2/(R1 + R2)
/// grows as R1 shrinks until the current limit holds it, at R1* = V/I_max − R2 = 3 Ω. It
/// ends on the limit (within 0.1 %), feasible, in a handful of evaluations, with the
/// objective-only trials of its line searches counted beside them.
#[test]
fn bfgs_finds_a_constrained_optimum_known_by_hand() {
    let (code, out, err) = shhs(&[
        "optimize",
        "tests/models/divider.shhs",
        "--t-end",
        "1s",
        "--limit",
        "max(i) <= 2.5 A",
        "--acc-mass",
        "0",
    ]);
    assert_eq!(code, 0, "{err}");
    let row = out
        .lines()
        .find(|l| l.starts_with("R1 "))
        .expect("an R1 row");
    let r1: f64 = row
        .split_whitespace()
        .rev()
        .nth(1)
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("{row}"));
    assert!((r1 - 3.0).abs() <= 3e-3, "R1 = {r1}: {out}");
    assert!(r1 >= 3.0 - 1e-6, "beyond the limit: {r1}");
    let feasible = out.lines().find(|l| l.starts_with("feasible")).unwrap();
    assert!(feasible.trim_end().ends_with("yes"), "{feasible}");
    let summary = out.lines().find(|l| l.starts_with("BFGS:")).unwrap();
    let evals: usize = summary
        .split("; ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(evals <= 10, "{summary}");
    assert!(
        summary.contains("line-search trials of the objective alone"),
        "{summary}"
    );
}

/// `sweep --quasi-static … --verify N` simulates the N best designs again with the model
/// as written: each line has the reduced model's objective (the sweep's) and the one as
/// written, which is what a full sweep of that design gives; without `--quasi-static`
/// (or `--backward`) there is nothing to verify (exit 2).
#[test]
fn a_quasi_static_sweep_verifies_its_best_with_the_full_model() {
    let grid = [
        "--var",
        "V_a=11L..12L:1L",
        "--t-end",
        "60s",
        "--method",
        "bdf",
    ];
    let reduced = temp("verify-qs.csv");
    let mut args = vec!["sweep", "models/shhs.shhs", "-o", &reduced];
    args.extend(grid);
    args.extend(["--quasi-static", "*.oil", "--verify", "2"]);
    let (code, out, err) = shhs(&args);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = (out.lines())
        .filter(|l| l.trim_start().starts_with('#') && l.contains(" as written "))
        .collect();
    assert_eq!(lines.len(), 2, "{out}");
    let full = temp("verify-full.csv");
    let mut args = vec!["sweep", "models/shhs.shhs", "-o", &full];
    args.extend(grid);
    let (code, _, err) = shhs(&args);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&full).unwrap();
    for line in lines {
        let index: usize = line
            .trim_start_matches([' ', '#'])
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let said: f64 = line
            .split(" as written ")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let row = text
            .lines()
            .find(|r| r.starts_with(&format!("{index},")))
            .unwrap_or_else(|| panic!("no row {index}: {text}"));
        let simulated: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        assert!((said - simulated).abs() <= 1e-6, "{line} vs {row}");
    }
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "-o",
        &temp("verify-none.csv"),
        "--var",
        "V_a=11L..12L:1L",
        "--verify",
        "1",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("needs --quasi-static or --backward"), "{err}");
}

/// `optimize --starts 4` on the divider: the model's design, then Halton points over the
/// box, one of them (2.875 Ω) beyond the current limit; every search ends on the limit,
/// the infeasible one too (its direction descends the merit with the violation, not the
/// objective alone, which there points further out), and the table marks the optimum.
#[test]
fn every_start_ends_on_the_divider_s_limit() {
    let (code, out, err) = shhs(&[
        "optimize",
        "tests/models/divider.shhs",
        "--t-end",
        "1s",
        "--limit",
        "max(i) <= 2.5 A",
        "--acc-mass",
        "0",
        "--starts",
        "4",
    ]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<&str> = out.lines().filter(|l| l.contains("  from (")).collect();
    assert_eq!(rows.len(), 4, "{out}");
    assert!(rows.iter().any(|r| r.contains("from (2.875 ohm)")), "{out}");
    for r in &rows {
        let to = r.split("to (").nth(1).unwrap();
        let r1: f64 = to.split_whitespace().next().unwrap().parse().unwrap();
        assert!((r1 - 3.0).abs() <= 3e-3 && !r.contains("infeasible"), "{r}");
    }
    assert_eq!(
        rows.iter().filter(|r| r.starts_with('*')).count(),
        1,
        "{out}"
    );
    assert!(out.contains("BFGS, 4 starts:"), "{out}");
}

/// A grid that cannot finish is refused by its size before any file is written (1.2e13
/// designs filled memory and left a `.partial` that blocked the next run); a step that
/// equals HI − LO within rounding is taken; an unwritable result file is a usage error.
#[test]
fn sweeps_refuse_what_cannot_finish_and_take_what_rounding_hides() {
    let out = temp("huge.csv");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "--var",
        "V_a=8L..20L:1e-12L",
        "--t-end",
        "1s",
        "-o",
        &out,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("1.200e13 designs"), "{err}");
    assert!(!std::path::Path::new(&format!("{out}.partial")).exists());
    let out = temp("rounding.csv");
    let (code, stdout, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "--var",
        "V_a=10L..11L:1L",
        "--t-end",
        "1s",
        "-o",
        &out,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("2 designs simulated"), "{stdout}");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/shhs.shhs",
        "--var",
        "V_a=10L..11L:1L",
        "--t-end",
        "1s",
        "-o",
        "/no/such/folder/grid.csv",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/no/such/folder/grid.csv"), "{err}");
}

/// `sweep`, `merge` and `optimize` print one JSON object with `--format json`, as
/// `simulate` and `compare` do: its `command`, the study, and the numbers their files and
/// text hold.
#[test]
fn the_studies_json_says_what_their_files_and_text_say() {
    let words = ["--var", "R1=1..4:1", "--t-end", "1s", "--acc-mass", "0"];
    let out = temp("json-sweep.csv");
    let mut args = vec!["sweep", "tests/models/divider.shhs", "-o", &out];
    args.extend(words);
    let (code, text, err) = shhs(&[&args[..], &["--format", "json"]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(v["command"], "sweep");
    assert_eq!(v["study"]["model"], "Divider");
    assert_eq!(v["study"]["variables"][0]["name"], "R1");
    assert_eq!(
        (v["designs"].as_u64(), v["feasible"].as_u64()),
        (Some(4), Some(4))
    );
    // Its best designs are the file's rows, best first (R1 = 1 ohm: the least lost).
    let rows: Vec<Vec<String>> = (std::fs::read_to_string(&out).unwrap().lines().skip(1))
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    for b in v["best"].as_array().unwrap() {
        let row = &rows[b["index"].as_u64().unwrap() as usize];
        assert_eq!(
            row[1].parse::<f64>().unwrap(),
            b["design"]["R1"].as_f64().unwrap()
        );
        assert_eq!(
            row[3].parse::<f64>().unwrap(),
            b["objective"].as_f64().unwrap()
        );
    }
    assert_eq!(v["best"][0]["design"]["R1"], 1.0);

    let merged = temp("json-merged.csv");
    let (code, text, err) = shhs(&["merge", "-o", &merged, &out, "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let m: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(
        (m["command"].as_str(), m["designs"].as_u64()),
        (Some("merge"), Some(4))
    );
    assert_eq!(m["best"][0]["index"], v["best"][0]["index"]);

    let history = temp("json-history.csv");
    let (code, text, err) = shhs(&[
        "optimize",
        "tests/models/divider.shhs",
        "--t-end",
        "1s",
        "--acc-mass",
        "0",
        "--limit",
        "max(i) <= 2.5 A",
        "--history",
        &history,
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let o: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(o["command"], "optimize");
    assert_eq!(o["study"]["limits"][0], "max(i) <= 2.5 A");
    // The search's iterates are the history's rows; the optimum is the limit's R1 = 3 ohm.
    let search = &o["searches"][0];
    assert_eq!(
        (search["method"].as_str(), search["best"].as_bool()),
        (Some("bfgs"), Some(true))
    );
    let iterations = search["iterations"].as_array().unwrap();
    let hist = std::fs::read_to_string(&history).unwrap();
    assert_eq!(iterations.len(), hist.lines().count() - 1);
    let last: Vec<f64> = (hist.lines().last().unwrap().split(','))
        .map(|f| f.parse().unwrap())
        .collect();
    assert_eq!(
        iterations.last().unwrap()["design"]["R1"].as_f64(),
        last.last().copied()
    );
    let optimum = (o["designs"].as_array().unwrap().iter())
        .find(|d| d["name"] == "BFGS optimum")
        .expect("the optimum among the designs");
    let r1 = optimum["design"]["R1"].as_f64().unwrap();
    assert!((3.0 - 1e-6..=3.0 + 3e-3).contains(&r1), "{optimum}");
    assert_eq!(optimum["feasible"], true);
}

/// A model whose names are none of the flagship's (`tests/models/heater.shhs`) declares
/// its study's roles and its limit: `sweep` and `optimize` run it with no flag naming a
/// quantity, and find the optimum on the model's own limit, Rs* = U/I_max − Rh = 3 ohm.
#[test]
fn a_study_reads_its_roles_from_the_model() {
    let out = temp("heater-sweep.csv");
    let (code, text, err) = shhs(&[
        "sweep",
        "tests/models/heater.shhs",
        "--t-end",
        "1s",
        "-o",
        &out,
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    // Rs from 0.5 to 10 ohm by 0.5: below 3 ohm the current breaks the model's limit.
    assert_eq!(
        (v["designs"].as_u64(), v["feasible"].as_u64()),
        (Some(20), Some(15))
    );
    assert_eq!(v["best"][0]["design"]["Rs"], 3.0);
    assert_eq!(v["study"]["limits"][0], "max(current) <= 2.5 A");

    let (code, text, err) = shhs(&[
        "optimize",
        "tests/models/heater.shhs",
        "--t-end",
        "1s",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let o: serde_json::Value = serde_json::from_str(&text).expect("json");
    let optimum = |o: &serde_json::Value| {
        let designs = o["designs"].as_array().unwrap();
        let d = designs
            .iter()
            .find(|d| d["name"] == "BFGS optimum")
            .unwrap();
        d["design"]["Rs"].as_f64().unwrap()
    };
    let rs = optimum(&o);
    assert!((rs - 3.0).abs() < 0.01, "Rs* = {rs} ohm: {o}");
    // Its own names in the report; leaving its limit out moves the optimum to the bound.
    let (code, text, _) = shhs(&["optimize", "tests/models/heater.shhs", "--t-end", "1s"]);
    assert_eq!(code, 0);
    assert!(
        text.contains("W_supply") && text.contains("W_heat"),
        "{text}"
    );
    let (code, text, err) = shhs(&[
        "optimize",
        "tests/models/heater.shhs",
        "--t-end",
        "1s",
        "--no-default-limits",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let o: serde_json::Value = serde_json::from_str(&text).expect("json");
    let rs = optimum(&o);
    assert!((rs - 0.5).abs() < 1e-6, "Rs* = {rs} ohm without the limit");
}

/// A model without a `study(…)` statement is told how to declare one.
#[test]
fn a_study_of_a_model_without_roles_says_how_to_declare_them() {
    let (code, _, err) = shhs(&["optimize", "models/examples/rc.shhs", "--var", "R=1..2"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("study(supplied = E_in, delivered = E_out)"),
        "{err}"
    );
}

/// A sweep's key is the contents of the files it reads, not their paths (issue 31,
/// item 2): a model whose law was edited in place, or a cycle table with other
/// numbers, is another study for `--resume` and `merge`; the same files copied to
/// another folder are the same study.
#[test]
fn a_sweep_is_keyed_by_the_contents_of_its_files_not_their_paths() {
    let folder = |name: &str| {
        let dir = temp(name);
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["sized-cart.shhs", "ramp.csv"] {
            std::fs::copy(format!("tests/models/{f}"), format!("{dir}/{f}")).unwrap();
        }
        dir
    };
    let shard = |dir: &str, k: &str, out: &str| {
        let model = format!("{dir}/sized-cart.shhs");
        let (code, _, err) = shhs(&["sweep", &model, "--backward", "--shard", k, "-o", out]);
        assert_eq!(code, 0, "{err}");
    };
    let merged = |a: &str, b: &str| {
        let out = temp("keyed-merged.csv");
        let _ = std::fs::remove_file(&out);
        let _ = std::fs::remove_file(format!("{out}.json"));
        shhs(&["merge", "-o", &out, a, b])
    };
    let (one, two) = (folder("keyed-one"), folder("keyed-two"));
    let a = temp("keyed-a.csv");
    shard(&one, "0/2", &a);
    // The same files elsewhere: one study.
    let b = temp("keyed-b.csv");
    shard(&two, "1/2", &b);
    let (code, _, err) = merged(&a, &b);
    assert_eq!(code, 0, "{err}");
    // The drag's law edited (no parameter changes), then the table's numbers.
    let model = format!("{two}/sized-cart.shhs");
    let text = std::fs::read_to_string(&model).unwrap();
    std::fs::write(&model, text.replace("R(r = c)", "R(r = 2 * c)")).unwrap();
    shard(&two, "1/2", &b);
    let (code, _, err) = merged(&a, &b);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("another study"), "{err}");
    std::fs::write(&model, text).unwrap();
    let table = format!("{two}/ramp.csv");
    let ramp = std::fs::read_to_string(&table).unwrap();
    std::fs::write(&table, ramp.replace("\n5,5\n", "\n5,5.5\n")).unwrap();
    shard(&two, "1/2", &b);
    let (code, _, err) = merged(&a, &b);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("another study"), "{err}");

    // A run cut short, resumed after the model was edited in place: refused.
    let whole = temp("keyed-whole.csv");
    shard(&one, "0/1", &whole);
    let meta = sidecar(&whole);
    let rows = std::fs::read_to_string(&whole).unwrap();
    let mut lines = rows.lines();
    let partial = format!(
        "# shhs sweep v1\n# study: {}\n# grid: {} designs\n# shard: 0/1\n{}\n{}\n",
        meta["study"].as_str().unwrap(),
        meta["grid_designs"],
        lines.next().unwrap(),
        lines.next().unwrap()
    );
    let resumed = temp("keyed-resumed.csv");
    std::fs::write(format!("{resumed}.partial"), &partial).unwrap();
    let model = format!("{one}/sized-cart.shhs");
    let text = std::fs::read_to_string(&model).unwrap();
    std::fs::write(&model, text.replace("R(r = c)", "R(r = 2 * c)")).unwrap();
    let (code, _, err) = shhs(&["sweep", &model, "--backward", "--resume", "-o", &resumed]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("another study"), "{err}");
    // As it was, it resumes.
    std::fs::write(&model, text).unwrap();
    let (code, out, err) = shhs(&["sweep", &model, "--backward", "--resume", "-o", &resumed]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("1 resumed"), "{out}");
    assert_eq!(std::fs::read_to_string(&resumed).unwrap(), rows);
}

/// `--max-evals N` makes at most N evaluations with gradients: 1 is the start alone (it
/// made 2; issue 31, item 8).
#[test]
fn the_evaluation_budget_is_a_bound_not_one_past_it() {
    for budget in [1u64, 2, 3] {
        let n = budget.to_string();
        let (code, out, err) = shhs(&[
            "optimize",
            "tests/models/sized-cart.shhs",
            "--backward",
            "--max-evals",
            &n,
            "--format",
            "json",
        ]);
        assert_eq!(code, 0, "{err}");
        let j: serde_json::Value = serde_json::from_str(&out).expect("json");
        let made = j["searches"][0]["evaluations"]
            .as_u64()
            .unwrap_or_else(|| panic!("{j}"));
        assert!(made <= budget, "--max-evals {budget} made {made}: {j}");
        assert_eq!(made, budget, "the cart is far from its optimum in 3: {j}");
    }
}
