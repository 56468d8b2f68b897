//! Parameter values given outside the model: `NAME = VALUE` lines of a parameter file and
//! `--set NAME=VALUE` items, each with the place it was written, turned into the
//! compiler's `Overrides`.

use crate::value::parse_value;
use shhs_compiler::Overrides;

/// Where a parameter item was written.
#[derive(Clone, Debug, PartialEq)]
pub enum Origin {
    /// A line of a parameter file (1-based).
    File { path: String, line: usize },
    /// A `--set` item (or, from Python, an entry of `set=`).
    Set,
}

/// One `NAME = VALUE` item, as written.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamItem {
    pub text: String,
    pub origin: Origin,
}

impl ParamItem {
    pub fn set(text: impl Into<String>) -> ParamItem {
        ParamItem {
            text: text.into(),
            origin: Origin::Set,
        }
    }

    /// The item as a message names it: `` p.params:3: `V_a = 8 L` `` or `` `--set V_a=8L` ``.
    fn describe(&self) -> String {
        match &self.origin {
            Origin::File { path, line } => format!("{path}:{line}: `{}`", self.text.trim()),
            Origin::Set => format!("`--set {}`", self.text.trim()),
        }
    }
}

/// The items of a parameter file's text: `NAME = VALUE` lines, `//` comments.
pub fn parse_file(path: &str, text: &str) -> Result<Vec<ParamItem>, String> {
    // A byte-order mark would become part of the first name, invisibly.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let body = line.split("//").next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        if !body.contains('=') {
            return Err(format!(
                "{path}:{}: write `NAME = VALUE`, e.g. `V_a = 8 L`",
                k + 1
            ));
        }
        out.push(ParamItem {
            text: body.to_string(),
            origin: Origin::File {
                path: path.to_string(),
                line: k + 1,
            },
        });
    }
    Ok(out)
}

/// The overrides of these items, later ones replacing earlier: a `--set` may replace a
/// file's value, but one name twice in one file, or in two `--set`s, is an error.
pub fn overrides(items: &[ParamItem]) -> Result<Overrides, String> {
    let mut o = Overrides::default();
    let mut from_set = std::collections::BTreeSet::new();
    let mut from_file = std::collections::BTreeSet::new();
    for item in items {
        let what = item.describe();
        let Some((name, value)) = item.text.split_once('=') else {
            return Err(format!("{what}: write NAME=VALUE, e.g. `--set V_a=10L`"));
        };
        let name = name.trim();
        let (si, dim) = parse_value(value).map_err(|e| format!("{what}: {e}"))?;
        o.values.insert(name.to_string(), (si, dim));
        o.origins.insert(name.to_string(), what.clone());
        match item.origin {
            Origin::Set if !from_set.insert(name.to_string()) => {
                return Err(format!("`--set {name}` is given twice"));
            }
            Origin::File { .. } if !from_file.insert(name.to_string()) => {
                return Err(format!("{what}: `{name}` is given twice in the file"));
            }
            _ => {}
        }
    }
    Ok(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_replaces_a_file_value_and_says_where_each_came_from() {
        let mut items = parse_file("p.params", "V_a = 8 L // the paper's\n\nP0 = 9 MPa\n").unwrap();
        items.push(ParamItem::set("V_a=10L"));
        let o = overrides(&items).unwrap();
        assert!((o.values["V_a"].0 - 0.010).abs() < 1e-15);
        assert_eq!(o.origin("V_a"), "`--set V_a=10L`");
        assert_eq!(o.origin("P0"), "p.params:3: `P0 = 9 MPa`");
    }

    #[test]
    fn a_name_twice_in_one_place_is_refused_with_its_line() {
        let items = parse_file("p.params", "V_a = 8 L\nV_a = 9 L\n").unwrap();
        let e = overrides(&items).unwrap_err();
        assert!(e.starts_with("p.params:2:"), "{e}");
        let twice = [ParamItem::set("V_a=1L"), ParamItem::set("V_a=2L")];
        assert_eq!(overrides(&twice).unwrap_err(), "`--set V_a` is given twice");
        let bad = parse_file("p.params", "\n\nV_a 8 L\n").unwrap_err();
        assert!(bad.starts_with("p.params:3:"), "{bad}");
    }
}
