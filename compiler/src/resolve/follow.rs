//! The `follow` statement: what the backward-facing evaluation imposes (a 1-junction's
//! flow, `car.v`), what it solves for (a controller's signal, the driver's demand) and
//! which storages it holds quasi-static. Checked here; `backward::derive` applies it.

use super::exprs::{describe, Allow, Ctx};
use super::*;
use crate::expr::{Ref, Var};
use crate::graph::{Follow, Kind};

impl<'a> Resolver<'a> {
    /// The model's sound `follow` statement, if it has one (after `finish`: the flow it
    /// names may be an output, whose value is known only then).
    pub(super) fn follow(&mut self, g: &BondGraph) -> Option<Follow> {
        let follows = std::mem::take(&mut self.follows);
        for extra in follows.iter().skip(1) {
            self.error(
                Diagnostic::new(Code::BadFollow, "a model has one `follow` statement")
                    .label(extra.span, "a second one")
                    .label(follows[0].span, "the first"),
            );
        }
        let w = *follows.first()?;
        let ctx = Ctx::new(0, Allow::Any, "a `follow` statement");
        let junction = self.followed_junction(g, w, ctx);
        let (speed, ty) = self.expr(&w.speed, Ctx::new(0, Allow::Time, "the speed to follow"));
        let demand = self.demand_signal(w, ctx);
        let range = demand.and_then(|d| self.demand_range(w, g.signals[d as usize].dim));
        let holding = self.held_storages(g, w);
        let (junction, demand, (lo, hi), holding) = (junction?, demand?, range?, holding?);
        let want = g.elements[junction as usize]
            .domain
            .map(|d| d.dim(Var::Flow))?;
        match ty {
            Ty::Dim(d) if d.same(want) => {}
            Ty::Unknown => return None,
            t => {
                self.error(
                    Diagnostic::new(
                        Code::DimensionMismatch,
                        format!(
                            "the speed to follow is {}, but `{}` is a flow of {want}",
                            describe(t),
                            w.target.text()
                        ),
                    )
                    .label(w.speed.span, "imposed as the flow")
                    .label(w.target.span, "this flow"),
                );
                return None;
            }
        }
        Some(Follow {
            junction,
            speed,
            demand,
            lo,
            hi,
            holding,
            span: w.span,
        })
    }

    /// `(min = …, max = …)` after the demand: numbers of its dimension, min < max.
    fn demand_range(&mut self, w: &'a ast::FollowDecl, dim: Dim) -> Option<(f64, f64)> {
        const ARGS: [&str; 2] = ["min", "max"];
        let mut got: [Option<f64>; 2] = [None; 2];
        let mut sound = true;
        let before = self.diags.len();
        for a in &w.range {
            let Some(k) = ARGS.iter().position(|n| *n == a.name.name) else {
                self.error(
                    Diagnostic::new(
                        Code::BadFollow,
                        format!("the demand's range takes no argument `{}`", a.name.name),
                    )
                    .label(a.name.span, "not `min` or `max`"),
                );
                sound = false;
                continue;
            };
            let what = format!("the demand's {}", ARGS[k]);
            let (x, ty) = self.expr(&a.value, Ctx::new(0, Allow::Constant, "a demand's bound"));
            self.expect(ty, dim, a.value.span, &what);
            match x.constant() {
                Some(v) if v.is_finite() => got[k] = Some(v),
                _ => {
                    self.error(
                        Diagnostic::new(Code::BadFollow, format!("{what} must be a number"))
                            .label(a.value.span, "not a number with its unit"),
                    );
                    sound = false;
                }
            }
        }
        if self.diags.len() > before {
            return None;
        }
        match got {
            [Some(lo), Some(hi)] if lo < hi => Some((lo, hi)),
            [Some(_), Some(_)] => {
                self.error(
                    Diagnostic::new(
                        Code::BadFollow,
                        "the demand's `min` must be below its `max`",
                    )
                    .label(w.demand.span, "an empty range"),
                );
                None
            }
            _ => {
                if sound {
                    self.error(
                        Diagnostic::new(Code::BadFollow, "the demand needs its range: `min = …, max = …`")
                            .label(w.demand.span, "the demand")
                            .help(format!("e.g. `by {}(min = -5 m/s, max = 5 m/s)`: beyond it the powertrain saturates", w.demand.text())),
                    );
                }
                None
            }
        }
    }

    /// `car.v` (an output that is a junction's flow) or `car.v_j.f`: the 1-junction.
    fn followed_junction(
        &mut self,
        g: &BondGraph,
        w: &'a ast::FollowDecl,
        ctx: Ctx,
    ) -> Option<u32> {
        let (r, _) = self.path(&w.target, ctx)?;
        let r = match r {
            Ref::Output(o) => match &g.outputs[o as usize].value {
                Expr::Ref(inner) => inner.clone(),
                _ => r,
            },
            r => r,
        };
        if let Ref::Var(e, Var::Flow) = r {
            if g.elements[e as usize].kind() == Kind::One {
                return Some(e);
            }
        }
        self.error(
            Diagnostic::new(
                Code::BadFollow,
                format!("`{}` is not the flow of a 1-junction", w.target.text()),
            )
            .label(w.target.span, "the flow to impose")
            .help("name the vehicle's 1-junction (`car.v_j.f`) or an output that is its flow (`car.v`)"),
        );
        None
    }

    /// The signal after `by`: a controller's, which the backward evaluation solves for.
    fn demand_signal(&mut self, w: &'a ast::FollowDecl, ctx: Ctx) -> Option<u32> {
        match self.path(&w.demand, ctx)? {
            (Ref::Signal(s), _) => Some(s),
            _ => {
                self.error(
                    Diagnostic::new(
                        Code::BadFollow,
                        format!("`{}` is not a controller's signal", w.demand.text()),
                    )
                    .label(w.demand.span, "the demand to solve for")
                    .help("name the signal the driver computes and the energy management reads, e.g. `ems.demand`"),
                );
                None
            }
        }
    }

    /// The C and I elements `holding` selects (names, instance prefixes, `*` patterns as
    /// for `--quasi-static`); a name that selects none is an error.
    fn held_storages(&mut self, g: &BondGraph, w: &'a ast::FollowDecl) -> Option<Vec<u32>> {
        let mut out = Vec::new();
        let mut sound = true;
        for p in &w.holding {
            let name = p.text();
            let before = out.len();
            for e in quasi_static::storages(g, &name) {
                if !out.contains(&e) {
                    out.push(e);
                }
            }
            if out.len() == before {
                sound = false;
                let mut d = Diagnostic::new(
                    Code::BadFollow,
                    format!(
                        "`holding {name}`: no C or I element of the model is `{name}` or inside it"
                    ),
                )
                .label(p.span, "holds nothing");
                if let Some(s) = quasi_static::nearest_storage(g, &name) {
                    d = d.help(format!("did you mean `{s}`?"));
                }
                self.error(d);
            }
        }
        sound.then_some(out)
    }
}
