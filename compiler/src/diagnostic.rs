//! Diagnostics: what went wrong in a model, where, and what to do about it.
//!
//! Stages collect every [`Diagnostic`] they find in a file rather than stopping at the
//! first. [`render`] turns them into miette reports; the compiler itself never prints.

use crate::source::{SourceMap, Span};
use std::fmt;
use std::sync::Arc;

named_enum! {
    /// The kind of a diagnostic; its text is the stable `code` a user can search for.
    pub enum Code, fn as_str {
        Syntax => "shhs::syntax",
        InvalidNumber => "shhs::invalid-number",
        UnknownName => "shhs::unknown-name",
        DuplicateName => "shhs::duplicate-name",
        UnknownKind => "shhs::unknown-element-kind",
        UnknownDomain => "shhs::unknown-domain",
        UnknownUnit => "shhs::unknown-unit",
        UnknownParameter => "shhs::unknown-parameter",
        MissingParameter => "shhs::missing-parameter",
        BadArgument => "shhs::bad-argument",
        UnconnectedPort => "shhs::unconnected-port",
        PortConnectedTwice => "shhs::port-connected-twice",
        PortDirection => "shhs::port-direction",
        Arity => "shhs::arity",
        DomainMismatch => "shhs::domain-mismatch",
        DimensionMismatch => "shhs::dimension-mismatch",
        ImportMissing => "shhs::import-missing",
        ImportCycle => "shhs::import-cycle",
        RecursiveComponent => "shhs::recursive-component",
        NoModel => "shhs::no-model",
        TwoModels => "shhs::two-models",
        BadTable => "shhs::bad-table",
        BadInitial => "shhs::bad-initial",
        Causality => "shhs::causality-conflict",
        AlgebraicLoop => "shhs::algebraic-loop",
        DerivativeCausality => "shhs::derivative-causality",
        BadOverride => "shhs::bad-override",
        BadValue => "shhs::bad-value",
        BadDesign => "shhs::bad-design",
        BadFollow => "shhs::bad-follow",
    }
}

/// A labelled place in the source.
#[derive(Clone, Debug)]
pub struct Label {
    /// Where.
    pub span: Span,
    /// What is there.
    pub text: String,
}

/// One problem with a model. The first label is the primary place.
#[derive(Clone, Debug)]
pub struct Diagnostic {
    /// Its stable code (`shhs::…`).
    pub code: Code,
    /// What is wrong.
    pub message: String,
    /// Where, the primary place first.
    pub labels: Vec<Label>,
    /// What to do about it.
    pub help: Option<String>,
}

impl Diagnostic {
    /// A diagnostic with no place yet.
    pub fn new(code: Code, message: impl Into<String>) -> Self {
        Diagnostic {
            code,
            message: message.into(),
            labels: Vec::new(),
            help: None,
        }
    }
    /// Adds a place (the first is the primary one).
    pub fn label(mut self, span: Span, text: impl Into<String>) -> Self {
        self.labels.push(Label {
            span,
            text: text.into(),
        });
        self
    }
    /// Sets what to do about it.
    pub fn help(mut self, text: impl Into<String>) -> Self {
        self.help = Some(text.into());
        self
    }
    /// The primary span, if any.
    pub fn span(&self) -> Option<Span> {
        self.labels.first().map(|l| l.span)
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.message)
    }
}

/// All diagnostics of one compilation, with the sources they point into.
pub struct Failure {
    /// Every file read, for rendering.
    pub sources: SourceMap,
    /// The problems, in the order found.
    pub diagnostics: Vec<Diagnostic>,
}

impl fmt::Debug for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for d in &self.diagnostics {
            match d.span() {
                Some(s) => writeln!(
                    f,
                    "{}: {} [{}]",
                    self.sources.locate(s),
                    d.message,
                    d.code.as_str()
                )?,
                None => writeln!(f, "{} [{}]", d.message, d.code.as_str())?,
            }
        }
        Ok(())
    }
}

/// Render diagnostics as miette reports. `color` picks the theme; `width` wraps text.
pub fn render(
    sources: &SourceMap,
    diagnostics: &[Diagnostic],
    color: bool,
    width: usize,
) -> String {
    let theme = if color {
        miette::GraphicalTheme::unicode()
    } else {
        miette::GraphicalTheme::unicode_nocolor()
    };
    let handler = miette::GraphicalReportHandler::new_themed(theme).with_width(width);
    let mut out = String::new();
    for d in diagnostics {
        let view = MietteView::of(sources, d);
        // Rendering into a String cannot fail except through fmt, which String never does.
        let _ = handler.render_report(&mut out, &view);
    }
    out
}

/// Labels that end past this column of their line are named by place, not drawn.
const MAX_SNIPPET_COLUMN: usize = 4096;

/// A diagnostic seen through miette: one source file per view; labels that point into
/// other files become related views of their own.
#[derive(Debug)]
struct MietteView {
    code: Option<&'static str>,
    message: String,
    help: Option<String>,
    source: Option<miette::NamedSource<Arc<str>>>,
    labels: Vec<miette::LabeledSpan>,
    related: Vec<MietteView>,
}

impl MietteView {
    fn of(sources: &SourceMap, d: &Diagnostic) -> MietteView {
        let mut view = MietteView {
            code: Some(d.code.as_str()),
            message: d.message.clone(),
            help: d.help.clone(),
            source: None,
            labels: Vec::new(),
            related: Vec::new(),
        };
        // miette draws a label with a width argument, which panics past 65,535 columns;
        // and a snippet that wide is read by nobody. Such labels are given as places.
        let (wide, labels): (Vec<&Label>, Vec<&Label>) = d.labels.iter().partition(|l| {
            let (_, start) = sources.line_col(l.span.file, l.span.start);
            let (_, end) = sources.line_col(l.span.file, l.span.end);
            start.max(end) > MAX_SNIPPET_COLUMN
        });
        for l in wide {
            view.message
                .push_str(&format!("\n  at {}: {}", sources.locate(l.span), l.text));
        }
        let primary = labels.first().map(|l| l.span.file);
        for (i, l) in labels.into_iter().enumerate() {
            let ls = miette::LabeledSpan::new_with_span(
                Some(l.text.clone()),
                (l.span.start as usize, l.span.len()),
            );
            if Some(l.span.file) == primary {
                let ls = if i == 0 {
                    miette::LabeledSpan::new_primary_with_span(
                        Some(l.text.clone()),
                        (l.span.start as usize, l.span.len()),
                    )
                } else {
                    ls
                };
                view.labels.push(ls);
            } else {
                let file = sources.get(l.span.file);
                view.related.push(MietteView {
                    code: None,
                    message: format!("see {}", file.path),
                    help: None,
                    source: Some(miette::NamedSource::new(
                        file.path.clone(),
                        file.text.clone(),
                    )),
                    labels: vec![ls],
                    related: Vec::new(),
                });
            }
        }
        if let Some(file) = primary {
            let f = sources.get(file);
            view.source = Some(miette::NamedSource::new(f.path.clone(), f.text.clone()));
        }
        view
    }
}

impl fmt::Display for MietteView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for MietteView {}

impl miette::Diagnostic for MietteView {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.code.map(|c| Box::new(c) as Box<dyn fmt::Display>)
    }
    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.help
            .as_ref()
            .map(|h| Box::new(h) as Box<dyn fmt::Display>)
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.source.as_ref().map(|s| s as &dyn miette::SourceCode)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        if self.labels.is_empty() {
            None
        } else {
            Some(Box::new(self.labels.iter().cloned()))
        }
    }
    fn related<'a>(&'a self) -> Option<Box<dyn Iterator<Item = &'a dyn miette::Diagnostic> + 'a>> {
        if self.related.is_empty() {
            None
        } else {
            Some(Box::new(
                self.related.iter().map(|r| r as &dyn miette::Diagnostic),
            ))
        }
    }
}

/// "Did you mean …?" — the closest candidate by edit distance, if it is close enough.
pub fn did_you_mean<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let d = edit_distance(&name.to_lowercase(), &c.to_lowercase());
        let limit = (name.chars().count().max(c.chars().count()) / 3).max(1);
        if d <= limit && best.is_none_or(|(bd, bc)| d < bd || (d == bd && c < bc)) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn suggestions_are_close_names() {
        assert_eq!(did_you_mean("capp", ["cap", "res", "j"]), Some("cap"));
        assert_eq!(did_you_mean("xyz", ["cap", "res"]), None);
        assert_eq!(
            did_you_mean("hydrolic", ["hydraulic", "rotational"]),
            Some("hydraulic")
        );
    }
}
