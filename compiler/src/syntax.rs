//! From text to [`ast::File`]: runs the pest parser and lowers its parse tree.
//!
//! A syntax error ends the file's parse (pest does not recover); it is reported with
//! the rules it expected named in words (`Rule::describe`).

use crate::ast::*;
use crate::diagnostic::{Code, Diagnostic};
use crate::source::{FileId, Span};
use pest::iterators::Pair;
use shhs_grammar::{Parser, Rule, ShhsParser};

/// Brackets nested deeper than this are refused before pest sees them: its recursive
/// descent (and every stage after it) would otherwise overflow the stack.
pub const MAX_NESTING: usize = 100;

/// Words that begin a statement: an `if` or `not` before one belongs to another.
const STATEMENT_WORDS: &[&str] = &[
    "param",
    "require",
    "follow",
    "signal",
    "output",
    "energy",
    "element",
    "input",
    "state",
    "der",
    "initial",
    "design",
    "map",
    "junction",
    "bond",
    "use",
    "component",
    "model",
    "port",
    "controller",
];

/// The first place nested deeper than `MAX_NESTING`, outside comments and strings:
/// brackets, and inside them `if` and `not` (each opens a level of the parser's
/// recursion until its statement, bracket or argument ends); a run of prefix minus signs
/// or a line of `^` counts as nesting too.
fn too_nested(text: &str) -> Option<usize> {
    let b = text.as_bytes();
    let (mut depth, mut i) = (0usize, 0);
    let (mut minus_run, mut pow_run) = (0usize, 0usize);
    // The `if`s and `not`s open in each bracket level, and their sum.
    let mut words: Vec<usize> = vec![0];
    let mut open_words = 0usize;
    while i < b.len() {
        match b[i] {
            b'-' if b.get(i + 1) != Some(&b'>') && b.get(i.wrapping_sub(1)) != Some(&b'<') => {
                minus_run += 1;
                if minus_run > MAX_NESTING {
                    return Some(i);
                }
            }
            b'^' => {
                pow_run += 1;
                if pow_run > MAX_NESTING {
                    return Some(i);
                }
            }
            b' ' | b'\t' | b'\r' => {}
            b'\n' => {
                pow_run = 0;
                minus_run = 0;
            }
            _ => minus_run = 0,
        }
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'(' | b'{' | b'[' => {
                depth += 1;
                words.push(0);
                if depth + open_words > MAX_NESTING {
                    return Some(i);
                }
            }
            b')' | b'}' | b']' => {
                depth = depth.saturating_sub(1);
                if words.len() > 1 {
                    open_words -= words.pop().unwrap_or(0);
                }
            }
            b',' => {
                let level = words.last_mut().expect("one level at least");
                open_words -= std::mem::take(level);
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                let start = i;
                while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                    i += 1;
                }
                let word = &text[start..i];
                let level = words.last_mut().expect("one level at least");
                if word == "if" || word == "not" {
                    *level += 1;
                    open_words += 1;
                    if depth + open_words > MAX_NESTING {
                        return Some(start);
                    }
                } else if STATEMENT_WORDS.contains(&word) {
                    open_words -= std::mem::take(level);
                }
                minus_run = 0;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    None
}

/// An expression deeper than `ast::MAX_DEPTH` is an error, not a stack overflow later.
fn too_deep(e: Expr) -> Result<Expr, Diagnostic> {
    if e.depth <= crate::ast::MAX_DEPTH {
        return Ok(e);
    }
    Err(Diagnostic::new(
        Code::Syntax,
        format!(
            "this expression is nested more than {} deep",
            crate::ast::MAX_DEPTH
        ),
    )
    .label(e.span, "here")
    .help("split it: give parts of it names with `param` or `signal`"))
}

/// A number or unit written in a way pest would only trip over a token later, on the
/// next line maybe: `5e ohm` (an exponent without digits) and `5 mm2` (a power without
/// `^`). Found by a scan outside comments and strings, and named where they are.
fn malformed_quantity(text: &str, file: FileId) -> Option<Diagnostic> {
    let b = text.as_bytes();
    let word_at = |i: usize| {
        b.get(i)
            .is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_')
    };
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' && b[i] != b'\n' {
                    i += 1;
                }
                i += 1;
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                while word_at(i) {
                    i += 1;
                }
            }
            c if c.is_ascii_digit() => {
                let start = i;
                while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                    i += 1;
                }
                if matches!(b.get(i), Some(b'e' | b'E')) {
                    let mut j = i + 1;
                    if matches!(b.get(j), Some(b'+' | b'-')) {
                        j += 1;
                    }
                    if !b.get(j).is_some_and(u8::is_ascii_digit) && !word_at(i + 1) {
                        return Some(
                            Diagnostic::new(
                                Code::Syntax,
                                format!(
                                    "`{}` is not a number: its exponent has no digits",
                                    &text[start..j]
                                ),
                            )
                            .label(Span::new(file, start, j), "an exponent needs digits")
                            .help("write the exponent, e.g. `5e3`, or leave the `e` out"),
                        );
                    }
                    i = j;
                    continue;
                }
                // Spaces, then a unit whose last letters are followed by a digit: `mm2`.
                let mut j = i;
                while matches!(b.get(j), Some(b' ' | b'\t')) {
                    j += 1;
                }
                let unit = j;
                while b.get(j).is_some_and(u8::is_ascii_alphabetic) {
                    j += 1;
                }
                if j > unit && b.get(j).is_some_and(u8::is_ascii_digit) {
                    let mut k = j;
                    while b.get(k).is_some_and(u8::is_ascii_digit) {
                        k += 1;
                    }
                    if !word_at(k) {
                        let (u, p) = (&text[unit..j], &text[j..k]);
                        return Some(
                            Diagnostic::new(
                                Code::Syntax,
                                format!("`{u}{p}` is not a unit: a power is written with `^`"),
                            )
                            .label(Span::new(file, unit, k), "here")
                            .help(format!("write `{u}^{p}`")),
                        );
                    }
                }
                i = j.max(i);
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    None
}

pub fn parse_file(text: &str, file: FileId) -> Result<File, Diagnostic> {
    if let Some(at) = too_nested(text) {
        return Err(Diagnostic::new(
            Code::Syntax,
            format!("nested more than {MAX_NESTING} deep (brackets, `if`, `not`, prefix minus signs or powers)"),
        )
        .label(Span::new(file, at, at + 1), "this level is one too many")
        .help("split the expression: give parts of it names with `param` or `signal`"));
    }
    if let Some(d) = malformed_quantity(text, file) {
        return Err(d);
    }
    let mut pairs = ShhsParser::parse(Rule::file, text).map_err(|_| {
        // Parse again, asking pest to record the literal tokens it expected (a bracket, a
        // comma), which costs time, so only once there is an error to explain.
        pest::set_error_detail(true);
        let again = ShhsParser::parse(Rule::file, text);
        pest::set_error_detail(false);
        match again {
            Err(e) => syntax_error(e, file, text),
            Ok(_) => {
                Diagnostic::new(Code::Syntax, "syntax error").label(Span::new(file, 0, 0), "here")
            }
        }
    })?;
    let root = pairs.next().expect("the file rule always yields one pair");
    let l = Lower { file, text };
    let mut out = File {
        uses: Vec::new(),
        components: Vec::new(),
    };
    for item in root.into_inner() {
        match item.as_rule() {
            Rule::use_decl => {
                let span = l.span(&item);
                let s = item.into_inner().nth(1).expect("use has a string");
                out.uses.push(Use {
                    path: string_text(s),
                    span,
                });
            }
            Rule::component => out.components.push(l.component(item, false)?),
            Rule::model => out.components.push(l.component(item, true)?),
            Rule::EOI => {}
            r => unreachable!("unexpected item {r:?}"),
        }
    }
    Ok(out)
}

fn syntax_error(e: pest::error::Error<Rule>, file: FileId, text: &str) -> Diagnostic {
    use pest::error::{ErrorVariant, InputLocation};
    let (mut start, mut end) = match e.location {
        InputLocation::Pos(p) => (p, next_char_end(text, p)),
        InputLocation::Span((a, b)) => (a, b.max(next_char_end(text, a))),
    };
    let mut words: Vec<String> = match &e.variant {
        ErrorVariant::ParsingError { positives, .. } => {
            positives.iter().map(|&r| describe(r)).collect()
        }
        ErrorVariant::CustomError { .. } => Vec::new(),
    };
    let keyword_here = ShhsParser::parse(Rule::keyword, &text[start..])
        .ok()
        .map(|p| p.as_str().to_string());
    // The detailed attempts reach further than the rule positives when a bracket, `=` or
    // `,` was what was missing; only those literal tokens are worth naming.
    if let Some(att) = e.parse_attempts() {
        let punct: Vec<String> = att
            .expected_tokens()
            .iter()
            .map(|t| t.to_string()) // `ParsingToken` is not exported; its `Display` is the token.
            .filter(|t| ["}", ")", "]", "=", ",", ":", "(", "{"].contains(&t.as_str()))
            .collect();
        if att.max_position > start && keyword_here.is_none() && !punct.is_empty() {
            words.clear();
            start = att.max_position;
            end = next_char_end(text, start);
        }
        if att.max_position == start {
            words.extend(punct.into_iter().map(|t| format!("`{t}`")));
        }
    }
    if let Some(k) = &keyword_here {
        if words.iter().any(|w| w == "a name") {
            return Diagnostic::new(
                Code::Syntax,
                format!("syntax error: `{k}` is a keyword and cannot be used as a name"),
            )
            .label(Span::new(file, start, start + k.len()), "a keyword")
            .help("choose another name, e.g. `{k}_1`".replace("{k}", k));
        }
    }
    let found = text[start..]
        .chars()
        .next()
        .map_or("the end of the file".to_string(), |c| {
            let word: String = text[start..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .take(20)
                .collect();
            if !word.is_empty() {
                format!("`{word}`")
            } else if c.is_whitespace() {
                "a space".to_string()
            } else if c.is_control() {
                // A NUL or an escape character would garble the terminal: name it.
                format!("the control character U+{:04X}", c as u32)
            } else {
                format!("`{c}`")
            }
        });
    words.sort();
    words.dedup();
    let message = match (&e.variant, words.len()) {
        (ErrorVariant::CustomError { message }, _) => message.clone(),
        (_, 0) => format!("unexpected {found}"),
        (_, 1) => format!("expected {}, found {found}", words[0]),
        (_, n) => format!(
            "expected {} or {}, found {found}",
            words[..n - 1].join(", "),
            words[n - 1]
        ),
    };
    Diagnostic::new(Code::Syntax, format!("syntax error: {message}"))
        .label(Span::new(file, start, end), "here")
}

/// The keyword tokens, which carry no information once parsed.
fn is_keyword(r: Rule) -> bool {
    use Rule::*;
    matches!(
        r,
        kw_use
            | kw_component
            | kw_model
            | kw_param
            | kw_require
            | kw_follow
            | kw_by
            | kw_holding
            | kw_study
            | kw_limit
            | kw_port
            | kw_junction
            | kw_element
            | kw_bond
            | kw_input
            | kw_table
            | kw_map
            | kw_controller
            | kw_state
            | kw_der
            | kw_signal
            | kw_initial
            | kw_output
            | kw_energy
            | kw_design
            | kw_integral
            | kw_if
            | kw_then
            | kw_else
            | kw_and
            | kw_or
            | kw_not
    )
}

/// Rules that begin a statement are all "a statement" in a message.
fn describe(r: Rule) -> String {
    use Rule::*;
    match r {
        param_decl | port_decl | junction_decl | element_decl | bond_decl | input_decl
        | map_decl | kw_map | controller | initial_decl | output_decl | energy_decl
        | instance_decl | design_decl | require_decl | follow_decl | study_decl | limit_decl
        | kw_param | kw_port | kw_junction | kw_element | kw_bond | kw_input | kw_controller
        | kw_initial | kw_output | kw_energy | kw_design | kw_require | kw_follow | kw_study
        | kw_limit => "a statement".into(),
        _ => r.describe().into(),
    }
}

fn next_char_end(text: &str, p: usize) -> usize {
    text[p..].chars().next().map_or(p, |c| p + c.len_utf8())
}

/// The next child of a parse-tree node. The grammar fixes each node's children, so a
/// missing one is a bug in the grammar or the lowering, not in the input.
fn child<'i>(it: &mut impl Iterator<Item = Pair<'i, Rule>>) -> Pair<'i, Rule> {
    it.next().expect("the grammar gives this node this child")
}

fn string_text(pair: Pair<Rule>) -> String {
    pair.into_inner()
        .next()
        .map_or(String::new(), |p| p.as_str().to_string())
}

struct Lower<'t> {
    file: FileId,
    text: &'t str,
}

/// The end of `text[start..end]` with trailing white space and comments removed.
fn trim_end(text: &str, start: usize, mut end: usize) -> usize {
    loop {
        let t = text[start..end].trim_end();
        end = start + t.len();
        if t.ends_with("*/") {
            if let Some(open) = t.rfind("/*") {
                end = start + open;
                continue;
            }
        }
        let line_start = t.rfind('\n').map_or(0, |i| i + 1);
        match t[line_start..].find("//") {
            Some(c) if !t[line_start..line_start + c].contains('"') => end = start + line_start + c,
            _ => return end,
        }
    }
}

impl Lower<'_> {
    /// A node's span without the white space and comments pest skipped while looking
    /// for an optional part that was not there.
    fn span(&self, p: &Pair<Rule>) -> Span {
        let s = p.as_span();
        Span::new(
            self.file,
            s.start(),
            trim_end(self.text, s.start(), s.end()),
        )
    }

    fn ident(&self, p: Pair<Rule>) -> Ident {
        debug_assert_eq!(p.as_rule(), Rule::ident);
        Ident {
            name: p.as_str().to_string(),
            span: self.span(&p),
        }
    }

    fn path(&self, p: Pair<Rule>) -> Path {
        let span = self.span(&p);
        Path {
            parts: p.into_inner().map(|i| self.ident(i)).collect(),
            span,
        }
    }

    /// Skip keyword pairs at the front of a statement's children.
    fn children<'i>(&self, p: Pair<'i, Rule>) -> impl Iterator<Item = Pair<'i, Rule>> {
        p.into_inner().filter(|c| !is_keyword(c.as_rule()))
    }

    fn component(&self, p: Pair<Rule>, is_model: bool) -> Result<Component, Diagnostic> {
        let mut it = self.children(p);
        let name = self.ident(child(&mut it));
        let mut params = Vec::new();
        let mut body = Vec::new();
        for c in it {
            match c.as_rule() {
                Rule::param_list => {
                    for spec in c.into_inner() {
                        params.push(self.param(spec)?);
                    }
                }
                Rule::block => {
                    for s in c.into_inner() {
                        if s.as_rule() == Rule::param_decl {
                            params.push(self.param(s)?);
                        } else {
                            body.push(self.stmt(s)?);
                        }
                    }
                }
                r => unreachable!("component child {r:?}"),
            }
        }
        Ok(Component {
            name,
            is_model,
            params,
            body,
        })
    }

    fn param(&self, p: Pair<Rule>) -> Result<ParamDecl, Diagnostic> {
        let span = self.span(&p);
        let mut it = self.children(p).peekable();
        let signal = it.peek().is_some_and(|c| c.as_rule() == Rule::signal_mark);
        if signal {
            it.next();
        }
        let name = self.ident(child(&mut it));
        let mut unit = None;
        let mut default = None;
        for c in it {
            match c.as_rule() {
                Rule::unit => unit = Some(self.unit(c)),
                Rule::expr => default = Some(self.expr(c)?),
                r => unreachable!("param child {r:?}"),
            }
        }
        Ok(ParamDecl {
            signal,
            name,
            unit,
            default,
            span,
        })
    }

    fn stmt(&self, p: Pair<Rule>) -> Result<Stmt, Diagnostic> {
        let span = self.span(&p);
        let rule = p.as_rule();
        let mut it = self.children(p);
        Ok(match rule {
            Rule::port_decl => {
                let name = self.ident(child(&mut it));
                let domain = self.ident(child(&mut it));
                Stmt::Port(PortDecl { name, domain, span })
            }
            Rule::junction_decl => {
                let name = self.ident(child(&mut it));
                let kind = match child(&mut it).as_str() {
                    "0" => JunctionKind::Zero,
                    _ => JunctionKind::One,
                };
                Stmt::Junction(JunctionDecl { name, kind, span })
            }
            Rule::element_decl => {
                let name = self.ident(child(&mut it));
                let kind = self.ident(child(&mut it));
                let mut flags = Vec::new();
                let mut args = Vec::new();
                for group in it {
                    for a in group.into_inner() {
                        match a.as_rule() {
                            Rule::flag => flags.push(self.ident(child(&mut a.into_inner()))),
                            Rule::named_arg => args.push(self.named_arg(a)?),
                            r => unreachable!("element arg {r:?}"),
                        }
                    }
                }
                Stmt::Element(ElementDecl {
                    name,
                    kind,
                    flags,
                    args,
                    span,
                })
            }
            Rule::bond_decl => {
                let mut ends = Vec::new();
                let mut arrows = Vec::new();
                for c in it {
                    match c.as_rule() {
                        Rule::endpoint => ends.push(self.path(child(&mut c.into_inner()))),
                        Rule::arrow => arrows.push(if c.as_str() == "->" {
                            Arrow::Right
                        } else {
                            Arrow::Left
                        }),
                        r => unreachable!("bond child {r:?}"),
                    }
                }
                Stmt::Bond(BondDecl { ends, arrows })
            }
            Rule::input_decl => {
                let name = self.ident(child(&mut it));
                let src = child(&mut it);
                let source = match src.as_rule() {
                    Rule::table_call => InputSource::Table(self.table(src)),
                    _ => InputSource::Expr(self.expr(src)?),
                };
                Stmt::Input(InputDecl { name, source, span })
            }
            Rule::map_decl => {
                let name = self.ident(child(&mut it));
                let table = self.table(child(&mut it));
                Stmt::Map(MapDecl { name, table, span })
            }
            Rule::controller => {
                let name = self.ident(child(&mut it));
                let mut stmts = Vec::new();
                for s in it {
                    let sspan = self.span(&s);
                    let srule = s.as_rule();
                    if srule == Rule::param_decl {
                        stmts.push(CtrlStmt::Param(self.param(s)?));
                        continue;
                    }
                    let mut si = self.children(s);
                    let n = self.ident(child(&mut si));
                    let v = self.expr(child(&mut si))?;
                    stmts.push(match srule {
                        Rule::state_decl => CtrlStmt::State {
                            name: n,
                            initial: v,
                            span: sspan,
                        },
                        Rule::der_decl => CtrlStmt::Der {
                            state: n,
                            value: v,
                            span: sspan,
                        },
                        Rule::signal_decl => CtrlStmt::Signal {
                            name: n,
                            value: v,
                            span: sspan,
                        },
                        r => unreachable!("controller statement {r:?}"),
                    });
                }
                Stmt::Controller(ControllerDecl { name, stmts })
            }
            Rule::initial_decl => {
                let target = self.path(child(&mut it));
                let value = self.expr(child(&mut it))?;
                Stmt::Initial(InitialDecl {
                    target,
                    value,
                    span,
                })
            }
            Rule::output_decl => {
                let name = self.ident(child(&mut it));
                let value = self.expr(child(&mut it))?;
                Stmt::Output(OutputDecl { name, value, span })
            }
            Rule::energy_decl => {
                let name = self.ident(child(&mut it));
                let integrand = self.expr(child(&mut it))?;
                Stmt::Energy(EnergyDecl {
                    name,
                    integrand,
                    span,
                })
            }
            Rule::design_decl => {
                let name = self.ident(child(&mut it));
                let args = it.map(|a| self.named_arg(a)).collect::<Result<_, _>>()?;
                Stmt::Design(DesignDecl { name, args, span })
            }
            Rule::require_decl => {
                let cond = self.expr(child(&mut it))?;
                let message = it.next().map(string_text);
                Stmt::Require(RequireDecl {
                    cond,
                    message,
                    span,
                })
            }
            Rule::follow_decl => {
                let target = self.path(child(&mut it));
                let speed = self.expr(child(&mut it))?;
                let demand = self.path(child(&mut it));
                let mut range = Vec::new();
                let mut holding = Vec::new();
                for p in it {
                    match p.as_rule() {
                        Rule::named_arg => range.push(self.named_arg(p)?),
                        _ => holding.push(self.path(p)),
                    }
                }
                Stmt::Follow(FollowDecl {
                    target,
                    speed,
                    demand,
                    range,
                    holding,
                    span,
                })
            }
            Rule::study_decl => {
                let args = it.map(|a| self.named_arg(a)).collect::<Result<_, _>>()?;
                Stmt::Study(StudyDecl { args, span })
            }
            Rule::limit_decl => {
                let cond = self.expr(child(&mut it))?;
                Stmt::Limit(LimitDecl { cond, span })
            }
            Rule::instance_decl => {
                let name = self.ident(child(&mut it));
                let component = self.ident(child(&mut it));
                let args = it.map(|a| self.named_arg(a)).collect::<Result<_, _>>()?;
                Stmt::Instance(InstanceDecl {
                    name,
                    component,
                    args,
                    span,
                })
            }
            r => unreachable!("statement {r:?}"),
        })
    }

    fn named_arg(&self, p: Pair<Rule>) -> Result<NamedArg, Diagnostic> {
        let span = self.span(&p);
        let mut it = p.into_inner();
        let name = self.ident(child(&mut it));
        let value = self.expr(child(&mut it))?;
        Ok(NamedArg { name, value, span })
    }

    fn table(&self, p: Pair<Rule>) -> TableDecl {
        let span = self.span(&p);
        let mut it = self.children(p);
        let s = child(&mut it);
        let path_span = self.span(&s);
        let path = string_text(s);
        let columns = it
            .map(|c| {
                let cspan = self.span(&c);
                let mut ci = c.into_inner();
                let name = self.ident(child(&mut ci));
                let column = self.ident(child(&mut ci));
                let unit = ci.next().map(|u| self.unit(u));
                ColumnMap {
                    name,
                    column,
                    unit,
                    span: cspan,
                }
            })
            .collect();
        TableDecl {
            path,
            path_span,
            columns,
            span,
        }
    }

    fn unit(&self, p: Pair<Rule>) -> UnitExpr {
        debug_assert_eq!(p.as_rule(), Rule::unit);
        let mut it = p.into_inner();
        let mut acc = self.unit_factor(child(&mut it));
        while let Some(op) = it.next() {
            let rhs = self.unit_factor(child(&mut it));
            acc = if op.as_str() == "*" {
                UnitExpr::Mul(Box::new(acc), Box::new(rhs))
            } else {
                UnitExpr::Div(Box::new(acc), Box::new(rhs))
            };
        }
        acc
    }

    fn unit_factor(&self, p: Pair<Rule>) -> UnitExpr {
        let span = self.span(&p);
        let mut it = p.into_inner();
        let base = child(&mut it);
        let base = match base.as_rule() {
            Rule::unit_name => UnitExpr::Name(Ident {
                name: base.as_str().to_string(),
                span: self.span(&base),
            }),
            Rule::unit => self.unit(base),
            r => unreachable!("unit factor {r:?}"),
        };
        match it.next() {
            // The grammar admits only digits here; a power too large for i32 saturates and
            // is caught as an absurd unit downstream.
            Some(pow) => UnitExpr::Pow(
                Box::new(base),
                pow.as_str().parse().unwrap_or(i32::MAX),
                span,
            ),
            None => base,
        }
    }

    fn expr(&self, p: Pair<Rule>) -> Result<Expr, Diagnostic> {
        let span = self.span(&p);
        let rule = p.as_rule();
        if rule == Rule::path {
            return Ok(Expr::new(ExprKind::Path(self.path(p)), span));
        }
        let mut it = p
            .into_inner()
            .filter(|c| !matches!(c.as_rule(), Rule::kw_if | Rule::kw_then | Rule::kw_else));
        let mk = |kind| too_deep(Expr::new(kind, span));
        match rule {
            Rule::expr => self.expr(child(&mut it)),
            Rule::if_expr => {
                let c = self.expr(child(&mut it))?;
                let a = self.expr(child(&mut it))?;
                let b = self.expr(child(&mut it))?;
                mk(ExprKind::If(Box::new(c), Box::new(a), Box::new(b)))
            }
            Rule::or_expr | Rule::and_expr => {
                let op = if rule == Rule::or_expr {
                    BinOp::Or
                } else {
                    BinOp::And
                };
                let mut acc = self.expr(child(&mut it))?;
                for c in it {
                    if matches!(c.as_rule(), Rule::kw_or | Rule::kw_and) {
                        continue;
                    }
                    let rhs = self.expr(c)?;
                    let s = acc.span.to(rhs.span);
                    acc = too_deep(Expr::new(
                        ExprKind::Binary(op, Box::new(acc), Box::new(rhs)),
                        s,
                    ))?;
                }
                Ok(acc)
            }
            Rule::not_expr => {
                let first = child(&mut it);
                if first.as_rule() == Rule::not_op {
                    let inner = self.expr(child(&mut it))?;
                    mk(ExprKind::Unary(UnOp::Not, Box::new(inner)))
                } else {
                    self.expr(first)
                }
            }
            Rule::cmp_expr | Rule::add_expr | Rule::mul_expr => {
                let mut acc = self.expr(child(&mut it))?;
                while let Some(op) = it.next() {
                    let op = match op.as_str() {
                        "+" => BinOp::Add,
                        "-" => BinOp::Sub,
                        "*" => BinOp::Mul,
                        "/" => BinOp::Div,
                        "<" => BinOp::Lt,
                        "<=" => BinOp::Le,
                        ">" => BinOp::Gt,
                        ">=" => BinOp::Ge,
                        "==" => BinOp::Eq,
                        _ => BinOp::Ne,
                    };
                    let rhs = self.expr(child(&mut it))?;
                    let s = acc.span.to(rhs.span);
                    acc = too_deep(Expr::new(
                        ExprKind::Binary(op, Box::new(acc), Box::new(rhs)),
                        s,
                    ))?;
                }
                Ok(acc)
            }
            Rule::unary => {
                let first = child(&mut it);
                if first.as_rule() == Rule::neg {
                    let inner = self.expr(child(&mut it))?;
                    mk(ExprKind::Unary(UnOp::Neg, Box::new(inner)))
                } else {
                    self.expr(first)
                }
            }
            Rule::pow_expr => {
                let base = self.expr(child(&mut it))?;
                match it.next() {
                    Some(e) => {
                        let e = self.expr(e)?;
                        mk(ExprKind::Binary(BinOp::Pow, Box::new(base), Box::new(e)))
                    }
                    None => Ok(base),
                }
            }
            Rule::quantity => {
                let num = child(&mut it);
                let value: f64 = num.as_str().parse().map_err(|_| {
                    Diagnostic::new(
                        Code::InvalidNumber,
                        format!("`{}` is not a number", num.as_str()),
                    )
                    .label(self.span(&num), "here")
                })?;
                if !value.is_finite() {
                    return Err(Diagnostic::new(
                        Code::InvalidNumber,
                        format!("`{}` is too large to be a finite number", num.as_str()),
                    )
                    .label(self.span(&num), "overflows a 64-bit float")
                    .help(
                        "numbers must lie within ±1.8e308; use a unit prefix or a smaller value",
                    ));
                }
                let mantissa = num.as_str().split(['e', 'E']).next().unwrap_or("");
                if value == 0.0 && mantissa.chars().any(|c| ('1'..='9').contains(&c)) {
                    return Err(Diagnostic::new(
                        Code::InvalidNumber,
                        format!("`{}` is too small: it would be zero", num.as_str()),
                    )
                    .label(self.span(&num), "underflows a 64-bit float")
                    .help("numbers must be 0 or beyond ±4.9e-324; use a unit prefix or a larger value"));
                }
                let unit = it.next().map(|u| self.unit(u));
                mk(ExprKind::Number { value, unit })
            }
            Rule::call => {
                let name = self.ident(child(&mut it));
                let args = it.map(|a| self.expr(a)).collect::<Result<_, _>>()?;
                mk(ExprKind::Call(name, args))
            }
            r => unreachable!("expression rule {r:?}"),
        }
    }
}

/// Parse a unit on its own (`cc/rev`, `N*m*s`), as the command line's `--set` gives it.
pub fn parse_unit(text: &str, file: FileId) -> Result<UnitExpr, Diagnostic> {
    let mut pairs = ShhsParser::parse(Rule::unit, text).map_err(|e| syntax_error(e, file, text))?;
    let p = pairs.next().expect("the unit rule yields one pair");
    if p.as_str().len() != text.len() {
        return Err(
            Diagnostic::new(Code::UnknownUnit, format!("`{text}` is not a unit"))
                .label(Span::new(file, p.as_str().len(), text.len()), "unexpected"),
        );
    }
    Ok(Lower { file, text }.unit(p))
}
