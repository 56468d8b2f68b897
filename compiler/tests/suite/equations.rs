//! Causality and state equations: the listing of every model is snapshotted, and the
//! derived right-hand sides are checked at random points against the textbook equations
//! written here by hand.

use crate::rng::Rng;
use crate::{corpus, shhs_files, stem, text};
use shhs_compiler::equations::{derive, StateSpace};
use shhs_compiler::interp::Interp;
use shhs_compiler::{check, diagnostic, Overrides};

pub fn state_space(path: &str) -> StateSpace {
    state_space_with(path, &Overrides::default())
}

pub fn state_space_with(path: &str, overrides: &Overrides) -> StateSpace {
    let r = check(path, corpus(), overrides).unwrap_or_else(|f| panic!("{path}:\n{f:?}"));
    derive(&r.graph)
        .unwrap_or_else(|d| panic!("{path}: {}", diagnostic::render(&r.sources, &d, false, 100)))
}

#[test]
fn every_model_has_a_stable_equation_listing() {
    let mut files = shhs_files("models/examples");
    files.extend(shhs_files("models"));
    files.extend(shhs_files("tests/models"));
    for path in files {
        let ss = state_space(&path);
        insta::with_settings!({ snapshot_path => "snapshots/equations", prepend_module_to_snapshot => false, omit_expression => true, description => path.clone() }, {
            insta::assert_snapshot!(stem(&path), ss.to_string());
        });
    }
}

#[test]
fn derivatives_have_the_dimension_of_their_state_per_second() {
    let mut files = shhs_files("models/examples");
    files.extend(shhs_files("models"));
    for path in files {
        let ss = state_space(&path);
        for (s, &d) in ss.states.iter().zip(&ss.dxdt) {
            if let Some(dim) = ss.dag.dim(d) {
                let want = s.dim.div(shhs_compiler::units::Dim::new(0, 0, 1, 0));
                assert!(
                    dim.same(want),
                    "{path}: d({})/dt is {dim}, expected {want}",
                    s.name
                );
            }
        }
    }
}

/// A point at which to compare: parameters perturbed around their defaults, states drawn
/// in ±scale.
struct At<'a> {
    ss: &'a StateSpace,
    p: Vec<f64>,
    x: Vec<f64>,
    t: f64,
}

impl At<'_> {
    fn p(&self, name: &str) -> f64 {
        self.p[self
            .ss
            .param_index(name)
            .unwrap_or_else(|| panic!("no parameter {name}"))]
    }
    fn x(&self, name: &str) -> f64 {
        self.x[self.state(name)]
    }
    fn state(&self, name: &str) -> usize {
        self.ss
            .states
            .iter()
            .position(|s| s.name == name)
            .unwrap_or_else(|| panic!("no state {name}"))
    }
}

fn close_to(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + 1e-300
}

/// At `n` random points, the derived dx/dt of each named state equals the hand-written one.
fn agrees(
    path: &str,
    scales: &[(&str, f64)],
    t_range: (f64, f64),
    expected: impl Fn(&At) -> Vec<(&'static str, f64)>,
) {
    agrees_with(
        path,
        &Overrides::default(),
        1e-11,
        scales,
        t_range,
        expected,
    )
}

/// `agrees` for a model checked with `overrides`, to `rel`.
fn agrees_with(
    path: &str,
    overrides: &Overrides,
    rel: f64,
    scales: &[(&str, f64)],
    t_range: (f64, f64),
    expected: impl Fn(&At) -> Vec<(&'static str, f64)>,
) {
    let ss = state_space_with(path, overrides);
    let mut interp = Interp::new(&ss);
    let mut rng = Rng::new(0x5eed ^ path.len() as u64);
    for _ in 0..200 {
        let p: Vec<f64> = ss
            .params
            .iter()
            .map(|q| q.value * rng.range(0.5, 2.0))
            .collect();
        let x: Vec<f64> = ss
            .states
            .iter()
            .map(|s| {
                scales
                    .iter()
                    .find(|(n, _)| *n == s.name)
                    .map_or(1.0, |(_, k)| *k)
                    * rng.range(-1.0, 1.0)
            })
            .collect();
        let t = rng.range(t_range.0, t_range.1);
        let u = vec![0.0; ss.inputs.len()];
        let mut dx = vec![0.0; x.len()];
        interp
            .rhs(t, &x, &p, &u, &mut dx)
            .expect("the unknowns solve");
        let at = At { ss: &ss, p, x, t };
        for (name, want) in expected(&at) {
            let got = dx[at.state(name)];
            assert!(
                close_to(got, want, rel),
                "{path}: d({name})/dt = {got}, by hand {want} at t = {}",
                at.t
            );
        }
    }
}

#[test]
fn rc_discharge() {
    agrees("models/examples/rc.shhs", &[], (0.0, 1.0), |a| {
        let (q, r, c) = (a.x("cap.q"), a.p("R"), a.p("C"));
        vec![("cap.q", -q / (r * c)), ("E_heat", (q / c) * (q / c) / r)]
    });
}

#[test]
fn series_rlc() {
    agrees("models/examples/rlc.shhs", &[], (0.0, 0.02), |a| {
        let (lam, q) = (a.x("ind.p"), a.x("cap.q"));
        let (v0, r, l, c) = (a.p("V0"), a.p("R"), a.p("L"), a.p("C"));
        let v = if a.t - 0.01 >= 0.0 { v0 } else { 0.0 };
        let i = lam / l;
        vec![("ind.p", v - r * i - q / c), ("cap.q", i)]
    });
}

#[test]
fn mass_spring_damper() {
    agrees("models/examples/msd.shhs", &[], (0.0, 0.2), |a| {
        let (p, q) = (a.x("mass.p"), a.x("spring.q"));
        let (m, k, b, f0, ts) = (a.p("m"), a.p("k"), a.p("b"), a.p("F0"), a.p("t_step"));
        let f = if a.t >= ts { f0 } else { 0.0 };
        // dp/dt = F - b·p/m - q/C with C = 1/k;  dq/dt = p/m
        vec![
            ("mass.p", f - b * p / m - q * k),
            ("spring.q", p / m),
            ("E_damper", b * (p / m) * (p / m)),
        ]
    });
}

#[test]
fn dc_motor() {
    agrees(
        "models/examples/dc-motor.shhs",
        &[("armature_l.p", 1e-3), ("rotor.p", 1e-2)],
        (0.0, 1.0),
        |a| {
            let (lam, h) = (a.x("armature_l.p"), a.x("rotor.p"));
            let (v, r, l, k, j, b, tl) = (
                a.p("V"),
                a.p("R_a"),
                a.p("L_a"),
                a.p("k_m"),
                a.p("J"),
                a.p("b"),
                a.p("T_load"),
            );
            let (i, w) = (lam / l, h / j);
            vec![
                ("armature_l.p", v - r * i - k * w),
                ("rotor.p", k * i - b * w - tl),
            ]
        },
    );
}

#[test]
fn two_rigidly_coupled_masses_move_as_one() {
    agrees("models/examples/two-masses.shhs", &[], (0.0, 1.0), |a| {
        let (m1, m2, f) = (a.p("m1"), a.p("m2"), a.p("F0"));
        // a = F/(m1+m2), and mass1 carries m1·a of it.
        vec![("mass1.p", m1 * f / (m1 + m2))]
    });
    let ss = state_space("models/examples/two-masses.shhs");
    assert_eq!(ss.states.len(), 1, "mass2 has no state of its own");
    assert_eq!(ss.eliminated.len(), 1);
}

#[test]
fn capacitor_through_a_resistor_loop() {
    agrees(
        "models/examples/rc-loop.shhs",
        &[("cap.q", 1e-2)],
        (0.0, 1.0),
        |a| {
            let (c, r1, r2, r3) = (a.p("C"), a.p("R1"), a.p("R2"), a.p("R3"));
            let tau = c * (r1 + r2 * r3 / (r2 + r3));
            vec![("cap.q", -a.x("cap.q") / tau)]
        },
    );
    let ss = state_space("models/examples/rc-loop.shhs");
    assert_eq!(ss.loops.len(), 1, "one zero-order loop");
    assert!(ss.unknowns.is_empty(), "solved symbolically");
}

fn hst_by_hand(a: &At, q: &str, h: &str, dp: f64, dm: f64, b: f64) -> Vec<(&'static str, f64)> {
    let _ = (q, h);
    let (wp, v, beta, rl, j, tl) = (
        a.p("w_p"),
        a.p("V_line"),
        a.p("beta"),
        a.p("R_l"),
        a.p("J"),
        a.p("T_L"),
    );
    let (p, w) = (a.x("line.q") / (v / beta), a.x("inertia.p") / j);
    vec![
        ("line.q", dp * wp - p / rl - dm * w),
        ("inertia.p", dm * p - b * w - tl),
    ]
}

#[test]
fn hydrostatic_transmission() {
    agrees(
        "models/examples/hydrostatic.shhs",
        &[("line.q", 1e-5), ("inertia.p", 5.0)],
        (0.0, 1.0),
        |a| hst_by_hand(a, "line.q", "inertia.p", a.p("D_p"), a.p("D_m"), a.p("b")),
    );
}

#[test]
fn hydrostatic_transmission_from_components() {
    agrees(
        "models/examples/hst-components.shhs",
        &[("line.oil.q", 1e-5), ("wheel.inertia.p", 5.0)],
        (0.0, 1.0),
        |a| {
            let (wp, v, beta, rl, j, tl) = (
                a.p("w_p"),
                a.p("line.V"),
                a.p("line.beta"),
                a.p("line.R_leak"),
                a.p("wheel.J"),
                a.p("T_L"),
            );
            let (dp, dm, bm) = (a.p("pump.D"), a.p("motor.D"), a.p("motor.B"));
            let (p, w) = (a.x("line.oil.q") / (v / beta), a.x("wheel.inertia.p") / j);
            vec![
                ("line.oil.q", dp * wp - p / rl - dm * w),
                ("wheel.inertia.p", dm * p - bm * w - tl),
            ]
        },
    );
}

#[test]
fn hydrostatic_steady_state_and_eigenvalues() {
    let ss = state_space("models/examples/hydrostatic.shhs");
    let mut interp = Interp::new(&ss);
    let p = interp.params();
    let v = |n: &str| p[ss.param_index(n).unwrap()];
    let (wp, dp, dm, rl, j, b, tl) = (
        v("w_p"),
        v("D_p"),
        v("D_m"),
        v("R_l"),
        v("J"),
        v("b"),
        v("T_L"),
    );
    let ch = v("V_line") / v("beta");
    let wm = (dp * wp - tl / (dm * rl)) / (dm + b / (dm * rl));
    let pr = (b * wm + tl) / dm;
    let iq = ss.states.iter().position(|s| s.name == "line.q").unwrap();
    let ih = ss
        .states
        .iter()
        .position(|s| s.name == "inertia.p")
        .unwrap();
    let mut x = vec![0.0; ss.states.len()];
    x[iq] = ch * pr;
    x[ih] = j * wm;
    let mut dx = vec![0.0; x.len()];
    interp.rhs(0.0, &x, &p, &[], &mut dx).unwrap();
    // At the steady state both derivatives vanish (relative to the flows and torques in play).
    assert!(dx[iq].abs() <= 1e-12 * dp * wp, "dq/dt = {}", dx[iq]);
    assert!(dx[ih].abs() <= 1e-12 * dm * pr, "dp/dt = {}", dx[ih]);
    // The Jacobian's eigenvalues are the roots of s² + (1/(R_l·C_h) + b/J)·s + (D_m² + b/R_l)/(J·C_h).
    let jac = interp.jacobian(0.0, &x, &p, &[]).unwrap();
    let sub = nalgebra::Matrix2::new(jac[(iq, iq)], jac[(iq, ih)], jac[(ih, iq)], jac[(ih, ih)]);
    let (a1, a0) = (1.0 / (rl * ch) + b / j, (dm * dm + b / rl) / (j * ch));
    let disc = nalgebra::Complex::new(a1 * a1 - 4.0 * a0, 0.0).sqrt();
    let roots = [(-a1 + disc.re) / 2.0, (-a1 - disc.re) / 2.0];
    let im = disc.im / 2.0;
    let eig = sub.complex_eigenvalues();
    for e in eig.iter() {
        let ok = roots.iter().any(|&r| (e.re - r).abs() <= 1e-9 * a1)
            && (e.im.abs() - im.abs()).abs() <= 1e-9 * im.abs().max(a1);
        assert!(ok, "eigenvalue {e} not among -{a1}/2 ± {}i", im);
    }
}

/// Causality conflicts and dependent storages that cannot be eliminated are diagnosed,
/// naming the elements and suggesting the fix.
#[test]
fn causality_problems_are_diagnosed() {
    for path in shhs_files("tests/errors-equations") {
        let input = text(&path).to_string();
        let r = check(&path, corpus(), &Overrides::default())
            .unwrap_or_else(|f| panic!("{path}:\n{f:?}"));
        let diags = match derive(&r.graph) {
            Ok(_) => panic!("{path}: equations should not derive"),
            Err(d) => d,
        };
        let text = diagnostic::render(&r.sources, &diags, false, 100);
        insta::with_settings!({ snapshot_path => "snapshots/errors-equations", prepend_module_to_snapshot => false, omit_expression => true, description => input }, {
            insta::assert_snapshot!(stem(&path), text);
        });
    }
}

#[test]
fn parallel_capacitors_share_one_state() {
    agrees(
        "tests/models/parallel-capacitors.shhs",
        &[],
        (0.0, 1.0),
        |a| {
            let (i0, c1, c2) = (a.p("I0"), a.p("C1"), a.p("C2"));
            // The charge of c1 grows with its share of the current: c1/(c1+c2).
            vec![("c1.q", i0 * c1 / (c1 + c2))]
        },
    );
    let ss = state_space("tests/models/parallel-capacitors.shhs");
    assert_eq!(ss.states.len(), 1);
    assert_eq!(ss.eliminated.len(), 1);
}

#[test]
fn inertias_through_a_gear_become_one() {
    agrees(
        "tests/models/masses-through-gear.shhs",
        &[],
        (0.0, 1.0),
        |a| {
            let (t, j1, j2, n) = (a.p("T"), a.p("J1"), a.p("J2"), a.p("n"));
            // dw1/dt = T / (J1 + J2/n²), and j1 carries J1 of it.
            vec![("j1.p", j1 * t / (j1 + j2 / (n * n)))]
        },
    );
}

/// Bisection on a decreasing function; the reference the Newton blocks are checked against.
fn root(mut lo: f64, mut hi: f64, h: impl Fn(f64) -> f64) -> f64 {
    assert!(
        h(lo) >= 0.0 && h(hi) <= 0.0,
        "no sign change in [{lo}, {hi}]"
    );
    for _ in 0..300 {
        let mid = 0.5 * (lo + hi);
        if h(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

fn sqrt_reg(x: f64, x0: f64) -> f64 {
    x / (x * x + x0 * x0).sqrt().sqrt()
}
fn smooth_step(x: f64, w: f64) -> f64 {
    0.5 * (1.0 + (x / w).tanh())
}

#[test]
fn two_nonlinear_resistors_in_series() {
    let path = "tests/models/orifices-in-series.shhs";
    agrees(
        path,
        &[("tank1.q", 4e-2), ("tank2.q", 8e-2)],
        (0.0, 1.0),
        |a| {
            let (p1, p2) = (a.x("tank1.q") / a.p("C1"), a.x("tank2.q") / a.p("C2"));
            let (cd, area, rho, dpl) = (a.p("Cd"), a.p("A"), a.p("rho"), a.p("dp_lin"));
            let (g, gl, pc) = (a.p("G"), a.p("G_leak"), a.p("p_crack"));
            let orifice = |e: f64| cd * area * sqrt_reg(2.0 * e / rho, 2.0 * dpl / rho);
            let check = |e: f64| g * (e - pc) * smooth_step(e - pc, 0.2e5) + gl * e;
            let d = p1 - p2;
            let span = d.abs() + 1e8;
            let eo = root(-span, span, |eo| check(d - eo) - orifice(eo));
            let f = orifice(eo);
            vec![("tank1.q", -f), ("tank2.q", f)]
        },
    );
}

#[test]
fn four_way_junction_without_storage() {
    agrees(
        "tests/models/four-way-junction.shhs",
        &[
            ("pump_side.q", 3e-5),
            ("accumulator.q", 3e-2),
            ("motor_side.q", 6e-5),
        ],
        (0.0, 1.0),
        |a| {
            let pm = a.x("pump_side.q") / a.p("C_p");
            let pa = a.x("accumulator.q") / a.p("C_a");
            let pt = a.x("motor_side.q") / a.p("C_m");
            let (r1, r2, cd, av, rho) =
                (a.p("R_h1"), a.p("R_h2"), a.p("Cd"), a.p("A_v"), a.p("rho"));
            let (pset, go, gc) = (a.p("p_set"), a.p("G_open"), a.p("G_closed"));
            let valve = |e: f64| cd * av * sqrt_reg(2.0 * e / rho, 2.0 * 1e5 / rho);
            let relief = |e: f64| go * (e - pset) * smooth_step(e - pset, 1e5) + gc * e;
            let balance = |p2: f64| (pm - p2) / r1 + valve(pa - p2) - relief(p2) - (p2 - pt) / r2;
            let p2 = root(-1e9, 1e9, balance);
            vec![
                ("pump_side.q", -(pm - p2) / r1),
                ("accumulator.q", -valve(pa - p2)),
                ("motor_side.q", (p2 - pt) / r2),
            ]
        },
    );
}

/// The four-way junction with its pump-side and motor-side oil volumes quasi-static:
/// no flow may enter either, so both hoses carry none, the junction's pressure is where
/// the accumulator valve's flow equals the relief valve's, and the accumulator is the one
/// state left, draining through the relief valve.
#[test]
fn quasi_static_oil_volumes_pass_no_flow() {
    let path = "tests/models/four-way-junction.shhs";
    let qs = Overrides {
        quasi_static: vec!["pump_side".into(), "motor_side".into()],
        ..Overrides::default()
    };
    let ss = state_space_with(path, &qs);
    let names: Vec<&str> = ss.states.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["accumulator.q"]);
    assert_eq!(ss.quasi_static.len(), 2);
    // To 1e-9: the junction's pressure is now a Newton unknown (corrections stop at 1e-10
    // of its size), and the valve's small pressure drop magnifies its error.
    agrees_with(
        path,
        &qs,
        1e-9,
        &[("accumulator.q", 3e-2)],
        (0.0, 1.0),
        |a| {
            let pa = a.x("accumulator.q") / a.p("C_a");
            let (cd, av, rho) = (a.p("Cd"), a.p("A_v"), a.p("rho"));
            let (pset, go, gc) = (a.p("p_set"), a.p("G_open"), a.p("G_closed"));
            let valve = |e: f64| cd * av * sqrt_reg(2.0 * e / rho, 2.0 * 1e5 / rho);
            let relief = |e: f64| go * (e - pset) * smooth_step(e - pset, 1e5) + gc * e;
            let p2 = root(-1e9, 1e9, |p2| valve(pa - p2) - relief(p2));
            vec![("accumulator.q", -valve(pa - p2))]
        },
    );
    insta::with_settings!({ snapshot_path => "snapshots/equations", prepend_module_to_snapshot => false, omit_expression => true, description => "four-way-junction.shhs --quasi-static pump_side,motor_side" }, {
        insta::assert_snapshot!("four-way-junction-quasi-static", ss.to_string());
    });
}

/// The Jacobian (symbolic partials, unknowns eliminated by the implicit function theorem)
/// against central differences of the right-hand side.
#[test]
fn jacobians_match_finite_differences() {
    for (path, scale) in [
        (
            "tests/models/four-way-junction.shhs",
            vec![3e-5, 3e-2, 6e-5],
        ),
        ("tests/models/orifices-in-series.shhs", vec![4e-2, 8e-2]),
        ("models/examples/two-masses.shhs", vec![1.0]),
        ("models/examples/dc-motor.shhs", vec![1e-3, 1e-2]),
    ] {
        let ss = state_space(path);
        let mut interp = Interp::new(&ss);
        let p = interp.params();
        let mut rng = Rng::new(42);
        for _ in 0..20 {
            let x: Vec<f64> = scale.iter().map(|s| s * rng.range(0.2, 1.0)).collect();
            let jac = interp.jacobian(0.3, &x, &p, &[]).unwrap();
            for j in 0..x.len() {
                let h = 1e-6 * x[j].abs().max(1e-12);
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[j] += h;
                xm[j] -= h;
                let (mut fp, mut fm) = (vec![0.0; x.len()], vec![0.0; x.len()]);
                interp.rhs(0.3, &xp, &p, &[], &mut fp).unwrap();
                interp.rhs(0.3, &xm, &p, &[], &mut fm).unwrap();
                for i in 0..x.len() {
                    let fd = (fp[i] - fm[i]) / (2.0 * h);
                    let tol = 1e-5 * (fd.abs().max(jac[(i, j)].abs()))
                        + 1e-9
                            * (0..x.len())
                                .map(|k| jac[(i, k)].abs() * scale[k] / scale[j])
                                .fold(0.0, f64::max);
                    assert!(
                        (fd - jac[(i, j)]).abs() <= tol,
                        "{path}: ∂f{i}/∂x{j} = {} but differences give {fd}",
                        jac[(i, j)]
                    );
                }
            }
        }
    }
}
