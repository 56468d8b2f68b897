//! `require` statements: conditions on parameters (`require V_a > 0 L`) that a
//! component or model states about every parameter set it accepts. Resolved here (a
//! condition of literals and parameters); checked with the values in force, overrides
//! included, by `equations::values`.

use super::exprs::{describe, Allow, Ctx};
use super::*;
use crate::graph::Requirement;

impl<'a> Resolver<'a> {
    /// Every sound `require` statement (after `resolve_all`).
    pub(super) fn requirements(&mut self) -> Vec<Requirement> {
        let mut out = Vec::new();
        for (q, scope) in std::mem::take(&mut self.requires) {
            let (cond, ty) = self.expr(&q.cond, Ctx::new(scope, Allow::Constant, "a requirement"));
            match ty {
                Ty::Bool => {}
                Ty::Unknown => continue, // already diagnosed
                t => {
                    self.error(
                        Diagnostic::new(
                            Code::DimensionMismatch,
                            format!("a requirement must be a condition, not {}", describe(t)),
                        )
                        .label(q.cond.span, "not true or false")
                        .help("compare it: `require V_a > 0 L`"),
                    );
                    continue;
                }
            }
            let span = q.cond.span;
            let text =
                &self.prog.sources.get(span.file).text[span.start as usize..span.end as usize];
            out.push(Requirement {
                cond,
                text: text.split_whitespace().collect::<Vec<_>>().join(" "),
                message: q.message.clone(),
                prefix: self.scopes[scope].prefix.clone(),
                span: q.span,
                instance: self.outermost_instance(scope),
            });
        }
        out
    }
}
