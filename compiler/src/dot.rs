//! The flat bond graph as Graphviz DOT: element kinds and names, half-arrows for power,
//! and, once causality is assigned, the causal stroke (a bar) at the end of each bond
//! where the effort goes in.

use crate::causality::Causality;
use crate::graph::BondGraph;
use std::fmt::Write;

/// Graphviz's `dot` text of the bond graph, its strokes drawn where `causality` is given.
pub fn to_dot(g: &BondGraph, causality: Option<&Causality>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph \"{}\" {{", escape(&g.name));
    let _ = writeln!(s, "  rankdir=LR;");
    let _ = writeln!(s, "  node [shape=plaintext, fontname=\"Helvetica\"];");
    let _ = writeln!(
        s,
        "  edge [arrowhead=lhalf, fontname=\"Helvetica\", fontsize=9];"
    );
    for (i, e) in g.elements.iter().enumerate() {
        let label = if e.kind().is_junction() {
            format!("{}\\n{}", e.kind_name(), escape(&e.name))
        } else {
            format!("{}: {}", e.kind_name(), escape(&e.name))
        };
        let _ = writeln!(s, "  e{i} [label=\"{label}\"];");
    }
    for (i, b) in g.bonds.iter().enumerate() {
        let stroke = match causality {
            Some(c) if c.effort_into[i] == b.to => ", arrowhead=teelhalf",
            Some(_) => ", dir=both, arrowtail=tee",
            None => "",
        };
        let _ = writeln!(
            s,
            "  e{} -> e{} [label=\"b{i} {}\"{stroke}];",
            b.from,
            b.to,
            b.domain.name()
        );
    }
    s.push_str("}\n");
    s
}

fn escape(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}
