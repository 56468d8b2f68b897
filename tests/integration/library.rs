//! The component library: each component's small model against its known answer.

use crate::models::state_space;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Simulation};
use shhs_runtime::{integrate, Method, Options};

struct Run {
    model: CompiledModel,
}

impl Run {
    fn new(path: &str) -> Run {
        Run {
            model: CompiledModel::new(&state_space(path), &CompileOptions::default()).unwrap(),
        }
    }
    /// Integrate to `t` with parameters set; the final state and outputs.
    fn at(&self, t: f64, set: &[(&str, f64)]) -> (Vec<f64>, Vec<f64>) {
        let mut sim = Simulation::new(&self.model, vec![]).unwrap();
        for (n, v) in set {
            assert!(sim.set(n, *v), "no parameter {n}");
        }
        let mut x = sim.initial();
        let o = Options {
            method: Method::Rodas4,
            rtol: 1e-9,
            atol: 1e-14,
            ..Options::default()
        };
        integrate(&mut sim, 0.0, t, &mut x, &o, &mut |_, _| {}).unwrap_or_else(|f| panic!("{f}"));
        let mut out = vec![0.0; self.model.ss.outputs.len()];
        sim.outputs(t, &x, &mut out).unwrap();
        (x, out)
    }
    fn state(&self, name: &str) -> usize {
        self.model
            .ss
            .states
            .iter()
            .position(|s| s.name == name)
            .unwrap_or_else(|| panic!("no state {name}"))
    }
    fn output(&self, name: &str) -> usize {
        self.model
            .ss
            .outputs
            .iter()
            .position(|s| s.name == name)
            .unwrap_or_else(|| panic!("no output {name}"))
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs())
}

#[test]
fn accumulator_stores_the_isentropic_work() {
    let r = Run::new("tests/models/lib-accumulator.shhs");
    let (x, out) = r.at(20.0, &[]);
    let (va, p0, g) = (10e-3f64, 90e5f64, 1.4f64);
    let (v1, v2) = (va - 0.5e-3, va - 0.5e-3 - 0.2e-3 * 20.0);
    let (p1, p2) = (p0 * (va / v1).powf(g), p0 * (va / v2).powf(g));
    let stored = (p2 * v2 - p1 * v1) / (g - 1.0);
    let w = x[r.state("W_in")];
    assert!(
        rel(w, stored) < 1e-6,
        "work {w} J, isentropic energy {stored} J"
    );
    assert!(rel(out[r.output("acc.p")], p2) < 1e-9);
    // E_gas counts from the precharge state; the difference is the work done.
    let e_gas = out[r.output("acc.E_gas")];
    let e_gas1 = (p1 * v1 - p0 * va) / (g - 1.0);
    assert!(rel(e_gas - e_gas1, stored) < 1e-6);
}

#[test]
fn accumulator_has_no_singularity_when_empty() {
    // Discharging to tank until empty: the oil volume stops just below zero (the hard
    // stop gives P = 0 at −V_a/(1000·γ)) and the pressure stays finite.
    let r = Run::new("tests/models/lib-accumulator-empty.shhs");
    let (x, out) = r.at(600.0, &[]);
    let v = x[r.state("acc.gas.q")];
    assert!(
        v < 0.0 && v > -10e-3 / (1000.0 * 1.4) * 1.001,
        "oil volume {v} m^3 stays near zero"
    );
    let p = out[r.output("acc.p")];
    assert!(p.is_finite() && p >= -1.0 && p < 90e5, "p = {p}");
}

#[test]
fn check_valve_passes_forwards_and_blocks_backwards() {
    let r = Run::new("tests/models/lib-check-valve.shhs");
    let (x, _) = r.at(1.0, &[]);
    let forward = x[r.state("V_passed")];
    let expect = 1e-10 * (40e5 - 2e5) + 1e-14 * 40e5; // fully open, plus the leakage, 1 s
    assert!(rel(forward, expect) < 1e-6, "{forward} vs {expect}");
    // Below cracking only the stated leakage passes, and at no drop nothing at all.
    for (p_a, leak) in [(11e5, 1e-14 * 1e5), (10e5, 0.0), (11.9e5, 1e-14 * 1.9e5)] {
        let (x, _) = r.at(1.0, &[("p_a", p_a)]);
        let passed = x[r.state("V_passed")];
        assert!(
            (passed - leak).abs() <= 1e-12 * leak.max(1e-20),
            "Δp = {} bar: {passed} m^3, the leak alone is {leak}",
            (p_a - 10e5) / 1e5
        );
    }
    let (x, _) = r.at(1.0, &[("p_a", 10e5), ("p_b", 50e5)]);
    let backward = x[r.state("V_passed")];
    // Backwards only the shut valve's leakage passes.
    assert!(
        rel(backward, -1e-14 * 40e5) < 1e-3,
        "reverse flow {backward} m^3"
    );
}

#[test]
fn relief_valve_caps_the_pressure() {
    let r = Run::new("tests/models/lib-relief.shhs");
    let (_, out) = r.at(10.0, &[]);
    let p = out[r.output("p")];
    let q = 20e-3 / 60.0;
    let expect = 200e5 + q / 1e-9;
    assert!(rel(p, expect) < 1e-3, "p = {p} Pa, cap {expect} Pa");
}

#[test]
fn pump_delivers_displacement_times_speed_minus_leakage() {
    let r = Run::new("tests/models/lib-pump.shhs");
    let (_, out) = r.at(2.0, &[]);
    let w = 1500.0 * 2.0 * std::f64::consts::PI / 60.0;
    let d = 11e-6 / (2.0 * std::f64::consts::PI);
    let (rl, rload) = (1e12, 5e11);
    let q = d * w / (1.0 + rload / rl);
    assert!(
        rel(out[r.output("q")], q) < 1e-6,
        "q = {}, expected {q}",
        out[r.output("q")]
    );
    assert!(rel(out[r.output("p")], rload * q) < 1e-6);
}

#[test]
fn pump_motor_pumps_and_motors_in_four_quadrants() {
    let r = Run::new("tests/models/lib-pump-motor.shhs");
    let d = 40e-6 / (2.0 * std::f64::consts::PI);
    let (w, p, b, rl) = (100.0, 20e6, 0.01, 1e12);
    for x in [0.5, -0.5] {
        let (_, out) = r.at(1.0, &[("x", x)]);
        // Into the line: D·x·ω less the leakage at the line's pressure.
        let q = d * x * w - p / rl;
        let torque = d * x * p + b * w;
        assert!(
            rel(out[r.output("q")], q) < 1e-6,
            "x = {x}: q = {}, expected {q}",
            out[r.output("q")]
        );
        assert!(
            rel(out[r.output("T")], torque) < 1e-6,
            "x = {x}: T = {}, expected {torque}",
            out[r.output("T")]
        );
    }
}

#[test]
fn clutch_locks_below_its_capacity_and_slips_above_it() {
    let r = Run::new("tests/models/lib-clutch.shhs");
    let (j1, j2, t_max, w_slip) = (0.1, 0.3, 100.0, 0.5);
    // Locked: both accelerate together; the clutch carries J2's share of the torque and
    // slips by w_slip·atanh(T/T_max); momentum says J1·ω1 + J2·ω2 = T_in·t.
    let (t, t_in) = (2.0, 50.0);
    let (_, out) = r.at(t, &[("T_in", t_in)]);
    let carried = j2 * t_in / (j1 + j2);
    let slip = w_slip * (carried / t_max).atanh();
    assert!(
        rel(out[r.output("T")], carried) < 1e-6,
        "T = {}",
        out[r.output("T")]
    );
    assert!(
        rel(out[r.output("slip")], slip) < 1e-6,
        "slip = {}",
        out[r.output("slip")]
    );
    let w2 = (t_in * t - j1 * slip) / (j1 + j2);
    assert!(
        rel(out[r.output("w2")], w2) < 1e-6,
        "w2 = {}, expected {w2}",
        out[r.output("w2")]
    );
    // Slipping: flywheel 2 gets the capacity, flywheel 1 the rest.
    let t_in = 300.0;
    let (_, out) = r.at(t, &[("T_in", t_in)]);
    assert!(
        rel(out[r.output("T")], t_max) < 1e-6,
        "T = {}",
        out[r.output("T")]
    );
    let w1 = (t_in - t_max) * t / j1;
    assert!(
        rel(out[r.output("w1")], w1) < 1e-3,
        "w1 = {}, expected {w1}",
        out[r.output("w1")]
    );
    // Disengaged, nothing passes.
    let (_, out) = r.at(t, &[("T_in", t_in), ("engage", 0.0)]);
    assert_eq!(out[r.output("w2")], 0.0);
}
