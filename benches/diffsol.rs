//! Our Rodas4 against diffsol's methods (BDF, ESDIRK34, TR-BDF2, Tsit45) on the series
//! hybrid over the full UDDS, at the same tolerances, the same compiled right-hand side and
//! Jacobian, and the same stops at every sample of the cycle. Accuracy is measured against
//! a Rodas4 run at rtol 1e-10; time is the best of three runs.

use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason};
use shhs::FsLoader;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Series, Simulation};
use shhs_compiler::equations::derive;
use shhs_compiler::{check, Overrides};
use shhs_runtime::{integrate, Method, Options, System};
use std::cell::RefCell;
use std::time::Instant;

type M = NalgebraMat<f64>;
type LS = NalgebraLU<f64>;

const ATOL_PER_RTOL: f64 = 1e-4;

fn ours(model: &CompiledModel, series: &[Series], rtol: f64, t_end: f64) -> (Vec<f64>, usize) {
    driven(model, series, Method::Rodas4, rtol, t_end)
}

/// A run through our driver: Rodas4, or diffsol's BDF behind it (`Method::Bdf`: events
/// located and restarted, as `shhs simulate --method bdf` runs it).
fn driven(
    model: &CompiledModel,
    series: &[Series],
    method: Method,
    rtol: f64,
    t_end: f64,
) -> (Vec<f64>, usize) {
    let mut sim = Simulation::new(model, series.to_vec()).unwrap();
    let mut x = sim.initial();
    let o = Options {
        method,
        rtol,
        atol: ATOL_PER_RTOL * rtol,
        ..Options::default()
    };
    let s = integrate(&mut sim, 0.0, t_end, &mut x, &o, &mut |_, _| {}).expect("the run completes");
    (x, s.rhs)
}

/// One diffsol run; `None` if the method fails.
fn theirs(
    model: &CompiledModel,
    series: &[Series],
    method: &str,
    rtol: f64,
    t_end: f64,
) -> Option<(Vec<f64>, usize)> {
    let sim = RefCell::new(Simulation::new(model, series.to_vec()).unwrap());
    let n = sim.borrow().len();
    let x0 = sim.borrow().initial();
    let stops: Vec<f64> = sim
        .borrow()
        .breakpoints()
        .iter()
        .copied()
        .filter(|&b| b > 0.0 && b < t_end)
        .chain([t_end])
        .collect();
    let evals = RefCell::new(0usize);
    let jac = RefCell::new((vec![0.0; n * n], f64::NAN, vec![f64::NAN; n]));
    let problem = OdeBuilder::<M>::new()
        .rtol(rtol)
        .atol(vec![ATOL_PER_RTOL * rtol; n])
        .rhs_implicit(
            |x: &[f64], _p: &[f64], t: f64, y: &mut [f64]| {
                *evals.borrow_mut() += 1;
                if sim.borrow_mut().rhs(t, x, y).is_err() {
                    y.iter_mut().for_each(|v| *v = f64::NAN);
                }
            },
            |x: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| {
                let mut j = jac.borrow_mut();
                if j.1 != t || j.2 != x {
                    let (m, _, _) = &mut *j;
                    if sim.borrow_mut().jacobian(t, x, m).is_err() {
                        m.iter_mut().for_each(|v| *v = f64::NAN);
                    }
                    j.1 = t;
                    j.2.copy_from_slice(x);
                }
                for (i, yi) in y.iter_mut().enumerate() {
                    *yi = (0..n).map(|k| j.0[i + n * k] * v[k]).sum();
                }
            },
        )
        .init(
            move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&x0),
            n,
        )
        .build()
        .ok()?;
    macro_rules! drive {
        ($solver:expr) => {{
            let mut s = match $solver {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("    {method}: {e}");
                    return None;
                }
            };
            // As many steps as it takes (diffsol stops at 5,000 by default).
            *diffsol::OdeSolverConfig::as_base_mut(s.config_mut()).maximum_number_timesteps =
                50_000_000;
            for &stop in &stops {
                if let Err(e) = s.set_stop_time(stop) {
                    eprintln!("    {method}: at {stop} s: {e}");
                    return None;
                }
                loop {
                    match s.step() {
                        Ok(OdeSolverStopReason::TstopReached) => break,
                        Ok(_) => {}
                        Err(e) => {
                            eprintln!("    {method}: at t = {} s: {e}", s.state().t);
                            return None;
                        }
                    }
                }
            }
            diffsol::Vector::clone_as_vec(s.state().y)
        }};
    }
    let y = match method {
        "bdf" => drive!(problem.bdf::<LS>()),
        "esdirk34" => drive!(problem.esdirk34::<LS>()),
        "tr_bdf2" => drive!(problem.tr_bdf2::<LS>()),
        _ => drive!(problem.tsit45()),
    };
    let e = *evals.borrow();
    Some((y, e))
}

fn main() {
    let path = "models/shhs.shhs";
    let r = check(path, &FsLoader, &Overrides::default()).unwrap_or_else(|f| panic!("{f:?}"));
    let ss = derive(&r.graph).unwrap_or_else(|_| panic!("derives"));
    let model = CompiledModel::new(&ss, &CompileOptions::default()).unwrap();
    let series = shhs::simulate::load_series(&ss).unwrap();
    let t_end: f64 = std::env::var("SHHS_BENCH_T_END")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1369.0);
    let (reference, _) = ours(&model, &series, 1e-10, t_end);
    let err = |y: &[f64]| -> f64 {
        // RMS of the relative error over the states that are not near zero.
        let v: Vec<f64> = y
            .iter()
            .zip(&reference)
            .filter(|(_, r)| r.abs() > 1e-12)
            .map(|(a, r)| ((a - r) / r).powi(2))
            .collect();
        (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
    };
    let time =
        |f: &mut dyn FnMut() -> Option<(Vec<f64>, usize)>| -> Option<(f64, Vec<f64>, usize)> {
            let mut best = f64::INFINITY;
            let mut out = None;
            for _ in 0..3 {
                let t0 = Instant::now();
                let r = f()?;
                best = best.min(t0.elapsed().as_secs_f64());
                out = Some(r);
            }
            out.map(|(y, e)| (best, y, e))
        };
    println!("series hybrid, UDDS 0–{t_end} s, atol = 1e-4·rtol; error: RMS relative error of the final state against Rodas4 at rtol 1e-10");
    println!(
        "  {:<18} {:>7} {:>10} {:>9} {:>10}",
        "method", "rtol", "time ms", "rhs", "error"
    );
    let mut rows: Vec<(String, f64, f64, f64)> = Vec::new();
    for rtol in [1e-5, 1e-6, 1e-7] {
        if let Some((t, y, e)) = time(&mut || Some(ours(&model, &series, rtol, t_end))) {
            println!(
                "  {:<18} {:>7.0e} {:>10.1} {:>9} {:>10.2e}",
                "shhs rodas4",
                rtol,
                t * 1e3,
                e,
                err(&y)
            );
            rows.push(("shhs rodas4".into(), rtol, t, err(&y)));
        }
        if let Some((t, y, e)) =
            time(&mut || Some(driven(&model, &series, Method::Bdf, rtol, t_end)))
        {
            println!(
                "  {:<18} {:>7.0e} {:>10.1} {:>9} {:>10.2e}",
                "shhs --method bdf",
                rtol,
                t * 1e3,
                e,
                err(&y)
            );
            rows.push(("shhs --method bdf".into(), rtol, t, err(&y)));
        }
        for m in ["bdf", "esdirk34", "tr_bdf2"] {
            match time(&mut || theirs(&model, &series, m, rtol, t_end)) {
                Some((t, y, e)) => {
                    println!(
                        "  {:<18} {:>7.0e} {:>10.1} {:>9} {:>10.2e}",
                        format!("diffsol {m}"),
                        rtol,
                        t * 1e3,
                        e,
                        err(&y)
                    );
                    rows.push((format!("diffsol {m}"), rtol, t, err(&y)));
                }
                None => println!("  {:<18} {:>7.0e} failed", format!("diffsol {m}"), rtol),
            }
        }
    }
    // Equal accuracy: for each of our runs, the fastest diffsol run at least as accurate.
    for (_, rtol, t, e) in rows.iter().filter(|r| r.0 == "shhs rodas4") {
        let best = rows
            .iter()
            .filter(|r| r.0 != "shhs rodas4" && r.3 <= *e)
            .min_by(|a, b| a.2.total_cmp(&b.2));
        match best {
            Some((m, r2, t2, e2)) => println!(
                "at error ≤ {e:.1e} (shhs rtol {rtol:e}): shhs rodas4 {:.1} ms, best diffsol {m} (rtol {r2:e}, error {e2:.1e}) {:.1} ms: shhs is {:.2}× faster",
                t * 1e3,
                t2 * 1e3,
                t2 / t
            ),
            None => println!("at error ≤ {e:.1e}: no diffsol run was as accurate"),
        }
    }
    println!(
        "(tsit45, explicit, is left out: it needs ~350× the right-hand sides on this stiff model)"
    );
}
