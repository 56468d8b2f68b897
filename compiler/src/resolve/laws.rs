//! Element laws, initial values and controller derivatives, then the assembly of the
//! finished [`BondGraph`].

use super::exprs::{describe, Allow, Ctx};
use super::*;
use crate::expr::{Ref, Var};
use crate::graph::{self, Law, ResistorLaw, StorageLaw};

/// One argument an element's law may be given: its name, the variables of the element
/// it may read, and the law it makes.
struct Form {
    name: &'static str,
    reads: &'static [Var],
    law: fn(Expr) -> Law,
}

/// The arguments each kind takes.
fn law_forms(kind: Kind) -> &'static [Form] {
    const SE: &[Form] = &[form("effort", &[], Law::Se)];
    const SF: &[Form] = &[form("flow", &[], Law::Sf)];
    const SQ: &[Form] = &[form("displacement", &[], Law::Sq)];
    const R: &[Form] = &[
        form("r", &[], |x| Law::R(ResistorLaw::Linear(x))),
        form("effort", &[Var::Flow], |x| Law::R(ResistorLaw::Effort(x))),
        form("flow", &[Var::Effort], |x| Law::R(ResistorLaw::Flow(x))),
    ];
    const C: &[Form] = &[
        form("c", &[], |x| Law::C(StorageLaw::Linear(x))),
        form("effort", &[Var::Displacement], |x| {
            Law::C(StorageLaw::Curve(x))
        }),
    ];
    const I: &[Form] = &[
        form("i", &[], |x| Law::I(StorageLaw::Linear(x))),
        form("flow", &[Var::Momentum], |x| Law::I(StorageLaw::Curve(x))),
    ];
    const TF: &[Form] = &[form("ratio", &[], Law::TF)];
    const GY: &[Form] = &[form("ratio", &[], Law::GY)];
    match kind {
        Kind::Se => SE,
        Kind::Sf => SF,
        Kind::Sq => SQ,
        Kind::R => R,
        Kind::C => C,
        Kind::I => I,
        Kind::TF => TF,
        Kind::GY => GY,
        Kind::Zero | Kind::One => &[],
    }
}

const fn form(name: &'static str, reads: &'static [Var], law: fn(Expr) -> Law) -> Form {
    Form { name, reads, law }
}

fn law_help(kind: Kind) -> &'static str {
    use Kind::*;
    match kind {
        Se => "a source of effort: `effort = …`",
        Sf => "a source of flow: `flow = …`",
        Sq => "a source of displacement: `displacement = …` of time, inputs and parameters (its flow is the rate)",
        R => "linear `r = …` (e = r·f), or `effort = φ(f)`, or `flow = φ(e)`",
        C => "linear `c = …` (e = q/c), or `effort = φ(q)`",
        I => "linear `i = …` (f = p/i), or `flow = φ(p)`",
        TF => "`ratio = k`: f₂ = k·f₁ and e₁ = k·e₂ (bond 1 in, bond 2 out)",
        GY => "`ratio = k`: e₁ = k·f₂ and e₂ = k·f₁ (bond 1 in, bond 2 out)",
        Zero | One => "",
    }
}

impl<'a> Resolver<'a> {
    pub(super) fn resolve_all(&mut self) {
        for i in 0..self.params.len() {
            self.param_ty(i as u32);
        }
        for i in 0..self.signals.len() {
            self.signal_ty(i as u32);
        }
        for i in 0..self.outputs.len() {
            self.output_ty(i as u32);
        }
        for i in 0..self.energies.len() {
            self.energy_ty(i as u32);
        }
        for i in 0..self.states.len() {
            self.state_derivative(i);
        }
        for e in 0..self.elements.len() {
            self.element_law(e);
        }
        for k in 0..self.initials.len() {
            self.initial(k);
        }
        // Inputs and maps nobody reads are still checked.
        for i in 0..self.inputs.len() {
            self.input_tys(i as u32);
        }
        for m in 0..self.maps.len() {
            self.map(m as u32);
        }
    }

    fn state_derivative(&mut self, i: usize) {
        let ty = self.state_ty(i as u32);
        let (Some(src), scope, name) = (
            self.states[i].der,
            self.states[i].scope,
            self.states[i].name.clone(),
        ) else {
            return;
        };
        let (x, t) = self.expr(src, Ctx::new(scope, Allow::Any, "a derivative"));
        if let Ty::Dim(d) = ty {
            let want = d.div(Dim::new(0, 0, 1, 0));
            let ok = match t {
                Ty::Dim(g) => g.same(want),
                _ => true,
            };
            if !ok {
                self.error(
                    Diagnostic::new(
                        Code::DimensionMismatch,
                        format!(
                            "`der({name})` is {} but `{name}` is {}",
                            describe(t),
                            describe(ty)
                        ),
                    )
                    .label(src.span, format!("should be {}", describe(Ty::Dim(want))))
                    .help(format!(
                        "a state's unit comes from its initial value: `state {} = 0 <unit>`",
                        name.rsplit('.').next().unwrap_or(&name)
                    )),
                );
            }
        }
        self.states[i].der_value = Some(x);
    }

    fn element_law(&mut self, e: usize) {
        let Some(decl) = self.elements[e].decl else {
            return;
        };
        let kind = self.elements[e].kind;
        let written = kind.name_as(self.elements[e].modulated);
        let forms = law_forms(kind);
        let name = self.elements[e].name.clone();
        let mut chosen: Option<(&'a ast::NamedArg, &'static Form)> = None;
        for a in &decl.args {
            match forms.iter().find(|f| f.name == a.name.name) {
                Some(f) => {
                    if let Some((first, _)) = chosen {
                        self.error(
                            Diagnostic::new(
                                Code::BadArgument,
                                format!("`{name}` is given two laws"),
                            )
                            .label(a.span, "a second law")
                            .label(first.span, "the first")
                            .help(law_help(kind)),
                        );
                    } else {
                        chosen = Some((a, f));
                    }
                }
                None => {
                    let names = forms.iter().map(|f| f.name);
                    let mut d = Diagnostic::new(
                        Code::BadArgument,
                        format!("{} `{name}` takes no argument `{}`", written, a.name.name),
                    )
                    .label(a.name.span, "not an argument of this kind");
                    d = match crate::diagnostic::did_you_mean(&a.name.name, names) {
                        Some(s) => d.help(format!("did you mean `{s}`? {}", law_help(kind))),
                        None => d.help(law_help(kind)),
                    };
                    self.error(d);
                }
            }
        }
        for f in &decl.flags {
            if kind.is_two_port() && Domain::from_name(&f.name).is_none() {
                self.domain(f);
            }
        }
        let Some((arg, form)) = chosen else {
            self.error(
                Diagnostic::new(
                    Code::MissingParameter,
                    format!("{} `{name}` has no law", written),
                )
                .label(decl.span, "give it one")
                .help(law_help(kind)),
            );
            return;
        };
        let scope = self.elements[e].scope;
        // An imposed displacement is a function of time: its rate is taken symbolically.
        let ctx = Ctx {
            scope,
            local: Some((e as u32, form.reads)),
            allow: if kind == Kind::Sq {
                Allow::Time
            } else {
                Allow::Any
            },
            what: if kind == Kind::Sq {
                "an imposed displacement"
            } else {
                "a law"
            },
        };
        let (x, ty) = self.expr(&arg.value, ctx);
        let span = arg.value.span;
        let dom = self.elements[e].domain;
        let sides: Option<(Domain, Domain)> = if kind.is_two_port() {
            let b = &self.elements[e].bonds;
            (b.len() == 2 && self.bond_known[b[0] as usize] && self.bond_known[b[1] as usize]).then(
                || {
                    (
                        self.bonds[b[0] as usize].domain,
                        self.bonds[b[1] as usize].domain,
                    )
                },
            )
        } else {
            None
        };
        let law = (form.law)(x);
        let coefficient = |d: Domain, num: Var, den: Var| {
            let what = format!("`{}` of {written} `{name}`", form.name);
            (d.dim(num).div(d.dim(den)), what)
        };
        let want = match &law {
            Law::Se(_) | Law::R(ResistorLaw::Effort(_)) | Law::C(StorageLaw::Curve(_)) => {
                dom.map(|d| (d.dim(Var::Effort), format!("the effort of `{name}`")))
            }
            Law::Sf(_) | Law::R(ResistorLaw::Flow(_)) | Law::I(StorageLaw::Curve(_)) => {
                dom.map(|d| (d.dim(Var::Flow), format!("the flow of `{name}`")))
            }
            Law::Sq(_) => dom.map(|d| {
                let what = format!("the displacement of `{name}`");
                (d.dim(Var::Displacement), what)
            }),
            Law::R(ResistorLaw::Linear(_)) => dom.map(|d| coefficient(d, Var::Effort, Var::Flow)),
            Law::C(StorageLaw::Linear(_)) => {
                dom.map(|d| coefficient(d, Var::Displacement, Var::Effort))
            }
            Law::I(StorageLaw::Linear(_)) => dom.map(|d| coefficient(d, Var::Momentum, Var::Flow)),
            Law::TF(k) | Law::GY(k) => {
                if let Some((a, b)) = sides {
                    self.ratio_dims(kind, k, (a, b), ty, span, &name, written);
                }
                None
            }
            Law::Zero | Law::One => None,
        };
        if let Some((want, what)) = want {
            self.expect(ty, want, span, &what);
        }
        self.elements[e].law = Some(law);
    }

    /// A two-port's ratio is the output's over the input's (a TF's flows; a GY's effort
    /// over a flow).
    #[allow(clippy::too_many_arguments)]
    fn ratio_dims(
        &mut self,
        kind: Kind,
        k: &Expr,
        (a, b): (Domain, Domain),
        ty: Ty,
        span: Span,
        name: &str,
        written: &str,
    ) {
        let want = if kind.is_gyrator() {
            b.dim(Var::Effort).div(a.dim(Var::Flow))
        } else {
            b.dim(Var::Flow).div(a.dim(Var::Flow))
        };
        let what = format!(
            "the ratio of {written} `{name}` ({} → {})",
            a.name(),
            b.name()
        );
        self.expect(ty, want, span, &what);
        // Only a constant displacement is checked for its angle: a modulated one may
        // carry the angle through its signals (a torque D·p is per radian), where the
        // bookkeeping no longer says anything.
        let mut refs = Vec::new();
        k.refs(&mut refs);
        if refs.iter().all(|r| matches!(r, crate::expr::Ref::Param(_))) {
            self.check_displacement_angle(kind, (a, b), ty, span, name);
        }
    }

    /// A displacement between a shaft and a fluid is per angle: `11 cc` instead of
    /// `11 cc/rev` would be wrong by 2π without any dimension noticing.
    fn check_displacement_angle(
        &mut self,
        kind: Kind,
        (a, b): (Domain, Domain),
        ty: Ty,
        span: Span,
        name: &str,
    ) {
        if kind.is_gyrator() {
            return;
        }
        let want = match (a, b) {
            (Domain::Rotational, Domain::Hydraulic) => -1,
            (Domain::Hydraulic, Domain::Rotational) => 1,
            _ => return,
        };
        if let Ty::Dim(d) = ty {
            if d.angle() != want {
                let unit = if want < 0 { "cc/rev" } else { "rev/cc" };
                self.error(
                    Diagnostic::new(
                        Code::DimensionMismatch,
                        format!("the displacement of `{name}` must be given per angle"),
                    )
                    .label(span, format!("this is {} with no angle", describe(ty)))
                    .help(format!(
                        "write the unit with the angle, e.g. `11 {unit}` or `m^3/rad`; without it the flow would be off by 2π"
                    )),
                );
            }
        }
    }

    fn initial(&mut self, k: usize) {
        let (decl, scope) = self.initials[k];
        let ctx = Ctx::new(scope, Allow::Any, "an initial value");
        let Some((r, target_ty)) = self.path(&decl.target, ctx) else {
            return;
        };
        let (el, var) = match r {
            Ref::Var(el, v) => (el, v),
            _ => {
                self.bad_initial(decl);
                return;
            }
        };
        let kind = self.elements[el as usize].kind;
        let ok = matches!(
            (kind, var),
            (Kind::C, Var::Displacement) | (Kind::I, Var::Momentum)
        );
        if !ok {
            self.bad_initial(decl);
            return;
        }
        let (x, t) = self.expr(
            &decl.value,
            Ctx::new(scope, Allow::Constant, "an initial value"),
        );
        self.expect(
            t,
            match target_ty {
                Ty::Dim(d) => d,
                _ => return,
            },
            decl.value.span,
            &format!("the initial value of `{}`", decl.target.text()),
        );
        if let Some((_, first)) = &self.elements[el as usize].initial {
            let first = *first;
            self.error(
                Diagnostic::new(
                    Code::DuplicateName,
                    format!("`{}` is given two initial values", decl.target.text()),
                )
                .label(decl.span, "again here")
                .label(first, "first here"),
            );
            return;
        }
        self.elements[el as usize].initial = Some((x, decl.span));
    }

    fn bad_initial(&mut self, decl: &ast::InitialDecl) {
        self.error(
            Diagnostic::new(Code::BadInitial, format!("`{}` is not a state", decl.target.text()))
                .label(decl.target.span, "initial values are given to states")
                .help("a C's state is its displacement `q` (`initial cap.q = 1 C`), an I's its momentum `p` (`initial mass.p = 0 N*s`)"),
        );
    }

    /// Assemble the graph. Slots left unresolved by errors become NaN placeholders; a
    /// graph is only handed out when there were no errors.
    pub(super) fn finish(&mut self) -> BondGraph {
        let done = |v: &Lazy<(Expr, Ty)>| match v {
            Lazy::Done((x, t)) => (x.clone(), if let Ty::Dim(d) = t { *d } else { Dim::NONE }),
            _ => (Expr::Num(f64::NAN, None), Dim::NONE),
        };
        let params = self
            .params
            .iter()
            .map(|p| {
                let (value, dim) = done(&p.value);
                graph::Param {
                    name: p.name.clone(),
                    value,
                    dim,
                    span: p.span,
                    fixed: p.fixed,
                }
            })
            .collect();
        let inputs = self
            .inputs
            .iter()
            .filter_map(|i| match &i.value {
                Lazy::Done((src, _)) => Some(graph::Input {
                    name: i.name.clone(),
                    source: src.clone(),
                    span: i.span,
                }),
                _ => None,
            })
            .collect();
        let maps = self
            .maps
            .iter()
            .filter_map(|m| match &m.value {
                // A map that failed was reported, and the graph is then not handed out.
                Lazy::Done(Some(def)) => Some(def.clone()),
                _ => None,
            })
            .collect();
        let elements = self
            .elements
            .iter()
            .map(|e| graph::Element {
                name: e.name.clone(),
                modulated: e.modulated,
                law: e.law.clone().unwrap_or_else(|| Law::unresolved(e.kind)),
                bonds: e.bonds.clone(),
                domain: e.domain,
                initial: e.initial.clone(),
                span: e.span,
                instance: e.instance,
                quasi_static: false,
            })
            .collect();
        let named = |list: &Vec<ExprSlot<'a>>| -> Vec<graph::Output> {
            list.iter()
                .map(|s| {
                    let (value, dim) = done(&s.value);
                    graph::Output {
                        name: s.name.clone(),
                        value,
                        dim,
                        span: s.span,
                    }
                })
                .collect()
        };
        let signals = named(&self.signals)
            .into_iter()
            .map(|o| graph::Signal {
                name: o.name,
                value: o.value,
                dim: o.dim,
                span: o.span,
            })
            .collect();
        let states = self
            .states
            .iter()
            .map(|s| {
                let (initial, dim) = done(&s.value);
                graph::State {
                    name: s.name.clone(),
                    initial,
                    derivative: s.der_value.clone().unwrap_or(Expr::Num(f64::NAN, None)),
                    dim,
                    span: s.span,
                }
            })
            .collect();
        let mut energies = named(&self.energies);
        for e in &mut energies {
            e.dim = e.dim.mul(Dim::new(0, 0, 1, 0));
        }
        let designs = self.design_vars();
        let requirements = self.requirements();
        let (study, limits) = (self.study(), self.limits());
        BondGraph {
            designs,
            study,
            limits,
            requirements,
            follow: None,
            backward: None,
            files_digest: String::new(),
            name: self.model_name.clone(),
            params,
            inputs,
            maps,
            elements,
            bonds: self.bonds.clone(),
            signals,
            states,
            outputs: named(&self.outputs),
            energies,
        }
    }
}
