//! Physical sanity of the constants, before any equation is built: every parameter is a
//! finite number, a linear C's or I's coefficient is positive, a linear R's is not
//! negative, a constant TF/GY ratio is finite and not zero, and no law, signal or output
//! divides by a constant that is zero. A zero bulk modulus or a
//! negative mass would otherwise surface as a blow-up in the middle of a simulation.

use super::build::Builder;
use crate::diagnostic::{Code, Diagnostic};
use crate::expr::{Expr, Ref};
use crate::graph::{fmt_num, BondGraph, Law, ResistorLaw, StorageLaw};

impl Builder<'_> {
    pub(super) fn check_values(&mut self) {
        let g = self.g;
        // What the components and the model require of their parameters.
        for q in &g.requirements {
            if value(g, &q.cond) != Some(0.0) {
                continue;
            }
            let mut refs = Vec::new();
            q.cond.refs(&mut refs);
            let mut values: Vec<String> = Vec::new();
            for r in refs {
                if let Ref::Param(i) = r {
                    let p = &g.params[i as usize];
                    let shown = match value(g, &p.value) {
                        Some(v) => format!("`{}` = {} {}", p.name, fmt_num(v), p.dim),
                        None => format!("`{}`", p.name),
                    };
                    if !values.contains(&shown) {
                        values.push(shown);
                    }
                }
            }
            let whose = if q.prefix.is_empty() {
                "the model".to_string()
            } else {
                format!("`{}`", q.prefix)
            };
            let mut d = Diagnostic::new(
                Code::BadValue,
                format!(
                    "{whose} requires `{}`{}, which does not hold: {}",
                    q.text,
                    q.message
                        .as_ref()
                        .map(|m| format!(" ({m})"))
                        .unwrap_or_default(),
                    values.join(", ")
                ),
            )
            .label(q.span, "required here");
            if let Some(at) = q.instance {
                d = d.label(at, "for this instance");
            }
            self.diags.push(d.help(
                "give the parameter a value that meets it, in the model or with `--set`/`--params`",
            ));
        }
        for p in &g.params {
            if let Some(v) = value(g, &p.value) {
                if !v.is_finite() {
                    self.diags.push(
                        Diagnostic::new(
                            Code::BadValue,
                            format!("parameter `{}` is {}, not a number a model can use", p.name, fmt_num(v)),
                        )
                        .label(p.span, "its value")
                        .help("look for a division by zero or an overflow in its expression (or in its `--set`)"),
                    );
                }
            }
        }
        // Divisions by a constant zero, wherever an expression is evaluated in time.
        let mut places: Vec<(&Expr, crate::source::Span, String)> = Vec::new();
        for el in &g.elements {
            if let Law::Se(x)
            | Law::Sf(x)
            | Law::R(ResistorLaw::Effort(x) | ResistorLaw::Flow(x))
            | Law::C(StorageLaw::Curve(x))
            | Law::I(StorageLaw::Curve(x)) = &el.law
            {
                places.push((
                    x,
                    el.span,
                    format!("the law of {} `{}`", el.kind_name(), el.name),
                ));
            }
        }
        for sg in &g.signals {
            places.push((&sg.value, sg.span, format!("signal `{}`", sg.name)));
        }
        for o in g.outputs.iter().chain(&g.energies) {
            places.push((&o.value, o.span, format!("`{}`", o.name)));
        }
        for (x, span, what) in places {
            if let Some(d) = zero_divisor(g, x) {
                self.diags.push(
                    Diagnostic::new(Code::BadValue, format!("{what} divides by zero"))
                        .label(span, "here")
                        .help(format!("{d} is 0 for these parameter values")),
                );
            }
        }
        for el in &g.elements {
            let (x, what, need) = match &el.law {
                Law::C(StorageLaw::Linear(x)) => (x, "the compliance `c`", Need::Positive),
                Law::I(StorageLaw::Linear(x)) => (x, "the inertance `i`", Need::Positive),
                Law::R(ResistorLaw::Linear(x)) => (x, "the resistance `r`", Need::NotNegative),
                Law::TF(x) | Law::GY(x) => (x, "the ratio", Need::NonZero),
                // Laws that are functions: their values are checked where evaluated.
                Law::Se(_) | Law::Sf(_) | Law::Sq(_) | Law::Zero | Law::One => continue,
                Law::R(ResistorLaw::Effort(_) | ResistorLaw::Flow(_)) => continue,
                Law::C(StorageLaw::Curve(_)) | Law::I(StorageLaw::Curve(_)) => continue,
            };
            let Some(v) = value(g, x) else {
                continue;
            };
            let ok = v.is_finite()
                && match need {
                    Need::Positive => v > 0.0,
                    Need::NotNegative => v >= 0.0,
                    Need::NonZero => v != 0.0,
                };
            if ok {
                continue;
            }
            let (must, help) = match need {
                Need::Positive => (
                    "must be positive and finite",
                    "a storage's volume, bulk modulus, mass or inertia must be positive",
                ),
                Need::NotNegative => (
                    "must be zero or positive and finite",
                    "a negative resistance would create energy; a zero conductance is an infinite resistance: leave the element out instead",
                ),
                Need::NonZero => (
                    "must be finite and not zero",
                    "a displacement or a gear ratio of zero (or one divided by zero) disconnects the ports",
                ),
            };
            self.diags.push(
                Diagnostic::new(
                    Code::BadValue,
                    format!(
                        "{what} of {} `{}` is {} (SI): it {must}",
                        el.kind_name(),
                        el.name,
                        fmt_num(v)
                    ),
                )
                .label(el.span, "this element")
                .help(help),
            );
        }
    }
}

/// A divisor in `e` that depends on literals and parameters only and is zero, shown as
/// a short description of the expression.
fn zero_divisor(g: &BondGraph, e: &Expr) -> Option<String> {
    let mut stack = vec![e];
    while let Some(e) = stack.pop() {
        match e {
            Expr::Bin(crate::ast::BinOp::Div, a, b) => {
                if value(g, b) == Some(0.0) {
                    return Some(describe(g, b));
                }
                stack.extend([a.as_ref(), b.as_ref()]);
            }
            Expr::Bin(_, a, b) => stack.extend([a.as_ref(), b.as_ref()]),
            Expr::Neg(a) | Expr::Not(a) => stack.push(a),
            Expr::Call(_, args) | Expr::Map(_, args) => stack.extend(args),
            Expr::If(c, a, b) => stack.extend([c.as_ref(), a.as_ref(), b.as_ref()]),
            Expr::Num(..) | Expr::Ref(_) => {}
        }
    }
    None
}

/// A divisor in words: a parameter by name, else what it is made of.
fn describe(g: &BondGraph, e: &Expr) -> String {
    match e {
        Expr::Ref(Ref::Param(i)) => format!("its divisor `{}`", g.params[*i as usize].name),
        Expr::Num(..) => "its divisor, a literal,".to_string(),
        _ => "a divisor made of parameters and numbers".to_string(),
    }
}

/// The value of an expression of literals and parameters (`None` if it reads anything
/// else). Parameters refer to earlier ones without cycles (resolution checked that).
fn value(g: &BondGraph, e: &Expr) -> Option<f64> {
    e.value_with(&|r| match r {
        Ref::Param(i) => value(g, &g.params[i as usize].value),
        _ => None,
    })
}

#[derive(Clone, Copy)]
enum Need {
    Positive,
    NotNegative,
    NonZero,
}
