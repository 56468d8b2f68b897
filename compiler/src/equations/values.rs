//! Physical sanity of the constants: every `require` holds, every parameter is a finite
//! number, a linear C's or I's coefficient is positive, a linear R's is not negative, a
//! constant TF/GY ratio is finite and not zero, and no law, signal or output divides by
//! a constant that is zero. A zero bulk modulus or a negative mass would otherwise
//! surface as a blow-up in the middle of a simulation.
//!
//! One check serves every place a value enters: `check` with the model's own values
//! (resolution runs it, so `shhs check` refuses what `simulate` would), and
//! `StateSpace::refusal` with a run's values (`--var`, Python's keyword values, an
//! FMU's parameters), so a study refuses such a design and never runs it.

use super::StateSpace;
use crate::diagnostic::{Code, Diagnostic};
use crate::expr::{Expr, Ref};
use crate::graph::{fmt_num, BondGraph, Law, ResistorLaw, StorageLaw};
use crate::source::Span;
use std::collections::HashMap;

/// A value that breaks what the model requires of it.
#[derive(Clone, Debug)]
pub struct Violation {
    /// What does not hold, with the values it was found with.
    pub message: String,
    /// The statement or element, and what to call it there.
    pub span: Span,
    pub label: &'static str,
    /// The instance statement that brought a component's requirement in.
    pub instance: Option<Span>,
    pub help: String,
}

/// The model's own values checked: the diagnostics of every violation.
pub fn check(g: &BondGraph) -> Vec<Diagnostic> {
    let values = param_values(g, &|_| None);
    (violations(g, &values).into_iter())
        .map(|v| {
            let mut d = Diagnostic::new(Code::BadValue, v.message).label(v.span, v.label);
            if let Some(at) = v.instance {
                d = d.label(at, "for this instance");
            }
            d.help(v.help)
        })
        .collect()
}

impl StateSpace {
    /// Why the model refuses to run with these parameters (`StateSpace::params` order;
    /// a longer slice's tail is ignored), or `None` if every requirement holds.
    pub fn refusal(&self, p: &[f64]) -> Option<String> {
        let g = &self.graph;
        let index: HashMap<&str, usize> = (self.params.iter().enumerate())
            .map(|(i, q)| (q.name.as_str(), i))
            .collect();
        let run: Vec<Option<f64>> = (g.params.iter())
            .map(|q| index.get(q.name.as_str()).and_then(|&i| p.get(i).copied()))
            .collect();
        let values = param_values(g, &|i| run[i]);
        let found = violations(g, &values);
        (!found.is_empty()).then(|| {
            let words: Vec<String> = found.into_iter().map(|v| v.message).collect();
            words.join("; ")
        })
    }
}

/// Every parameter's value (SI, the graph's order), `None` where it reads anything but
/// literals and parameters; `given(i)` overrides parameter `i` (a run's values).
/// Evaluated once each, dependencies first, without recursion: a chain of 100,000
/// parameters is linear in time and needs no deep stack.
pub fn param_values(g: &BondGraph, given: &dyn Fn(usize) -> Option<f64>) -> Vec<Option<f64>> {
    let n = g.params.len();
    let mut value: Vec<Option<f64>> = vec![None; n];
    let mut done = vec![false; n];
    let mut refs = Vec::new();
    for root in 0..n {
        let mut stack = vec![(root, false)];
        while let Some((i, ready)) = stack.pop() {
            if done[i] {
                continue;
            }
            if let Some(v) = given(i) {
                (value[i], done[i]) = (Some(v), true);
                continue;
            }
            let e = &g.params[i].value;
            if ready {
                let v = e.value_with(&|r| match r {
                    Ref::Param(j) => value[j as usize],
                    _ => None,
                });
                (value[i], done[i]) = (v, true);
                continue;
            }
            // Resolution refused cycles: every dependency is done before `i` is.
            stack.push((i, true));
            refs.clear();
            e.refs(&mut refs);
            for r in &refs {
                if let Ref::Param(j) = *r {
                    if !done[j as usize] {
                        stack.push((j as usize, false));
                    }
                }
            }
        }
    }
    value
}

/// Every violation of the model's requirements with these parameter values.
pub fn violations(g: &BondGraph, values: &[Option<f64>]) -> Vec<Violation> {
    let value = |e: &Expr| constant(values, e);
    let mut out = Vec::new();
    requirements(g, values, &mut out);
    for (p, v) in g.params.iter().zip(values) {
        if let Some(v) = v.filter(|v| !v.is_finite()) {
            out.push(Violation {
                message: format!("parameter `{}` is {}, not a number a model can use", p.name, fmt_num(v)),
                span: p.span,
                label: "its value",
                instance: None,
                help: "look for a division by zero or an overflow in its expression (or in its `--set`)".into(),
            });
        }
    }
    for (x, span, what) in evaluated_in_time(g) {
        if let Some(d) = zero_divisor(g, values, x) {
            out.push(Violation {
                message: format!("{what} divides by zero"),
                span,
                label: "here",
                instance: None,
                help: format!("{d} is 0 for these parameter values"),
            });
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
        let Some(v) = value(x) else {
            continue;
        };
        if need.holds(v) {
            continue;
        }
        let (must, help) = need.words();
        out.push(Violation {
            message: format!(
                "{what} of {} `{}` is {} (SI): it {must}",
                el.kind_name(),
                el.name,
                fmt_num(v)
            ),
            span: el.span,
            label: "this element",
            instance: None,
            help: help.into(),
        });
    }
    out
}

/// What the components and the model require of their parameters.
fn requirements(g: &BondGraph, values: &[Option<f64>], out: &mut Vec<Violation>) {
    for q in &g.requirements {
        if constant(values, &q.cond) != Some(0.0) {
            continue;
        }
        let mut refs = Vec::new();
        q.cond.refs(&mut refs);
        let mut shown: Vec<String> = Vec::new();
        for r in refs {
            if let Ref::Param(i) = r {
                let p = &g.params[i as usize];
                let s = match values[i as usize] {
                    Some(v) => format!("`{}` = {} {}", p.name, fmt_num(v), p.dim),
                    None => format!("`{}`", p.name),
                };
                if !shown.contains(&s) {
                    shown.push(s);
                }
            }
        }
        let whose = if q.prefix.is_empty() {
            "the model".to_string()
        } else {
            format!("`{}`", q.prefix)
        };
        let why = (q.message.as_ref())
            .map(|m| format!(" ({m})"))
            .unwrap_or_default();
        out.push(Violation {
            message: format!(
                "{whose} requires `{}`{why}, which does not hold: {}",
                q.text,
                shown.join(", ")
            ),
            span: q.span,
            label: "required here",
            instance: q.instance,
            help:
                "give the parameter a value that meets it, in the model or with `--set`/`--params`"
                    .into(),
        });
    }
}

/// Every expression evaluated in time, where it is and what to call it.
fn evaluated_in_time(g: &BondGraph) -> Vec<(&Expr, Span, String)> {
    let mut places: Vec<(&Expr, Span, String)> = Vec::new();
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
    places
}

/// A divisor in `e` that depends on literals and parameters only and is zero, shown as
/// a short description of the expression.
fn zero_divisor(g: &BondGraph, values: &[Option<f64>], e: &Expr) -> Option<String> {
    let mut stack = vec![e];
    while let Some(e) = stack.pop() {
        match e {
            Expr::Bin(crate::ast::BinOp::Div, a, b) => {
                if constant(values, b) == Some(0.0) {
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
/// else), from the parameters' values.
fn constant(values: &[Option<f64>], e: &Expr) -> Option<f64> {
    e.value_with(&|r| match r {
        Ref::Param(i) => values[i as usize],
        _ => None,
    })
}

#[derive(Clone, Copy)]
enum Need {
    Positive,
    NotNegative,
    NonZero,
}

impl Need {
    fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Need::Positive => v > 0.0,
                Need::NotNegative => v >= 0.0,
                Need::NonZero => v != 0.0,
            }
    }

    /// What it asks, and why.
    fn words(self) -> (&'static str, &'static str) {
        match self {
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
        }
    }
}
