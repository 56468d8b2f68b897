//! `--cycle FILE`: a cycle in other units, with other headers, quoted or tab-separated,
//! drives the model as the cycle it encodes; columns that cannot be found are a usage
//! error that lists the file's headers.

use crate::{shhs, temp};

/// (t [s], v [m/s]) of the UDDS as shipped.
fn udds() -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string("models/cycles/udds.csv").unwrap();
    (text.lines().skip(1))
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (c[0], c[1])
        })
        .collect()
}

fn integrals(args: &[&str]) -> serde_json::Value {
    integrals_of("models/examples/hydrostatic-udds.shhs", args)
}

fn integrals_of(model: &str, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["simulate", model, "--format", "json"];
    all.extend_from_slice(args);
    let (code, out, err) = shhs(&all);
    assert_eq!(code, 0, "{args:?}: {err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["t_end"], 1369.0, "{args:?}");
    v["final_integrals_SI"].clone()
}

#[test]
fn a_cycle_in_other_units_and_headers_drives_the_model_alike() {
    let reference = integrals(&["--cycle", "udds"]);
    let cycle = udds();
    let write = |name: &str, header: &str, sep: &str, f: &dyn Fn(f64, f64) -> (f64, f64)| {
        let mut text = format!("# the UDDS, written another way\n{header}\n");
        for &(t, v) in &cycle {
            let (a, b) = f(t, v);
            text += &format!("{a:?}{sep}{b:?}\n");
        }
        let path = temp(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let epa = write(
        "epa.csv",
        "\"Test Time, secs\",\"Target Speed, mph\"",
        ",",
        &|t, v| (t, v / 0.44704),
    );
    let tabs = write("tabs.txt", "time [s]\tSpeed (km/h)", "\t", &|t, v| {
        (t, v * 3.6)
    });
    let named = write("named.csv", "minutes,kmh", ",", &|t, v| (t / 60.0, v * 3.6));
    let named_arg = format!("{named}:time=minutes[min],speed=kmh[km/h]");
    let agree = |arg: &str, got: &serde_json::Value, reference: &serde_json::Value| {
        let all = reference.as_object().unwrap();
        assert!(!all.is_empty(), "{reference}");
        for (k, want) in all {
            let (a, b) = (got[k].as_f64().unwrap(), want.as_f64().unwrap());
            // Units converted and back: the speeds differ in the last bits only.
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1.0),
                "{arg}: {k}: {a} vs {b}"
            );
        }
    };
    for arg in [epa.as_str(), tabs.as_str(), named_arg.as_str()] {
        agree(arg, &integrals(&["--cycle", arg]), &reference);
    }
    // Backward, the cycle's speed is also read as its slope (the car's acceleration),
    // from the same column: a file in other units and headers drives it alike.
    let flagship = "models/shhs.shhs";
    let reference = integrals_of(flagship, &["--cycle", "udds", "--backward"]);
    for arg in [tabs.as_str(), named_arg.as_str()] {
        let got = integrals_of(flagship, &["--cycle", arg, "--backward"]);
        agree(arg, &got, &reference);
    }
}

#[test]
fn columns_that_cannot_be_found_are_a_usage_error_that_lists_the_headers() {
    let path = temp("unknown-columns.csv");
    std::fs::write(&path, "a,b\n0,0\n1,1\n").unwrap();
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        &path,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("(its columns: `a`, `b`)"), "{err}");
    assert!(err.contains(":time=t[s],speed=v[km/h]"), "{err}");
    let named = format!("{path}:time=a[s],speed=c[m/s]");
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        &named,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("no column `c`"), "{err}");
    let (code, _, err) = shhs(&[
        "simulate",
        "models/examples/hydrostatic-udds.shhs",
        "--cycle",
        &format!("{path}:time=a[m],speed=b[m/s]"),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("not a unit of"), "{err}");
}

#[test]
fn a_cycle_that_ends_where_the_run_starts_asks_for_an_end() {
    // One sample at 0 s, or samples that end before 0: the run would be of no time (or of
    // negative time), which was reported as complete.
    for (name, text) in [
        ("one-row.csv", "t,v\n0,1\n"),
        ("ends-early.csv", "t,v\n-5,0\n-1,1\n"),
    ] {
        let path = temp(name);
        std::fs::write(&path, text).unwrap();
        let cycle = format!("{path}:time=t[s],speed=v[m/s]");
        let model = "models/examples/hydrostatic-udds.shhs";
        let (code, out, err) = shhs(&["simulate", model, "--cycle", &cycle]);
        assert_eq!(code, 2, "{name}: {out}{err}");
        assert!(err.contains("give --t-end"), "{name}: {err}");
        let sweep_out = temp(&format!("{name}.sweep.csv"));
        let (code, _, err) = shhs(&[
            "sweep",
            "models/shhs.shhs",
            "--cycle",
            &cycle,
            "--var",
            "V_a=10L..12L:2L",
            "-o",
            &sweep_out,
        ]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains("give --t-end"), "{name}: {err}");
        let (code, _, err) = shhs(&["simulate", model, "--cycle", &cycle, "--t-end", "5 s"]);
        assert_eq!(code, 0, "{name}: {err}");
    }
}

#[test]
fn a_run_longer_than_its_cycle_says_where_the_cycle_is_held() {
    // The HWFET ends at 765 s; run to the UDDS's 1369 s, it holds its last speed.
    let args = ["simulate", "models/shhs.shhs", "--cycle", "hwfet"];
    let (code, out, err) = shhs(&[&args[..], &["--t-end", "1369s"]].concat());
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("note: `cycle.speed`'s table spans 0 to 765 s of the run's 0 to 1369 s"),
        "{out}"
    );
    let (code, out, err) = shhs(&[&args[..], &["--t-end", "800s", "--format", "json"]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let held = &v["inputs_beyond_their_tables"];
    assert_eq!(
        held,
        &serde_json::json!([{"input": "cycle.speed", "table_s": [0.0, 765.0]}]),
        "{v}"
    );
    // To the cycle's own end: nothing to say.
    let (code, out, err) = shhs(&[&args[..], &["--format", "json"]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        v["inputs_beyond_their_tables"],
        serde_json::json!([]),
        "{v}"
    );
}

/// An ambiguous choice of column is refused and names the candidates (issue 31, item 7):
/// both `speed_kmh` and `speed_mph`, two columns of one name, a key named twice.
#[test]
fn an_ambiguous_column_is_refused_naming_the_candidates() {
    let model = "models/examples/hydrostatic-udds.shhs";
    let run = |cycle: &str| shhs(&["simulate", model, "--cycle", cycle]);
    let both = temp("both-speeds.csv");
    std::fs::write(&both, "time_s,speed_kmh,speed_mph\n0,0,0\n1,1.609344,1\n").unwrap();
    let (code, _, err) = run(&both);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("2 columns could be the speed: `speed_kmh` and `speed_mph`"),
        "{err}"
    );
    // Named, it runs.
    let (code, _, err) = run(&format!("{both}:speed=speed_mph[mph]"));
    assert_eq!(code, 0, "{err}");
    let twice = temp("twice-named.csv");
    std::fs::write(&twice, "t,v,v\n0,0,0\n1,1,2\n").unwrap();
    let (code, _, err) = run(&format!("{twice}:time=t[s],speed=v[m/s]"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("2 columns are named `v`"), "{err}");
    let (code, _, err) = run(&format!("{twice}:time=t[s],speed=v[m/s],speed=t[m/s]"));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("`speed` is named twice"), "{err}");
    // A model's own table with two columns of the name it reads: a model error.
    let dir = temp("twice-model");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        format!("{dir}/ramp.csv"),
        "time,speed,speed\n0,0,0\n1,1,2\n",
    )
    .unwrap();
    let text = std::fs::read_to_string("tests/models/sized-cart.shhs").unwrap();
    std::fs::write(format!("{dir}/cart.shhs"), text).unwrap();
    let (code, _, err) = shhs(&["check", &format!("{dir}/cart.shhs")]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("has 2 columns named `speed` (columns 2, 3)"),
        "{err}"
    );
}
