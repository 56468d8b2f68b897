//! Resolution: from parsed files to a checked, flat [`BondGraph`].
//!
//! First every file is loaded (`load`), then the model is instantiated into scopes
//! (`declare`), bonds are joined through ports and domains inferred (`connect`), and
//! finally every expression is resolved to SI and dimension-checked (`exprs`, `laws`).
//! Each step collects all the diagnostics it finds; later steps run on what is sound.

mod connect;
mod declare;
mod design;
mod exprs;
mod follow;
mod laws;
mod load;
mod maps;
pub(crate) mod quasi_static;
mod require;
mod study;

use crate::ast;
use crate::diagnostic::{Code, Diagnostic, Failure};
use crate::expr::Expr;
use crate::graph::{BondGraph, Domain, Kind};
use crate::source::{Loader, SourceMap, Span};
use crate::units::Dim;
use std::collections::{BTreeMap, HashMap};

/// Values given from outside the model (the command line, an optimiser), by flat name.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// SI value and, where a unit was given, its dimension.
    pub values: BTreeMap<String, (f64, Option<Dim>)>,
    /// Where a value came from, for messages (`` `--set V_a=8L` ``, `` p.params:3: `V_a = 8 L` ``);
    /// a name without one reads `` `--set NAME` ``.
    pub origins: BTreeMap<String, String>,
    /// Storages to hold in equilibrium (`--quasi-static`): element names, a name standing
    /// for everything inside an instance (`mp` for `mp.oil`), `*` matching any run of
    /// characters (`*.oil`).
    pub quasi_static: Vec<String>,
    /// A `quasi_static` name that selects nothing is no error (`shhs compare` gives the
    /// same names to every model; the command checks each selects something somewhere).
    pub quasi_static_optional: bool,
    /// Derive the backward-facing evaluation of the model (`backward::derive`): its
    /// `follow` statement imposes the speed and solves for the demand.
    pub backward: bool,
}

impl Overrides {
    /// How the value of `name` was given, for a message.
    pub fn origin(&self, name: &str) -> String {
        self.origins
            .get(name)
            .cloned()
            .unwrap_or_else(|| format!("`--set {name}`"))
    }
}

/// A checked model and the sources its spans point into.
pub struct Resolved {
    /// The checked, flattened model.
    pub graph: BondGraph,
    /// Every file read, for diagnostics later stages report.
    pub sources: SourceMap,
}

/// Load `root` and everything it imports, and resolve its model.
pub fn resolve(
    root: &str,
    loader: &dyn Loader,
    overrides: &Overrides,
) -> Result<Resolved, Failure> {
    let loader = &Digesting::new(loader);
    let mut diags = Vec::new();
    let program = load::load(root, loader, &mut diags);
    let Some(model) = program.model else {
        return Err(Failure {
            sources: program.sources,
            diagnostics: diags,
        });
    };
    let mut r = Resolver::new(&program, loader, overrides);
    r.diags = diags;
    r.instantiate_model(model);
    r.connect();
    r.resolve_all();
    // `finish` checks the design statements too: its diagnostics join the others.
    let mut graph = r.finish();
    graph.files_digest = loader.digest();
    graph.follow = r.follow(&graph);
    let mut diags = std::mem::take(&mut r.diags);
    diags.extend(quasi_static::mark(
        &mut graph,
        &overrides.quasi_static,
        overrides.quasi_static_optional,
    ));
    // The values in force meet what the model requires of them: `check` refuses what a
    // run would.
    if diags.is_empty() {
        diags.extend(crate::equations::values::check(&graph));
    }
    if overrides.backward && diags.is_empty() {
        match crate::backward::derive(&graph) {
            Ok(b) => graph = b,
            Err(d) => diags.push(d),
        }
    }
    let Program { sources, .. } = program;
    if diags.is_empty() {
        Ok(Resolved { graph, sources })
    } else {
        // Stable order: by file, then position.
        diags.sort_by_key(|d| d.span().map(|s| (s.file, s.start)));
        Err(Failure {
            sources,
            diagnostics: diags,
        })
    }
}

use load::Program;

/// A loader that digests every text it serves (`BondGraph::files_digest`), each with its
/// length so that no two sequences of texts digest alike by their joins.
struct Digesting<'a> {
    inner: &'a dyn Loader,
    hash: std::cell::RefCell<sha2::Sha256>,
}

impl<'a> Digesting<'a> {
    fn new(inner: &'a dyn Loader) -> Self {
        use sha2::Digest;
        Digesting {
            inner,
            hash: std::cell::RefCell::new(sha2::Sha256::new()),
        }
    }

    fn eat(&self, bytes: &[u8]) {
        use sha2::Digest;
        let mut h = self.hash.borrow_mut();
        h.update((bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    }

    fn digest(&self) -> String {
        use sha2::Digest;
        let d = self.hash.borrow().clone().finalize();
        d.iter().map(|b| format!("{b:02x}")).collect()
    }
}

impl Loader for Digesting<'_> {
    fn load(&self, path: &str) -> Result<String, String> {
        let text = self.inner.load(path)?;
        self.eat(text.as_bytes());
        Ok(text)
    }
    fn table_columns(&self, path: &str) -> Result<Vec<String>, String> {
        let columns = self.inner.table_columns(path)?;
        self.eat(columns.join("\n").as_bytes());
        Ok(columns)
    }
}

pub(crate) type ScopeId = usize;

/// What a name in a scope stands for.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Entity {
    Param(u32),
    Element(u32),
    Port(u32),
    Instance(ScopeId),
    Input(u32),
    Map(u32),
    Controller(ScopeId),
    Signal(u32),
    State(u32),
    Output(u32),
    Energy(u32),
    /// Declared but broken (an unknown component or kind, already reported): uses of
    /// it are dropped silently so one mistake gives one diagnostic.
    Poisoned,
}

impl Entity {
    fn what(self) -> &'static str {
        match self {
            Entity::Param(_) => "a parameter",
            Entity::Element(_) => "an element",
            Entity::Port(_) => "a port",
            Entity::Instance(_) => "a component instance",
            Entity::Input(_) => "an input",
            Entity::Map(_) => "a map",
            Entity::Controller(_) => "a controller",
            Entity::Signal(_) => "a signal",
            Entity::State(_) => "a controller state",
            Entity::Output(_) => "an output",
            Entity::Energy(_) => "an energy",
            Entity::Poisoned => "something with an error",
        }
    }
}

/// The names declared in one component instance or controller.
pub(crate) struct Scope {
    /// `""` for the model, `mp` for an instance, `mp.ctl` for a controller inside it.
    pub prefix: String,
    pub names: HashMap<String, (Entity, Span)>,
    /// Controllers see their component's names; instances see only their own.
    pub parent: Option<ScopeId>,
    /// The component this scope instantiates (name), for messages.
    pub component: String,
    /// The instance statement (`None` for the model).
    pub instance_span: Option<Span>,
    /// The scope the instance statement is in.
    pub caller: Option<ScopeId>,
}

impl Scope {
    fn flat(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{}", self.prefix, name)
        }
    }
}

/// The type of an expression while it is checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Ty {
    Dim(Dim),
    /// A bare `0`: fits any dimension.
    Zero,
    Bool,
    /// Already reported; suppresses follow-on errors.
    Unknown,
}

/// A value computed on first use, so that definitions may come in any order and cycles
/// are found.
pub(crate) enum Lazy<T> {
    Todo,
    Busy,
    Done(T),
}

pub(crate) struct ParamSlot<'a> {
    pub name: String,
    pub span: Span,
    /// The expression and the scope it is read in (the caller's, for an instance argument).
    pub source: Option<(&'a ast::Expr, ScopeId)>,
    pub unit: Option<&'a ast::UnitExpr>,
    pub overridden: Option<(f64, Option<Dim>)>,
    pub value: Lazy<(Expr, Ty)>,
    /// Its value sets a dimension (the exponent of a base with a unit): fixed when the
    /// model is compiled, so no run may set it.
    pub fixed: bool,
}

pub(crate) struct ElementSlot<'a> {
    pub name: String,
    pub kind: Kind,
    /// Written as the kind's modulated twin (`MTF`).
    pub modulated: bool,
    pub decl: Option<&'a ast::ElementDecl>,
    pub scope: ScopeId,
    pub span: Span,
    pub bonds: Vec<u32>,
    pub domain: Option<Domain>,
    pub through: bool,
    pub initial: Option<(Expr, Span)>,
    /// Set once the element's law resolved; a junction has none to resolve, and
    /// `Law::unresolved` gives it its own.
    pub law: Option<crate::graph::Law>,
    /// The element's name where it was declared, for labels.
    pub name_span: Span,
    /// The statement in the model that brought it in (`mp = Pump(…)`), if any.
    pub instance: Option<Span>,
    /// Touched by an error already reported (a bond end that did not resolve, a broken
    /// port, an unknown domain): checks that would only repeat it are skipped.
    pub tainted: bool,
}

pub(crate) struct ExprSlot<'a> {
    pub name: String,
    pub span: Span,
    pub source: &'a ast::Expr,
    pub scope: ScopeId,
    /// The unit a component's `signal` parameter declares.
    pub unit: Option<&'a ast::UnitExpr>,
    pub value: Lazy<(Expr, Ty)>,
}

pub(crate) struct StateSlot<'a> {
    pub name: String,
    pub span: Span,
    pub initial: &'a ast::Expr,
    pub der: Option<&'a ast::Expr>,
    pub der_value: Option<Expr>,
    pub scope: ScopeId,
    pub value: Lazy<(Expr, Ty)>,
}

pub(crate) struct InputSlot<'a> {
    pub name: String,
    pub span: Span,
    pub decl: &'a ast::InputDecl,
    pub scope: ScopeId,
    pub value: Lazy<(crate::graph::InputSource, Vec<Ty>)>,
}

pub(crate) struct MapSlot<'a> {
    pub name: String,
    pub decl: &'a ast::MapDecl,
    /// `None` once reported.
    pub value: Lazy<Option<crate::graph::Map>>,
}

/// A port: a named place where a bond inside a component meets one outside it.
pub(crate) struct PortSlot {
    pub name: String,
    pub domain: Option<Domain>,
    pub span: Span,
    pub owner: ScopeId,
    /// Raw bonds that touch it from inside its component, and from outside.
    pub inside: Vec<u32>,
    pub outside: Vec<u32>,
    /// The final bond it became part of.
    pub bond: Option<u32>,
    /// On a path with an error already reported (a bond to an instance that failed):
    /// no further diagnostic about how it is bonded.
    pub tainted: bool,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum End {
    Node(u32),
    Port(u32),
}

pub(crate) struct RawBond {
    pub from: End,
    pub to: End,
    pub span: Span,
    /// Nesting depth of the scope that wrote it; the shallowest names a joined bond.
    pub depth: usize,
}

pub(crate) struct Resolver<'a> {
    pub prog: &'a Program,
    pub loader: &'a dyn Loader,
    pub overrides: &'a Overrides,
    pub diags: Vec<Diagnostic>,
    pub scopes: Vec<Scope>,
    pub params: Vec<ParamSlot<'a>>,
    pub elements: Vec<ElementSlot<'a>>,
    pub ports: Vec<PortSlot>,
    pub raw_bonds: Vec<RawBond>,
    /// Bond ends whose other end did not resolve.
    pub broken_ends: Vec<End>,
    pub bonds: Vec<crate::graph::Bond>,
    /// Per final bond: whether its domain is known (not in conflict or undetermined).
    pub bond_known: Vec<bool>,
    pub inputs: Vec<InputSlot<'a>>,
    pub maps: Vec<MapSlot<'a>>,
    pub signals: Vec<ExprSlot<'a>>,
    pub states: Vec<StateSlot<'a>>,
    pub outputs: Vec<ExprSlot<'a>>,
    pub energies: Vec<ExprSlot<'a>>,
    pub initials: Vec<(&'a ast::InitialDecl, ScopeId)>,
    /// The model's `design` statements (read in the model's scope, 0).
    pub designs: Vec<&'a ast::DesignDecl>,
    /// Every `require` statement, with the scope (instance) it is read in.
    pub requires: Vec<(&'a ast::RequireDecl, ScopeId)>,
    /// The model's `follow` statements (one is allowed).
    pub follows: Vec<&'a ast::FollowDecl>,
    /// The model's `study(…)` statements (one is sound) and `limit`s.
    pub studies: Vec<&'a ast::StudyDecl>,
    pub limit_decls: Vec<&'a ast::LimitDecl>,
    pub model_name: String,
}

impl<'a> Resolver<'a> {
    fn new(prog: &'a Program, loader: &'a dyn Loader, overrides: &'a Overrides) -> Self {
        Resolver {
            prog,
            loader,
            overrides,
            diags: Vec::new(),
            scopes: Vec::new(),
            params: Vec::new(),
            elements: Vec::new(),
            ports: Vec::new(),
            raw_bonds: Vec::new(),
            broken_ends: Vec::new(),
            bonds: Vec::new(),
            bond_known: Vec::new(),
            inputs: Vec::new(),
            maps: Vec::new(),
            signals: Vec::new(),
            states: Vec::new(),
            outputs: Vec::new(),
            energies: Vec::new(),
            initials: Vec::new(),
            designs: Vec::new(),
            requires: Vec::new(),
            follows: Vec::new(),
            studies: Vec::new(),
            limit_decls: Vec::new(),
            model_name: String::new(),
        }
    }

    pub fn error(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    /// Look a name up in a scope and, for controllers, the scopes around it.
    pub fn lookup(&self, scope: ScopeId, name: &str) -> Option<(Entity, Span)> {
        let mut s = Some(scope);
        while let Some(id) = s {
            if let Some(e) = self.scopes[id].names.get(name) {
                return Some(*e);
            }
            s = self.scopes[id].parent;
        }
        None
    }

    /// Names visible from a scope, for "did you mean".
    pub fn visible(&self, scope: ScopeId) -> Vec<String> {
        let mut out = Vec::new();
        let mut s = Some(scope);
        while let Some(id) = s {
            out.extend(self.scopes[id].names.keys().cloned());
            s = self.scopes[id].parent;
        }
        out
    }

    pub fn unknown_name(
        &self,
        name: &ast::Ident,
        scope: ScopeId,
        extra: &[&str],
        hint: &str,
    ) -> Diagnostic {
        let cands = self.visible(scope);
        let all = cands
            .iter()
            .map(String::as_str)
            .chain(extra.iter().copied());
        let mut d = Diagnostic::new(Code::UnknownName, format!("unknown name `{}`", name.name))
            .label(
                name.span,
                format!("not declared in {}", self.scope_title(scope)),
            );
        d = match crate::diagnostic::did_you_mean(&name.name, all) {
            Some(s) => d.help(format!("did you mean `{s}`?")),
            None if !hint.is_empty() => d.help(hint.to_string()),
            None => d,
        };
        d
    }

    pub fn scope_title(&self, scope: ScopeId) -> String {
        let s = &self.scopes[scope];
        if s.prefix.is_empty() {
            format!("model `{}`", s.component)
        } else {
            format!("`{}` ({})", s.prefix, s.component)
        }
    }
}
