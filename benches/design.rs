//! Design throughput on this machine, as ratios and projections from one run:
//! designs simulated per second over the full UDDS on one core and on all cores, the
//! cost of a gradient (forward sensitivities) relative to a plain run, and what those
//! make of the paper's 703,170-design grid and of a 60-evaluation BFGS.
//! Goals (issue #6, and #15 for the backward evaluation): the whole grid in ≤ 15 min on 2
//! cores; BFGS in ≤ 60 evaluations, ≤ 1 s; a gradient ≤ 4× a plain run.
//!
//! `cargo bench --bench design` (a plain harness: each sample is a whole drive cycle),
//! for the model as written, with its oil volumes quasi-static, and backward.

use rayon::prelude::*;
use shhs::design::problem::{Problem, Spec};
use shhs::design::Evaluator;
use shhs::FsLoader;
use shhs_compiler::codegen::{CompileOptions, CompiledModel};
use shhs_compiler::{check, equations::derive, Overrides};
use std::time::Instant;

fn main() {
    // `cargo bench` passes `--bench`; nothing else to parse.
    measure("models/shhs.shhs", &Overrides::default());
    // The machines' oil volumes held in equilibrium: their spring-mass mode gone.
    let qs = Overrides {
        quasi_static: vec!["*.oil".into()],
        ..Overrides::default()
    };
    measure("models/shhs.shhs --quasi-static '*.oil'", &qs);
    // The backward evaluation (`--backward`): midpoint steps at the samples, gradients by
    // central differences (2n side runs on all cores).
    let backward = Overrides {
        backward: true,
        ..Overrides::default()
    };
    measure("models/shhs.shhs --backward", &backward);
}

fn measure(label: &str, overrides: &Overrides) {
    let r = check("models/shhs.shhs", &FsLoader, overrides).expect("checks");
    let ss = derive(&r.graph).unwrap_or_else(|_| panic!("derives"));
    let series = shhs::simulate::load_series(&ss).expect("cycle");
    let backward = overrides.backward;
    let opts = shhs_runtime::Options {
        rtol: 1e-6,
        atol: 1e-10,
        method: if backward {
            shhs_runtime::Method::Midpoint
        } else {
            shhs_runtime::Method::Rodas4
        },
        ..Default::default()
    };
    let p = Problem::new(&ss, &Spec::default(), 1369.0, opts.clone()).expect("problem");
    let plain = CompiledModel::new(&ss, &CompileOptions::default()).expect("compiles");
    // Backward, the gradient is differenced on the plain model.
    let sens = (!backward).then(|| {
        CompiledModel::new(
            &ss,
            &CompileOptions {
                sensitivities: p.sensitivity_params(),
                ..Default::default()
            },
        )
        .expect("compiles")
    });
    let ev = Evaluator {
        problem: &p,
        model: &plain,
        series: &series,
    };
    let evs = Evaluator {
        problem: &p,
        model: sens.as_ref().unwrap_or(&plain),
        series: &series,
    };
    // Sixteen designs spread over Table 4's grid (enough that two threads share them evenly).
    let n = p.grid_len();
    let designs: Vec<Vec<f64>> = (0..16)
        .map(|k| p.grid_point(k * (n / 16) + n / 32))
        .collect();

    let t = Instant::now();
    let mut steps = 0;
    for d in &designs {
        steps += ev.evaluate(d, false, false).stats.steps;
    }
    let one = t.elapsed().as_secs_f64() / designs.len() as f64;
    let threads = rayon::current_num_threads();
    // Seconds per design, the designs shared among all threads.
    let parallel = |ev: &Evaluator| {
        let t = Instant::now();
        let _: Vec<_> = designs
            .par_iter()
            .map(|d| ev.evaluate(d, false, false).objective)
            .collect();
        t.elapsed().as_secs_f64() / designs.len() as f64
    };
    let all = parallel(&ev);
    // The same plain runs with diffsol's BDF (`sweep --method bdf`), forward only.
    let pb = Problem::new(
        &ss,
        &Spec::default(),
        1369.0,
        shhs_runtime::Options {
            method: shhs_runtime::Method::Bdf,
            ..opts
        },
    )
    .expect("problem");
    let evb = Evaluator {
        problem: &pb,
        model: &plain,
        series: &series,
    };
    let all_bdf = if backward { f64::NAN } else { parallel(&evb) };
    let x0: Vec<f64> = p.vars.iter().map(|v| ss.params[v.param].value).collect();
    let t = Instant::now();
    let g = evs.evaluate(&x0, true, false);
    let grad = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let _ = ev.evaluate(&x0, false, false);
    let base = t.elapsed().as_secs_f64();

    println!(
        "full UDDS (1,369 s) of {label} at rtol 1e-6, {} designs:",
        designs.len()
    );
    println!(
        "  one core: {:.2} designs/s ({:.0} steps per design); {threads} threads: {:.2} designs/s ({:.2}× one core)",
        1.0 / one,
        steps as f64 / designs.len() as f64,
        1.0 / all,
        one / all
    );
    let grid_s = n as f64 * all;
    println!(
        "  the {n}-design grid would take {:.1} h here: {:.0}× the 15-minute goal; on N cores of a cluster ≈ {:.0} core-hours / N (`--shard K/N`)",
        grid_s / 3600.0,
        grid_s / 900.0,
        n as f64 * one / 3600.0
    );
    if !backward {
        println!(
            "  with BDF (`sweep --method bdf`): {:.2} designs/s on {threads} threads ({:.2}× Rodas4's), the grid in {:.1} h ({:.0}× the goal)",
            1.0 / all_bdf,
            all / all_bdf,
            n as f64 * all_bdf / 3600.0,
            n as f64 * all_bdf / 900.0
        );
    }
    println!(
        "  a gradient ({}) costs {:.1}× a plain run ({} vs {} steps)",
        if backward {
            "central differences, 8 side runs on all threads"
        } else {
            "4 forward sensitivities + the accumulator's mass"
        },
        grad / base,
        g.stats.steps,
        ev.evaluate(&x0, false, false).stats.steps
    );
    println!(
        "  60 BFGS evaluations would take {:.0} s: {:.0}× the 1-second goal",
        60.0 * grad,
        60.0 * grad
    );
}
