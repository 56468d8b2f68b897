//! `--quasi-static`: storages held in equilibrium. A small oil volume under a stiff bulk
//! modulus is a spring whose mode (against the vehicle's mass, through a motor) the
//! integrator must follow step by step although no result depends on it; held in
//! equilibrium, its pressure follows from the flows at every instant instead.

use crate::diagnostic::{did_you_mean, Code, Diagnostic};
use crate::graph::BondGraph;

/// Mark the storages `names` select; a name that selects none is a diagnostic unless
/// `optional` (the same names given to several models, `shhs compare`).
pub(super) fn mark(g: &mut BondGraph, names: &[String], optional: bool) -> Vec<Diagnostic> {
    let mut diags = Vec::new();
    for name in names {
        let selected = storages(g, name);
        for &e in &selected {
            g.elements[e as usize].quasi_static = true;
        }
        if selected.is_empty() && !optional {
            let mut d = Diagnostic::new(
                Code::BadOverride,
                format!("`--quasi-static {name}`: no C or I element of the model is `{name}` or inside it"),
            );
            d = match nearest_storage(g, name) {
                Some(s) => d.help(format!("did you mean `{s}`?")),
                None => d.help("storages are named as in `shhs check --emit graph`, e.g. `tm.oil`; `*.oil` selects every `oil`"),
            };
            diags.push(d);
        }
    }
    diags
}

/// The C and I elements `name` selects (`selects`), by index.
pub(super) fn storages(g: &BondGraph, name: &str) -> Vec<u32> {
    (g.elements.iter().enumerate())
        .filter(|(_, e)| e.kind().is_storage() && selects(name, &e.name))
        .map(|(i, _)| i as u32)
        .collect()
}

/// The storage whose name is nearest `name`, for "did you mean".
pub(super) fn nearest_storage<'g>(g: &'g BondGraph, name: &str) -> Option<&'g str> {
    let names = g.elements.iter().filter(|e| e.kind().is_storage());
    did_you_mean(name, names.map(|e| e.name.as_str()))
}

/// `name` selects an element by its whole name, an instance's prefix, or a `*` pattern.
pub fn selects(pattern: &str, name: &str) -> bool {
    if !pattern.contains('*') {
        return name == pattern
            || name
                .strip_prefix(pattern)
                .is_some_and(|rest| rest.starts_with('.'));
    }
    // `*` matches any run of characters: the pieces in order, anchored at both ends.
    let pieces: Vec<&str> = pattern.split('*').collect();
    let (first, last) = (pieces[0], pieces[pieces.len() - 1]);
    if !name.starts_with(first) || name.len() < first.len() + last.len() {
        return false;
    }
    let mut rest = &name[first.len()..];
    for piece in &pieces[1..pieces.len() - 1] {
        match rest.find(piece) {
            Some(i) => rest = &rest[i + piece.len()..],
            None => return false,
        }
    }
    rest.ends_with(last)
}

#[cfg(test)]
mod tests {
    use super::selects;

    #[test]
    fn names_prefixes_and_patterns() {
        assert!(selects("tm.oil", "tm.oil"));
        assert!(selects("tm", "tm.oil"));
        assert!(!selects("t", "tm.oil"));
        assert!(!selects("tm.oi", "tm.oil"));
        assert!(selects("*.oil", "mp.oil"));
        assert!(selects("*.oil", "a.b.oil"));
        assert!(!selects("*.oil", "mp.oil.x"));
        assert!(selects("m*l", "mp.oil"));
        assert!(!selects("mp*mp", "mp"));
        assert!(selects("*", "car.body"));
    }
}
