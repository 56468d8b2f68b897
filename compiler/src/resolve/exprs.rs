//! Expressions: names to [`Ref`]s, literals to SI, and the dimension of every
//! sub-expression checked. Parameters, signals, inputs and outputs are resolved on first
//! use, so they may be written in any order; a definition that depends on itself is
//! reported.

use super::*;
use crate::ast::{BinOp, ExprKind, UnOp};
use crate::expr::{Func, Ref, Var};
use crate::graph::{Column, InputSource};

/// What an expression may depend on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum Allow {
    /// Literals and parameters (parameter values, initial values).
    Constant,
    /// Also time and inputs (expression inputs).
    Time,
    /// Anything: laws, signals, outputs.
    Any,
}

#[derive(Clone, Copy)]
pub(super) struct Ctx {
    pub scope: ScopeId,
    /// The element whose law this is, and the variables its law may name by letter.
    pub local: Option<(u32, &'static [Var])>,
    pub allow: Allow,
    /// What is being defined, for messages: "a parameter", "an initial value".
    pub what: &'static str,
}

impl Ctx {
    pub fn new(scope: ScopeId, allow: Allow, what: &'static str) -> Ctx {
        Ctx {
            scope,
            local: None,
            allow,
            what,
        }
    }
}

/// "a pressure (Pa)", "dimensionless", …
pub(super) fn describe(ty: Ty) -> String {
    match ty {
        Ty::Dim(d) if d.is_none() => "dimensionless".into(),
        Ty::Dim(d) => match d.quantity() {
            Some(q) if q.starts_with(['a', 'e', 'i', 'o', 'u']) => format!("an {q} ({d})"),
            Some(q) => format!("a {q} ({d})"),
            None => format!("a quantity in {d}"),
        },
        Ty::Zero => "zero".into(),
        Ty::Bool => "a condition (true or false)".into(),
        Ty::Unknown => "unknown".into(),
    }
}

pub(super) fn describe_dim(d: Dim) -> String {
    describe(Ty::Dim(d))
}

const NUMBER_HELP: &str =
    "a number written without a unit is dimensionless; write its unit, e.g. `2 bar`";

impl<'a> Resolver<'a> {
    pub(super) fn expr(&mut self, e: &'a ast::Expr, ctx: Ctx) -> (Expr, Ty) {
        match &e.kind {
            ExprKind::Number { value, unit } => {
                let (factor, dim) = match unit {
                    None => (1.0, None),
                    Some(u) => match crate::units::eval(u) {
                        Ok(u) => (u.factor, Some(u.dim)),
                        Err(d) => {
                            self.error(d);
                            return (Expr::Num(*value, None), Ty::Unknown);
                        }
                    },
                };
                let v = value * factor;
                if !v.is_finite() {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidNumber,
                            "this quantity overflows when converted to SI",
                        )
                        .label(e.span, format!("{value} × {factor:e} is beyond ±1.8e308")),
                    );
                    return (Expr::Num(0.0, dim), Ty::Unknown);
                }
                if v == 0.0 && *value != 0.0 {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidNumber,
                            "this quantity underflows to zero when converted to SI",
                        )
                        .label(e.span, format!("{value} × {factor:e} is below 4.9e-324"))
                        .help("write it in a larger unit or check the exponent"),
                    );
                    return (Expr::Num(0.0, dim), Ty::Unknown);
                }
                let ty = match dim {
                    Some(d) => Ty::Dim(d),
                    None if v == 0.0 => Ty::Zero,
                    None => Ty::Dim(Dim::NONE),
                };
                (Expr::Num(v, dim), ty)
            }
            // `pi`, unless the model names something so.
            ExprKind::Path(p)
                if p.parts.len() == 1
                    && p.parts[0].name == "pi"
                    && self.lookup(ctx.scope, "pi").is_none() =>
            {
                (Expr::Num(std::f64::consts::PI, None), Ty::Dim(Dim::NONE))
            }
            ExprKind::Path(p) => match self.path(p, ctx) {
                Some((r, ty)) => (Expr::Ref(r), ty),
                None => (Expr::Num(f64::NAN, None), Ty::Unknown),
            },
            ExprKind::Unary(UnOp::Neg, a) => {
                let (x, t) = self.expr(a, ctx);
                let t = self.number(t, a.span, "`-`");
                (Expr::Neg(Box::new(x)), t)
            }
            ExprKind::Unary(UnOp::Not, a) => {
                let (x, t) = self.expr(a, ctx);
                self.condition(t, a.span, "`not`");
                (Expr::Not(Box::new(x)), Ty::Bool)
            }
            ExprKind::Binary(op, a, b) => {
                let (x, ta) = self.expr(a, ctx);
                let (y, tb) = self.expr(b, ctx);
                let ty = self.binary(*op, (&x, ta, a.span), (&y, tb, b.span));
                (Expr::Bin(*op, Box::new(x), Box::new(y)), ty)
            }
            ExprKind::If(c, a, b) => {
                let (xc, tc) = self.expr(c, ctx);
                self.condition(tc, c.span, "`if`");
                let (xa, ta) = self.expr(a, ctx);
                let (xb, tb) = self.expr(b, ctx);
                let ty = self.unify(ta, a.span, tb, b.span, "the two branches of `if`");
                (Expr::If(Box::new(xc), Box::new(xa), Box::new(xb)), ty)
            }
            ExprKind::Call(name, args) => self.call(name, args, e.span, ctx),
        }
    }

    fn call(
        &mut self,
        name: &ast::Ident,
        args: &'a [ast::Expr],
        span: Span,
        ctx: Ctx,
    ) -> (Expr, Ty) {
        if let Some((Entity::Map(m), _)) = self.lookup(ctx.scope, &name.name) {
            return self.map_call(m, name, args, span, ctx);
        }
        let Some(f) = Func::from_name(&name.name) else {
            let names: Vec<&str> = Func::ALL.iter().map(|f| f.name()).collect();
            let mut d = Diagnostic::new(
                Code::UnknownName,
                format!("unknown function `{}`", name.name),
            )
            .label(name.span, "not a built-in function");
            d = match crate::diagnostic::did_you_mean(&name.name, names.iter().copied()) {
                Some(s) => d.help(format!("did you mean `{s}`?")),
                None => d.help(format!("the functions are {}", names.join(", "))),
            };
            if name.name == "integral" || name.name == "der" {
                d = d.help("`integral(…)` is written in an `energy` declaration; `der(x) = …` inside a controller");
            }
            self.error(d);
            return (Expr::Num(f64::NAN, None), Ty::Unknown);
        };
        let resolved: Vec<(Expr, Ty)> = args.iter().map(|a| self.expr(a, ctx)).collect();
        if args.len() != f.arity() {
            self.error(
                Diagnostic::new(
                    Code::BadArgument,
                    format!(
                        "`{}` takes {} argument{}, not {}",
                        f.name(),
                        f.arity(),
                        if f.arity() == 1 { "" } else { "s" },
                        args.len()
                    ),
                )
                .label(span, "here")
                .help(f.signature()),
            );
            return (Expr::Num(f64::NAN, None), Ty::Unknown);
        }
        let tys: Vec<Ty> = resolved.iter().map(|r| r.1).collect();
        let sp: Vec<Span> = args.iter().map(|a| a.span).collect();
        for (t, s) in tys.iter().zip(&sp) {
            self.number(*t, *s, &format!("`{}`", f.name()));
        }
        use Func::*;
        let ty = match f {
            Sqrt => self.sqrt_ty(tys[0], sp[0]),
            Abs => tys[0],
            Sign | Step => Ty::Dim(Dim::NONE),
            Min | Max => self.unify(
                tys[0],
                sp[0],
                tys[1],
                sp[1],
                &format!("the arguments of `{}`", f.name()),
            ),
            Clamp => {
                let t = self.unify(tys[0], sp[0], tys[1], sp[1], "the arguments of `clamp`");
                self.unify(t, sp[0], tys[2], sp[2], "the arguments of `clamp`")
            }
            Exp | Ln | Log10 | Sin | Cos | Tan | Tanh | Atan => {
                self.dimensionless(tys[0], sp[0], f.name());
                Ty::Dim(Dim::NONE)
            }
            SqrtReg => {
                let t = self.unify(tys[0], sp[0], tys[1], sp[1], "the arguments of `sqrt_reg`");
                self.sqrt_ty(t, span)
            }
            SmoothStep => {
                self.unify(
                    tys[0],
                    sp[0],
                    tys[1],
                    sp[1],
                    "the arguments of `smooth_step`",
                );
                Ty::Dim(Dim::NONE)
            }
        };
        (
            Expr::Call(f, resolved.into_iter().map(|r| r.0).collect()),
            ty,
        )
    }

    /// `bsfc(w, T)`: one argument per axis, each in the axis's dimension.
    fn map_call(
        &mut self,
        m: u32,
        name: &ast::Ident,
        args: &'a [ast::Expr],
        span: Span,
        ctx: Ctx,
    ) -> (Expr, Ty) {
        let resolved: Vec<(Expr, Ty)> = args.iter().map(|a| self.expr(a, ctx)).collect();
        let Some(map) = self.map(m) else {
            return (Expr::Num(f64::NAN, None), Ty::Unknown);
        };
        let axes: Vec<(String, Dim)> = map.axes.iter().map(|c| (c.name.clone(), c.dim)).collect();
        let value = map.value.dim;
        if args.len() != axes.len() {
            let list: Vec<&str> = axes.iter().map(|a| a.0.as_str()).collect();
            self.error(
                Diagnostic::new(
                    Code::BadArgument,
                    format!(
                        "the map `{}` takes {} argument{}, not {}",
                        name.name,
                        axes.len(),
                        if axes.len() == 1 { "" } else { "s" },
                        args.len()
                    ),
                )
                .label(span, "here")
                .help(format!(
                    "`{}({})`, its axes in the order of its `table(…)`",
                    name.name,
                    list.join(", ")
                )),
            );
            return (Expr::Num(f64::NAN, None), Ty::Unknown);
        }
        for ((axis, dim), (a, (_, t))) in axes.iter().zip(args.iter().zip(&resolved)) {
            let what = format!("the axis `{axis}` of the map `{}`", name.name);
            self.expect(*t, *dim, a.span, &what);
        }
        (
            Expr::Map(m, resolved.into_iter().map(|r| r.0).collect()),
            Ty::Dim(value),
        )
    }

    fn sqrt_ty(&mut self, t: Ty, span: Span) -> Ty {
        match t {
            Ty::Dim(d) => match d.sqrt() {
                Some(r) => Ty::Dim(r),
                None => {
                    self.error(
                        Diagnostic::new(
                            Code::DimensionMismatch,
                            format!("the square root of {} has no unit", describe(t)),
                        )
                        .label(span, "its dimension has odd powers"),
                    );
                    Ty::Unknown
                }
            },
            other => other,
        }
    }

    fn dimensionless(&mut self, t: Ty, span: Span, f: &str) {
        if let Ty::Dim(d) = t {
            if !d.is_none() {
                self.error(
                    Diagnostic::new(
                        Code::DimensionMismatch,
                        format!("`{f}` needs a dimensionless argument"),
                    )
                    .label(span, format!("this is {}", describe(t)))
                    .help("divide by a reference value to make it dimensionless"),
                );
            }
        }
    }

    /// A number is expected here; report a condition.
    fn number(&mut self, t: Ty, span: Span, op: &str) -> Ty {
        if t == Ty::Bool {
            self.error(
                Diagnostic::new(
                    Code::DimensionMismatch,
                    format!("{op} needs a number, not a condition"),
                )
                .label(span, "this is true or false")
                .help("turn a condition into a number with `if … then 1 else 0`"),
            );
            return Ty::Unknown;
        }
        t
    }

    fn condition(&mut self, t: Ty, span: Span, op: &str) {
        if matches!(t, Ty::Dim(_) | Ty::Zero) {
            self.error(
                Diagnostic::new(
                    Code::DimensionMismatch,
                    format!("{op} needs a condition, not a number"),
                )
                .label(span, format!("this is {}", describe(t)))
                .help("compare it: `x > 0 Pa`"),
            );
        }
    }

    /// The common type of two operands that must agree.
    pub(super) fn unify(&mut self, a: Ty, sa: Span, b: Ty, sb: Span, what: &str) -> Ty {
        match (a, b) {
            (Ty::Unknown, _) | (_, Ty::Unknown) => Ty::Unknown,
            (Ty::Zero, t) | (t, Ty::Zero) => t,
            (Ty::Bool, Ty::Bool) => Ty::Bool,
            (Ty::Dim(x), Ty::Dim(y)) if x.same(y) => Ty::Dim(if x.angle() != 0 { x } else { y }),
            _ => {
                let mut d = Diagnostic::new(
                    Code::DimensionMismatch,
                    format!(
                        "dimension mismatch in {what}: {} and {}",
                        describe(a),
                        describe(b)
                    ),
                )
                .label(sa, describe(a))
                .label(sb, describe(b));
                if a == Ty::Dim(Dim::NONE) || b == Ty::Dim(Dim::NONE) {
                    d = d.help(NUMBER_HELP);
                }
                self.error(d);
                Ty::Unknown
            }
        }
    }

    fn binary(&mut self, op: BinOp, a: (&Expr, Ty, Span), b: (&Expr, Ty, Span)) -> Ty {
        let (_, ta, sa) = a;
        let (y, tb, sb) = b;
        if op.is_logical() {
            self.condition(ta, sa, &format!("`{}`", op.symbol()));
            self.condition(tb, sb, &format!("`{}`", op.symbol()));
            return Ty::Bool;
        }
        let ta = self.number(ta, sa, &format!("`{}`", op.symbol()));
        let tb = self.number(tb, sb, &format!("`{}`", op.symbol()));
        if op.is_comparison() {
            let t = self.unify(ta, sa, tb, sb, &format!("a comparison `{}`", op.symbol()));
            return if t == Ty::Unknown && (ta == Ty::Unknown || tb == Ty::Unknown) {
                Ty::Bool
            } else {
                Ty::Bool
            };
        }
        match op {
            BinOp::Add | BinOp::Sub => self.unify(ta, sa, tb, sb, &format!("`{}`", op.symbol())),
            BinOp::Mul | BinOp::Div => match (ta, tb) {
                (Ty::Unknown, _) | (_, Ty::Unknown) => Ty::Unknown,
                (Ty::Zero, _) => Ty::Zero,
                (Ty::Dim(x), Ty::Zero) => Ty::Dim(x),
                (Ty::Dim(x), Ty::Dim(z)) => {
                    Ty::Dim(if op == BinOp::Mul { x.mul(z) } else { x.div(z) })
                }
                _ => Ty::Unknown,
            },
            BinOp::Pow => {
                if let Ty::Dim(d) = tb {
                    if !d.is_none() {
                        self.error(
                            Diagnostic::new(
                                Code::DimensionMismatch,
                                "an exponent must be dimensionless",
                            )
                            .label(sb, format!("this is {}", describe(tb))),
                        );
                        return Ty::Unknown;
                    }
                }
                match ta {
                    Ty::Dim(d) if !d.is_none() || d.angle() != 0 => {
                        // A number, or parameters known when the model is compiled:
                        // those become constants of the compiled model.
                        let Some(k) = y.value_with(&|r| self.param_value(r)) else {
                            self.error(
                                Diagnostic::new(
                                    Code::DimensionMismatch,
                                    format!("{} can only be raised to a constant power", describe(ta)),
                                )
                                .label(sb, "this exponent is not a number known when the model is compiled")
                                .help("use numbers and parameters in the exponent, or make the base dimensionless, e.g. `(V / V0) ^ gamma`"),
                            );
                            return Ty::Unknown;
                        };
                        self.fix_params(y);
                        let mut out = [0i8; 8];
                        for (i, o) in out.iter_mut().enumerate() {
                            let x = d.0[i] as f64 * k;
                            if (x - x.round()).abs() > 1e-9 || x.abs() > 100.0 {
                                self.error(
                                    Diagnostic::new(
                                        Code::DimensionMismatch,
                                        format!(
                                            "{} raised to the power {k} has no unit",
                                            describe(ta)
                                        ),
                                    )
                                    .label(sb, "this power leaves a fractional dimension")
                                    .help("raise a ratio instead, e.g. `(V / V0) ^ gamma` with `V0` in the unit of `V`"),
                                );
                                return Ty::Unknown;
                            }
                            *o = x.round() as i8;
                        }
                        Ty::Dim(Dim(out))
                    }
                    other => other,
                }
            }
            _ => Ty::Unknown,
        }
    }

    /// Check an expression's type against the dimension a place needs.
    pub(super) fn expect(&mut self, ty: Ty, want: Dim, span: Span, what: &str) {
        let ok = match ty {
            Ty::Dim(d) => d.same(want),
            Ty::Zero | Ty::Unknown => true,
            Ty::Bool => false,
        };
        if !ok {
            let mut d = Diagnostic::new(
                Code::DimensionMismatch,
                format!(
                    "{what} must be {}, but this is {}",
                    describe_dim(want),
                    describe(ty)
                ),
            )
            .label(span, describe(ty));
            if ty == Ty::Dim(Dim::NONE) {
                d = d.help(NUMBER_HELP);
            }
            self.error(d);
        }
    }

    fn too_dynamic(&mut self, span: Span, ctx: Ctx, thing: &str) {
        let why = match ctx.allow {
            Allow::Constant => "it may use only numbers and other parameters",
            _ => "it may use only numbers, parameters, time `t` and inputs",
        };
        self.error(
            Diagnostic::new(
                Code::BadArgument,
                format!("{} cannot depend on {thing}", ctx.what),
            )
            .label(span, format!("{thing} changes while the model runs"))
            .help(format!(
                "{why}; compute it in a controller `signal` instead"
            )),
        );
    }

    /// Resolve a name in an expression.
    pub(super) fn path(&mut self, p: &'a ast::Path, ctx: Ctx) -> Option<(Ref, Ty)> {
        let first = &p.parts[0];
        if let (Some((el, vars)), 1) = (ctx.local, p.parts.len()) {
            if let Some(v) = Var::from_letter(&first.name) {
                if vars.contains(&v) {
                    return Some((Ref::Var(el, v), self.var_ty(el, v)));
                }
            }
            // A declared name wins over a variable letter this law may not use.
            if let (Some(_), None) = (
                Var::from_letter(&first.name),
                self.lookup(ctx.scope, &first.name),
            ) {
                let allowed: Vec<&str> = vars.iter().map(|v| v.letter()).collect();
                let dep = if allowed.is_empty() {
                    "no variable of its own".into()
                } else {
                    format!("`{}`", allowed.join("`, `"))
                };
                self.error(
                    Diagnostic::new(
                        Code::BadArgument,
                        format!("this law cannot use `{}`", first.name),
                    )
                    .label(
                        first.span,
                        format!("a law of this form is a function of {dep}"),
                    )
                    .help(
                        "R: `effort = φ(f)` or `flow = φ(e)`; C: `effort = φ(q)`; I: `flow = φ(p)`",
                    ),
                );
                return None;
            }
        }
        if first.name == "t" && p.parts.len() == 1 {
            if ctx.allow == Allow::Constant {
                self.too_dynamic(first.span, ctx, "the time `t`");
            }
            return Some((Ref::Time, Ty::Dim(Dim::new(0, 0, 1, 0))));
        }
        let Some((mut ent, _)) = self.lookup(ctx.scope, &first.name) else {
            let mut extra = vec!["t"];
            if let Some((_, vars)) = ctx.local {
                extra.extend(vars.iter().map(|v| v.letter()));
            }
            let mut d = self.unknown_name(first, ctx.scope, &extra, "");
            if crate::units::lookup(&first.name).is_some() && p.parts.len() == 1 {
                d = d.help(format!(
                    "`{}` is a unit: write units right after the number with no spaces inside, e.g. `0.165 N*m*s`",
                    first.name
                ));
            }
            self.error(d);
            return None;
        };
        let mut i = 1;
        loop {
            let here = &p.parts[i - 1];
            let next = p.parts.get(i);
            match ent {
                Entity::Poisoned => return None,
                Entity::Map(m) => {
                    let args = self.map(m).map_or("x".to_string(), |m| {
                        let names: Vec<&str> = m.axes.iter().map(|c| c.name.as_str()).collect();
                        names.join(", ")
                    });
                    self.error(
                        Diagnostic::new(
                            Code::BadArgument,
                            format!("`{}` is a map; call it with its axes", here.name),
                        )
                        .label(p.span, format!("e.g. `{}({args})`", here.name)),
                    );
                    return None;
                }
                Entity::Instance(s) | Entity::Controller(s) => {
                    let Some(n) = next else {
                        self.error(
                            Diagnostic::new(
                                Code::BadArgument,
                                format!("`{}` is {}; name something in it", here.name, ent.what()),
                            )
                            .label(p.span, format!("e.g. `{}.x`", p.text())),
                        );
                        return None;
                    };
                    match self.scopes[s].names.get(&n.name).copied() {
                        Some((e, _)) => ent = e,
                        None => {
                            let d = self.unknown_name(n, s, &[], "");
                            self.error(d);
                            return None;
                        }
                    }
                    i += 1;
                    continue;
                }
                _ => {}
            }
            // Everything but elements, ports and tables ends the path here.
            let takes_part = matches!(ent, Entity::Element(_) | Entity::Port(_))
                || matches!(ent, Entity::Input(id) if matches!(self.inputs[id as usize].decl.source, ast::InputSource::Table(_)));
            let want_len = if takes_part { i + 1 } else { i };
            if p.parts.len() != want_len {
                let msg = if p.parts.len() < want_len {
                    match ent {
                        Entity::Element(_) | Entity::Port(_) => {
                            format!("name a variable of `{}`: `{0}.e` or `{0}.f`", here.name)
                        }
                        _ => format!("name a column of the table `{}`", here.name),
                    }
                } else {
                    format!("`{}` is {} and has no parts", here.name, ent.what())
                };
                self.error(Diagnostic::new(Code::BadArgument, msg).label(p.span, "here"));
                return None;
            }
            let need_any = !matches!(ent, Entity::Param(_) | Entity::Input(_));
            if (need_any && ctx.allow != Allow::Any)
                || (matches!(ent, Entity::Input(_)) && ctx.allow == Allow::Constant)
            {
                self.too_dynamic(p.span, ctx, &format!("{} (`{}`)", ent.what(), p.text()));
            }
            return match ent {
                Entity::Param(id) => Some((Ref::Param(id), self.param_ty(id))),
                Entity::Signal(id) => Some((Ref::Signal(id), self.signal_ty(id))),
                Entity::State(id) => Some((Ref::State(id), self.state_ty(id))),
                Entity::Output(id) => Some((Ref::Output(id), self.output_ty(id))),
                Entity::Energy(id) => Some((Ref::Energy(id), self.energy_ty(id))),
                Entity::Input(id) => {
                    let col = p.parts.get(i);
                    self.input_ref(id, col)
                }
                Entity::Element(el) => self.element_var(el, &p.parts[i]),
                Entity::Port(port) => {
                    let n = &p.parts[i];
                    let v = match Var::from_letter(&n.name) {
                        Some(v @ (Var::Effort | Var::Flow)) => v,
                        _ => {
                            self.error(
                                Diagnostic::new(
                                    Code::UnknownName,
                                    format!("a port has `e` and `f`, not `{}`", n.name),
                                )
                                .label(n.span, "here"),
                            );
                            return None;
                        }
                    };
                    let slot = &self.ports[port as usize];
                    let b = slot.bond?;
                    let ty = if self.bond_known[b as usize] {
                        Ty::Dim(self.bonds[b as usize].domain.dim(v))
                    } else {
                        Ty::Unknown
                    };
                    Some((Ref::Bond(b, v), ty))
                }
                Entity::Instance(_) | Entity::Controller(_) | Entity::Map(_) | Entity::Poisoned => {
                    unreachable!("handled above")
                }
            };
        }
    }

    fn var_ty(&self, el: u32, v: Var) -> Ty {
        match self.elements[el as usize].domain {
            Some(d) => Ty::Dim(d.dim(v)),
            None => Ty::Unknown,
        }
    }

    fn element_var(&mut self, el: u32, n: &ast::Ident) -> Option<(Ref, Ty)> {
        let slot = &self.elements[el as usize];
        let (kind, written) = (slot.kind, slot.kind.name_as(slot.modulated));
        let allowed: &[Var] = match kind {
            Kind::Zero => &[Var::Effort],
            Kind::One => &[Var::Flow],
            Kind::C => &[Var::Effort, Var::Flow, Var::Displacement],
            Kind::I => &[Var::Effort, Var::Flow, Var::Momentum],
            Kind::Sq => &[Var::Effort, Var::Flow, Var::Displacement],
            k if k.is_two_port() => &[],
            _ => &[Var::Effort, Var::Flow],
        };
        // A two-port's sides are its bonds': `e1`, `f1` of the bond into it, `e2`, `f2`
        // of the bond out of it, as their half-arrows take them.
        if kind.is_two_port() {
            let side = match n.name.as_str() {
                "e1" => Some((0, Var::Effort)),
                "f1" => Some((0, Var::Flow)),
                "e2" => Some((1, Var::Effort)),
                "f2" => Some((1, Var::Flow)),
                _ => None,
            };
            if let Some((k, v)) = side {
                let Some(&b) = slot.bonds.get(k) else {
                    self.error(
                        Diagnostic::new(
                            Code::UnknownName,
                            format!(
                                "`{}` has no bond {} to take `{}` from",
                                slot.name,
                                k + 1,
                                n.name
                            ),
                        )
                        .label(n.span, "its side has no bond")
                        .help(format!(
                            "a {} takes one bond in and one out: `bond a -> {} -> b`",
                            written, slot.name
                        )),
                    );
                    return None;
                };
                let ty = if self.bond_known.get(b as usize).copied().unwrap_or(false) {
                    Ty::Dim(self.bonds[b as usize].domain.dim(v))
                } else {
                    Ty::Unknown
                };
                return Some((Ref::Bond(b, v), ty));
            }
        }
        match Var::from_letter(&n.name) {
            Some(v) if allowed.contains(&v) => Some((Ref::Var(el, v), self.var_ty(el, v))),
            _ => {
                let list: Vec<String> = allowed
                    .iter()
                    .map(|v| format!("`{}`", v.letter()))
                    .collect();
                let what = match kind {
                    Kind::Zero => "a 0-junction has one effort `e` (its flows differ bond by bond)"
                        .to_string(),
                    Kind::One => "a 1-junction has one flow `f` (its efforts differ bond by bond)"
                        .to_string(),
                    k if k.is_two_port() => format!(
                        "a {} has two sides: `{}.e1`, `{}.f1` of the bond into it, `{}.e2`, `{}.f2` of the bond out of it",
                        written, slot.name, slot.name, slot.name, slot.name
                    ),
                    _ => format!("a {} has {}", written, list.join(", ")),
                };
                self.error(
                    Diagnostic::new(
                        Code::UnknownName,
                        format!("`{}` has no variable `{}`", slot.name, n.name),
                    )
                    .label(n.span, "not a variable of this element")
                    .help(what),
                );
                None
            }
        }
    }

    /// A parameter's value where it is one known when the model is compiled (a number,
    /// or an expression of numbers and such parameters); `None` for any other reference.
    fn param_value(&self, r: Ref) -> Option<f64> {
        let Ref::Param(id) = r else { return None };
        match &self.params.get(id as usize)?.value {
            Lazy::Done((e, _)) => e.value_with(&|r| self.param_value(r)),
            _ => None,
        }
    }

    /// Mark every parameter `e` reads, and those they are defined by, as fixed: their
    /// values set a dimension, so no run may change them.
    fn fix_params(&mut self, e: &Expr) {
        let mut refs = Vec::new();
        e.refs(&mut refs);
        while let Some(r) = refs.pop() {
            let Ref::Param(id) = r else { continue };
            let Some(p) = self.params.get_mut(id as usize) else {
                continue;
            };
            if p.fixed {
                continue;
            }
            p.fixed = true;
            if let Lazy::Done((v, _)) = &p.value {
                v.refs(&mut refs);
            }
        }
    }

    pub(super) fn param_ty(&mut self, id: u32) -> Ty {
        let i = id as usize;
        match &self.params[i].value {
            Lazy::Done((_, t)) => return *t,
            Lazy::Busy => {
                let (name, span) = (self.params[i].name.clone(), self.params[i].span);
                self.error(
                    Diagnostic::new(
                        Code::AlgebraicLoop,
                        format!("parameter `{name}` is defined in terms of itself"),
                    )
                    .label(span, "its value depends on its own value"),
                );
                self.params[i].value = Lazy::Done((Expr::Num(f64::NAN, None), Ty::Unknown));
                return Ty::Unknown;
            }
            Lazy::Todo => {}
        }
        self.params[i].value = Lazy::Busy;
        let slot = &self.params[i];
        let (source, unit, over) = (slot.source, slot.unit, slot.overridden);
        let declared = unit.and_then(|u| match crate::units::eval(u) {
            Ok(u) => Some(u.dim),
            Err(d) => {
                self.error(d);
                None
            }
        });
        let mut result = (Expr::Num(f64::NAN, None), Ty::Unknown);
        if let Some((e, scope)) = source {
            let (x, t) = self.expr(e, Ctx::new(scope, Allow::Constant, "a parameter"));
            let t = if t == Ty::Zero { Ty::Dim(Dim::NONE) } else { t };
            if let Some(d) = declared {
                self.expect(
                    t,
                    d,
                    e.span,
                    &format!("parameter `{}`", self.params[i].name),
                );
            }
            result = (x, declared.map_or(t, Ty::Dim));
        } else if let Some(d) = declared {
            result.1 = Ty::Dim(d);
        }
        if let Some((v, dim)) = over {
            let natural = result.1;
            if let (Some(d), Ty::Dim(n)) = (dim, natural) {
                let origin = self.overrides.origin(&self.params[i].name);
                if !d.same(n) {
                    self.error(Diagnostic::new(
                        Code::BadOverride,
                        format!(
                            "{origin}: the value is {} but the parameter is {}",
                            describe_dim(d),
                            describe(natural)
                        ),
                    ));
                } else if !d.same_with_angle(n) {
                    // The language refuses `11 cc` for a displacement: so does `--set`.
                    self.error(
                        Diagnostic::new(
                            Code::BadOverride,
                            format!(
                                "{origin}: the value is in {d} but the parameter is in {n}",
                            ),
                        )
                        .help(format!(
                            "write the unit with its angle as the parameter has it (e.g. `cc/rev`, `rpm`, `rad/s`): `{d}` for `{n}` would be off by 2π"
                        )),
                    );
                }
            }
            let ty = match (natural, dim) {
                (Ty::Unknown, Some(d)) => Ty::Dim(d),
                (Ty::Unknown, None) => Ty::Dim(Dim::NONE),
                (t, _) => t,
            };
            result = (Expr::Num(v, dim), ty);
        }
        let ty = result.1;
        self.params[i].value = Lazy::Done(result);
        ty
    }

    pub(super) fn signal_ty(&mut self, id: u32) -> Ty {
        self.slot_ty(id, |r| &mut r.signals, "signal", Allow::Any)
    }
    pub(super) fn output_ty(&mut self, id: u32) -> Ty {
        self.slot_ty(id, |r| &mut r.outputs, "output", Allow::Any)
    }
    pub(super) fn energy_ty(&mut self, id: u32) -> Ty {
        match self.slot_ty(id, |r| &mut r.energies, "energy", Allow::Any) {
            Ty::Dim(d) => Ty::Dim(d.mul(Dim::new(0, 0, 1, 0))),
            t => t,
        }
    }

    /// Resolve a named expression on first use, finding self-reference.
    fn slot_ty(
        &mut self,
        id: u32,
        list: fn(&mut Self) -> &mut Vec<ExprSlot<'a>>,
        what: &'static str,
        allow: Allow,
    ) -> Ty {
        let i = id as usize;
        match &list(self)[i].value {
            Lazy::Done((_, t)) => return *t,
            Lazy::Busy => {
                let (name, span) = (list(self)[i].name.clone(), list(self)[i].span);
                self.error(
                    Diagnostic::new(
                        Code::AlgebraicLoop,
                        format!("{what} `{name}` is defined in terms of itself"),
                    )
                    .label(
                        span,
                        "its value depends, through other definitions, on its own value",
                    )
                    .help(
                        "break the loop with a state: a controller `state` with its own `der(…)`",
                    ),
                );
                list(self)[i].value = Lazy::Done((Expr::Num(f64::NAN, None), Ty::Unknown));
                return Ty::Unknown;
            }
            Lazy::Todo => {}
        }
        list(self)[i].value = Lazy::Busy;
        let (src, scope) = (list(self)[i].source, list(self)[i].scope);
        let (x, t) = self.expr(src, Ctx::new(scope, allow, what_article(what)));
        let t = if t == Ty::Zero { Ty::Dim(Dim::NONE) } else { t };
        let t = match list(self)[i].unit.map(crate::units::eval) {
            Some(Ok(u)) => {
                let label = format!("the signal `{}`", list(self)[i].name);
                self.expect(t, u.dim, src.span, &label);
                Ty::Dim(u.dim)
            }
            Some(Err(d)) => {
                self.error(d);
                Ty::Unknown
            }
            None => t,
        };
        let label = format!("{what} `{}`", list(self)[i].name);
        // A signal may be a condition (`signal braking = e < 0 m/s`); outputs and energies
        // are numbers.
        let t = if what == "signal" {
            t
        } else {
            self.number(t, src.span, &label)
        };
        if let Lazy::Busy = list(self)[i].value {
            list(self)[i].value = Lazy::Done((x, t));
        }
        t
    }

    pub(super) fn state_ty(&mut self, id: u32) -> Ty {
        let i = id as usize;
        match &self.states[i].value {
            Lazy::Done((_, t)) => return *t,
            Lazy::Busy => return Ty::Unknown,
            Lazy::Todo => {}
        }
        self.states[i].value = Lazy::Busy;
        let (src, scope) = (self.states[i].initial, self.states[i].scope);
        let (x, t) = self.expr(
            src,
            Ctx::new(scope, Allow::Constant, "a state's initial value"),
        );
        let t = if t == Ty::Zero { Ty::Dim(Dim::NONE) } else { t };
        self.states[i].value = Lazy::Done((x, t));
        t
    }

    fn input_ref(&mut self, id: u32, col: Option<&ast::Ident>) -> Option<(Ref, Ty)> {
        let tys = self.input_tys(id)?;
        let Some(col) = col else {
            return Some((Ref::Input(id, 0), tys[0]));
        };
        let Lazy::Done((InputSource::Table { columns, time, .. }, _)) =
            &self.inputs[id as usize].value
        else {
            return None;
        };
        if col.name == time.name.rsplit('.').next().unwrap_or("") {
            self.error(
                Diagnostic::new(
                    Code::BadArgument,
                    format!("`{}` is the table's time axis", col.name),
                )
                .label(col.span, "use the time `t` instead"),
            );
            return None;
        }
        match columns
            .iter()
            .position(|c| c.name.rsplit('.').next() == Some(col.name.as_str()))
        {
            Some(k) => Some((Ref::Input(id, k as u32), tys[k])),
            None => {
                let names: Vec<&str> = columns
                    .iter()
                    .filter_map(|c| c.name.rsplit('.').next())
                    .collect();
                let mut d = Diagnostic::new(
                    Code::UnknownName,
                    format!(
                        "input `{}` has no column `{}`",
                        self.inputs[id as usize].name, col.name
                    ),
                )
                .label(col.span, "not mapped in its `table(…)`");
                d = match crate::diagnostic::did_you_mean(&col.name, names.iter().copied()) {
                    Some(s) => d.help(format!("did you mean `{s}`?")),
                    None => d.help(format!("its columns are: {}", names.join(", "))),
                };
                self.error(d);
                None
            }
        }
    }

    pub(super) fn input_tys(&mut self, id: u32) -> Option<Vec<Ty>> {
        let i = id as usize;
        match &self.inputs[i].value {
            Lazy::Done((_, t)) => return Some(t.clone()),
            Lazy::Busy => {
                let (name, span) = (self.inputs[i].name.clone(), self.inputs[i].span);
                self.error(
                    Diagnostic::new(
                        Code::AlgebraicLoop,
                        format!("input `{name}` is defined in terms of itself"),
                    )
                    .label(span, "here"),
                );
                return None;
            }
            Lazy::Todo => {}
        }
        self.inputs[i].value = Lazy::Busy;
        let (decl, scope) = (self.inputs[i].decl, self.inputs[i].scope);
        let done = match &decl.source {
            ast::InputSource::Expr(e) => {
                let (x, t) = self.expr(e, Ctx::new(scope, Allow::Time, "an input"));
                let t = if t == Ty::Zero { Ty::Dim(Dim::NONE) } else { t };
                let d = if let Ty::Dim(d) = t { d } else { Dim::NONE };
                (InputSource::Expr(x, d), vec![t])
            }
            ast::InputSource::Table(tab) => {
                let name = self.inputs[i].name.clone();
                match self.table(tab, scope, &name) {
                    Some(t) => t,
                    None => {
                        // Reported; later uses stay silent.
                        let n = tab.columns.len() + 1;
                        self.inputs[i].value = Lazy::Done((
                            InputSource::Expr(Expr::Num(f64::NAN, None), Dim::NONE),
                            vec![Ty::Unknown; n],
                        ));
                        return None;
                    }
                }
            }
        };
        self.inputs[i].value = Lazy::Done(done);
        match &self.inputs[i].value {
            Lazy::Done((_, t)) => Some(t.clone()),
            _ => None,
        }
    }

    fn table(
        &mut self,
        tab: &'a ast::TableDecl,
        scope: ScopeId,
        name: &str,
    ) -> Option<(InputSource, Vec<Ty>)> {
        let file = tab.path_span.file;
        let path = crate::source::join_relative(&self.prog.sources.get(file).path, &tab.path);
        let header = match self.loader.table_columns(&path) {
            Ok(h) => h,
            Err(why) => {
                self.error(
                    Diagnostic::new(
                        Code::BadTable,
                        format!("cannot read the table `{path}`: {why}"),
                    )
                    .label(tab.path_span, "read from here")
                    .help("table paths are relative to the model file"),
                );
                return None;
            }
        };
        let _ = scope;
        let mut time = None;
        let mut columns = Vec::new();
        let mut tys = Vec::new();
        let mut ok = true;
        for c in &tab.columns {
            let Some((factor, dim)) = self.column(&path, c, &header) else {
                ok = false;
                continue;
            };
            let col = Column {
                name: format!("{name}.{}", c.name.name),
                column: c.column.name.clone(),
                factor,
                dim,
            };
            if c.name.name == "time" {
                self.expect(
                    Ty::Dim(dim),
                    Dim::new(0, 0, 1, 0),
                    c.span,
                    "the `time` column",
                );
                time = Some(col);
            } else {
                columns.push(col);
                tys.push(Ty::Dim(dim));
            }
        }
        if time.is_none() && ok {
            self.error(
                Diagnostic::new(Code::BadTable, "a table needs a `time` column")
                    .label(tab.span, "map one: `time = cycSecs [s]`"),
            );
            return None;
        }
        if !ok {
            return None;
        }
        let time = time.expect("checked above");
        Some((
            InputSource::Table {
                path,
                time,
                columns,
            },
            tys,
        ))
    }
}

impl Resolver<'_> {
    /// A mapped column of a table or map file: in the file's header, its unit known; its
    /// factor to SI and its dimension, or `None` once reported.
    pub(super) fn column(
        &mut self,
        path: &str,
        c: &ast::ColumnMap,
        header: &[String],
    ) -> Option<(f64, Dim)> {
        if !header.iter().any(|h| h == &c.column.name) {
            let mut d = Diagnostic::new(
                Code::BadTable,
                format!("`{path}` has no column `{}`", c.column.name),
            )
            .label(c.column.span, "not in the file's header");
            d = match crate::diagnostic::did_you_mean(
                &c.column.name,
                header.iter().map(String::as_str),
            ) {
                Some(s) => d.help(format!("did you mean `{s}`?")),
                None => d.help(format!("its columns are: {}", header.join(", "))),
            };
            self.error(d);
            return None;
        }
        let places: Vec<String> = (header.iter().enumerate())
            .filter(|(_, h)| *h == &c.column.name)
            .map(|(k, _)| (k + 1).to_string())
            .collect();
        if places.len() > 1 {
            self.error(
                Diagnostic::new(
                    Code::BadTable,
                    format!(
                        "`{path}` has {} columns named `{}` (columns {}): which one is meant is not said",
                        places.len(),
                        c.column.name,
                        places.join(", ")
                    ),
                )
                .label(c.column.span, "read from here")
                .help("give the columns distinct headers in the file"),
            );
            return None;
        }
        match &c.unit {
            Some(u) => match crate::units::eval(u) {
                Ok(u) => Some((u.factor, u.dim)),
                Err(d) => {
                    self.error(d);
                    None
                }
            },
            None => Some((1.0, Dim::NONE)),
        }
    }
}

fn what_article(what: &'static str) -> &'static str {
    match what {
        "signal" => "a signal",
        "output" => "an output",
        "energy" => "an energy",
        _ => "a definition",
    }
}
