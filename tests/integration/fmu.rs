//! `shhs fmu`'s parts that need no importer: the model description, the bundle of the
//! model's files and its reading back, and the export's refusals. FMPy checks and runs
//! the units themselves (`python/tests/test_fmu.py`).

use crate::temp;
use shhs::fmu::bundle::{Bundle, MANIFEST};
use shhs::fmu::description::{self, Kind, Version};
use shhs::model::LoadOptions;

/// The RLC's description: its parameters tunable with their start values, the states with
/// their nominals and descriptions, each derivative naming its state, the step's event
/// indicator, the units with their base units and display units, the default experiment.
#[test]
fn the_model_description_of_the_rlc() {
    let (xml, _, e) = shhs::fmu::export::describe(
        "models/examples/rlc.shhs",
        Version::Fmi2,
        Kind::Both,
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(e.events, 1);
    insta::assert_snapshot!(xml);
}

/// The same in FMI 3.0: `Float64`s referenced by value reference, the time and the event
/// indicator as variables of their own, the derivative naming its state's value
/// reference, the same units and experiment.
#[test]
fn the_fmi3_model_description_of_the_rlc() {
    let load = LoadOptions::default();
    let describe =
        |v| shhs::fmu::export::describe("models/examples/rlc.shhs", v, Kind::Both, &load);
    let (xml, _, e) = describe(Version::Fmi3).unwrap();
    let (xml2, _, _) = describe(Version::Fmi2).unwrap();
    // One model, one token: the runtime checks either against what it loads.
    let token = |x: &str, attr: &str| {
        let at = x.find(&format!("{attr}=\"")).unwrap() + attr.len() + 2;
        x[at..at + 38].to_string()
    };
    assert_eq!(token(&xml, "instantiationToken"), token(&xml2, "guid"));
    assert_eq!(e.layout.events, 1);
    insta::assert_snapshot!(xml);
}

/// What the export writes into `resources/` reads back as the same bundle, which derives
/// the same model (the same GUID), reading no file outside it.
#[test]
fn a_bundle_read_back_is_the_bundle_written() {
    let o = LoadOptions {
        set: vec!["D_p=12 cc/rev".into()],
        ..LoadOptions::default()
    };
    let (_, b, _) = shhs::fmu::export::describe(
        "models/examples/hydrostatic-udds.shhs",
        Version::Fmi2,
        Kind::Both,
        &o,
    )
    .unwrap();
    // The model and the UDDS table it reads, by the paths the model reads them by.
    let paths: Vec<&str> = b.files.iter().map(|(p, _)| p.as_str()).collect();
    assert_eq!(
        paths,
        [
            "models/examples/hydrostatic-udds.shhs",
            "models/cycles/udds.csv"
        ]
    );
    let dir = std::path::PathBuf::from(temp("bundle/resources"));
    std::fs::create_dir_all(dir.join("shhs/files")).unwrap();
    let manifest = b.manifest();
    std::fs::write(dir.join(MANIFEST), &manifest).unwrap();
    for k in 0..b.files.len() {
        std::fs::write(dir.join(b.resource(k)), &b.files[k].1).unwrap();
    }
    let (read, text) = Bundle::read(&dir).unwrap();
    assert!(
        read == b,
        "the bundle read back differs from the one written"
    );
    assert_eq!(text, manifest);
    let (a, c) = (b.derive(&[]).unwrap(), read.derive(&[]).unwrap());
    assert_eq!(
        description::guid(&manifest, &a),
        description::guid(&text, &c)
    );
    assert_eq!(
        a.params.iter().find(|p| p.name == "D_p").map(|p| p.value),
        Some(12e-6 / (2.0 * std::f64::consts::PI))
    );

    // An edited file is not the model exported (issue 31, item 3: an edited model or
    // table ran and gave other results): refused, naming the file, and so is an edit of
    // the manifest's digest to match, since the GUID digests the manifest.
    let table = dir.join(b.resource(1));
    let edited = b.files[1].1.replacen(",0\n", ",0.5\n", 1);
    assert_ne!(edited, b.files[1].1, "the edit changes the table");
    std::fs::write(&table, &edited).unwrap();
    let e = Bundle::read(&dir).unwrap_err();
    assert!(e.contains("is not the file that was exported"), "{e}");
    assert!(e.contains(&b.resource(1)), "{e}");
    let retold = manifest.replace(
        &shhs::digest::text(&b.files[1].1),
        &shhs::digest::text(&edited),
    );
    std::fs::write(dir.join(MANIFEST), &retold).unwrap();
    let (read, text) = Bundle::read(&dir).unwrap();
    let c = read.derive(&[]).unwrap();
    assert_ne!(
        description::guid(&manifest, &a),
        description::guid(&text, &c)
    );
    std::fs::write(&table, &b.files[1].1).unwrap();

    // A manifest is data: a resource outside `resources/` is refused, not read.
    let hostile = manifest.replace(&b.resource(1), "../../../etc/passwd");
    std::fs::write(dir.join(MANIFEST), hostile).unwrap();
    let e = Bundle::read(&dir).unwrap_err();
    assert!(e.contains("malformed"), "{e}");
}

/// A value the importer gives is checked as the model checks its own.
#[test]
fn an_importers_value_the_model_refuses_is_its_diagnostic() {
    let (_, b, _) = shhs::fmu::export::describe(
        "models/examples/rc.shhs",
        Version::Fmi2,
        Kind::Both,
        &LoadOptions::default(),
    )
    .unwrap();
    let Err(e) = b.derive(&[("C".into(), -1.0)]) else {
        panic!("a negative capacitance derived");
    };
    let e = e.render(false);
    assert!(e.contains("is -1 (SI): it must be positive"), "{e}");
}

fn fmu(args: &[&str], runtime: &str) -> (i32, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_shhs"))
        .arg("fmu")
        .args(args)
        .env(shhs::fmu::export::RUNTIME_ENV, runtime)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_export_refuses_what_it_cannot_do_with_exit_2_and_writes_nothing() {
    let out = temp("refused.fmu");
    let (code, err) = fmu(
        &["models/examples/rc.shhs", "-o", &out],
        "/nonexistent/libshhs_fmu.so",
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("cargo build --release -p shhs-fmu"), "{err}");
    let (code, err) = fmu(
        &["models/examples/rc.shhs", "-o", &out, "--fmi", "4"],
        "/nonexistent",
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("FMI versions are 2 and 3"), "{err}");
    assert!(!std::path::Path::new(&out).exists());
}
