//! The commands' library: a model loaded, compiled once and run several times, as the
//! Python package will; every failure one `Error` with the exit code the command line
//! gives for it.

use crate::shhs;
use shhs::error::{Error, EXIT_MODEL, EXIT_NUMERICAL, EXIT_USAGE};
use shhs::model::{self, LoadOptions};
use shhs::simulate::{run_compiled, Request};
use shhs_compiler::codegen::{CompileOptions, CompiledModel};
use shhs_runtime::{Method, Options};

fn request(method: Method) -> Request {
    Request {
        plot: None,
        cycle: None,
        audit: false,
        t_end: Some(2.0),
        options: Options {
            method,
            rtol: 1e-10,
            atol: 1e-14,
            ..Options::default()
        },
        ..Request::default()
    }
}

/// One compilation, runs with different resistances: each the closed form
/// v = v0·exp(−t/RC), and the run after the override as if the override had been given
/// when loading (`--set R=…`).
#[test]
fn a_model_compiled_once_runs_with_parameters_set_per_run() {
    let r = model::load("models/examples/rc.shhs", &LoadOptions::default()).unwrap();
    let ss = model::derive(&r, false).unwrap();
    let compiled = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let v = ss.outputs.iter().position(|o| o.name == "v").unwrap();
    for resistance in [2.0, 0.5, 8.0] {
        let set = [("R".to_string(), resistance)];
        let (o, _, _) = run_compiled(&ss, &compiled, &request(Method::Rodas4), &set).unwrap();
        assert!(o.failure.is_none());
        let last = *o.outputs[v].last().unwrap();
        let exact = (-2.0 / resistance).exp();
        assert!(
            (last - exact).abs() < 1e-8,
            "R = {resistance}: {last} vs {exact}"
        );
    }
    let loaded = LoadOptions {
        set: vec!["R=0.5ohm".into()],
        ..LoadOptions::default()
    };
    let ss2 = model::derive(
        &model::load("models/examples/rc.shhs", &loaded).unwrap(),
        false,
    )
    .unwrap();
    let (a, _, _) = shhs::simulate::run(&ss2, &request(Method::Rodas4)).unwrap();
    let set = [("R".to_string(), 0.5)];
    let (b, _, _) = run_compiled(&ss, &compiled, &request(Method::Rodas4), &set).unwrap();
    assert_eq!(a.final_x, b.final_x);
}

/// Each kind of failure is its variant, with the command line's exit code.
#[test]
fn failures_are_typed_with_their_exit_codes() {
    let missing = model::load("models/nothing-here.shhs", &LoadOptions::default())
        .err()
        .expect("an error");
    assert!(matches!(missing, Error::Usage(_)), "{missing:?}");
    assert_eq!(missing.exit_code(), EXIT_USAGE);

    let broken = model::load(
        "tests/errors/follow-demand-range.shhs",
        &LoadOptions::default(),
    )
    .err()
    .expect("an error");
    let Error::Diagnostics { failure, usage, .. } = &broken else {
        panic!("{broken:?}")
    };
    assert!(!usage && failure.diagnostics.len() == 2);
    assert_eq!(broken.exit_code(), EXIT_MODEL);
    assert!(broken.to_string().starts_with("2 errors in tests/errors/"));
    assert!(broken.render(false).contains("shhs::bad-follow"));

    let wrong_set = LoadOptions {
        set: vec!["Q=4".into()],
        ..LoadOptions::default()
    };
    let e = model::load("models/examples/rc.shhs", &wrong_set)
        .err()
        .expect("an error");
    assert!(matches!(e, Error::Diagnostics { usage: true, .. }) && e.exit_code() == EXIT_USAGE);

    // An option the integrator cannot carry out: refused before the run, a usage error.
    let r = model::load("models/examples/rc.shhs", &LoadOptions::default()).unwrap();
    let ss = model::derive(&r, false).unwrap();
    let compiled = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let mut fixed = request(Method::Bdf);
    fixed.options.fixed_step = Some(0.1);
    let e = run_compiled(&ss, &compiled, &fixed, &[])
        .err()
        .expect("an error");
    assert_eq!(
        e.to_string(),
        "bdf takes no fixed step; use rodas4 or dopri5"
    );
    assert_eq!(e.exit_code(), EXIT_USAGE);
    let e = run_compiled(
        &ss,
        &compiled,
        &request(Method::Rodas4),
        &[("Q".into(), 1.0)],
    )
    .err()
    .expect("an error");
    assert_eq!(e.exit_code(), EXIT_USAGE, "{e}");
}

/// `compare` prints its table with the failed run's row, then says on stderr that a run
/// failed, and exits 3; the run that did not fail is in the table whole.
#[test]
fn compare_says_when_a_run_failed() {
    let (code, out, err) = shhs(&[
        "compare",
        "tests/models/blow-up-on-a-cycle.shhs",
        "tests/models/backward-cart.shhs",
        "--cycle",
        "tests/models/ramp.csv",
    ]);
    assert_eq!(code, EXIT_NUMERICAL, "{out}\n{err}");
    assert!(
        err.contains("error: 1 run of 2 failed: the table says where"),
        "{err}"
    );
    assert!(
        out.contains("BlowUpOnACycle") && out.contains("Cart"),
        "{out}"
    );
    assert!(
        out.contains("stopped: the step size underflowed at t = 0.99"),
        "{out}"
    );
}
