//! The Rust side of `python/benches/overhead.py`: `N` runs of a compiled model through
//! the library, as `Model.simulate` makes them but without Python, each run's wall time
//! printed in microseconds (one per line), for the script to set beside its own.
//!
//!     cargo run --release --example simulate_loop -- models/examples/rc.shhs 1000 10

use shhs::model::{self, LoadOptions};
use shhs::simulate::{self, Request};
use shhs_compiler::codegen::{CompileOptions, CompiledModel};
use std::time::Instant;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [file, n, t_end] = &args[..] else {
        return Err("usage: simulate_loop MODEL N T_END_SECONDS".into());
    };
    let n: usize = n.parse().map_err(|e| format!("N: {e}"))?;
    let t_end: f64 = t_end.parse().map_err(|e| format!("T_END: {e}"))?;
    let resolved = model::load(file, &LoadOptions::default()).map_err(|e| e.render(false))?;
    let ss = model::derive(&resolved, false).map_err(|e| e.render(false))?;
    let code = CompiledModel::new(&ss, &CompileOptions::default()).map_err(|e| e.to_string())?;
    // As the Python package asks: BDF, its default tolerances, JSON summary.
    let req = Request {
        plot: None,
        cycle: None,
        audit: false,
        t_end: Some(t_end),
        options: shhs_runtime::Options {
            method: simulate::method_for(None, false).map_err(|e| e.render(false))?,
            rtol: 1e-6,
            atol: 1e-10,
            ..Default::default()
        },
        csv: None,
        csv_at_samples: false,
        json: true,
        units: Vec::new(),
    };
    let mut out = String::new();
    for _ in 0..=n {
        let t0 = Instant::now();
        let (outcome, _, _) =
            simulate::run_compiled(&ss, &code, &req, &[]).map_err(|e| e.render(false))?;
        let summary = simulate::summary(&ss, &outcome, req.options.method, true);
        std::hint::black_box((outcome, summary));
        out.push_str(&format!("{}\n", t0.elapsed().as_secs_f64() * 1e6));
    }
    // The first run warms the caches, as the script's first call does.
    print!("{}", out.split_once('\n').map_or("", |(_, rest)| rest));
    Ok(())
}
