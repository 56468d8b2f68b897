//! Loading a model and everything it imports: parse each file once, find import cycles,
//! and gather the components into one namespace.

use crate::ast::{Component, File};
use crate::diagnostic::{Code, Diagnostic};
use crate::source::{join_relative, FileId, Loader, SourceMap, Span};
use crate::syntax::parse_file;
use std::collections::BTreeMap;

/// Imports deeper than this are taken for a runaway chain.
const MAX_IMPORT_DEPTH: usize = 64;

/// Every file of a model, parsed, and the components they define.
pub struct Program {
    pub sources: SourceMap,
    /// Parsed files by `FileId`; `None` where the file did not parse.
    pub files: Vec<Option<File>>,
    /// Component name → (file, index into that file's components).
    pub components: BTreeMap<String, (FileId, usize)>,
    /// The root file's model.
    pub model: Option<(FileId, usize)>,
}

impl Program {
    pub fn component(&self, at: (FileId, usize)) -> &Component {
        &self.files[at.0 .0 as usize]
            .as_ref()
            .expect("components come from parsed files")
            .components[at.1]
    }
}

pub fn load(root: &str, loader: &dyn Loader, diags: &mut Vec<Diagnostic>) -> Program {
    let mut p = Program {
        sources: SourceMap::default(),
        files: Vec::new(),
        components: BTreeMap::new(),
        model: None,
    };
    let mut stack = Vec::new();
    let Some(root_id) = visit(&mut p, root, None, loader, &mut stack, diags) else {
        return p;
    };
    if let Some(file) = &p.files[root_id.0 as usize] {
        let models: Vec<usize> = (0..file.components.len())
            .filter(|&i| file.components[i].is_model)
            .collect();
        match models.as_slice() {
            [] => diags.push(
                Diagnostic::new(Code::NoModel, format!("`{root}` defines no model"))
                    .label(
                        Span::new(root_id, 0, 0),
                        "a file to check or simulate needs a `model Name { … }`",
                    )
                    .help("a library of components is checked through a model that uses it"),
            ),
            [one] => p.model = Some((root_id, *one)),
            [first, rest @ ..] => {
                let mut d = Diagnostic::new(Code::TwoModels, "a file may define only one model")
                    .label(file.components[rest[0]].name.span, "a second model")
                    .label(file.components[*first].name.span, "the first model");
                d = d.help(
                    "move the other model to a file of its own; share components through `use`",
                );
                diags.push(d);
            }
        }
    }
    p
}

/// Load, parse and register one file (and its imports) unless already loaded.
fn visit(
    p: &mut Program,
    path: &str,
    used_at: Option<Span>,
    loader: &dyn Loader,
    stack: &mut Vec<String>,
    diags: &mut Vec<Diagnostic>,
) -> Option<FileId> {
    if let Some(pos) = stack.iter().position(|s| s == path) {
        let mut chain: Vec<&str> = stack[pos..].iter().map(String::as_str).collect();
        chain.push(path);
        let span = used_at.expect("the root file is never on the stack when visited");
        diags.push(
            Diagnostic::new(Code::ImportCycle, format!("import cycle: {}", chain.join(" → ")))
                .label(span, "this import closes the cycle")
                .help("files may not import each other in a circle; move the shared components into a file both import"),
        );
        return None;
    }
    if let Some(id) = p.sources.find(path) {
        return Some(id);
    }
    if stack.len() >= MAX_IMPORT_DEPTH {
        let span = used_at.expect("depth > 0 means an import");
        diags.push(
            Diagnostic::new(
                Code::ImportCycle,
                format!("imports nest deeper than {MAX_IMPORT_DEPTH} files"),
            )
            .label(span, "here"),
        );
        return None;
    }
    let text = match loader.load(path) {
        Ok(t) => t,
        Err(why) => {
            let mut d =
                Diagnostic::new(Code::ImportMissing, format!("cannot read `{path}`: {why}"));
            if let Some(span) = used_at {
                d = d
                    .label(span, "imported here")
                    .help("import paths are relative to the file that imports them");
            }
            diags.push(d);
            return None;
        }
    };
    let id = p
        .sources
        .add(path.to_string(), crate::source::lone_cr_to_lf(text));
    p.files.push(None);
    let text = p.sources.get(id).text.clone();
    let file = match parse_file(&text, id) {
        Ok(f) => f,
        Err(d) => {
            diags.push(d);
            return Some(id);
        }
    };
    stack.push(path.to_string());
    for u in &file.uses {
        let target = join_relative(path, &u.path);
        visit(p, &target, Some(u.span), loader, stack, diags);
    }
    stack.pop();
    let names: Vec<(String, Span, bool)> = file
        .components
        .iter()
        .map(|c| (c.name.name.clone(), c.name.span, c.is_model))
        .collect();
    p.files[id.0 as usize] = Some(file);
    for (i, (name, span, is_model)) in names.into_iter().enumerate() {
        if is_model {
            continue;
        }
        if let Some(&first) = p.components.get(&name) {
            let first = p.component(first).name.span;
            diags.push(
                Diagnostic::new(
                    Code::DuplicateName,
                    format!("component `{name}` is defined twice"),
                )
                .label(span, "defined again here")
                .label(first, "first defined here"),
            );
        } else {
            p.components.insert(name, (id, i));
        }
    }
    Some(id)
}
