//! `study(…)` and `limit` statements: what the model's design studies optimise (the
//! energies supplied and delivered), what they respect (the trace, the limits, the precharge rule) and
//! what a design adds (the accumulator's mass), each role named by one of the model's own
//! quantities and checked here, so that the study layer names none.

use super::exprs::{Allow, Ctx};
use super::*;
use crate::ast::{BinOp, ExprKind};
use crate::diagnostic::did_you_mean;
use crate::graph::{AddedMass, Agg, Limit, Study};

/// The roles, what fills each, in the order the help lists them.
const ROLES: [(&str, &str); 10] = [
    ("supplied", "an energy: what the powertrain is given"),
    (
        "delivered",
        "an energy: what it delivers (η = delivered / supplied)",
    ),
    (
        "trace",
        "an energy ∫(v_ref − v)² dt / (1 m/s): how far the cycle is missed",
    ),
    ("max_miss", "the bound on the trace's RMS, a speed"),
    ("speed", "an output: the vehicle's speed"),
    ("reference", "an output: the speed it is to follow"),
    (
        "mass",
        "a parameter: the vehicle's mass (what `added_mass` adds to; the backward trace estimate's)",
    ),
    ("added_mass", "RATE * PARAMETER: the mass a design adds"),
    (
        "precharge",
        "a parameter held at most 0.9 × the lowest `pressure` (--precharge-rule)",
    ),
    (
        "pressure",
        "an output: the pressure the precharge rule reads",
    ),
];

/// What an argument names.
#[derive(Clone, Copy, PartialEq)]
enum Want {
    Energy,
    Output,
    Param,
}

impl<'a> Resolver<'a> {
    /// The model's sound `study(…)` statement, if it has one.
    pub(super) fn study(&mut self) -> Option<Study> {
        let decls = std::mem::take(&mut self.studies);
        let (first, rest) = decls.split_first()?;
        for d in rest {
            self.error(
                Diagnostic::new(Code::BadDesign, "a model has one `study(…)` statement")
                    .label(d.span, "a second one")
                    .label(first.span, "the first")
                    .help("give every role in one statement"),
            );
        }
        let mut s = Study {
            supplied: None,
            delivered: None,
            trace: None,
            speed: None,
            reference: None,
            mass: None,
            added_mass: None,
            precharge: None,
            span: first.span,
        };
        let mut seen: Vec<(&str, Span)> = Vec::new();
        let (mut max_miss, mut mass, mut added, mut precharge, mut pressure) =
            (None, None, None, None, None);
        let mut trace = None;
        let mut sound = true;
        for a in &first.args {
            let name = a.name.name.as_str();
            let Some(&(role, _)) = ROLES.iter().find(|(r, _)| *r == name) else {
                let roles = ROLES.iter().map(|(r, _)| *r);
                let list: Vec<&str> = roles.clone().collect();
                let d = Diagnostic::new(Code::BadArgument, format!("`study` has no role `{name}`"))
                    .label(a.name.span, "not a role");
                let d = match did_you_mean(name, roles) {
                    Some(r) => d.help(format!("did you mean `{r}`?")),
                    None => d.help(format!("the roles are {}", list.join(", "))),
                };
                self.error(d);
                sound = false;
                continue;
            };
            if let Some(&(_, at)) = seen.iter().find(|(r, _)| *r == role) {
                self.error(super::declare::given_twice(&a.name, at));
                sound = false;
                continue;
            }
            seen.push((role, a.name.span));
            let who = format!("`{role}`");
            let named = |s: &mut Self, want| s.role_name(&a.value, &who, want);
            match role {
                "supplied" => s.supplied = named(self, Want::Energy),
                "delivered" => s.delivered = named(self, Want::Energy),
                "trace" => trace = named(self, Want::Energy),
                "speed" => s.speed = named(self, Want::Output),
                "reference" => s.reference = named(self, Want::Output),
                "mass" => mass = named(self, Want::Param),
                "precharge" => precharge = named(self, Want::Param),
                "pressure" => pressure = named(self, Want::Output),
                "max_miss" => {
                    let ctx = Ctx::new(0, Allow::Constant, "the trace's bound");
                    let (x, ty) = self.expr(&a.value, ctx);
                    self.expect(ty, Dim::new(1, 0, -1, 0), a.value.span, "`max_miss`");
                    max_miss = x.constant().map(|v| (v, a.value.span));
                }
                _ => added = self.added_mass(&a.value),
            }
            sound &= match role {
                "max_miss" => max_miss.is_some(),
                "added_mass" => added.is_some(),
                _ => true,
            };
        }
        // Roles that only mean something together (`mass` means something alone).
        let pairs = [
            ("supplied", "delivered", true),
            ("trace", "max_miss", true),
            ("mass", "added_mass", false),
            ("precharge", "pressure", true),
        ];
        for (a, b, both_ways) in pairs {
            let given = |r: &str| seen.iter().find(|(n, _)| *n == r).map(|&(_, at)| at);
            let (lone, missing, at) = match (given(a), given(b)) {
                (Some(at), None) if both_ways => (a, b, at),
                (None, Some(at)) => (b, a, at),
                _ => continue,
            };
            self.error(
                Diagnostic::new(
                    Code::BadDesign,
                    format!("`study` gives `{lone}` without `{missing}`"),
                )
                .label(at, format!("needs `{missing}` beside it"))
                .help(format!(
                    "`{missing}` is {}",
                    ROLES
                        .iter()
                        .find(|(r, _)| *r == missing)
                        .map_or("", |r| r.1)
                )),
            );
            sound = false;
        }
        s.mass = mass.filter(|_| sound);
        if let (Some((m, (per, rate))), true) = (mass.zip(added), sound) {
            s.added_mass = Some(AddedMass { mass: m, per, rate });
        }
        s.trace = trace.zip(max_miss.map(|(v, _)| v));
        s.precharge = precharge.zip(pressure);
        sound.then_some(s)
    }

    /// The quantity `who` (a role of `study`, or a limit) names: one of the model's own,
    /// of the kind it wants.
    fn role_name(&mut self, e: &'a ast::Expr, who: &str, want: Want) -> Option<u32> {
        let what = match want {
            Want::Energy => "an energy (`energy NAME = integral(…)`)",
            Want::Output => "an output (`output NAME = …`)",
            Want::Param => "a parameter (`param NAME = …`)",
        };
        let ExprKind::Path(p) = &e.kind else {
            self.error(
                Diagnostic::new(Code::BadDesign, format!("{who} names {what} of the model"))
                    .label(e.span, "not a name")
                    .help("declare the quantity and give its name here"),
            );
            return None;
        };
        let [ident] = &p.parts[..] else {
            self.error(
                Diagnostic::new(Code::BadDesign, format!("{who} names {what} of the model"))
                    .label(p.span, "a name inside an instance")
                    .help(format!(
                        "declare it in the model: `output {} = {}`",
                        p.parts.last().map_or("", |i| i.name.as_str()),
                        p.text()
                    )),
            );
            return None;
        };
        let found = match self.lookup(0, &ident.name) {
            Some((Entity::Energy(i), _)) if want == Want::Energy => Some(i),
            Some((Entity::Output(i), _)) if want == Want::Output => Some(i),
            Some((Entity::Param(i), _)) if want == Want::Param => Some(i),
            Some((Entity::Poisoned, _)) => return None,
            Some((other, _)) => {
                self.error(
                    Diagnostic::new(
                        Code::BadDesign,
                        format!("{who} names {what}; `{}` is {}", ident.name, other.what()),
                    )
                    .label(ident.span, format!("not {what}")),
                );
                return None;
            }
            None => {
                let d = self.unknown_name(ident, 0, &[], "declare it in the model");
                self.error(d);
                return None;
            }
        };
        if want == Want::Energy {
            if let Some(i) = found {
                self.energy_ty(i);
            }
        }
        found
    }

    /// `added_mass = RATE * PARAMETER` (either order): the parameter and the rate (SI),
    /// the product a mass.
    fn added_mass(&mut self, e: &'a ast::Expr) -> Option<(u32, f64)> {
        let fail = |s: &mut Self, span: Span| {
            s.error(
                Diagnostic::new(
                    Code::BadDesign,
                    "`added_mass` is a rate times a parameter, `1.5 kg/L * V_a`",
                )
                .label(span, "not of that form")
                .help("the mass a design adds grows with one parameter at a constant rate"),
            );
            None
        };
        let ExprKind::Binary(BinOp::Mul, a, b) = &e.kind else {
            return fail(self, e.span);
        };
        let param_of = |s: &Self, x: &ast::Expr| match &x.kind {
            ExprKind::Path(p) if p.parts.len() == 1 => match s.lookup(0, &p.parts[0].name) {
                Some((Entity::Param(i), _)) => Some(i),
                _ => None,
            },
            _ => None,
        };
        let (param, rate) = match (param_of(self, a), param_of(self, b)) {
            (Some(i), _) => (i, b),
            (None, Some(i)) => (i, a),
            _ => return fail(self, e.span),
        };
        let (x, ty) = self.expr(rate, Ctx::new(0, Allow::Constant, "a mass rate"));
        let Some(r) = x.constant() else {
            return fail(self, rate.span);
        };
        if let (Ty::Dim(rd), Ty::Dim(pd)) = (ty, self.param_ty(param)) {
            self.expect(
                Ty::Dim(rd.mul(pd)),
                Dim::new(0, 1, 0, 0),
                e.span,
                "`added_mass`",
            );
        }
        Some((param, r))
    }

    /// The model's sound `limit` statements.
    pub(super) fn limits(&mut self) -> Vec<Limit> {
        let decls = std::mem::take(&mut self.limit_decls);
        decls.iter().filter_map(|d| self.limit(d)).collect()
    }

    fn limit(&mut self, d: &'a ast::LimitDecl) -> Option<Limit> {
        let fail = |s: &mut Self, span: Span, why: &str| {
            s.error(
                Diagnostic::new(Code::BadDesign, format!("a limit {why}"))
                    .label(span, "here")
                    .help("write `limit max(OUTPUT) <= VALUE`, `limit min(OUTPUT) >= VALUE` or `limit OUTPUT <= VALUE` (its value at the end)"),
            );
            None
        };
        let ExprKind::Binary(op, lhs, rhs) = &d.cond.kind else {
            return fail(self, d.cond.span, "compares an output with a value");
        };
        let upper = match op {
            BinOp::Le | BinOp::Lt => true,
            BinOp::Ge | BinOp::Gt => false,
            _ => return fail(self, d.cond.span, "is `<=` or `>=`"),
        };
        let (agg, path) = match &lhs.kind {
            ExprKind::Call(f, args) if matches!(f.name.as_str(), "max" | "min") => {
                let [arg] = &args[..] else {
                    return fail(self, lhs.span, "reads one output");
                };
                let agg = if f.name == "max" { Agg::Max } else { Agg::Min };
                (agg, arg)
            }
            ExprKind::Call(f, _) => {
                let why = format!("reads `max(OUTPUT)`, `min(OUTPUT)` or an output's value at the end, not `{}(…)`", f.name);
                return fail(self, lhs.span, &why);
            }
            _ => (Agg::Final, &**lhs),
        };
        let output = self.role_name(path, "a limit", Want::Output)?;
        let (x, ty) = self.expr(rhs, Ctx::new(0, Allow::Constant, "a limit's bound"));
        if let Ty::Dim(want) = self.output_ty(output) {
            self.expect(ty, want, rhs.span, "the limit's bound");
        }
        let Some(bound) = x.constant() else {
            return fail(self, rhs.span, "is bounded by a number with its unit");
        };
        let text = &self.prog.sources.get(d.cond.span.file).text;
        let text = text
            .get(d.cond.span.start as usize..d.cond.span.end as usize)
            .unwrap_or_default()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        Some(Limit {
            text,
            agg,
            output,
            upper,
            bound,
            span: d.span,
        })
    }
}
