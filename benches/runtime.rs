//! Speed of the generated code and the integrators, reported as ratios measured in one
//! run: the right-hand side per call for the JIT, the reference interpreter and the same
//! equations written by hand in Rust; text → compiled model; a 1,369 s UDDS simulation.
//! Targets: JIT ≤ 1.25× hand-written, ≥ 20× faster than the interpreter.

use criterion::{black_box, criterion_group, Criterion};
use shhs::FsLoader;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Series, Simulation};
use shhs_compiler::equations::{derive, StateSpace};
use shhs_compiler::interp::Interp;
use shhs_compiler::{check, Overrides};
use shhs_runtime::{integrate, Method, Options, Stats};

#[path = "hand/shhs.rs"]
mod hand_shhs;

fn state_space(path: &str) -> StateSpace {
    state_space_with(path, &Overrides::default())
}

fn state_space_with(path: &str, overrides: &Overrides) -> StateSpace {
    let r = check(path, &FsLoader, overrides).unwrap_or_else(|f| panic!("{f:?}"));
    derive(&r.graph).unwrap_or_else(|_| panic!("{path} derives"))
}

/// The hydrostatic transmission's equations, by hand (states: line.q, inertia.p, E_in).
struct Hand {
    w_p: usize,
    d_p: usize,
    d_m: usize,
    v: usize,
    beta: usize,
    r_l: usize,
    j: usize,
    b: usize,
    t_l: usize,
}

impl Hand {
    fn new(ss: &StateSpace) -> Hand {
        let i = |n: &str| ss.param_index(n).unwrap();
        Hand {
            w_p: i("w_p"),
            d_p: i("D_p"),
            d_m: i("D_m"),
            v: i("V_line"),
            beta: i("beta"),
            r_l: i("R_l"),
            j: i("J"),
            b: i("b"),
            t_l: i("T_L"),
        }
    }
    #[inline(never)]
    fn rhs(&self, x: &[f64], p: &[f64], dx: &mut [f64]) {
        let pr = x[0] / (p[self.v] / p[self.beta]);
        let w = x[1] / p[self.j];
        dx[0] = p[self.d_p] * p[self.w_p] - pr / p[self.r_l] - p[self.d_m] * w;
        dx[1] = p[self.d_m] * pr - p[self.b] * w - p[self.t_l];
        dx[2] = (p[self.w_p] * p[self.d_p] * pr).max(0.0);
    }
}

fn rhs(c: &mut Criterion) {
    let path = "models/examples/hydrostatic.shhs";
    let ss = state_space(path);
    let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let mut interp = Interp::new(&ss);
    let hand = Hand::new(&ss);
    let p: Vec<f64> = ss.params.iter().map(|q| q.value).collect();
    // The JIT's parameter argument: the parameters and their derived values.
    let pj = model.params(&p);
    let x = [3e-6, 5.0, 0.0];
    let mut dx = [0.0; 3];
    // The three agree before they are timed.
    let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
    hand.rhs(&x, &p, &mut a);
    model.fns.rhs.call(0.0, &x, &pj, &[], &[], &mut b);
    assert!(
        a.iter()
            .zip(&b)
            .all(|(u, v)| (u - v).abs() <= 1e-12 * u.abs().max(v.abs())),
        "{a:?} vs {b:?}"
    );
    let mut g = c.benchmark_group("rhs_hydrostatic");
    g.bench_function("jit", |bch| {
        bch.iter(|| {
            model
                .fns
                .rhs
                .call(0.0, black_box(&x), black_box(&pj), &[], &[], &mut dx)
        })
    });
    g.bench_function("hand", |bch| {
        bch.iter(|| hand.rhs(black_box(&x), black_box(&p), &mut dx))
    });
    g.bench_function("interp", |bch| {
        bch.iter(|| {
            interp
                .rhs(0.0, black_box(&x), black_box(&p), &[], &mut dx)
                .unwrap()
        })
    });
    g.finish();
}

/// The series hybrid's right-hand side at a point of the UDDS (18 m/s, pressures 20–30
/// MPa), the unknowns as the simulation's Newton iteration leaves them.
fn rhs_shhs(c: &mut Criterion) {
    let ss = state_space("models/shhs.shhs");
    let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let mut interp = Interp::new(&ss);
    let p: Vec<f64> = ss.params.iter().map(|q| q.value).collect();
    let pj = model.params(&p);
    let hand = hand_shhs::Shhs::new(&ss, &p);
    let c_oil = 5e-4 / 1.5e9;
    let mut x = vec![0.0; ss.states.len()];
    x[0] = c_oil * 26e6;
    x[1] = c_oil * 25e6;
    x[2] = 1000.0 * 18.0;
    x[3] = c_oil * 0.2e6;
    x[4] = 4e-3;
    x[5] = 0.3;
    let u = [18.5];
    // The unknowns at this point: the interpreter's Newton solution.
    let mut dx = vec![0.0; x.len()];
    interp.rhs(0.0, &x, &p, &u, &mut dx).unwrap();
    let z = interp.z.clone();
    let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    hand.rhs(&x, u[0], &z, &mut a);
    model.fns.rhs.call(0.0, &x, &pj, &u, &z, &mut b);
    // At a Newton solution the accumulator's in- and outflows nearly cancel, so its
    // derivative agrees to 1e-10 only; the test `the_hand_written_hybrid_agrees_with_the_jit`
    // checks 1e-12 at random points.
    for (u, v) in a.iter().zip(&b) {
        assert!(
            (u - v).abs() <= 1e-9 * u.abs().max(v.abs()),
            "{a:?} vs {b:?}"
        );
    }
    let mut g = c.benchmark_group("rhs_shhs");
    g.bench_function("jit", |bch| {
        bch.iter(|| {
            model
                .fns
                .rhs
                .call(0.0, black_box(&x), black_box(&pj), &u, &z, &mut dx)
        })
    });
    g.bench_function("hand", |bch| {
        bch.iter(|| hand.rhs(black_box(&x), black_box(u[0]), &z, &mut dx))
    });
    // The same function: the unknowns given, not solved.
    g.bench_function("interp", |bch| {
        bch.iter(|| interp.rhs_with(0.0, black_box(&x), black_box(&p), &u, &z, &mut dx))
    });
    g.finish();
}

fn compile(c: &mut Criterion) {
    let mut g = c.benchmark_group("text_to_native");
    g.sample_size(20);
    for path in [
        "models/examples/hydrostatic.shhs",
        "tests/models/modulated.shhs",
        "tests/models/four-way-junction.shhs",
        "models/shhs.shhs",
    ] {
        let name = std::path::Path::new(path)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        g.bench_function(name, |bch| {
            bch.iter(|| {
                let ss = state_space(path);
                CompiledModel::new(&ss, &CompileOptions::default())
                    .unwrap()
                    .lens()
                    .x
            })
        });
    }
    g.finish();
}

/// One UDDS (1,369 s) of a compiled model at rtol 1e-6: a fresh simulation each time.
fn udds_run(model: &CompiledModel, series: &[Series], method: Method) -> Stats {
    let mut sim = Simulation::new(model, series.to_vec()).unwrap();
    let mut x = sim.initial();
    let o = Options {
        method,
        rtol: 1e-6,
        atol: 1e-10,
        ..Options::default()
    };
    integrate(&mut sim, 0.0, 1369.0, &mut x, &o, &mut |_, _| {}).unwrap()
}

fn udds(c: &mut Criterion) {
    let ss = state_space("models/examples/hydrostatic-udds.shhs");
    let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let series = shhs::simulate::load_series(&ss).unwrap();
    let mut g = c.benchmark_group("udds_hydrostatic");
    g.sample_size(20);
    for method in [Method::Rodas4, Method::Dopri5] {
        g.bench_function(method.name(), |bch| {
            bch.iter(|| udds_run(&model, &series, method).steps)
        });
    }
    g.finish();
}

/// Issue 5's benchmark: the series hybrid over the full UDDS at rtol 1e-6, compiled once
/// and re-run (target ≤ 2 ms on one core), with each method's steps, right-hand sides and
/// Jacobians printed.
fn udds_shhs(c: &mut Criterion) {
    let mut g = c.benchmark_group("udds_shhs");
    g.sample_size(10);
    // As written, and with the machines' oil volumes held in equilibrium.
    let qs = Overrides {
        quasi_static: vec!["*.oil".into()],
        ..Overrides::default()
    };
    for (variant, overrides) in [("", Overrides::default()), ("-quasi-static", qs)] {
        let ss = state_space_with("models/shhs.shhs", &overrides);
        let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
        let series = shhs::simulate::load_series(&ss).unwrap();
        for method in [Method::Bdf, Method::Rodas4] {
            let id = format!("{}{variant}", method.name());
            let run = || udds_run(&model, &series, method);
            let s = run();
            println!(
            "udds_shhs/{id}: {} steps ({} rejected), {} right-hand sides, {} Jacobians, {} factorisations",
            s.steps,
            s.rejected,
            s.rhs,
            s.jacobians,
            s.factorizations
        );
            g.bench_function(&id, |bch| bch.iter(|| run().steps));
        }
    }
    g.finish();
}

/// Issue 15's benchmark: each powertrain over the full UDDS, forward (BDF, rtol 1e-6, as
/// `simulate` runs it) and backward (`--backward`: the implicit midpoint rule at the
/// cycle's samples) side by side; and text → compiled backward model.
fn udds_backward(c: &mut Criterion) {
    let mut g = c.benchmark_group("udds_backward");
    g.sample_size(10);
    let backward = Overrides {
        backward: true,
        ..Overrides::default()
    };
    for model in ["shhs", "conventional"] {
        let path = format!("models/{model}.shhs");
        for (mode, overrides, method) in [
            ("forward", Overrides::default(), Method::Bdf),
            ("backward", backward.clone(), Method::Midpoint),
        ] {
            let ss = state_space_with(&path, &overrides);
            let compiled = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
            let series = shhs::simulate::load_series(&ss).unwrap();
            let run = || udds_run(&compiled, &series, method);
            let s = run();
            println!(
                "udds_backward/{model}-{mode}: {} steps, {} right-hand sides, {} Jacobians",
                s.steps, s.rhs, s.jacobians
            );
            g.bench_function(format!("{model}-{mode}"), |bch| bch.iter(|| run().steps));
        }
    }
    g.bench_function("text_to_native-shhs-backward", |bch| {
        bch.iter(|| {
            let ss = state_space_with("models/shhs.shhs", &backward);
            CompiledModel::new(&ss, &CompileOptions::default())
                .unwrap()
                .lens()
                .x
        })
    });
    g.finish();
}

criterion_group!(
    benches,
    rhs,
    rhs_shhs,
    compile,
    udds,
    udds_shhs,
    udds_backward
);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    let m = |group: &str, id: &str| -> Option<f64> {
        let text =
            std::fs::read_to_string(format!("target/criterion/{group}/{id}/new/estimates.json"))
                .ok()?;
        let rest = &text[text.find("\"mean\"")?..];
        let p = rest.find("\"point_estimate\":")? + "\"point_estimate\":".len();
        rest[p..].split([',', '}']).next()?.trim().parse().ok()
    };
    if let (Some(j), Some(h), Some(i)) = (
        m("rhs_hydrostatic", "jit"),
        m("rhs_hydrostatic", "hand"),
        m("rhs_hydrostatic", "interp"),
    ) {
        println!("rhs (hydrostatic): JIT = {:.2}× hand-written (target ≤ 1.25×); interpreter = {:.1}× JIT (target ≥ 20×)", j / h, i / j);
    }
    if let (Some(j), Some(h), Some(i)) = (
        m("rhs_shhs", "jit"),
        m("rhs_shhs", "hand"),
        m("rhs_shhs", "interp"),
    ) {
        println!("rhs (series hybrid): JIT = {:.2}× hand-written (target ≤ 1.25×); interpreter = {:.1}× JIT (target ≥ 20×)", j / h, i / j);
    }
    for method in ["bdf", "rodas4", "bdf-quasi-static", "rodas4-quasi-static"] {
        if let Some(t) = m("udds_shhs", method) {
            println!(
                "series hybrid, full UDDS with {method}: {:.0} ms ({:.0}× the 2 ms target)",
                t * 1e-6,
                t * 1e-6 / 2.0
            );
        }
    }
    for model in ["shhs", "conventional"] {
        if let (Some(f), Some(b)) = (
            m("udds_backward", &format!("{model}-forward")),
            m("udds_backward", &format!("{model}-backward")),
        ) {
            println!(
                "{model}, full UDDS: backward {:.2} ms, forward {:.1} ms ({:.0}× faster; target ≤ 2 ms backward)",
                b * 1e-6,
                f * 1e-6,
                f / b
            );
        }
    }
    if let Some(t) = m("udds_backward", "text_to_native-shhs-backward") {
        println!(
            "text → native backward model (series hybrid): {:.1} ms (target ≤ 20 ms)",
            t * 1e-6
        );
    }
    if let Some(t) = m("text_to_native", "shhs") {
        println!(
            "text → native code (series hybrid): {:.1} ms (target ≤ 20 ms)",
            t * 1e-6
        );
    }
}
