//! Instantiation: walk the model and every component instance in it, declaring each
//! name in its scope with a hierarchical flat name, and collect the bonds as written.

use super::*;
use crate::ast::{CtrlStmt, Stmt};
use crate::diagnostic::did_you_mean;
use crate::source::FileId;

/// `name` given twice in one argument list.
pub(super) fn given_twice(name: &ast::Ident, first: Span) -> Diagnostic {
    Diagnostic::new(
        Code::DuplicateName,
        format!("`{}` is given twice", name.name),
    )
    .label(name.span, "given again here")
    .label(first, "first given here")
}

/// Components nest at most this deep (a guard against runaway recursion).
const MAX_DEPTH: usize = 64;

impl<'a> Resolver<'a> {
    pub(super) fn instantiate_model(&mut self, model: (FileId, usize)) {
        let comp = self.prog.component(model);
        self.model_name = comp.name.name.clone();
        let mut stack = vec![comp.name.name.clone()];
        self.instantiate(comp, String::new(), None, &mut stack);
        self.check_overrides();
    }

    /// Declare one component's contents; `call` is the instance and its caller's scope.
    fn instantiate(
        &mut self,
        comp: &'a ast::Component,
        prefix: String,
        call: Option<(&'a ast::InstanceDecl, ScopeId)>,
        stack: &mut Vec<String>,
    ) -> ScopeId {
        let scope = self.scopes.len();
        self.scopes.push(Scope {
            prefix,
            names: HashMap::new(),
            parent: None,
            component: comp.name.name.clone(),
            instance_span: call.map(|(i, _)| i.span),
            caller: call.map(|(_, c)| c),
        });

        self.declare_params(comp, scope, call);
        for stmt in &comp.body {
            self.declare_stmt(comp, stmt, scope, stack);
        }
        // Bonds and initial values name things declared anywhere in the body.
        for stmt in &comp.body {
            match stmt {
                Stmt::Bond(b) => self.declare_bonds(b, scope, stack.len()),
                Stmt::Initial(i) => self.initials.push((i, scope)),
                _ => {}
            }
        }
        scope
    }

    /// Declare a name in a scope, reporting a duplicate.
    fn declare(&mut self, scope: ScopeId, name: &ast::Ident, e: Entity) -> bool {
        if name.name == "t" {
            self.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    "`t` is the time and cannot be declared",
                )
                .label(name.span, "choose another name"),
            );
            return false;
        }
        if let Some((_, first)) = self.scopes[scope].names.get(&name.name) {
            let first = *first;
            self.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    format!("`{}` is declared twice", name.name),
                )
                .label(name.span, "declared again here")
                .label(first, "first declared here")
                .help("every name in a component or model must be different"),
            );
            return false;
        }
        self.scopes[scope]
            .names
            .insert(name.name.clone(), (e, name.span));
        true
    }

    fn declare_params(
        &mut self,
        comp: &'a ast::Component,
        scope: ScopeId,
        call: Option<(&'a ast::InstanceDecl, ScopeId)>,
    ) {
        if let Some((inst, _)) = call {
            let mut seen: BTreeMap<&str, Span> = BTreeMap::new();
            for a in &inst.args {
                if let Some(first) = seen.insert(&a.name.name, a.name.span) {
                    self.error(given_twice(&a.name, first));
                }
                if !comp.params.iter().any(|p| p.name.name == a.name.name) {
                    let mut d = Diagnostic::new(
                        Code::UnknownParameter,
                        format!("`{}` has no parameter `{}`", comp.name.name, a.name.name),
                    )
                    .label(a.name.span, "not a parameter of this component")
                    .label(
                        comp.name.span,
                        format!("`{}` is defined here", comp.name.name),
                    );
                    let names = comp.params.iter().map(|p| p.name.name.as_str());
                    d = match did_you_mean(&a.name.name, names) {
                        Some(s) => d.help(format!("did you mean `{s}`?")),
                        None => d.help(format!(
                            "its parameters are: {}",
                            comp.params
                                .iter()
                                .map(|p| p.name.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        )),
                    };
                    self.error(d);
                }
            }
        }
        for p in &comp.params {
            let flat = self.scopes[scope].flat(&p.name.name);
            let arg = call.and_then(|(inst, caller)| {
                inst.args
                    .iter()
                    .find(|a| a.name.name == p.name.name)
                    .map(|a| (&a.value, caller))
            });
            let source = arg.or(p.default.as_ref().map(|d| (d, scope)));
            if p.signal {
                // A command input: an expression of the caller's, resolved like a signal.
                match source {
                    Some((e, s)) => {
                        let id = self.signals.len() as u32;
                        self.signals.push(ExprSlot {
                            name: flat,
                            span: p.span,
                            source: e,
                            scope: s,
                            unit: p.unit.as_ref(),
                            value: Lazy::Todo,
                        });
                        self.declare(scope, &p.name, Entity::Signal(id));
                    }
                    None => {
                        let d = match call {
                            Some((inst, _)) => Diagnostic::new(
                                Code::MissingParameter,
                                format!("`{}` needs the signal `{}`", inst.name.name, p.name.name),
                            )
                            .label(inst.span, format!("no `{} = …` given here", p.name.name))
                            .label(p.name.span, "a signal input without a default"),
                            None => Diagnostic::new(
                                Code::MissingParameter,
                                format!("signal `{}` has no value", p.name.name),
                            )
                            .label(p.name.span, "declared without a value"),
                        };
                        self.error(d);
                        self.declare(scope, &p.name, Entity::Poisoned);
                    }
                }
                continue;
            }
            let overridden = self.overrides.values.get(&flat).copied();
            if source.is_none() && overridden.is_none() {
                let d = match call {
                    Some((inst, _)) => Diagnostic::new(
                        Code::MissingParameter,
                        format!(
                            "`{}` needs a value for parameter `{}`",
                            inst.name.name, p.name.name
                        ),
                    )
                    .label(inst.span, format!("no `{} = …` given here", p.name.name))
                    .label(p.name.span, "declared without a default")
                    .help(format!(
                        "give it: `{}({} = …)`",
                        comp.name.name, p.name.name
                    )),
                    None => Diagnostic::new(
                        Code::MissingParameter,
                        format!("parameter `{}` has no value", p.name.name),
                    )
                    .label(p.name.span, "declared without a value")
                    .help(format!(
                        "give it a default (`param {} = …`) or set it when running: `--set {}=…`",
                        p.name.name, p.name.name
                    )),
                };
                self.error(d);
            }
            let id = self.params.len() as u32;
            self.params.push(ParamSlot {
                name: flat,
                span: p.span,
                source,
                unit: p.unit.as_ref(),
                overridden,
                value: Lazy::Todo,
                fixed: false,
            });
            self.declare(scope, &p.name, Entity::Param(id));
        }
    }

    fn declare_stmt(
        &mut self,
        comp: &'a ast::Component,
        stmt: &'a Stmt,
        scope: ScopeId,
        stack: &mut Vec<String>,
    ) {
        match stmt {
            Stmt::Port(p) => {
                if comp.is_model {
                    self.error(
                        Diagnostic::new(Code::UnconnectedPort, "a model has no ports")
                            .label(p.span, "nothing outside the model can connect here")
                            .help("ports belong to components; in a model, bond to an element or junction"),
                    );
                    return;
                }
                let domain = self.domain(&p.domain);
                let id = self.ports.len() as u32;
                self.ports.push(PortSlot {
                    name: self.scopes[scope].flat(&p.name.name),
                    domain,
                    span: p.span,
                    owner: scope,
                    inside: Vec::new(),
                    outside: Vec::new(),
                    bond: None,
                    tainted: false,
                });
                self.declare(scope, &p.name, Entity::Port(id));
            }
            Stmt::Junction(j) => {
                let kind = match j.kind {
                    ast::JunctionKind::Zero => Kind::Zero,
                    ast::JunctionKind::One => Kind::One,
                };
                self.new_element(scope, &j.name, (kind, false), None, j.span);
            }
            Stmt::Element(e) => {
                let Some((kind, modulated)) = Kind::from_name(&e.kind.name) else {
                    let names: Vec<&str> = Kind::element_names().collect();
                    let mut d = Diagnostic::new(
                        Code::UnknownKind,
                        format!("unknown element kind `{}`", e.kind.name),
                    )
                    .label(e.kind.span, "not a bond graph element");
                    d = match did_you_mean(&e.kind.name, names.iter().copied()) {
                        Some(s) => d.help(format!("did you mean `{s}`?")),
                        None => d.help(format!(
                            "the kinds are {}; junctions are declared with `junction j: 0` or `junction j: 1`",
                            names.join(", ")
                        )),
                    };
                    self.error(d);
                    self.declare(scope, &e.name, Entity::Poisoned);
                    return;
                };
                self.new_element(scope, &e.name, (kind, modulated), Some(e), e.span);
            }
            Stmt::Instance(i) => self.declare_instance(i, scope, stack),
            Stmt::Input(i) => {
                let id = self.inputs.len() as u32;
                self.inputs.push(InputSlot {
                    name: self.scopes[scope].flat(&i.name.name),
                    span: i.span,
                    decl: i,
                    scope,
                    value: Lazy::Todo,
                });
                self.declare(scope, &i.name, Entity::Input(id));
            }
            Stmt::Map(m) => {
                let id = self.maps.len() as u32;
                self.maps.push(MapSlot {
                    name: self.scopes[scope].flat(&m.name.name),
                    decl: m,
                    value: Lazy::Todo,
                });
                self.declare(scope, &m.name, Entity::Map(id));
            }
            Stmt::Controller(c) => self.declare_controller(c, scope),
            Stmt::Output(o) => {
                let id = self.outputs.len() as u32;
                let slot = self.expr_slot(scope, &o.name, o.span, &o.value);
                self.outputs.push(slot);
                self.declare(scope, &o.name, Entity::Output(id));
            }
            Stmt::Energy(o) => {
                let id = self.energies.len() as u32;
                let slot = self.expr_slot(scope, &o.name, o.span, &o.integrand);
                self.energies.push(slot);
                self.declare(scope, &o.name, Entity::Energy(id));
            }
            Stmt::Require(q) => self.requires.push((q, scope)),
            Stmt::Follow(w) => {
                if comp.is_model {
                    self.follows.push(w);
                } else {
                    self.error(
                        Diagnostic::new(
                            Code::BadFollow,
                            "a `follow` statement belongs to the model, not to a component",
                        )
                        .label(w.span, format!("inside component `{}`", comp.name.name))
                        .help("write it in the model, naming the instance's junction: `follow car.v = cycle.speed by …`"),
                    );
                }
            }
            Stmt::Study(d) if comp.is_model => self.studies.push(d),
            Stmt::Limit(d) if comp.is_model => self.limit_decls.push(d),
            Stmt::Study(ast::StudyDecl { span, .. }) | Stmt::Limit(ast::LimitDecl { span, .. }) => {
                self.error(
                    Diagnostic::new(
                        Code::BadDesign,
                        "a study's roles and limits belong to the model, not to a component",
                    )
                    .label(*span, format!("inside component `{}`", comp.name.name))
                    .help("give the component an output and name it in the model's `study(…)` or `limit`"),
                );
            }
            Stmt::Design(d) => {
                if comp.is_model {
                    self.designs.push(d);
                } else {
                    self.error(
                        Diagnostic::new(
                            Code::BadDesign,
                            "design variables belong to the model, not to a component",
                        )
                        .label(d.span, format!("inside component `{}`", comp.name.name))
                        .help(format!(
                            "give the component a parameter and declare `design` on the model's parameter that sets it"
                        )),
                    );
                }
            }
            Stmt::Bond(_) | Stmt::Initial(_) => {}
        }
    }

    fn expr_slot(
        &self,
        scope: ScopeId,
        name: &ast::Ident,
        span: Span,
        e: &'a ast::Expr,
    ) -> ExprSlot<'a> {
        ExprSlot {
            name: self.scopes[scope].flat(&name.name),
            span,
            source: e,
            scope,
            unit: None,
            value: Lazy::Todo,
        }
    }

    fn new_element(
        &mut self,
        scope: ScopeId,
        name: &ast::Ident,
        (kind, modulated): (Kind, bool),
        decl: Option<&'a ast::ElementDecl>,
        span: Span,
    ) {
        let id = self.elements.len() as u32;
        if !self.declare(scope, name, Entity::Element(id)) {
            return;
        }
        let mut domain = None;
        let mut through = false;
        let mut tainted = false;
        if let Some(d) = decl {
            for f in &d.flags {
                if f.name == "through" {
                    through = true;
                } else if !kind.is_two_port() {
                    match self.domain(f) {
                        Some(dom) => domain = Some(dom),
                        None => tainted = true,
                    }
                }
            }
        }
        let instance = self.outermost_instance(scope);
        self.elements.push(ElementSlot {
            name: self.scopes[scope].flat(&name.name),
            kind,
            modulated,
            decl,
            scope,
            span,
            bonds: Vec::new(),
            domain,
            through,
            initial: None,
            law: None,
            name_span: name.span,
            instance,
            tainted,
        });
    }

    /// The instance statement in the model that (through nesting) brought `scope` in.
    pub(super) fn outermost_instance(&self, scope: ScopeId) -> Option<Span> {
        let mut found = None;
        let mut s = Some(scope);
        while let Some(id) = s {
            if self.scopes[id].instance_span.is_some() {
                found = self.scopes[id].instance_span;
            }
            s = self.scopes[id].parent.or(self.scopes[id].caller);
        }
        found
    }

    /// A domain name, or a diagnostic.
    pub(super) fn domain(&mut self, id: &ast::Ident) -> Option<Domain> {
        if let Some(d) = Domain::from_name(&id.name) {
            return Some(d);
        }
        let names = Domain::ALL.map(|d| d.name());
        let mut d = Diagnostic::new(Code::UnknownDomain, format!("unknown domain `{}`", id.name))
            .label(id.span, "not an energy domain");
        d = match did_you_mean(&id.name, names) {
            Some(s) => d.help(format!("did you mean `{s}`?")),
            None => d.help(format!("the domains are {}", names.join(", "))),
        };
        self.error(d);
        None
    }

    fn declare_instance(
        &mut self,
        i: &'a ast::InstanceDecl,
        scope: ScopeId,
        stack: &mut Vec<String>,
    ) {
        let Some(&at) = self.prog.components.get(&i.component.name) else {
            let names = self.prog.components.keys().map(String::as_str);
            let mut d = Diagnostic::new(
                Code::UnknownName,
                format!("unknown component `{}`", i.component.name),
            )
            .label(
                i.component.span,
                "no component of this name is defined or imported",
            );
            d = match did_you_mean(&i.component.name, names) {
                Some(s) => d.help(format!("did you mean `{s}`?")),
                None => d.help("define it with `component Name(…) { … }` or import its file with `use \"file.shhs\"`"),
            };
            self.error(d);
            self.declare(scope, &i.name, Entity::Poisoned);
            return;
        };
        let comp = self.prog.component(at);
        if stack.contains(&comp.name.name) {
            let mut chain = stack.clone();
            chain.push(comp.name.name.clone());
            self.error(
                Diagnostic::new(
                    Code::RecursiveComponent,
                    format!(
                        "component `{}` contains itself: {}",
                        comp.name.name,
                        chain.join(" → ")
                    ),
                )
                .label(i.span, "this instance closes the loop")
                .help("a component cannot be built out of itself; the expansion would never end"),
            );
            self.declare(scope, &i.name, Entity::Poisoned);
            return;
        }
        if stack.len() >= MAX_DEPTH {
            self.error(
                Diagnostic::new(
                    Code::RecursiveComponent,
                    format!("components nest deeper than {MAX_DEPTH} levels"),
                )
                .label(i.span, "here"),
            );
            self.declare(scope, &i.name, Entity::Poisoned);
            return;
        }
        let prefix = self.scopes[scope].flat(&i.name.name);
        stack.push(comp.name.name.clone());
        let child = self.instantiate(comp, prefix, Some((i, scope)), stack);
        stack.pop();
        self.declare(scope, &i.name, Entity::Instance(child));
    }

    fn declare_controller(&mut self, c: &'a ast::ControllerDecl, scope: ScopeId) {
        let cs = self.scopes.len();
        self.scopes.push(Scope {
            prefix: self.scopes[scope].flat(&c.name.name),
            names: HashMap::new(),
            parent: Some(scope),
            component: format!("controller {}", c.name.name),
            instance_span: None,
            caller: None,
        });
        self.declare(scope, &c.name, Entity::Controller(cs));
        for s in &c.stmts {
            match s {
                CtrlStmt::Param(p) => {
                    let flat = self.scopes[cs].flat(&p.name.name);
                    let overridden = self.overrides.values.get(&flat).copied();
                    if p.default.is_none() && overridden.is_none() {
                        self.error(
                            Diagnostic::new(
                                Code::MissingParameter,
                                format!("parameter `{}` has no value", p.name.name),
                            )
                            .label(p.name.span, "declared without a value")
                            .help(format!("give it a default: `param {} = …`", p.name.name)),
                        );
                    }
                    let id = self.params.len() as u32;
                    self.params.push(ParamSlot {
                        name: flat,
                        span: p.span,
                        source: p.default.as_ref().map(|d| (d, cs)),
                        unit: p.unit.as_ref(),
                        overridden,
                        value: Lazy::Todo,
                        fixed: false,
                    });
                    self.declare(cs, &p.name, Entity::Param(id));
                }
                CtrlStmt::State {
                    name,
                    initial,
                    span,
                } => {
                    let id = self.states.len() as u32;
                    self.states.push(StateSlot {
                        name: self.scopes[cs].flat(&name.name),
                        span: *span,
                        initial,
                        der: None,
                        der_value: None,
                        scope: cs,
                        value: Lazy::Todo,
                    });
                    self.declare(cs, name, Entity::State(id));
                }
                CtrlStmt::Signal { name, value, span } => {
                    let id = self.signals.len() as u32;
                    let slot = self.expr_slot(cs, name, *span, value);
                    self.signals.push(slot);
                    self.declare(cs, name, Entity::Signal(id));
                }
                CtrlStmt::Der { .. } => {}
            }
        }
        for s in &c.stmts {
            if let CtrlStmt::Der { state, value, span } = s {
                match self.scopes[cs].names.get(&state.name).copied() {
                    Some((Entity::State(id), _)) => {
                        let slot = &mut self.states[id as usize];
                        if slot.der.is_some() {
                            self.error(
                                Diagnostic::new(
                                    Code::DuplicateName,
                                    format!("`der({})` is given twice", state.name),
                                )
                                .label(*span, "again here"),
                            );
                        } else {
                            slot.der = Some(value);
                        }
                    }
                    _ => {
                        let d = self.unknown_name(
                            state,
                            cs,
                            &[],
                            "`der(x)` needs a `state x = …` in the same controller",
                        );
                        self.error(d);
                    }
                }
            }
        }
        for s in &c.stmts {
            if let CtrlStmt::State { name, span, .. } = s {
                if let Some((Entity::State(id), _)) = self.scopes[cs].names.get(&name.name).copied()
                {
                    if self.states[id as usize].der.is_none() {
                        self.error(
                            Diagnostic::new(
                                Code::MissingParameter,
                                format!("state `{}` has no derivative", name.name),
                            )
                            .label(*span, "declared here")
                            .help(format!("add `der({}) = …` to the controller", name.name)),
                        );
                    }
                }
            }
        }
    }

    /// Every `--set` name must be a parameter of the model.
    fn check_overrides(&mut self) {
        for name in self.overrides.values.keys() {
            if !self.params.iter().any(|p| &p.name == name) {
                let names = self.params.iter().map(|p| p.name.as_str());
                let mut d = Diagnostic::new(
                    Code::BadOverride,
                    format!(
                        "{}: the model has no parameter `{name}`",
                        self.overrides.origin(name)
                    ),
                );
                d = match did_you_mean(name, names) {
                    Some(s) => d.help(format!("did you mean `{s}`?")),
                    None => {
                        d.help("parameters are named as in `shhs check --emit graph`, e.g. `mp.D`")
                    }
                };
                self.diags.push(d);
            }
        }
    }

    /// `bond a -> b <- c`: one raw bond per arrow.
    fn declare_bonds(&mut self, b: &'a ast::BondDecl, scope: ScopeId, depth: usize) {
        let ends: Vec<Option<End>> = b.ends.iter().map(|p| self.bond_end(p, scope)).collect();
        for (k, arrow) in b.arrows.iter().enumerate() {
            let (Some(x), Some(y)) = (ends[k], ends[k + 1]) else {
                // Its other end is tainted once all bonds are known (in `connect`).
                self.broken_ends
                    .extend([ends[k], ends[k + 1]].into_iter().flatten());
                continue;
            };
            let (from, to) = match arrow {
                ast::Arrow::Right => (x, y),
                ast::Arrow::Left => (y, x),
            };
            let span = b.ends[k].span.to(b.ends[k + 1].span);
            if from == to {
                self.error(
                    Diagnostic::new(
                        Code::Arity,
                        format!("a bond from `{}` to itself", b.ends[k].text()),
                    )
                    .label(span, "both ends are the same")
                    .help("a bond joins two different elements or junctions"),
                );
                continue;
            }
            let id = self.raw_bonds.len() as u32;
            self.raw_bonds.push(RawBond {
                from,
                to,
                span,
                depth,
            });
            for end in [from, to] {
                if let End::Port(p) = end {
                    let port = &mut self.ports[p as usize];
                    if port.owner == scope {
                        port.inside.push(id);
                    } else {
                        port.outside.push(id);
                    }
                }
            }
        }
    }

    /// Mark what a bond end touches as already in error.
    /// Mark what an end touches as having an error reported already, through every
    /// chain of ports it is on (an instance that failed leaves its callers' ports and
    /// the elements bonded to them without a bond, which is no new mistake).
    pub(super) fn taint(&mut self, end: End) {
        let mut work = vec![end];
        while let Some(end) = work.pop() {
            match end {
                End::Node(e) => self.elements[e as usize].tainted = true,
                End::Port(p) => {
                    let port = &mut self.ports[p as usize];
                    if std::mem::replace(&mut port.tainted, true) {
                        continue;
                    }
                    let raw: Vec<u32> = port.inside.iter().chain(&port.outside).copied().collect();
                    for b in raw {
                        let rb = &self.raw_bonds[b as usize];
                        work.extend([rb.from, rb.to].into_iter().filter(|&x| x != end));
                    }
                }
            }
        }
    }

    /// What a bond end names: an element or junction here, a port of this component, or
    /// `instance.port`.
    fn bond_end(&mut self, p: &ast::Path, scope: ScopeId) -> Option<End> {
        let first = &p.parts[0];
        if let Some((Entity::Poisoned, _)) = self.scopes[scope].names.get(&first.name) {
            return None;
        }
        let Some((ent, _)) = self.scopes[scope].names.get(&first.name).copied() else {
            let d = self.unknown_name(
                first,
                scope,
                &[],
                "a bond joins elements, junctions and ports declared in the same component",
            );
            self.error(d);
            return None;
        };
        match (ent, p.parts.len()) {
            (Entity::Element(e), 1) => Some(End::Node(e)),
            (Entity::Port(q), 1) => Some(End::Port(q)),
            (Entity::Instance(child), 2) => {
                let port = &p.parts[1];
                match self.scopes[child].names.get(&port.name).copied() {
                    Some((Entity::Port(q), _)) => Some(End::Port(q)),
                    _ => {
                        let mut ports: Vec<String> = self.scopes[child]
                            .names
                            .iter()
                            .filter(|(_, (e, _))| matches!(e, Entity::Port(_)))
                            .map(|(n, _)| n.clone())
                            .collect();
                        ports.sort();
                        let mut d = Diagnostic::new(
                            Code::UnknownName,
                            format!("`{}` has no port `{}`", first.name, port.name),
                        )
                        .label(
                            port.span,
                            format!("not a port of {}", self.scope_title(child)),
                        );
                        d = match did_you_mean(&port.name, ports.iter().map(String::as_str)) {
                            Some(s) => d.help(format!("did you mean `{s}`?")),
                            None => d.help(format!("its ports are: {}", ports.join(", "))),
                        };
                        self.error(d);
                        None
                    }
                }
            }
            (Entity::Instance(_), 1) => {
                self.error(
                    Diagnostic::new(
                        Code::BadArgument,
                        format!(
                            "`{}` is a component instance; bond to one of its ports",
                            first.name
                        ),
                    )
                    .label(p.span, "name a port: `instance.port`"),
                );
                None
            }
            (ent, _) => {
                self.error(
                    Diagnostic::new(
                        Code::BadArgument,
                        format!("a bond cannot end at `{}`", p.text()),
                    )
                    .label(p.span, format!("this is {}", ent.what()))
                    .help("bonds join elements, junctions and ports (`instance.port`)"),
                );
                None
            }
        }
    }
}
