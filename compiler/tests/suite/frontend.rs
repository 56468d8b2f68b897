//! The front end, data-driven: every model in `models/` checks and its flattened graph
//! is snapshotted; every model in `tests/errors/` fails with the snapshotted diagnostics.

use crate::{corpus, shhs_files, stem, text};
use shhs_compiler::{check, diagnostic, Overrides};

fn graph_of(path: &str) -> shhs_compiler::BondGraph {
    match check(path, corpus(), &Overrides::default()) {
        Ok(r) => r.graph,
        Err(f) => panic!("{path} should check:\n{f:?}"),
    }
}

#[test]
fn every_model_checks_and_its_graph_is_stable() {
    let mut files = shhs_files("models/examples");
    files.extend(shhs_files("models"));
    assert!(
        files.len() >= 8,
        "expected the example models, found {files:?}"
    );
    for path in files {
        let g = graph_of(&path);
        insta::with_settings!({ snapshot_path => "snapshots/graphs", prepend_module_to_snapshot => false, omit_expression => true, description => path.clone() }, {
            insta::assert_snapshot!(stem(&path), g.to_string());
        });
    }
}

#[test]
fn every_wrong_model_is_diagnosed() {
    let files = shhs_files("tests/errors");
    assert!(
        files.len() >= 25,
        "the corpus of wrong models is too small: {}",
        files.len()
    );
    for path in files {
        let input = text(&path).to_string();
        let failure = match check(&path, corpus(), &Overrides::default()) {
            Ok(_) => panic!("{path} should not check"),
            Err(f) => f,
        };
        assert!(
            !failure.diagnostics.is_empty(),
            "{path}: failed without a diagnostic"
        );
        let text = diagnostic::render(&failure.sources, &failure.diagnostics, false, 100);
        insta::with_settings!({ snapshot_path => "snapshots/errors", prepend_module_to_snapshot => false, omit_expression => true, description => input }, {
            insta::assert_snapshot!(stem(&path), text);
        });
    }
}

/// Every kind of error the front end promises has a model in the corpus that shows it.
#[test]
fn the_corpus_covers_every_error_kind() {
    use diagnostic::Code;
    let mut seen = std::collections::BTreeSet::new();
    for path in shhs_files("tests/errors") {
        if let Err(f) = check(&path, corpus(), &Overrides::default()) {
            seen.extend(f.diagnostics.iter().map(|d| d.code));
        }
    }
    // The equations' own diagnostics, on models that check.
    for path in shhs_files("tests/errors-equations") {
        let r = check(&path, corpus(), &Overrides::default()).unwrap();
        if let Err(d) = shhs_compiler::equations::derive(&r.graph) {
            seen.extend(d.iter().map(|d| d.code));
        }
    }
    // An override of a name the model does not have.
    let overrides = Overrides {
        values: [("no_such_parameter".to_string(), (1.0, None))]
            .into_iter()
            .collect(),
        ..Overrides::default()
    };
    if let Err(f) = check("models/examples/rc.shhs", corpus(), &overrides) {
        seen.extend(f.diagnostics.iter().map(|d| d.code));
    }
    for &code in Code::ALL {
        assert!(
            seen.contains(&code),
            "no model in tests/errors or tests/errors-equations shows {}",
            code.as_str()
        );
    }
}

#[test]
fn literals_are_converted_to_si() {
    let g = graph_of("models/examples/hydrostatic.shhs");
    let value = |name: &str| {
        g.params[g.param_index(name).unwrap()]
            .value
            .constant()
            .unwrap()
    };
    let close = |a: f64, b: f64| ((a - b) / b).abs() < 1e-14;
    assert!(close(value("D_p"), 1.1e-5 / (2.0 * std::f64::consts::PI)));
    assert!(close(
        value("w_p"),
        1500.0 * 2.0 * std::f64::consts::PI / 60.0
    ));
    assert!(close(value("beta"), 1.5e9));
    assert!(close(value("V_line"), 5e-4));
}

#[test]
fn components_flatten_with_hierarchical_names() {
    let g = graph_of("models/examples/hst-components.shhs");
    let names: Vec<&str> = g.elements.iter().map(|e| e.name.as_str()).collect();
    for n in [
        "pump.disp",
        "line.oil",
        "line.leak",
        "motor.friction",
        "wheel.inertia",
    ] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    // Ports are gone: each joined pair of bonds is one bond between elements.
    let disp = names.iter().position(|n| *n == "pump.disp").unwrap() as u32;
    let node = names.iter().position(|n| *n == "line.node").unwrap() as u32;
    assert!(g.bonds.iter().any(|b| b.from == disp && b.to == node));
    // Elements of an instance remember the statement that brought them in.
    let oil = &g.elements[names.iter().position(|n| *n == "line.oil").unwrap()];
    assert!(oil.instance.is_some());
    let drive = &g.elements[names.iter().position(|n| *n == "drive").unwrap()];
    assert!(drive.instance.is_none());
}

#[test]
fn overrides_replace_parameter_values() {
    let mut o = Overrides::default();
    o.values.insert("pump.D".into(), (2e-6, None));
    let r = check("models/examples/hst-components.shhs", corpus(), &o)
        .unwrap_or_else(|f| panic!("{f:?}"));
    let g = r.graph;
    assert_eq!(
        g.params[g.param_index("pump.D").unwrap()].value.constant(),
        Some(2e-6)
    );
    o.values.insert("pump.Dx".into(), (1.0, None));
    let f = check("models/examples/hst-components.shhs", corpus(), &o)
        .err()
        .expect("unknown name rejected");
    assert!(f.diagnostics.iter().any(|d| d.message.contains("pump.Dx")));
}

/// Inputs built to exhaust the stack or the patience: each ends as one clear diagnostic.
#[test]
fn hostile_sizes_and_shapes_are_diagnosed() {
    use shhs_compiler::MemoryLoader;
    let first = |text: &str| -> String {
        let loader = MemoryLoader::default().with("m.shhs", text);
        match check("m.shhs", &loader, &Overrides::default()) {
            Ok(_) => panic!("should not check"),
            Err(f) => {
                let d = &f.diagnostics[0];
                let line = text[..d.labels[0].span.start as usize].lines().count();
                format!("{} (line {line})", d.message)
            }
        }
    };
    // A 1 MB file: 20,000 lines of a valid model, then one mistake on its last line.
    let mut big = String::from("model Big {\n");
    while big.len() < 1_000_000 {
        let k = big.len();
        big.push_str(&format!(
            "    param p{k} = {k} Pa   // a parameter among thousands\n"
        ));
    }
    big.push_str("    param last = 1 furlong\n}\n");
    let lines = big.lines().count();
    assert_eq!(
        first(&big),
        format!("unknown unit `furlong` (line {})", lines - 1)
    );
    // A sum of 200,000 terms (1.4 MB): refused before any stage recurses through it.
    let chain = format!(
        "model C {{\n    param x = 1 Pa{}\n}}\n",
        " + 1 Pa".repeat(200_000)
    );
    assert!(first(&chain).contains("nested more than 400 deep"));
    // 100,000 prefix minus signs, powers, brackets.
    for deep in [
        format!(
            "model D {{\n    param x = {}1 Pa\n}}\n",
            "-".repeat(100_000)
        ),
        format!("model D {{\n    param x = 2{}\n}}\n", "^1".repeat(100_000)),
        format!(
            "model D {{\n    param x = {}1 Pa{}\n}}\n",
            "(".repeat(50_000),
            ")".repeat(50_000)
        ),
    ] {
        assert!(
            first(&deep).contains("nested more than 100 deep"),
            "{}",
            first(&deep)
        );
    }
    // A NUL byte is named, not printed.
    assert!(first("model N {\n    param R = 1\0 ohm\n}\n").contains("U+0000"));
    // 2,500 nested `if … else`, one per line, and 100,000 `not` on one line: each level is
    // a recursion of the parser, refused before it (the ifs overflowed the stack).
    let ifs = format!(
        "model I {{\n    param x = {}1 Pa\n}}\n",
        "if 1 > 0 then 1 Pa else\n".repeat(2_500)
    );
    let nots = format!(
        "model N {{\n    signal s = {}1 > 0\n}}\n",
        "not ".repeat(100_000)
    );
    for deep in [ifs, nots] {
        let message = first(&deep);
        assert!(message.contains("nested more than 100 deep"), "{message}");
    }
    // An `if` chain in each of many statements is no nesting.
    let lines: String = (0..300)
        .map(|k| format!("    param p{k} = if 1 > 0 then 1 Pa else if 2 > 1 then 2 Pa else 3 Pa\n"))
        .collect();
    let many = format!("model F {{\n{lines}}}\n");
    let loader = MemoryLoader::default().with("m.shhs", &many);
    if let Err(f) = check("m.shhs", &loader, &Overrides::default()) {
        panic!("{f:?}");
    }
}

/// Components nested past the limit are one diagnostic, not a false "port not bonded"
/// before it and an unbonded source after it (issue 16, item 16).
#[test]
fn nesting_too_deep_is_one_diagnostic() {
    use shhs_compiler::MemoryLoader;
    let mut text = String::from(
        "component C0 {\n    port a: hydraulic\n    element r: R(hydraulic, r = 1 Pa*s/m^3)\n    bond a -> r\n}\n",
    );
    for k in 1..70 {
        text += &format!(
            "component C{k} {{\n    port a: hydraulic\n    inner = C{}()\n    bond a -> inner.a\n}}\n",
            k - 1
        );
    }
    text += "model M {\n    element src: Sf(hydraulic, flow = 1 m^3/s)\n    top = C69()\n    bond src -> top.a\n}\n";
    let loader = MemoryLoader::default().with("m.shhs", &text);
    let Err(f) = check("m.shhs", &loader, &Overrides::default()) else {
        panic!("should not check");
    };
    let messages: Vec<&str> = f.diagnostics.iter().map(|d| d.message.as_str()).collect();
    assert_eq!(messages, ["components nest deeper than 64 levels"]);
}

/// A mistake past column 65,535 of its line is rendered with its place (miette's
/// snippet panicked there): an unknown name, a syntax error.
#[test]
fn mistakes_far_along_a_line_are_rendered_with_their_place() {
    use shhs_compiler::MemoryLoader;
    let pad = " ".repeat(70_000);
    for (text, what) in [
        (format!("model M {{\n    param a = 1{pad} + zz\n}}\n"), "zz"),
        (
            format!("model M {{\n    param a = 1{pad} + * 2\n}}\n"),
            "expected",
        ),
    ] {
        let loader = MemoryLoader::default().with("m.shhs", &text);
        let Err(f) = check("m.shhs", &loader, &Overrides::default()) else {
            panic!("should not check");
        };
        let out = shhs_compiler::diagnostic::render(&f.sources, &f.diagnostics, false, 100);
        assert!(out.contains("at m.shhs:2:"), "{out}");
        assert!(out.contains(what), "{out}");
        assert!(
            out.len() < 10_000,
            "no 70,000-column snippet: {} bytes",
            out.len()
        );
    }
}
