// Scratch: gradient vs central differences on a short cycle, with stats.
use shhs::design::problem::{Problem, Spec};
use shhs::design::Evaluator;
use shhs_compiler::codegen::{CompileOptions, CompiledModel};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let t_end: f64 = args.get(1).map_or(100.0, |s| s.parse().unwrap());
    let rtol: f64 = args.get(2).map_or(1e-8, |s| s.parse().unwrap());
    let r = shhs_compiler::check("models/shhs.shhs", &shhs::FsLoader, &Default::default())
        .ok()
        .unwrap();
    let ss = shhs_compiler::equations::derive(&r.graph).ok().unwrap();
    let series = shhs::simulate::load_series(&ss).unwrap();
    let opts = shhs_runtime::Options {
        rtol,
        atol: 1e-12,
        ..Default::default()
    };
    let p = Problem::new(&ss, &Spec::default(), t_end, opts).unwrap();
    let model = CompiledModel::new(
        &ss,
        &CompileOptions {
            sensitivities: p.sensitivity_params(),
        },
    )
    .unwrap();
    let ev = Evaluator {
        problem: &p,
        model: &model,
        series: &series,
    };
    let x0: Vec<f64> = p.vars.iter().map(|v| ss.params[v.param].value).collect();
    let t = std::time::Instant::now();
    let e = ev.evaluate(&x0, true, false);
    println!(
        "grad run {:.2} s {:?} fail {:?}",
        t.elapsed().as_secs_f64(),
        e.stats,
        e.failure
    );
    let t = std::time::Instant::now();
    let e0 = ev.evaluate(&x0, false, false);
    println!(
        "plain run {:.2} s {:?}",
        t.elapsed().as_secs_f64(),
        e0.stats
    );
    let g = e.gradient.clone().unwrap();
    for k in 0..x0.len() {
        let h = args.get(3).map_or(1e-4, |s| s.parse::<f64>().unwrap()) * x0[k];
        let mut a = x0.clone();
        a[k] += h;
        let mut b = x0.clone();
        b[k] -= h;
        let fa = ev.evaluate(&a, false, false).objective;
        let fb = ev.evaluate(&b, false, false).objective;
        let fd = (fa - fb) / (2.0 * h);
        println!(
            "{}: sens {:.6e} fd {:.6e} rel {:.2e}",
            p.vars[k].name,
            g[k],
            fd,
            (g[k] - fd).abs() / fd.abs()
        );
    }
}
