//! Integrators on hand-written systems with known solutions.

use super::*;

/// x' = f(t, x) from a closure, with an optional analytic Jacobian.
struct Ode<F: FnMut(f64, &[f64], &mut [f64])> {
    n: usize,
    f: F,
    breaks: Vec<f64>,
}

impl<F: FnMut(f64, &[f64], &mut [f64])> System for Ode<F> {
    fn len(&self) -> usize {
        self.n
    }
    fn rhs(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), RhsError> {
        (self.f)(t, x, dx);
        Ok(())
    }
    fn breakpoints(&self) -> &[f64] {
        &self.breaks
    }
}

fn ode<F: FnMut(f64, &[f64], &mut [f64])>(n: usize, f: F) -> Ode<F> {
    Ode {
        n,
        f,
        breaks: Vec::new(),
    }
}

fn run(sys: &mut dyn System, t1: f64, x: &mut [f64], o: &Options) -> Stats {
    integrate(sys, 0.0, t1, x, o, &mut |_, _| {}).unwrap_or_else(|f| panic!("{f}"))
}

#[test]
fn every_method_meets_tight_tolerances_on_decay() {
    for method in [Method::Dopri5, Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            rtol: 1e-10,
            atol: 1e-14,
            ..Options::default()
        };
        let mut x = [1.0];
        run(&mut ode(1, |_, x, d| d[0] = -2.0 * x[0]), 3.0, &mut x, &o);
        let exact = (-6.0f64).exp();
        assert!(
            ((x[0] - exact) / exact).abs() < 1e-8,
            "{method:?}: {} vs {exact}",
            x[0]
        );
    }
}

/// The observed order under halving of a fixed step matches each method's order.
#[test]
fn observed_orders_of_convergence() {
    // x' = -x + sin t, x(0) = 1: x = 1.5 e^{-t} + (sin t - cos t)/2.
    let exact = |t: f64| 1.5 * (-t).exp() + 0.5 * (t.sin() - t.cos());
    for (method, order, hs) in [
        (Method::Dopri5, 5.0, [0.05, 0.025, 0.0125]),
        (Method::Rodas4, 4.0, [0.1, 0.05, 0.025]),
    ] {
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| {
                let o = Options {
                    method,
                    fixed_step: Some(h),
                    ..Options::default()
                };
                let mut x = [1.0];
                run(
                    &mut ode(1, |t, x, d| d[0] = -x[0] + t.sin()),
                    2.0,
                    &mut x,
                    &o,
                );
                (x[0] - exact(2.0)).abs()
            })
            .collect();
        for w in errs.windows(2) {
            let p = (w[0] / w[1]).log2();
            assert!(
                (p - order).abs() < 0.35,
                "{method:?}: observed order {p:.2}, expected {order}"
            );
        }
    }
}

/// Van der Pol with μ = 1000: stiff. Rodas4 crosses it in few steps; its result agrees
/// with a tight Dopri5 reference over a short, still tractable interval.
#[test]
fn rodas4_handles_a_stiff_oscillator() {
    let vdp = |_: f64, x: &[f64], d: &mut [f64]| {
        d[0] = x[1];
        d[1] = 1000.0 * ((1.0 - x[0] * x[0]) * x[1]) - x[0];
    };
    let o = Options {
        method: Method::Rodas4,
        rtol: 1e-6,
        atol: 1e-9,
        ..Options::default()
    };
    let mut x = [2.0, 0.0];
    let stats = run(&mut ode(2, vdp), 1500.0, &mut x, &o);
    assert!(stats.steps < 5000, "{stats:?}");
    let mut xs = [2.0, 0.0];
    let mut xr = [2.0, 0.0];
    run(&mut ode(2, vdp), 10.0, &mut xs, &o);
    let tight = Options {
        method: Method::Dopri5,
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    };
    run(&mut ode(2, vdp), 10.0, &mut xr, &tight);
    assert!((xs[0] - xr[0]).abs() < 1e-5, "{} vs {}", xs[0], xr[0]);
}

/// A lossless oscillator keeps its energy over 100 periods.
#[test]
fn a_lossless_oscillator_keeps_its_energy() {
    for method in [Method::Dopri5, Method::Rodas4] {
        let o = Options {
            method,
            rtol: 1e-10,
            atol: 1e-12,
            ..Options::default()
        };
        let mut x = [1.0, 0.0];
        run(
            &mut ode(2, |_, x, d| {
                d[0] = x[1];
                d[1] = -x[0];
            }),
            200.0 * std::f64::consts::PI,
            &mut x,
            &o,
        );
        let e = 0.5 * (x[0] * x[0] + x[1] * x[1]);
        assert!((e - 0.5).abs() < 1e-6, "{method:?}: energy {e}");
    }
}

/// A blow-up ends with a failure at the right time, naming the state, after recording
/// what was computed.
#[test]
fn a_blow_up_fails_with_time_and_state() {
    for method in [Method::Dopri5, Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            ..Options::default()
        };
        let mut x = [0.0, 1.0];
        let mut seen = 0;
        let f = integrate(
            &mut ode(2, |_, x, d| {
                d[0] = 0.0;
                d[1] = x[1] * x[1];
            }),
            0.0,
            2.0,
            &mut x,
            &o,
            &mut |_, _| seen += 1,
        )
        .expect_err("x' = x² from 1 blows up at t = 1");
        assert!((f.t - 1.0).abs() < 1e-3, "{method:?}: failed at {}", f.t);
        assert_eq!(f.state, Some(1), "{method:?}: {f:?}");
        assert!(seen > 1, "the computed part was observed");
    }
}

/// Breakpoints are never stepped over: a table-like input with a kink at 1.5 s is
/// integrated exactly, where stepping across the kink costs accuracy.
#[test]
fn breakpoints_are_not_straddled() {
    let ramp = |t: f64, _: &[f64], d: &mut [f64]| d[0] = if t < 1.5 { t } else { 3.0 - t };
    let o = Options {
        method: Method::Dopri5,
        rtol: 1e-4,
        atol: 1e-6,
        ..Options::default()
    };
    let mut calls: Vec<f64> = Vec::new();
    let mut x = [0.0];
    let mut sys = Ode {
        n: 1,
        f: ramp,
        breaks: vec![1.5],
    };
    integrate(&mut sys, 0.0, 3.0, &mut x, &o, &mut |t, _| calls.push(t)).unwrap();
    assert!((x[0] - 2.25).abs() < 1e-12, "x(3) = {}", x[0]);
    assert!(calls.contains(&1.5));
    let mut y = [0.0];
    integrate(&mut ode(1, ramp), 0.0, 3.0, &mut y, &o, &mut |_, _| {}).unwrap();
    assert!(
        (y[0] - 2.25).abs() > 1e-10,
        "without the breakpoint the kink costs accuracy: {}",
        y[0]
    );
}

#[test]
fn breakpoints_closer_than_a_step_are_one_stop() {
    // A table sampled at 0, 1e-16 s (closer than BDF's shortest step, ε s) and 1 s, and
    // one with a sample just short of the end: every method runs to the end.
    for method in [Method::Bdf, Method::Rodas4, Method::Dopri5] {
        for breaks in [vec![1e-300, 1e-16, 1e-13, 1.0], vec![1.0, 2.0 - 1e-13]] {
            let o = Options {
                method,
                rtol: 1e-8,
                atol: 1e-10,
                ..Options::default()
            };
            let mut x = [1.0];
            let mut sys = Ode {
                n: 1,
                f: |_: f64, x: &[f64], d: &mut [f64]| d[0] = -x[0],
                breaks: breaks.clone(),
            };
            let mut last = 0.0;
            integrate(&mut sys, 0.0, 2.0, &mut x, &o, &mut |t, _| last = t)
                .unwrap_or_else(|f| panic!("{method:?} {breaks:?}: {f}"));
            assert_eq!(last, 2.0, "{method:?} {breaks:?}");
            assert!((x[0] - (-2f64).exp()).abs() < 1e-6, "{method:?}: {}", x[0]);
        }
        // A run shorter than any step is its initial state at its end.
        for t1 in [1e-300, 1e-16] {
            let mut x = [1.0];
            let mut last = 0.0;
            let o = Options {
                method,
                ..Options::default()
            };
            let f = |_: f64, x: &[f64], d: &mut [f64]| d[0] = -x[0];
            integrate(&mut ode(1, f), 0.0, t1, &mut x, &o, &mut |t, _| last = t)
                .unwrap_or_else(|f| panic!("{method:?} to {t1:e} s: {f}"));
            assert_eq!(last, t1, "{method:?}");
            assert!((x[0] - (1.0 - t1)).abs() <= 1e-15, "{method:?}: {}", x[0]);
        }
    }
}

#[test]
fn the_output_grid_is_exact() {
    for method in [Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            every: Some(0.25),
            ..Options::default()
        };
        let mut ts = Vec::new();
        let mut x = [1.0];
        integrate(
            &mut ode(1, |_, x, d| d[0] = -x[0]),
            0.0,
            1.0,
            &mut x,
            &o,
            &mut |t, _| ts.push(t),
        )
        .unwrap();
        assert_eq!(ts, [0.0, 0.25, 0.5, 0.75, 1.0], "{method:?}");
    }
}

/// diffsol's BDF on the stiff Van der Pol oscillator agrees with a tight explicit run, and
/// lands on every breakpoint as the one-step methods do.
#[test]
fn bdf_handles_a_stiff_oscillator_and_its_stops() {
    let vdp = |_: f64, x: &[f64], d: &mut [f64]| {
        d[0] = x[1];
        d[1] = 1000.0 * ((1.0 - x[0] * x[0]) * x[1]) - x[0];
    };
    let o = Options {
        method: Method::Bdf,
        rtol: 1e-7,
        atol: 1e-10,
        ..Options::default()
    };
    let mut xs = [2.0, 0.0];
    let mut seen = Vec::new();
    let mut sys = Ode {
        n: 2,
        f: vdp,
        breaks: vec![2.5, 5.0, 7.5],
    };
    integrate(&mut sys, 0.0, 10.0, &mut xs, &o, &mut |t, _| seen.push(t)).unwrap();
    for b in [2.5, 5.0, 7.5, 10.0] {
        assert!(seen.contains(&b), "stop {b} not observed");
    }
    let mut xr = [2.0, 0.0];
    let tight = Options {
        method: Method::Dopri5,
        rtol: 1e-11,
        atol: 1e-13,
        ..Options::default()
    };
    run(&mut ode(2, vdp), 10.0, &mut xr, &tight);
    assert!((xs[0] - xr[0]).abs() < 1e-4, "{} vs {}", xs[0], xr[0]);
}

/// A system with one condition: `x' = if g(t, x) ≥ 0 then a else b`.
struct Switch<G: Fn(f64, &[f64]) -> f64> {
    g: G,
    a: f64,
    b: f64,
}

impl<G: Fn(f64, &[f64]) -> f64> System for Switch<G> {
    fn len(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, x: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        d[0] = if (self.g)(t, x) >= 0.0 {
            self.a
        } else {
            self.b
        };
        Ok(())
    }
    fn conditions_len(&self) -> usize {
        1
    }
    fn conditions(&mut self, t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
        g[0] = (self.g)(t, x);
        Ok(())
    }
}

/// A jump in the right-hand side is located, not stepped over: exact results at tight
/// tolerances, few rejected steps.
#[test]
fn discontinuities_are_located() {
    for method in [Method::Dopri5, Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            rtol: 1e-10,
            atol: 1e-14,
            ..Options::default()
        };
        // A jump in time: x' = 1 after t = 0.5.
        let mut x = [0.0];
        let s = run(
            &mut Switch {
                g: |t: f64, _: &[f64]| t - 0.5,
                a: 1.0,
                b: 0.0,
            },
            1.0,
            &mut x,
            &o,
        );
        assert!((x[0] - 0.5).abs() < 1e-12, "{method:?}: {}", x[0]);
        assert_eq!(s.events, 1);
        // BDF restarts at order one after the jump and climbs back through its orders,
        // rejecting on the way; the one-step methods just go on.
        let budget = if method == Method::Bdf { 150 } else { 10 };
        assert!(s.rejected < budget, "{method:?}: {s:?}");
        // A jump in state: x grows at 1 until it reaches 0.3, then at 3.
        let mut x = [0.0];
        let s = run(
            &mut Switch {
                g: |_: f64, x: &[f64]| x[0] - 0.3,
                a: 3.0,
                b: 1.0,
            },
            1.0,
            &mut x,
            &o,
        );
        assert!(
            (x[0] - (0.3 + 3.0 * 0.7)).abs() < 1e-11,
            "{method:?}: {}",
            x[0]
        );
        assert_eq!(s.events, 1);
    }
}

/// A sliding mode (the condition pushes the state back onto the switching surface) is
/// reported as chattering soon after it starts (Rodas4 may slide along the surface for a
/// step before it sees the switching), not integrated forever.
#[test]
fn a_sliding_mode_is_reported_not_chattered_through() {
    for method in [Method::Dopri5, Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            rtol: 1e-8,
            atol: 1e-12,
            ..Options::default()
        };
        let mut x = [0.0];
        let f = integrate(
            &mut Switch {
                g: |_: f64, x: &[f64]| x[0] - 0.1,
                a: -1.0,
                b: 1.0,
            },
            0.0,
            1.0,
            &mut x,
            &o,
            &mut |_, _| {},
        )
        .expect_err("a sliding mode");
        assert_eq!(f.kind, FailureKind::Chattering(0), "{method:?}");
        assert!(f.t >= 0.1 - 1e-9 && f.t < 0.2, "{method:?}: {}", f.t);
        assert!((x[0] - 0.1).abs() < 1e-6, "{method:?}: x = {}", x[0]);
        let budget = if method == Method::Bdf { 2000 } else { 1000 };
        assert!(f.stats.steps < budget, "{method:?}: {:?}", f.stats);
    }
}

/// A model with no states (only parameters) integrates to its end with either method:
/// found by the fuzzer, when an empty block panicked in Rodas4.
#[test]
fn a_system_without_states_integrates() {
    for method in [Method::Rodas4, Method::Dopri5, Method::Bdf] {
        let mut sys = ode(0, |_, _, _| {});
        let o = Options {
            method,
            ..Options::default()
        };
        let mut x: Vec<f64> = Vec::new();
        integrate(&mut sys, 0.0, 1.0, &mut x, &o, &mut |_, _| {}).expect("no states, no trouble");
    }
}

/// A stiff pair and two quadratures of it (x₁² and x₁·x₂, read by nothing): declaring them
/// quadratures changes only how W is factorised, so the steps and the result are those
/// of the full factorisation to rounding.
#[test]
fn quadratures_solve_by_substitution_as_the_full_matrix_would() {
    struct Quad(usize);
    impl System for Quad {
        fn len(&self) -> usize {
            4
        }
        fn rhs(&mut self, _t: f64, x: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
            d[0] = -1000.0 * x[0] + x[1];
            d[1] = -x[1];
            d[2] = x[0] * x[0];
            d[3] = x[0] * x[1];
            Ok(())
        }
        fn jacobian(&mut self, _t: f64, x: &[f64], j: &mut [f64]) -> Result<(), RhsError> {
            j.fill(0.0);
            j[0] = -1000.0;
            j[4] = 1.0;
            j[5] = -1.0;
            j[2] = 2.0 * x[0];
            j[3] = x[1];
            j[4 + 3] = x[0];
            Ok(())
        }
        fn quadratures(&self) -> usize {
            self.0
        }
    }
    let o = Options {
        method: Method::Rodas4,
        rtol: 1e-8,
        atol: 1e-12,
        ..Options::default()
    };
    let (mut a, mut b) = ([1.0, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]);
    let sa = run(&mut Quad(0), 5.0, &mut a, &o);
    let sb = run(&mut Quad(2), 5.0, &mut b, &o);
    assert_eq!(sa.steps, sb.steps);
    for i in 0..4 {
        assert!(
            (a[i] - b[i]).abs() <= 1e-13 * a[i].abs().max(1e-300),
            "{a:?} vs {b:?}"
        );
    }
    // x₁ = A e^{-1000t} + e^{-t}/999 with A = 1 − 1/999: ∫₀⁵ x₁x₂ dt in closed form.
    let (a0, c) = (1.0 - 1.0 / 999.0, 1.0 / 999.0);
    let exact = a0 * (1.0 - (-5005.0f64).exp()) / 1001.0 + c * (1.0 - (-10.0f64).exp()) / 2.0;
    assert!((b[3] - exact).abs() <= 1e-6 * exact, "{} vs {exact}", b[3]);
}

/// x' = 1 up to a switch at x = 0.5, 2 after it, with a right-hand side that fails every
/// other time it is asked for a time in `flaky` — as a stiff model's fails or not at a
/// trial stage depending on where its Newton iteration last stopped. The bisection for
/// the switch counts a failed trial as crossed; the step up to the crossing it located,
/// taken again, may then fail: it is shortened like any rejected step (it used to end
/// the run).
struct Flaky {
    flaky: (f64, f64),
    asked: usize,
    failed: usize,
}

impl System for Flaky {
    fn len(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, x: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
        if t > self.flaky.0 && t < self.flaky.1 {
            self.asked += 1;
            if self.asked % 2 == 1 {
                self.failed += 1;
                return Err(RhsError {
                    message: "no solution from here".into(),
                });
            }
        }
        d[0] = if x[0] < 0.5 { 1.0 } else { 2.0 };
        Ok(())
    }
    fn jacobian(&mut self, _t: f64, _x: &[f64], j: &mut [f64]) -> Result<(), RhsError> {
        j[0] = 0.0;
        Ok(())
    }
    fn conditions_len(&self) -> usize {
        1
    }
    fn conditions(&mut self, _t: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
        g[0] = x[0] - 0.5;
        Ok(())
    }
}

#[test]
fn a_step_to_a_crossing_that_fails_is_shortened() {
    let o = Options {
        method: Method::Rodas4,
        rtol: 1e-8,
        atol: 1e-12,
        ..Options::default()
    };
    // The window holds the stages of the steps the bisection tries last (found by
    // recording the times asked for: the step from 0.39 to the switch at 0.5).
    let mut sys = Flaky {
        flaky: (0.4595, 0.4596),
        asked: 0,
        failed: 0,
    };
    let mut x = [0.0];
    let s = run(&mut sys, 1.0, &mut x, &o);
    assert!(
        sys.failed >= 2,
        "the window was not reached: {}",
        sys.failed
    );
    assert_eq!(s.events, 1);
    assert!((x[0] - 1.5).abs() < 1e-9, "{}", x[0]);
}

/// Output times end steps but do not spend the step budget: a grid of more points than
/// `max_steps` completes with every method (the flagship at `--every 0.5ms` stopped at
/// t = 999 s as "more than the allowed number of steps"), and a runaway still fails.
#[test]
fn an_output_grid_does_not_spend_the_step_budget() {
    for method in [Method::Dopri5, Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            every: Some(1e-3),
            max_steps: 100,
            ..Options::default()
        };
        let mut x = [1.0];
        let mut rows = 0usize;
        integrate(
            &mut ode(1, |_, x, d| d[0] = -x[0]),
            0.0,
            1.0,
            &mut x,
            &o,
            &mut |_, _| rows += 1,
        )
        .unwrap_or_else(|f| panic!("{method:?}: {f}"));
        assert!(rows >= 1001, "{method:?}: {rows} rows");
        assert!(
            ((x[0] - (-1.0f64).exp()) / x[0]).abs() < 1e-5,
            "{method:?}: {}",
            x[0]
        );
        // Without the grid, 100 steps do not reach a stiff decay's end at rtol 1e-12.
        let tight = Options {
            method,
            rtol: 1e-12,
            atol: 1e-16,
            max_steps: 100,
            ..Options::default()
        };
        let mut x = [1.0];
        let r = integrate(
            &mut ode(1, |t, _, d| d[0] = (50.0 * t).sin()),
            0.0,
            100.0,
            &mut x,
            &tight,
            &mut |_, _| {},
        );
        assert!(r.is_err(), "{method:?}: 100 steps sufficed");
    }
}

/// Options a method cannot carry out are refused before anything is integrated, with
/// what to use instead; the methods that can take them are not refused.
#[test]
fn unsupported_options_are_refused_before_integrating() {
    struct Blocks;
    impl System for Blocks {
        fn len(&self) -> usize {
            2
        }
        fn rhs(&mut self, _: f64, x: &[f64], dx: &mut [f64]) -> Result<(), RhsError> {
            dx[0] = -x[0];
            dx[1] = -x[1] - x[0];
            Ok(())
        }
        fn jacobian_blocks(&self) -> usize {
            2
        }
    }
    let fixed = Options {
        method: Method::Bdf,
        fixed_step: Some(0.1),
        ..Options::default()
    };
    let mut decay = ode(1, |_, x, d| d[0] = -x[0]);
    let u = fixed.supported_by(&decay).unwrap_err();
    assert_eq!(
        u.to_string(),
        "bdf takes no fixed step; use rodas4 or dopri5"
    );
    let mut x = [1.0];
    let f = integrate(&mut decay, 0.0, 1.0, &mut x, &fixed, &mut |_, _| {}).unwrap_err();
    assert_eq!(f.kind, FailureKind::Unsupported(u));
    assert_eq!((f.t, x[0], f.stats), (0.0, 1.0, Stats::default()));
    for (method, refused) in [
        (Method::Bdf, true),
        (Method::Midpoint, true),
        (Method::Rodas4, false),
        (Method::Dopri5, false),
    ] {
        let o = Options {
            method,
            ..Options::default()
        };
        assert_eq!(o.supported_by(&Blocks).is_err(), refused, "{method:?}");
    }
}

/// A run cut into pieces at its table samples, each piece continuing with the step the
/// last one would have taken (`integrate_on`, an FMU's communication steps), is the run
/// in one piece, step for step: the same states to the last bit.
#[test]
fn a_run_cut_at_its_stops_is_the_run_in_one_piece() {
    // A forced, kinked oscillator: x'' = -x - 0.1 x' + u(t), u a ramp that kinks every 0.5 s.
    let f = |t: f64, x: &[f64], d: &mut [f64]| {
        let u = (t / 0.5).floor() % 2.0 + (t % 0.5);
        d[0] = x[1];
        d[1] = -x[0] - 0.1 * x[1] + u;
    };
    let breaks: Vec<f64> = (1..10).map(|k| 0.5 * k as f64).collect();
    for method in [Method::Dopri5, Method::Rodas4] {
        let o = Options {
            method,
            rtol: 1e-7,
            atol: 1e-10,
            ..Options::default()
        };
        let mut whole = [1.0, 0.0];
        let mut sys = Ode {
            n: 2,
            f,
            breaks: breaks.clone(),
        };
        let one = run(&mut sys, 5.0, &mut whole, &o);
        let mut pieces = [1.0, 0.0];
        let (mut next, mut steps) = (None, 0);
        for k in 0..10 {
            let (t0, t1) = (0.5 * k as f64, 0.5 * (k + 1) as f64);
            let s = integrate_on(&mut sys, t0, t1, &mut pieces, &o, &mut next, &mut |_, _| {})
                .unwrap_or_else(|f| panic!("{f}"));
            steps += s.steps;
        }
        assert_eq!(whole, pieces, "{method:?}");
        assert_eq!(one.steps, steps, "{method:?}");
    }
}

/// States nothing reads (an energy audit's integrals): every method takes the very steps
/// of the run without them, across a located jump, and integrates them to their closed
/// forms. x grows at 1 until it reaches 0.3, then at 3; y' = −5y; the quadratures are
/// ∫x dt and ∫y² dt.
#[test]
fn unread_states_do_not_change_the_run() {
    struct Watched {
        watched: bool,
        scale: Vec<f64>,
        unread: Vec<bool>,
    }
    impl System for Watched {
        fn len(&self) -> usize {
            if self.watched {
                4
            } else {
                2
            }
        }
        fn rhs(&mut self, _: f64, x: &[f64], d: &mut [f64]) -> Result<(), RhsError> {
            d[0] = if x[0] - 0.3 >= 0.0 { 3.0 } else { 1.0 };
            d[1] = -5.0 * x[1];
            if self.watched {
                d[2] = x[0];
                d[3] = x[1] * x[1];
            }
            Ok(())
        }
        fn conditions_len(&self) -> usize {
            1
        }
        fn conditions(&mut self, _: f64, x: &[f64], g: &mut [f64]) -> Result<(), RhsError> {
            g[0] = x[0] - 0.3;
            Ok(())
        }
        fn tolerance_scale(&self) -> Option<&[f64]> {
            self.watched.then_some(&self.scale[..])
        }
        fn unread(&self) -> &[bool] {
            &self.unread
        }
        fn quadratures(&self) -> usize {
            if self.watched {
                2
            } else {
                0
            }
        }
    }
    for method in [Method::Dopri5, Method::Rodas4, Method::Bdf] {
        let o = Options {
            method,
            rtol: 1e-9,
            atol: 1e-12,
            ..Options::default()
        };
        let mut watched = Watched {
            watched: true,
            scale: vec![1.0, 1.0, f64::INFINITY, f64::INFINITY],
            unread: vec![false, false, true, true],
        };
        let mut plain = Watched {
            watched: false,
            scale: Vec::new(),
            unread: Vec::new(),
        };
        let (mut xw, mut xp) = ([0.0, 1.0, 0.0, 0.0], [0.0, 1.0]);
        let (mut tw, mut tp) = (Vec::new(), Vec::new());
        let sw = integrate(&mut watched, 0.0, 1.0, &mut xw, &o, &mut |t, x| {
            tw.push((t, x[..2].to_vec()))
        })
        .unwrap();
        let sp = integrate(&mut plain, 0.0, 1.0, &mut xp, &o, &mut |t, x| {
            tp.push((t, x.to_vec()))
        })
        .unwrap();
        assert_eq!(
            (sw.steps, sw.rejected, sw.events),
            (sp.steps, sp.rejected, sp.events),
            "{method:?}"
        );
        assert_eq!(tw, tp, "{method:?}: the accepted points");
        assert_eq!(sw.events, 1);
        let exact = [0.99, (1.0 - (-10.0f64).exp()) / 10.0];
        for (q, e) in xw[2..].iter().zip(exact) {
            assert!((q / e - 1.0).abs() < 1e-6, "{method:?}: {q} vs {e}");
        }
    }
}
