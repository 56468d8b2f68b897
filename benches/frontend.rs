//! Cost against model size: `shhs check` and the state equations of generated RC ladders
//! of 1,000 and 10,000 elements, and the whole pipeline (text to native code) of chains
//! of 1,000 and 10,000 component instances. The cost should grow linearly: the printed
//! ratios should be near 10.

use criterion::{criterion_group, BenchmarkId, Criterion};
use shhs_compiler::equations::derive;
use shhs_compiler::{check, MemoryLoader, Overrides};

use shhs::generate::{chain, ladder};
use shhs_compiler::codegen::{CompileOptions, CompiledModel};

fn frontend(c: &mut Criterion) {
    let mut g = c.benchmark_group("check_ladder");
    g.sample_size(20);
    for n in [1_000usize, 10_000] {
        let text = ladder(n);
        let loader = MemoryLoader::default().with("ladder.shhs", &text);
        check("ladder.shhs", &loader, &Overrides::default()).expect("the ladder checks");
        g.bench_with_input(BenchmarkId::from_parameter(n), &loader, |b, l| {
            b.iter(|| {
                check("ladder.shhs", l, &Overrides::default())
                    .map(|r| r.graph.elements.len())
                    .unwrap_or(0)
            })
        });
    }
    g.finish();
}

/// Causality and state equations of the same ladders (front end excluded).
fn derivation(c: &mut Criterion) {
    let mut g = c.benchmark_group("derive_ladder");
    g.sample_size(10);
    for n in [1_000usize, 10_000] {
        let text = ladder(n);
        let loader = MemoryLoader::default().with("ladder.shhs", &text);
        let graph = check("ladder.shhs", &loader, &Overrides::default())
            .expect("the ladder checks")
            .graph;
        derive(&graph).expect("the ladder derives");
        g.bench_with_input(BenchmarkId::from_parameter(n), &graph, |b, graph| {
            b.iter(|| derive(graph).map(|ss| ss.dxdt.len()).unwrap_or(0))
        });
    }
    g.finish();
}

/// Text to native code: check, derive, compile (Jacobian and all), for chains of
/// component instances (30,000 elements at 10,000 instances).
fn pipeline(c: &mut Criterion) {
    let mut g = c.benchmark_group("compile_chain");
    g.sample_size(10);
    for n in [1_000usize, 10_000] {
        let text = chain(n);
        let loader = MemoryLoader::default().with("chain.shhs", &text);
        g.bench_with_input(BenchmarkId::from_parameter(n), &loader, |b, l| {
            b.iter(|| {
                let graph = check("chain.shhs", l, &Overrides::default())
                    .expect("checks")
                    .graph;
                let ss = derive(&graph).expect("derives");
                CompiledModel::new(&ss, &CompileOptions::default())
                    .expect("compiles")
                    .ss
                    .states
                    .len()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, frontend, derivation, pipeline);

fn main() {
    benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
    report_ratio();
}

/// Read criterion's estimates back and print the 10k/1k ratios.
fn report_ratio() {
    for group in ["check_ladder", "derive_ladder", "compile_chain"] {
        if let (Some(a), Some(b)) = (mean(group, 1_000), mean(group, 10_000)) {
            println!(
                "{group}: 10,000 / 1,000 elements = {:.2}× the time (linear would be 10×)",
                b / a
            );
        }
    }
}

fn mean(group: &str, n: usize) -> Option<f64> {
    let path = format!("target/criterion/{group}/{n}/new/estimates.json");
    let text = std::fs::read_to_string(path).ok()?;
    let at = text.find("\"mean\"")?;
    let rest = &text[at..];
    let p = rest.find("\"point_estimate\":")? + "\"point_estimate\":".len();
    rest[p..].split([',', '}']).next()?.trim().parse().ok()
}
