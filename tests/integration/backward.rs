//! The backward-facing evaluation (`--backward`, the `follow` statement): a closed form,
//! saturation, the energy audit, and agreement with the forward model as written.

use crate::shhs;

/// `simulate MODEL ARGS --format json`, which must succeed: its summary.
fn summary(model: &str, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["simulate", model, "--format", "json"];
    all.extend(args);
    let (code, out, err) = shhs(&all);
    assert_eq!(code, 0, "{model} {args:?}: {err}");
    serde_json::from_str(&out).expect("json")
}

fn integral(v: &serde_json::Value, name: &str) -> f64 {
    v["final_integrals_SI"][name]
        .as_f64()
        .unwrap_or_else(|| panic!("{name}"))
}

const CART: &str = "tests/models/backward-cart.shhs";

/// A cart on a ramp to 10 m/s over 10 s, then at 10 m/s: it needs F = m·a + c·v, 100 + 5t
/// while accelerating and 50 N after (at a sample, the slope is that of the interval
/// after it), and E_in is the midpoint rule's sum of F·v over the 1 s samples.
#[test]
fn the_cart_needs_exactly_its_inertia_and_its_drag() {
    let csv = crate::temp("cart.csv");
    let (code, _, err) = shhs(&["simulate", "--backward", CART, "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| h.starts_with(name)).unwrap();
    let (t, f) = (col("t ["), col("F ["));
    let mut rows = 0;
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let want = if v[t] < 10.0 {
            100.0 + 5.0 * v[t]
        } else {
            50.0
        };
        assert!(
            (v[f] - want).abs() <= 1e-9 * want,
            "t = {}: F = {}, want {want}",
            v[t],
            v[f]
        );
        rows += 1;
    }
    assert_eq!(rows, 21);
    let s = summary(CART, &["--backward"]);
    let midpoint: f64 = (0..10)
        .map(|k| {
            let t = k as f64 + 0.5;
            (100.0 + 5.0 * t) * t
        })
        .sum::<f64>()
        + 10.0 * 50.0 * 10.0;
    assert!((integral(&s, "E_in") - midpoint).abs() <= 1e-9 * midpoint);
    // Within the rule's error of the exact ∫F·v dt = 11,666.7 J.
    assert!((midpoint - 35000.0 / 3.0).abs() < 5.0);
    assert_eq!(s["shortfall"]["seconds"].as_f64(), Some(0.0));
    assert_eq!(s["method"], "midpoint");
}

/// Capped at 120 N, the actuator falls short from the interval whose middle needs more
/// (100 + 5·4.5 = 122.5 N) to the end of the ramp: 6 s, by 27.5 N at its worst.
#[test]
fn a_saturated_demand_is_reported_with_its_shortfall() {
    let s = summary(CART, &["--backward", "--set", "F_max=120N"]);
    let f = &s["shortfall"];
    assert_eq!(f["seconds"].as_f64(), Some(6.0), "{f}");
    assert_eq!(f["first_s"].as_f64(), Some(4.0), "{f}");
    assert!((f["worst"].as_f64().unwrap() - 27.5).abs() < 1e-6, "{f}");
    assert_eq!(f["worst_at_s"].as_f64(), Some(9.5), "{f}");
    assert_eq!(f["unit"], "N");
    let (code, out, _) = shhs(&["simulate", "--backward", CART, "--set", "F_max=120N"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("short of the cycle for 6 s from t = 4 s"),
        "{out}"
    );
}

/// The speed the capped cart loses while short: ∫ (100 + 5t − 120) / 100 kg dt from
/// t = 4 s, 0.025 (t − 4)² m/s, regained when the ramp ends. Its RMS over the 20 s is
/// √(∫₀⁶ (0.025 u²)² du / 20) = 0.2205 m/s in closed form; at the 1 s samples the speed
/// lost is exact (the shortfall is linear, taken at each step's middle) and its square
/// is summed by the trapezoidal rule: √(6.25e-4 · 1627 / 20) = 0.22548 m/s.
#[test]
fn the_speed_lost_while_short_is_reckoned_with_the_study_s_mass() {
    let s = summary(CART, &["--backward", "--set", "F_max=120N"]);
    let lost = s["shortfall"]["speed_lost_rms_m_per_s"].as_f64().unwrap();
    let trapezoid = (6.25e-4 * 1627.0 / 20.0f64).sqrt();
    assert!((lost - trapezoid).abs() < 1e-6, "{lost} vs {trapezoid}");
    let exact = (6.25e-4 * 6.0f64.powi(5) / 5.0 / 20.0).sqrt();
    assert!((lost / exact - 1.0).abs() < 0.03, "{lost} vs {exact}");
    // Not short: nothing lost.
    let s = summary(CART, &["--backward"]);
    assert_eq!(s["shortfall"]["speed_lost_rms_m_per_s"].as_f64(), Some(0.0));
}

/// Within the bounds: E_in and E_out within 2 %, η_EE within 1 point, fuel
/// within 2 %, where the forward model follows the cycle (the flagship's sound design
/// does not on the WLTC, nor series-4q on the UDDS: both modes say so, see below).
#[test]
fn backward_agrees_with_the_forward_model_where_it_follows() {
    for (model, cycle) in [
        ("models/shhs.shhs", "udds"),
        ("models/shhs.shhs", "hwfet"),
        ("models/conventional.shhs", "udds"),
        ("models/conventional.shhs", "wltc"),
    ] {
        let fwd = summary(model, &["--cycle", cycle]);
        let bwd = summary(model, &["--cycle", cycle, "--backward"]);
        for e in ["E_in", "E_out", "fuel"] {
            let (a, b) = (integral(&fwd, e), integral(&bwd, e));
            assert!(
                (a - b).abs() <= 0.02 * a.abs(),
                "{model} {cycle} {e}: forward {a}, backward {b}"
            );
        }
        let eta = |v: &serde_json::Value| v["ratios"]["eta_EE"].as_f64().unwrap();
        assert!(
            (eta(&fwd) - eta(&bwd)).abs() <= 0.01,
            "{model} {cycle}: η_EE {} vs {}",
            eta(&fwd),
            eta(&bwd)
        );
        // Short for 5 s at most: the conventional car's engine tops out at the cycles'
        // hardest accelerations (UDDS: 2 s from t = 193 s, where forward it lags by
        // 1.1 m/s; WLTC: 5 s).
        assert!(
            bwd["shortfall"]["seconds"].as_f64().unwrap() <= 5.0,
            "{model} {cycle}"
        );
    }
}

/// The verdict where a design cannot follow: a 10 cc/rev traction motor (Table 4's lower
/// end) misses the UDDS forward by more than the EPA's ±0.894 m/s, and backward it is short.
#[test]
fn both_modes_agree_that_a_small_motor_cannot_follow() {
    let set = ["--set", "D_tm=10cc/rev"];
    let fwd = summary("models/shhs.shhs", &set);
    let miss = fwd["trace_miss_m_per_s"]["max"].as_f64().unwrap();
    assert!(miss > 0.894, "{miss}");
    let bwd = summary("models/shhs.shhs", &[&set[..], &["--backward"]].concat());
    let short = bwd["shortfall"]["seconds"].as_f64().unwrap();
    assert!(short > 10.0, "{}", bwd["shortfall"]);
    assert!(
        bwd["shortfall"]["worst"].as_f64().unwrap() > 0.0,
        "traction is what is missing"
    );
}

/// Junctions and two-ports conserve power in the backward graph too, and the source that
/// imposes the speed gives nothing while the demand follows.
#[test]
fn the_energy_audit_closes_backward() {
    let s = summary("models/shhs.shhs", &["--backward", "--audit"]);
    let a = &s["audit"];
    assert!(a["residual_relative"].as_f64().unwrap() <= 1e-6, "{a}");
    let follow = a["groups_J"]["follow"].as_f64().unwrap();
    assert!(
        follow.abs() <= 1e-6 * a["delivered_J"].as_f64().unwrap(),
        "{a}"
    );
}

/// Every shipped powertrain runs backward from its own file.
#[test]
fn every_powertrain_runs_backward() {
    for model in ["shhs", "series-4q", "phhs", "conventional"] {
        let s = summary(
            &format!("models/{model}.shhs"),
            &["--backward", "--cycle", "hwfet"],
        );
        assert_eq!(s["complete"], true, "{model}: {s}");
        assert!(integral(&s, "E_in") > 0.0, "{model}");
    }
}

/// A held storage must settle within a step. phhs holds its engine flywheel: with the
/// clutch open and the engine above idle, only its friction slows it, and it settles in
/// J_e / B_e = 0.15 / 0.005 = 30 s, far longer than the UDDS's 1 s steps; the run says
/// so (the engine revs to T/B_e there, which is where the backward E_in goes wrong). The
/// flagship's oil volumes settle in milliseconds, and nothing is said.
#[test]
fn a_storage_held_too_slow_to_settle_is_reported() {
    let s = summary("models/phhs.shhs", &["--backward"]);
    let slow = s["held_too_slow"].as_array().expect("a list");
    assert_eq!(slow.len(), 1, "{slow:?}");
    assert_eq!(slow[0]["element"], "flywheel");
    let longest = slow[0]["longest_settling_s"].as_f64().unwrap();
    assert!((longest - 30.0).abs() < 1e-6 * 30.0, "{longest}");
    let seconds = slow[0]["seconds"].as_f64().unwrap();
    assert!(seconds >= 1.0 && seconds < 60.0, "{seconds}");
    let (code, out, _) = shhs(&["simulate", "--backward", "models/phhs.shhs"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("warning: `flywheel` is held quasi-static but settles slower than the steps"),
        "{out}"
    );
    let flagship = summary("models/shhs.shhs", &["--backward"]);
    assert_eq!(
        flagship["held_too_slow"],
        serde_json::json!([]),
        "{flagship}"
    );
    // Forward, nothing is held.
    let forward = summary(CART, &[]);
    assert!(forward["held_too_slow"].is_null(), "{forward}");
    // A study counts such a design infeasible backward.
    let csv = crate::temp("phhs-held.csv");
    let (code, _, err) = shhs(&[
        "sweep",
        "models/phhs.shhs",
        "--backward",
        "--var",
        "B_e=0.005..0.5:0.495",
        "--verify",
        "0",
        "-o",
        &csv,
    ]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let first = text.lines().nth(1).expect("a row");
    assert!(first.starts_with("0,0.005,0,"), "{first}");
    assert!(
        first.contains("`flywheel` is held quasi-static but settles slower than the steps"),
        "{first}"
    );
}

/// A run reads the model's own `limit`s. Backward over the WLTC, series-4q cannot follow
/// and keeps drawing the oil the imposed speed asks for: its accumulator goes below empty
/// (η_EE comes out negative), and the run says which limit that breaks, and when.
#[test]
fn a_run_reads_the_model_s_limits() {
    let s = summary("models/series-4q.shhs", &["--backward", "--cycle", "wltc"]);
    let limits = s["limits"].as_array().expect("a list");
    assert_eq!(limits.len(), 2, "{limits:?}");
    let oil = (limits.iter())
        .find(|l| l["limit"] == "min(V_oil_acc) >= 1 mL")
        .expect("the oil limit");
    assert_eq!(oil["holds"], false);
    assert!(oil["value_SI"].as_f64().unwrap() < 0.0, "{oil}");
    let at = oil["at_s"].as_f64().unwrap();
    assert!(at > 0.0 && at <= 1800.0, "{at}");
    let (code, out, _) = shhs(&[
        "simulate",
        "--backward",
        "models/series-4q.shhs",
        "--cycle",
        "wltc",
    ]);
    assert_eq!(code, 0);
    assert!(
        out.contains("limit min(V_oil_acc) >= 1 mL does not hold: -"),
        "{out}"
    );
    // The flagship keeps its four backward over the UDDS.
    let flagship = summary("models/shhs.shhs", &["--backward"]);
    let all = flagship["limits"].as_array().expect("a list");
    assert_eq!(all.len(), 4);
    assert!(all.iter().all(|l| l["holds"] == true), "{all:?}");
}

/// `--backward` on a model that does not say what it follows: a diagnostic, exit 1.
#[test]
fn a_model_without_follow_has_no_backward_evaluation() {
    let (code, _, err) = shhs(&["simulate", "--backward", "tests/models/divider.shhs"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("shhs::bad-follow") && err.contains("no `follow` statement"),
        "{err}"
    );
}

/// The backward system of the cart, as `shhs equations --backward` lists it.
#[test]
fn the_backward_equations_are_listed() {
    let (code, out, err) = shhs(&["equations", "--backward", CART]);
    assert_eq!(code, 0, "{err}");
    insta::with_settings!({ snapshot_path => "snapshots/backward", prepend_module_to_snapshot => false, omit_expression => true }, {
        insta::assert_snapshot!("cart", out);
    });
}

const SIZED: &str = "tests/models/sized-cart.shhs";

/// `sweep --backward` on the sized cart searches backward: the actuators below 150 N
/// lose more speed than the study's 0.05 m/s (the backward estimate says so), the rest
/// follow; the best rows are then simulated as written, and each objective so found is
/// the forward sweep's for that row.
#[test]
fn a_backward_sweep_verifies_its_best_rows_as_written() {
    let csv = crate::temp("backward-sweep.csv");
    let (code, out, err) = shhs(&["sweep", SIZED, "--backward", "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    let rows = std::fs::read_to_string(&csv).unwrap();
    let row = |i: usize| {
        (rows.lines())
            .find(|r| r.starts_with(&format!("{i},")))
            .unwrap_or_else(|| panic!("row {i}: {rows}"))
            .to_string()
    };
    for i in 0..3 {
        assert!(row(i).contains("(backward estimate)"), "{}", row(i));
    }
    for i in 3..11 {
        assert!(row(i).ends_with(",ok"), "{}", row(i));
    }
    // Every feasible row (8, within the default 10) again as written.
    let checked: Vec<&str> = (out.lines())
        .filter(|l| l.trim_start().starts_with('#') && l.contains(" as written "))
        .collect();
    assert_eq!(checked.len(), 8, "{out}");
    let forward = crate::temp("backward-sweep-forward.csv");
    let (code, _, err) = shhs(&["sweep", SIZED, "-o", &forward]);
    assert_eq!(code, 0, "{err}");
    let text = std::fs::read_to_string(&forward).unwrap();
    for line in checked {
        let index = line
            .trim_start_matches([' ', '#'])
            .split_whitespace()
            .next()
            .unwrap();
        let said: f64 = (line.split(" as written ").nth(1).unwrap())
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        let row = (text.lines())
            .find(|r| r.starts_with(&format!("{index},")))
            .unwrap_or_else(|| panic!("no row {index}: {text}"));
        let simulated: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        assert!((said - simulated).abs() <= 1e-6, "{line} vs {row}");
    }
    // --verify needs a reduced evaluation to verify.
    let (code, _, err) = shhs(&["sweep", SIZED, "-o", &forward, "--verify", "2"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("needs --quasi-static or --backward"), "{err}");
}

/// `optimize --backward` (BFGS, gradients by central differences) ends where the cart
/// loses just the study's 0.05 m/s, between the 140 N and 160 N the sweep brackets it
/// with; the optimum is then simulated as written, which gives its own verdict.
#[test]
fn a_backward_optimum_is_on_the_trace_bound_and_checked_as_written() {
    let (code, out, err) = shhs(&["optimize", SIZED, "--backward", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).expect("json");
    let designs = j["designs"].as_array().unwrap();
    let best = (designs.iter())
        .find(|d| d["name"] == "BFGS optimum")
        .expect("the optimum");
    let f = best["design"]["F_max"].as_f64().unwrap();
    assert!((140.0..160.0).contains(&f), "{best}");
    let miss = best["miss_rms_m_per_s"].as_f64().unwrap();
    assert!((miss / 0.05 - 1.0).abs() < 0.02, "{best}");
    assert_eq!(best["feasible"], true, "{best}");
    let verified = j["verified"].as_array().expect("verified");
    assert_eq!(verified.len(), 1, "{verified:?}");
    assert_eq!(verified[0]["label"], "BFGS optimum");
    let as_written = &verified[0]["as_written"];
    assert_eq!(as_written["design"]["F_max"].as_f64(), Some(f));
    let eta = as_written["eta_EE"].as_f64().unwrap();
    assert!(
        (eta - best["eta_EE"].as_f64().unwrap()).abs() < 0.02,
        "{as_written}"
    );
}

/// Backward runs take the midpoint rule: another method's stages would fall on the
/// samples, where the imposed speed's slope jumps.
#[test]
fn backward_refuses_the_adaptive_methods() {
    for m in ["bdf", "rodas4", "dopri5"] {
        let (code, _, err) = shhs(&["simulate", "--backward", CART, "--method", m]);
        assert_eq!(code, 2, "{m}: {err}");
        assert!(err.contains("--method midpoint"), "{m}: {err}");
    }
    // Nor does a forward run take steps with no error control.
    let (code, _, err) = shhs(&["simulate", CART, "--method", "midpoint"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("it is the backward evaluation's"), "{err}");
}

/// A demand that enters linearly keeps its range as a bracketed one does (issue 31,
/// item 4): at 1 while the ramp asks for more, with the shortfall the law leaves, 5t N.
#[test]
fn a_linear_demand_stays_in_its_range_and_reports_its_shortfall() {
    let csv = crate::temp("linear-demand.csv");
    let model = "tests/models/linear-demand.shhs";
    let (code, out, err) = shhs(&["simulate", model, "--backward", "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("short of the cycle for 10 s from t = 0 s"),
        "{out}"
    );
    let (names, rows) = crate::read_csv(&csv);
    let col = |n: &str| names.iter().position(|h| h == n).unwrap();
    let (t, x, short) = (col("t"), col("x"), col("follow.shortfall"));
    for r in &rows {
        assert!((-0.8..=1.0).contains(&r[x]), "{r:?}");
        let want = if r[t] > 0.0 && r[t] < 10.0 {
            5.0 * r[t]
        } else {
            0.0
        };
        assert!(
            (r[short] - want).abs() < 1e-9,
            "t = {}: {} against {want}",
            r[t],
            r[short]
        );
    }
    let (_, listing, _) = shhs(&["equations", model, "--backward"]);
    assert!(
        listing.contains("the demand `drv.x` is solved at run time"),
        "{listing}"
    );
}

/// A state far faster than the samples settles instead of ringing (issue 31, item 5):
/// a 1 s filter of a constant 10 m/s under 1,000 s samples alternated 0 ↔ 20 m/s.
#[test]
fn a_state_faster_than_the_samples_settles_instead_of_ringing() {
    let csv = crate::temp("fast-filter.csv");
    let model = "tests/models/fast-filter-slow-samples.shhs";
    let (code, _, err) = shhs(&["simulate", model, "--backward", "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    let (names, rows) = crate::read_csv(&csv);
    let f = names.iter().position(|n| n == "v_filtered").unwrap();
    assert_eq!(rows.len(), 6, "{rows:?}");
    // After 1,000 τ the filter is at its input, to rounding.
    for r in &rows[1..] {
        assert!((r[f] - 10.0).abs() < 1e-9, "t = {}: {}", r[0], r[f]);
    }
    // A slower filter, within the samples' reach, is stepped as before: one step a
    // sample, and the rule's own factor (1 − h/2τ)/(1 + h/2τ) on its error.
    let (code, _, err) = shhs(&[
        "simulate",
        model,
        "--backward",
        "-o",
        &csv,
        "--set",
        "tau=1e4s",
    ]);
    assert_eq!(code, 0, "{err}");
    let (_, rows) = crate::read_csv(&csv);
    let r: f64 = (1.0 - 0.05) / (1.0 + 0.05);
    for (k, row) in rows.iter().enumerate() {
        let want = 10.0 * (1.0 - r.powi(k as i32));
        assert!(
            (row[f] - want).abs() < 1e-9,
            "t = {}: {} against {want}",
            row[0],
            row[f]
        );
    }
}
