//! Native code and integration: the JIT against the reference interpreter, and
//! simulations against closed-form solutions.

use crate::models::{state_space, state_space_with};
use crate::rng::Rng;
use crate::shhs;
use crate::shhs_files;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Simulation};
use shhs_compiler::interp::Interp;
use shhs_compiler::Overrides;
use shhs_runtime::{integrate, Method, Options, System};

fn compiled(path: &str) -> CompiledModel {
    compiled_with(path, &Overrides::default())
}

fn compiled_with(path: &str, overrides: &Overrides) -> CompiledModel {
    let ss = state_space_with(path, overrides);
    // With every parameter's sensitivities, so that their code is compiled and run too.
    let all = (0..ss.params.len()).collect();
    CompiledModel::new(
        &ss,
        &CompileOptions {
            sensitivities: all,
            verify: true,
        },
    )
    .unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

/// Oil volumes held quasi-static: the runs below check these models too.
fn quasi_static_cases() -> Vec<(String, Overrides)> {
    let qs = |names: &[&str]| Overrides {
        quasi_static: names.iter().map(|n| n.to_string()).collect(),
        ..Overrides::default()
    };
    vec![
        ("models/shhs.shhs".into(), qs(&["*.oil"])),
        ("tests/models/pump-line.shhs".into(), qs(&["line_oil"])),
        (
            "tests/models/four-way-junction.shhs".into(),
            qs(&["pump_side", "motor_side"]),
        ),
    ]
}

/// JIT and interpreter agree to 1e-12 relative at 1,000 random points, for every model
/// (and those with quasi-static storages): right-hand side, outputs and Jacobian.
#[test]
fn jit_agrees_with_the_interpreter() {
    let mut files = shhs_files("models/examples");
    files.extend(shhs_files("models"));
    files.extend(shhs_files("tests/models"));
    let mut cases: Vec<(String, Overrides)> = files
        .into_iter()
        .map(|f| (f, Overrides::default()))
        .collect();
    cases.extend(quasi_static_cases());
    for (path, overrides) in cases {
        let model = compiled_with(&path, &overrides);
        let ss = &model.ss;
        let mut interp = Interp::new(ss);
        let mut rng = Rng::new(7);
        let (nx, nu) = (ss.states.len(), ss.inputs.len());
        let scale: Vec<f64> = interp
            .initial(&interp.params())
            .iter()
            .map(|v| v.abs().max(1e-6))
            .collect();
        let mut worst = 0.0f64;
        for _ in 0..1000 {
            let p: Vec<f64> = ss
                .params
                .iter()
                .map(|q| q.value * rng.range(0.8, 1.25))
                .collect();
            let x: Vec<f64> = scale.iter().map(|s| s * rng.range(-1.0, 1.0)).collect();
            let u: Vec<f64> = (0..nu).map(|_| rng.range(0.0, 20.0)).collect();
            let t = rng.range(0.0, 100.0);
            // The compiled functions read the parameters' derived values after them.
            let pj = model.params(&p);
            let mut a = vec![0.0; nx];
            let mut b = vec![0.0; nx];
            interp.rhs(t, &x, &p, &u, &mut a).unwrap();
            // The compiled code with the interpreter's unknowns: the same point exactly.
            let z = interp.z.clone();
            model.fns.rhs.call(t, &x, &pj, &u, &z, &mut b);
            for i in 0..nx {
                worst = worst.max(rel(a[i], b[i]));
            }
            // `outputs` solves the unknowns again; compare at the point it used.
            let oi = interp.outputs(t, &x, &p, &u).unwrap();
            let z = interp.z.clone();
            let mut oj = vec![0.0; oi.len()];
            model.fns.outputs.call(t, &x, &pj, &u, &z, &mut oj);
            for (i, j) in oi.iter().zip(&oj) {
                worst = worst.max(rel(*i, *j));
            }
            let ji = interp.jacobian(t, &x, &p, &u).unwrap();
            let mut jj = vec![0.0; nx * nx];
            model.fns.dfdx.call(t, &x, &pj, &u, &z, &mut jj);
            if z.is_empty() {
                for c in 0..nx {
                    for r in 0..nx {
                        worst = worst.max(rel(ji[(r, c)], jj[r + nx * c]));
                    }
                }
            }
        }
        assert!(
            worst <= 1e-12,
            "{path}: JIT and interpreter differ by {worst:e}"
        );
    }
}

/// The compiled simulation, solving its own unknowns, matches the interpreter.
#[test]
fn compiled_newton_matches_the_interpreter() {
    let mut cases: Vec<(String, Overrides)> = [
        "tests/models/four-way-junction.shhs",
        "tests/models/orifices-in-series.shhs",
    ]
    .into_iter()
    .map(|p| (p.to_string(), Overrides::default()))
    .collect();
    cases.extend(quasi_static_cases().into_iter().skip(1));
    for (path, overrides) in cases {
        let path = path.as_str();
        let model = compiled_with(path, &overrides);
        let ss = &model.ss;
        let mut interp = Interp::new(ss);
        let mut sim = Simulation::new(&model, vec![]).unwrap();
        let x0 = sim.initial();
        let p = interp.params();
        let mut rng = Rng::new(3);
        for _ in 0..200 {
            let x: Vec<f64> = x0
                .iter()
                .map(|v| (v.abs().max(1e-5)) * rng.range(0.2, 1.0))
                .collect();
            let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
            interp.rhs(0.0, &x, &p, &[], &mut a).unwrap();
            sim.rhs(0.0, &x, &mut b).unwrap();
            for i in 0..x.len() {
                assert!(rel(a[i], b[i]) <= 1e-9, "{path}: {} vs {}", a[i], b[i]);
            }
        }
    }
}

fn run(path: &str, t_end: f64, method: Method, rtol: f64) -> (CompiledModel, Vec<f64>) {
    let model = compiled(path);
    let x = {
        let mut sim = Simulation::new(&model, vec![]).unwrap();
        let mut x = sim.initial();
        let o = Options {
            method,
            rtol,
            atol: 1e-14,
            ..Options::default()
        };
        integrate(&mut sim, 0.0, t_end, &mut x, &o, &mut |_, _| {})
            .unwrap_or_else(|f| panic!("{path}: {f}"));
        x
    };
    (model, x)
}

fn state(model: &CompiledModel, name: &str) -> usize {
    model.ss.states.iter().position(|s| s.name == name).unwrap()
}

const METHODS: [Method; 2] = [Method::Rodas4, Method::Dopri5];

#[test]
fn rc_decays_as_the_exponential() {
    for m in METHODS {
        let (model, x) = run("models/examples/rc.shhs", 10.0, m, 1e-8);
        let exact = (-10.0f64 / 2.0).exp();
        let q = x[state(&model, "cap.q")];
        assert!(rel(q, exact) <= 1e-6, "{m:?}: q(10) = {q}, exact {exact}");
        // The heat is the capacitor's lost energy.
        let heat = x[state(&model, "E_heat")];
        let lost = 0.5 * (1.0 - exact * exact);
        assert!(rel(heat, lost) <= 1e-6, "{m:?}: heat {heat}, lost {lost}");
    }
}

/// A spring against viscous and Coulomb friction, no mass: the friction law, inverted for
/// the velocity, holds sign(f) and must be solved by Newton, never "symbolically" with the
/// sign at zero, which lost the Coulomb force (the spring ran to 0.0067 m, not 0.205 m).
#[test]
fn coulomb_friction_keeps_its_force_when_its_law_is_inverted() {
    let path = "tests/regressions/coulomb-slides.shhs";
    let ss = state_space(path);
    assert_eq!(ss.blocks.len(), 1, "{ss}");
    assert!(!ss.blocks[0].linear && ss.blocks[0].jumps, "{ss}");
    assert!(
        ss.to_string().contains("nonlinear, Newton iteration"),
        "{ss}"
    );
    for m in [Method::Rodas4, Method::Dopri5, Method::Bdf] {
        let (model, x) = run(path, 0.5, m, 1e-8);
        let exact = 0.2 + 0.8 * (-5.0f64).exp();
        let q = x[state(&model, "k.q")];
        assert!(rel(q, exact) <= 1e-5, "{m:?}: x(0.5) = {q}, exact {exact}");
    }
}

/// Structural linearity: the terms that made the old test (∂r/∂z free of z) say "linear".
#[test]
fn linearity_in_an_unknown_is_decided_by_structure() {
    use shhs_compiler::dag::{Bin, Dag, Node, Un};
    use shhs_compiler::units::Dim;
    let mut dag = Dag::default();
    let z = dag.leaf(Node::Unknown(0), Dim::NONE);
    let p = dag.leaf(Node::Param(0), Dim::NONE);
    let is_z = |n: Node| n == Node::Unknown(0);
    let pz = dag.mul(p, z);
    let lin = dag.add(pz, p);
    assert!(dag.affine_in(&[lin], is_z));
    let sp = dag.un(Un::Sign, p);
    let free = dag.mul(z, sp);
    assert!(
        dag.affine_in(&[free], is_z),
        "a sign of a parameter is a factor"
    );
    for op in [Un::Sign, Un::Step, Un::Abs, Un::Sqrt, Un::Exp] {
        let f = dag.un(op, z);
        let r = dag.add(pz, f);
        assert!(!dag.affine_in(&[r], is_z), "{op:?}(z)");
    }
    for op in [Bin::Min, Bin::Max, Bin::Lt, Bin::Mul, Bin::Div] {
        let f = dag.bin(op, z, pz);
        assert!(!dag.affine_in(&[f], is_z), "{op:?}(z, p·z)");
    }
    let c = dag.bin(Bin::Lt, z, p);
    let s = dag.select(c, p, pz);
    assert!(!dag.affine_in(&[s], is_z), "if z < p …");
    let q = dag.leaf(Node::Param(1), Dim::NONE);
    let c = dag.bin(Bin::Lt, p, q);
    let s = dag.select(c, z, pz);
    assert!(dag.affine_in(&[s], is_z), "if p < q then z else p·z");
}

/// Maps: a 1-D flow map (linear, so the tank's pressure decays as the exponential) and a
/// 2-D map integrated in an energy (bilinear, so E(t) = 7t + 5t² exactly).
#[test]
fn maps_follow_their_closed_forms() {
    for m in METHODS {
        let (model, x) = run("models/examples/maps.shhs", 4.0, m, 1e-8);
        let q = x[state(&model, "tank.q")];
        let exact = 1e6 * 2e-9 * (-4.0f64 / 2.0).exp();
        assert!(rel(q, exact) <= 1e-6, "{m:?}: q(4) = {q}, exact {exact}");
        let e = x[state(&model, "E")];
        assert!(rel(e, 7.0 * 4.0 + 5.0 * 16.0) <= 1e-9, "{m:?}: E(4) = {e}");
    }
}

#[test]
fn mass_spring_damper_step_response() {
    let (m, k, b, f0, ts) = (2.0f64, 200.0f64, 4.0, 10.0, 0.1);
    let wn = (k / m).sqrt();
    let zeta = b / (2.0 * (k * m).sqrt());
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    for method in METHODS {
        for t in [0.7, 2.0] {
            let (model, x) = run("models/examples/msd.shhs", t, method, 1e-8);
            let tau = t - ts;
            let exact = f0 / k
                * (1.0
                    - (-zeta * wn * tau).exp()
                        * ((wd * tau).cos()
                            + zeta / (1.0 - zeta * zeta).sqrt() * (wd * tau).sin()));
            let q = x[state(&model, "spring.q")];
            assert!(
                rel(q, exact) <= 1e-6,
                "{method:?}: x({t}) = {q}, exact {exact}"
            );
        }
    }
}

#[test]
fn series_rlc_step_response() {
    let (v0, r, l, c, ts) = (12.0f64, 10.0f64, 0.05f64, 1e-4f64, 0.01);
    let w0 = 1.0 / (l * c).sqrt();
    let alpha = r / (2.0 * l);
    let wd = (w0 * w0 - alpha * alpha).sqrt();
    for method in METHODS {
        let t = 0.03;
        let (model, x) = run("models/examples/rlc.shhs", t, method, 1e-8);
        let tau = t - ts;
        let vc =
            v0 * (1.0 - (-alpha * tau).exp() * ((wd * tau).cos() + alpha / wd * (wd * tau).sin()));
        let got = x[state(&model, "cap.q")] / c;
        assert!(
            rel(got, vc) <= 1e-6,
            "{method:?}: v_c({t}) = {got}, exact {vc}"
        );
    }
}

#[test]
fn hydrostatic_transmission_reaches_its_steady_state() {
    let (model, x) = run(
        "models/examples/hydrostatic.shhs",
        30.0,
        Method::Rodas4,
        1e-8,
    );
    let p = |n: &str| model.ss.params[model.ss.param_index(n).unwrap()].value;
    let (wp, dp, dm, rl, j, b, tl) = (
        p("w_p"),
        p("D_p"),
        p("D_m"),
        p("R_l"),
        p("J"),
        p("b"),
        p("T_L"),
    );
    let ch = p("V_line") / p("beta");
    let wm = (dp * wp - tl / (dm * rl)) / (dm + b / (dm * rl));
    let pr = (b * wm + tl) / dm;
    let got_w = x[state(&model, "inertia.p")] / j;
    let got_p = x[state(&model, "line.q")] / ch;
    assert!(rel(got_w, wm) <= 1e-6, "ω_m = {got_w}, steady {wm}");
    assert!(rel(got_p, pr) <= 1e-6, "p = {got_p}, steady {pr}");
}

#[test]
fn a_lossless_spring_keeps_its_energy_over_100_periods() {
    for method in METHODS {
        let model = compiled("tests/models/lossless-spring.shhs");
        let mut sim = Simulation::new(&model, vec![]).unwrap();
        let mut x = sim.initial();
        let o = Options {
            method,
            rtol: 1e-10,
            atol: 1e-12,
            ..Options::default()
        };
        integrate(
            &mut sim,
            0.0,
            200.0 * std::f64::consts::PI,
            &mut x,
            &o,
            &mut |_, _| {},
        )
        .unwrap();
        let mut e = [0.0];
        sim.outputs(0.0, &x, &mut e).unwrap();
        assert!(
            (e[0] - 0.5).abs() <= 1e-6,
            "{method:?}: energy {} after 100 periods",
            e[0]
        );
    }
}

/// Scale: a ladder of 1,000 capacitors (1,000 states, a dense 1,000 × 1,000 Jacobian)
/// compiles, agrees with the interpreter, and simulates.
#[test]
fn the_jit_handles_a_thousand_states() {
    use shhs_compiler::{check, MemoryLoader, Overrides};
    let text = shhs::generate::ladder(2000);
    let loader = MemoryLoader::default().with("ladder.shhs", &text);
    let r = check("ladder.shhs", &loader, &Overrides::default()).expect("the ladder checks");
    let ss = shhs_compiler::equations::derive(&r.graph).unwrap_or_else(|_| panic!("derives"));
    assert_eq!(ss.states.len(), 1000);
    let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let mut interp = Interp::new(&ss);
    let p: Vec<f64> = ss.params.iter().map(|q| q.value).collect();
    let mut rng = Rng::new(3);
    let x: Vec<f64> = (0..1000).map(|_| rng.range(-1e-3, 1e-3)).collect();
    let (mut a, mut b) = (vec![0.0; 1000], vec![0.0; 1000]);
    interp.rhs(0.5, &x, &p, &[], &mut a).unwrap();
    model
        .fns
        .rhs
        .call(0.5, &x, &model.params(&p), &[], &[], &mut b);
    for i in 0..1000 {
        assert!(rel(a[i], b[i]) <= 1e-12, "state {i}: {} vs {}", a[i], b[i]);
    }
    let mut sim = Simulation::new(&model, vec![]).unwrap();
    let mut x0 = sim.initial();
    let stats = integrate(
        &mut sim,
        0.0,
        0.01,
        &mut x0,
        &Options::default(),
        &mut |_, _| {},
    )
    .expect("simulates");
    assert!(stats.steps > 0);
    // The source charges the first capacitor first.
    assert!(x0[0] > 0.0, "{:?}", &x0[..3]);
}

#[path = "../../benches/hand/shhs.rs"]
mod hand_shhs;

/// The hand-written series hybrid (the runtime benchmark's reference) computes what the
/// generated code computes, at random states, inputs and unknowns around the cycle's.
#[test]
fn the_hand_written_hybrid_agrees_with_the_jit() {
    let ss = state_space("models/shhs.shhs");
    let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let p: Vec<f64> = ss.params.iter().map(|q| q.value).collect();
    let pj = model.params(&p);
    let hand = hand_shhs::Shhs::new(&ss, &p);
    let mut rng = Rng::new(11);
    let c = 5e-4 / 1.5e9;
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        // Pressures 0–35 MPa in the oil volumes, the accumulator from empty to nearly full,
        // the car from standing to 30 m/s.
        let mut x = vec![0.0; ss.states.len()];
        x[0] = c * rng.range(0.0, 35e6);
        x[1] = c * rng.range(-1e5, 35e6);
        x[2] = 1000.0 * rng.range(0.0, 30.0);
        x[3] = c * rng.range(0.0, 35e6);
        x[4] = rng.range(-1e-4, 9e-3);
        x[5] = rng.range(-3.0, 3.0);
        let v_ref = rng.range(0.0, 30.0);
        let z = [
            rng.range(-1e-4, 1e-3),
            rng.range(0.0, 38e6),
            rng.range(-1e5, 5e6),
            rng.range(-1e-4, 1e-3),
        ];
        let (mut a, mut b) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        hand.rhs(&x, v_ref, &z, &mut a);
        model.fns.rhs.call(0.0, &x, &pj, &[v_ref], &z, &mut b);
        for i in 0..x.len() {
            worst = worst.max(rel(a[i], b[i]));
        }
    }
    assert!(worst <= 1e-12, "hand-written and JIT differ by {worst:e}");
}

/// A switch at a table's sample keeps that sample's row, with every method and with the
/// audit, and time never runs backwards in the rows (issue 31, item 6).
#[test]
fn a_switch_at_a_sample_keeps_the_samples_row() {
    let model = "tests/models/switch-at-a-sample.shhs";
    for extra in [
        &["--method", "bdf"][..],
        &["--method", "rodas4"],
        &["--method", "dopri5"],
        &["--audit"],
    ] {
        let csv = crate::temp("switch-at-a-sample.csv");
        let mut args = vec!["simulate", model, "-o", &csv];
        args.extend(extra);
        let (code, _, err) = shhs(&args);
        assert_eq!(code, 0, "{extra:?}: {err}");
        let (names, rows) = crate::read_csv(&csv);
        let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        assert_eq!(times, [0.0, 1.0, 2.0, 3.0], "{extra:?}");
        let q = names.iter().position(|n| n == "cap.q").unwrap();
        let want = 1.0 - (-1.0f64).exp();
        assert!(
            (rows[3][q] - want).abs() < 1e-4,
            "{extra:?}: {} against {want}",
            rows[3][q]
        );
        let every = crate::temp("switch-every-step.csv");
        let mut args = vec!["simulate", model, "-o", &every, "--every", "step"];
        args.extend(extra);
        assert_eq!(shhs(&args).0, 0);
        let (_, rows) = crate::read_csv(&every);
        assert!(
            rows.windows(2).all(|w| w[0][0] <= w[1][0]),
            "{extra:?}: time ran backwards"
        );
    }
}

/// A model of no states writes its tables' samples, as any other does.
#[test]
fn a_model_of_no_states_writes_its_tables_samples() {
    let csv = crate::temp("no-state.csv");
    let (code, _, err) = shhs(&["simulate", "tests/models/no-state.shhs", "-o", &csv]);
    assert_eq!(code, 0, "{err}");
    let (_, rows) = crate::read_csv(&csv);
    let got: Vec<(f64, f64)> = rows.iter().map(|r| (r[0], r[1])).collect();
    assert_eq!(got, [(0.0, 0.0), (1.0, 0.5), (2.0, 1.0), (3.0, 1.5)]);
}
