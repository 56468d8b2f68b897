//! `design` statements: the parameters the model's design studies vary, with their bounds
//! and grid step, checked here so that a study never starts from a range that is wrong.

use super::exprs::{Allow, Ctx};
use super::*;
use crate::ast::ExprKind;
use crate::diagnostic::did_you_mean;
use crate::graph::Design;

const ARGS: [&str; 3] = ["min", "max", "step"];

impl<'a> Resolver<'a> {
    /// Every sound `design` statement of the model (after `resolve_all`).
    pub(super) fn design_vars(&mut self) -> Vec<Design> {
        let mut out: Vec<Design> = Vec::new();
        for d in std::mem::take(&mut self.designs) {
            let Some(v) = self.design_var(d) else {
                continue;
            };
            if let Some(first) = out.iter().find(|w| w.param == v.param) {
                let first = first.span;
                self.error(
                    Diagnostic::new(
                        Code::DuplicateName,
                        format!("`{}` is declared a design variable twice", d.name.name),
                    )
                    .label(d.span, "declared again here")
                    .label(first, "first declared here"),
                );
                continue;
            }
            out.push(v);
        }
        out
    }

    fn design_var(&mut self, d: &'a ast::DesignDecl) -> Option<Design> {
        let scope = 0;
        let param = match self.lookup(scope, &d.name.name) {
            Some((Entity::Param(id), _)) => id,
            Some((Entity::Poisoned, _)) => return None,
            Some((e, _)) => {
                self.error(
                    Diagnostic::new(
                        Code::BadDesign,
                        format!("`{}` is {}, not a parameter", d.name.name, e.what()),
                    )
                    .label(
                        d.name.span,
                        "a design variable must be a `param` of the model",
                    ),
                );
                return None;
            }
            None => {
                let diag = self.unknown_name(&d.name, scope, &[], "declare it with `param`");
                self.error(diag);
                return None;
            }
        };
        let (value, dim) = match &self.params[param as usize].value {
            Lazy::Done((x, Ty::Dim(dim))) => (x.clone(), *dim),
            // Already reported.
            _ => return None,
        };
        if !matches!(value, Expr::Num(..)) {
            self.error(
                Diagnostic::new(
                    Code::BadDesign,
                    format!(
                        "`{}` is computed from other parameters, so a study cannot vary it",
                        d.name.name
                    ),
                )
                .label(d.name.span, "not an independent parameter")
                .label(
                    self.params[param as usize].span,
                    "its value is an expression",
                )
                .help("declare the design variable on a parameter whose value is a number"),
            );
            return None;
        }
        let mut got: [Option<(f64, Span)>; 3] = [None; 3];
        let mut unit = (String::new(), 1.0);
        let mut sound = true;
        for a in &d.args {
            let Some(k) = ARGS.iter().position(|n| *n == a.name.name) else {
                let mut diag = Diagnostic::new(
                    Code::BadArgument,
                    format!("`design` takes no argument `{}`", a.name.name),
                )
                .label(a.name.span, "not `min`, `max` or `step`");
                if let Some(s) = did_you_mean(&a.name.name, ARGS.into_iter()) {
                    diag = diag.help(format!("did you mean `{s}`?"));
                }
                self.error(diag);
                sound = false;
                continue;
            };
            if let Some((_, first)) = got[k] {
                self.error(super::declare::given_twice(&a.name, first));
                sound = false;
                continue;
            }
            let what = format!("the {} of design variable `{}`", ARGS[k], d.name.name);
            let (x, ty) = self.expr(&a.value, Ctx::new(scope, Allow::Constant, "a design bound"));
            self.expect(ty, dim, a.value.span, &what);
            let Some(v) = x.constant() else {
                self.error(
                    Diagnostic::new(Code::BadDesign, format!("{what} must be a number"))
                        .label(a.value.span, "not a number with its unit")
                        .help("write the bound as a quantity, e.g. `min = 8 L`"),
                );
                sound = false;
                continue;
            };
            if k == 0 {
                unit = self.written_unit(&a.value).unwrap_or(unit);
            }
            got[k] = Some((v, a.value.span));
        }
        let (Some((lo, lo_span)), Some((hi, hi_span))) = (got[0], got[1]) else {
            let missing: Vec<&str> = (0..2)
                .filter(|&k| got[k].is_none())
                .map(|k| ARGS[k])
                .collect();
            // A bound that was there but wrong is reported already.
            if sound {
                self.error(
                    Diagnostic::new(
                        Code::MissingParameter,
                        format!(
                            "design variable `{}` needs {}",
                            d.name.name,
                            missing
                                .iter()
                                .map(|m| format!("`{m}`"))
                                .collect::<Vec<_>>()
                                .join(" and ")
                        ),
                    )
                    .label(d.span, "its bounds are not all given")
                    .help(format!(
                        "write `design {}(min = …, max = …)`, with `step = …` for a grid",
                        d.name.name
                    )),
                );
            }
            return None;
        };
        if !sound {
            return None;
        }
        if !(lo < hi) {
            self.error(
                Diagnostic::new(
                    Code::BadDesign,
                    format!(
                        "design variable `{}`: `min` must be below `max`",
                        d.name.name
                    ),
                )
                .label(lo_span, "min")
                .label(hi_span, "max"),
            );
            return None;
        }
        let step = got[2].map(|(s, _)| s);
        if let Some((s, span)) = got[2] {
            // Within rounding: 11 L − 10 L falls short of 1 L in binary.
            if !(s > 0.0 && s <= (hi - lo) * (1.0 + 1e-9)) {
                self.error(
                    Diagnostic::new(
                        Code::BadDesign,
                        format!(
                            "design variable `{}`: the step must be positive and at most max − min",
                            d.name.name
                        ),
                    )
                    .label(span, format!("max − min is {}", show(hi - lo, &unit))),
                );
                return None;
            }
        }
        Some(Design {
            param,
            lo,
            hi,
            step,
            unit,
            span: d.span,
        })
    }

    /// The unit a literal was written in (`8 L` → `("L", 1e-3)`), for reports.
    fn written_unit(&self, e: &ast::Expr) -> Option<(String, f64)> {
        let ExprKind::Number { unit: Some(u), .. } = &e.kind else {
            return None;
        };
        let span = u.span();
        let text = &self.prog.sources.get(span.file).text;
        let written = text.get(span.start as usize..span.end as usize)?;
        let factor = crate::units::eval(u).ok()?.factor;
        Some((written.to_string(), factor))
    }
}

/// `v` (SI) in the unit the bounds were written in.
fn show(v: f64, (unit, factor): &(String, f64)) -> String {
    let x = v / factor;
    if unit.is_empty() {
        format!("{x}")
    } else {
        format!("{x} {unit}")
    }
}
