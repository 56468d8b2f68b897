//! A structure-aware fuzzer (proptest): models put together from the language's pieces —
//! elements of every kind with linear and expression laws, junctions, bonds between any
//! names, parameters at the edges of floating point, controllers, outputs, design
//! statements, maps (good, incomplete and extreme grids, called with anything), with
//! storages held quasi-static or not — run through check, equations, compilation and a
//! short simulation. None may panic, and none under 4 KB may take a second. proptest
//! shrinks a failing model to a small one and keeps it in `proptest-regressions/`, so
//! every crash found is replayed from then on.

use crate::mutate::pipeline_with;
use proptest::prelude::*;
use shhs_compiler::MemoryLoader;
use std::time::{Duration, Instant};

/// Names the random statements declare and refer to; `cap`, `res` and `n0` are the
/// circuit's, so some statements reach into it (and some collide with it).
const NAMES: [&str; 8] = ["a", "b", "cap", "res", "n0", "j1", "p", "x"];
const VALUES: [&str; 12] = [
    "0", "1", "-1", "2.5", "1e308", "1e-300", "1e-9", "1e12", "0.5", "100", "-1e-3", "3",
];
const UNITS: [&str; 10] = [
    "",
    " Pa",
    " m^3/Pa",
    " kg",
    " ohm",
    " F",
    " N*s/m",
    " cc/rev",
    " Pa*s/m^3",
    " rad/s",
];
/// Every kind an `element` statement declares, from the compiler's own list.
fn kinds() -> impl Strategy<Value = &'static str> {
    let names: Vec<&'static str> = shhs_compiler::graph::Kind::element_names().collect();
    prop::sample::select(names)
}
const DOMAINS: [&str; 5] = [
    "",
    "hydraulic, ",
    "rotational, ",
    "electrical, ",
    "translational, ",
];

fn pick<T: Clone + std::fmt::Debug + 'static>(xs: &'static [T]) -> impl Strategy<Value = T> {
    prop::sample::select(xs.to_vec())
}

fn quantity() -> impl Strategy<Value = String> {
    (pick(&VALUES), pick(&UNITS)).prop_map(|(v, u)| format!("{v}{u}"))
}

fn expression() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        quantity(),
        pick(&NAMES).prop_map(|n| n.to_string()),
        pick(&NAMES).prop_map(|n| format!("{n}.e")),
        pick(&NAMES).prop_map(|n| format!("{n}.q")),
        Just("t".to_string()),
        Just("g(res.e)".to_string()),
        Just("h(t, cap.e)".to_string()),
    ];
    leaf.prop_recursive(3, 12, 3, |inner| {
        prop_oneof![
            (
                inner.clone(),
                pick(&["+", "-", "*", "/", "^"]),
                inner.clone()
            )
                .prop_map(|(a, op, b)| format!("({a} {op} {b})")),
            (pick(&["sqrt", "exp", "ln", "abs", "tanh"]), inner.clone())
                .prop_map(|(f, a)| format!("{f}({a})")),
            (inner.clone(), inner.clone(), inner)
                .prop_map(|(c, a, b)| format!("if {c} > 0 then {a} else {b}")),
        ]
    })
}

fn element() -> impl Strategy<Value = String> {
    (
        pick(&NAMES),
        kinds(),
        pick(&DOMAINS),
        0..4usize,
        quantity(),
        expression(),
    )
        .prop_map(|(name, kind, domain, law, q, e)| {
            let args = match (kind, law) {
                ("R" | "MR", 0) => format!("{domain}r = {q}"),
                ("C", 0) => format!("{domain}c = {q}"),
                ("I", 0) => format!("{domain}i = {q}"),
                ("TF" | "GY" | "MTF" | "MGY", _) => format!("{domain}ratio = {q}"),
                ("Se" | "MSe", _) => format!("{domain}effort = {e}"),
                ("Sf" | "MSf", _) => format!("{domain}flow = {e}"),
                ("Sq", _) => format!("{domain}displacement = {e}"),
                (_, 1) => format!("{domain}through, r = {q}"),
                _ => domain.trim_end_matches(", ").to_string(),
            };
            let body = match (kind, law) {
                ("R" | "MR", 2) => format!(" {{ flow = {e} }}"),
                ("C", 2 | 3) => format!(" {{ effort = {e} }}"),
                ("I", 2 | 3) => format!(" {{ flow = {e} }}"),
                _ => String::new(),
            };
            format!("    element {name}: {kind}({args}){body}\n")
        })
}

fn statement() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => element(),
        2 => (pick(&NAMES), pick(&["0", "1"])).prop_map(|(n, k)| format!("    junction {n}: {k}\n")),
        4 => (pick(&NAMES), pick(&["->", "<-"]), pick(&NAMES))
            .prop_map(|(a, d, b)| format!("    bond {a} {d} {b}\n")),
        2 => (pick(&NAMES), quantity()).prop_map(|(n, q)| format!("    param {n} = {q}\n")),
        1 => (pick(&NAMES), expression()).prop_map(|(n, e)| format!("    output {n} = {e}\n")),
        1 => (pick(&NAMES), expression()).prop_map(|(n, e)| format!("    energy {n} = integral({e})\n")),
        1 => (pick(&NAMES), quantity()).prop_map(|(n, q)| format!("    initial {n}.q = {q}\n")),
        1 => pick(&MAPS).prop_map(|m| format!("    {m}\n")),
        1 => (pick(&NAMES), expression(), quantity(), quantity()).prop_map(|(n, lo, hi, step)| {
            format!("    design {n}(min = {lo}, max = {hi}, step = {step})\n")
        }),
        1 => (expression(), pick(&[">", "<=", "=="]), quantity()).prop_map(|(e, op, q)| {
            format!("    require {e} {op} {q}, \"a reason\"\n")
        }),
        1 => expression().prop_map(|e| format!(
            "    controller k {{\n        state s = 0\n        der(s) = {e}\n        signal u = s\n    }}\n"
        )),
    ]
}

/// Map files the loader serves: a smooth one, one with extreme values and a cell of
/// 1e-300 V, one with a point missing, one repeated.
const MAP_FILES: [(&str, &str); 4] = [
    ("g.csv", "v,i\n-10,-1\n0,0\n10,1\n"),
    (
        "huge.csv",
        "v,i\n-1e300,-1e300\n0,1e-300\n1e-300,1e300\n1e300,1e-9\n",
    ),
    ("holes.csv", "t,v,z\n0,0,1\n0,1,2\n1,0,3\n"),
    ("twice.csv", "t,v,z\n0,0,1\n0,1,2\n1,0,3\n1,1,4\n1,1,5\n"),
];
const MAPS: [&str; 6] = [
    "map g = table(\"g.csv\", v = v [V], i = i [A])",
    "map g = table(\"huge.csv\", v = v [V], i = i [A])",
    "map h = table(\"holes.csv\", t = t [s], v = v [V], z = z [V])",
    "map h = table(\"twice.csv\", t = t [s], v = v [V], z = z [V])",
    "map h = table(\"g.csv\", t = v [s], v = i [V], z = i [V])",
    "map g = table(\"nowhere.csv\", v = v [V], i = i [A])",
];

/// A well-formed electrical circuit (source, C, R, I on two junctions) whose laws and
/// values are random, at the edges of floating point included, so that most cases reach
/// the equations, the JIT and the integrator.
fn circuit() -> impl Strategy<Value = String> {
    (
        pick(&["Se", "Sf", "MSe", "MSf"]),
        (pick(&VALUES), pick(&VALUES), pick(&VALUES), pick(&VALUES), pick(&VALUES)),
        0..3usize,
        pick(&["0", "1"]),
        pick(&["sin", "tanh", "exp", "sqrt", "abs"]),
        0..3usize,
    )
        .prop_map(|(src, (v, c, r, i, w), law, k, f, res_law)| {
            let (var, unit) = if src.ends_with("Se") { ("effort", "V") } else { ("flow", "A") };
            let cap = match law {
                0 => format!("C(c = {c} F)"),
                1 => format!("C {{ effort = {w} V * tanh(q / ({c} C)) }}"),
                _ => format!("C {{ effort = {w} V * {f}(q / ({c} C)) }}"),
            };
            let other = if k == "0" { "1" } else { "0" };
            // The resistor linear, or a tabulated law (a smooth map, or an extreme one).
            let res = match res_law {
                0 => format!("R(r = {r} ohm)"),
                1 => format!("R {{ flow = {r} * g(e) }}\n    {}", MAPS[0]),
                _ => format!("R {{ flow = g(e) }}\n    {}", MAPS[1]),
            };
            format!(
                "    element src: {src}(electrical, {var} = {v} {unit} * {f}(t / (1 s)))\n    element cap: {cap}\n    element res: {res}\n    element ind: I(i = {i} H)\n    junction n0: {k}\n    junction n1: {other}\n    bond src -> n0\n    bond n0 -> cap\n    bond n0 -> n1\n    bond n1 -> res\n    bond n1 -> ind\n    output v = cap.e\n    energy E = integral(res.e * res.f)\n"
            )
        })
}

/// `--quasi-static` for a generated model: none, the circuit's C, its I, every storage, or
/// names that may select nothing.
const QUASI: [&[&str]; 5] = [&[], &["cap"], &["ind"], &["*"], &["a", "x"]];

/// A circuit alone, a circuit with a few random statements, or random statements alone.
fn model() -> impl Strategy<Value = String> {
    let wrap = |body: String| format!("model Fuzz {{\n{body}}}\n");
    prop_oneof![
        2 => circuit().prop_map(wrap),
        1 => (circuit(), prop::collection::vec(statement(), 1..3))
            .prop_map(move |(c, s)| wrap(c + &s.concat())),
        1 => prop::collection::vec(statement(), 1..12).prop_map(move |s| wrap(s.concat())),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]
    #[test]
    fn generated_models_never_panic_or_hang(
        text in model(),
        quasi in pick(&QUASI),
    ) {
        let overrides = shhs_compiler::Overrides {
            quasi_static: quasi.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        };
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let start = Instant::now();
        let loader = MAP_FILES
            .iter()
            .fold(MemoryLoader::default(), |l, (path, text)| l.with(path, text));
        let result = pipeline_with("fuzz.shhs", &text, &loader, &overrides);
        let took = start.elapsed();
        std::panic::set_hook(previous);
        // `SHHS_FUZZ_STAGES=1 cargo test fuzz -- --nocapture` shows how far each model
        // got (0 check … 4 simulated): the generator should keep reaching the integrator.
        if std::env::var("SHHS_FUZZ_STAGES").is_ok() {
            eprintln!("stage {:?}", result);
        }
        prop_assert!(result.is_ok(), "panic: {:?} (quasi-static {:?})\n--- input ---\n{}", result, quasi, text);
        if text.len() < 4096 {
            prop_assert!(took < Duration::from_secs(1), "took {:?}\n--- input ---\n{}", took, text);
        }
    }
}
