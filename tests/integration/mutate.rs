//! A bounded mutation fuzzer over the whole pipeline: every shipped model, mutated many
//! times (bytes dropped, repeated, replaced, lines swapped), must come back as a model or
//! as diagnostics — never a panic — through check, equations, compilation and a short
//! simulation.

use crate::rng::Rng;
use shhs_compiler::codegen::{CompileOptions, CompiledModel, Simulation};
use shhs_compiler::equations::derive;
use shhs_compiler::{check, MemoryLoader, Overrides};
use shhs_runtime::{integrate, Options};

const TOKENS: [&str; 24] = [
    "->",
    "<-",
    "{",
    "}",
    "(",
    ")",
    "=",
    ":",
    ",",
    ".",
    "0",
    "1e308",
    "-",
    "*",
    "/",
    "^",
    "bond ",
    "element ",
    "junction j: 0\n",
    "param p = 1 Pa\n",
    " Pa",
    " cc/rev",
    "through",
    "q",
];

fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut s: Vec<char> = text.chars().collect();
    for _ in 0..1 + (rng.unit() * 3.0) as usize {
        if s.is_empty() {
            break;
        }
        let at = (rng.unit() * s.len() as f64) as usize % s.len();
        match (rng.unit() * 4.0) as u32 {
            0 => {
                let n = 1 + (rng.unit() * 8.0) as usize;
                s.drain(at..(at + n).min(s.len()));
            }
            1 => {
                let tok = TOKENS[(rng.unit() * TOKENS.len() as f64) as usize % TOKENS.len()];
                for (k, c) in tok.chars().enumerate() {
                    s.insert(at + k, c);
                }
            }
            2 => {
                let n = (1 + (rng.unit() * 20.0) as usize).min(s.len() - at);
                let piece: Vec<char> = s[at..at + n].to_vec();
                for (k, c) in piece.into_iter().enumerate() {
                    s.insert(at + n + k, c);
                }
            }
            _ => s[at] = ['x', '0', ' ', '\n', '"', '\u{e9}'][(rng.unit() * 6.0) as usize % 6],
        }
    }
    s.into_iter().collect()
}

/// Run the pipeline on one text: how far it got (0 check failed … 4 simulated); `Err`
/// only for a panic.
pub(crate) fn pipeline(path: &str, text: &str, libs: &MemoryLoader) -> Result<usize, String> {
    pipeline_with(path, text, libs, &Overrides::default())
}

/// `pipeline` with the model checked under `overrides` (quasi-static storages, say).
pub(crate) fn pipeline_with(
    path: &str,
    text: &str,
    libs: &MemoryLoader,
    overrides: &Overrides,
) -> Result<usize, String> {
    let mut loader = MemoryLoader {
        files: libs.files.clone(),
    };
    loader.files.insert(path.to_string(), text.to_string());
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let Ok(r) = check(path, &loader, overrides) else {
            return 0;
        };
        let Ok(ss) = derive(&r.graph) else { return 1 };
        let Ok(model) = CompiledModel::new(&ss, &CompileOptions::default()) else {
            return 2;
        };
        let series = vec![
            shhs_compiler::codegen::Series {
                times: vec![0.0, 1.0],
                values: vec![1.0, 2.0]
            };
            ss.inputs.len()
        ];
        let Ok(mut sim) = Simulation::new(&model, series) else {
            return 3;
        };
        let mut x = sim.initial();
        let o = Options {
            max_steps: 2_000,
            ..Options::default()
        };
        let _ = integrate(&mut sim, 0.0, 0.01, &mut x, &o, &mut |_, _| {});
        4
    }));
    run.map_err(|e| {
        e.downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    })
}

#[test]
fn mutated_models_never_panic() {
    let mut libs = MemoryLoader::default();
    for dir in ["models/lib", "models/cycles"] {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path().to_string_lossy().replace('\\', "/");
            libs.files
                .insert(p.clone(), std::fs::read_to_string(&p).unwrap_or_default());
        }
    }
    let mut files = crate::shhs_files("models/examples");
    files.extend(crate::shhs_files("models"));
    let mut rng = Rng::new(2026);
    let mut failures = Vec::new();
    let mut reached = [0usize; 5];
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        for _ in 0..150 {
            let m = mutate(&text, &mut rng);
            match pipeline(path, &m, &libs) {
                Ok(stage) => reached[stage] += 1,
                Err(why) => failures.push(format!("{path}: {why}\n--- input ---\n{m}")),
            }
        }
    }
    std::panic::set_hook(previous);
    assert!(
        failures.is_empty(),
        "{} panics; the first:\n{}",
        failures.len(),
        failures[0]
    );
    // The fuzzer must reach every stage, or it tests only the parser.
    eprintln!(
        "mutants by the stage they reached (check, equations, code, simulation): {reached:?}"
    );
    assert!(reached[4] > 100, "too few mutants simulate: {reached:?}");
}
