//! What an optimisation prints and draws: the designs side by side (initial, paper,
//! optimum), the iteration history, the convergence (Figure 10) and the energies against
//! time before and after (Figure 11).

use super::bfgs::Iterate;
use super::evaluate::Evaluation;
use super::problem::Problem;
use crate::plot::{Multi, Section};
use std::fmt::Write as _;

/// The columns of the comparison: a title and an evaluation.
pub fn table(problem: &Problem, columns: &[(&str, &Evaluation)]) -> String {
    let mut s = String::new();
    let w = 18;
    let _ = write!(s, "{:<16}", "");
    for (name, _) in columns {
        let _ = write!(s, "{name:>w$}");
    }
    s.push('\n');
    for (k, v) in problem.vars.iter().enumerate() {
        let _ = write!(s, "{:<16}", v.name);
        for (_, e) in columns {
            let _ = write!(s, "{:>w$}", v.show(e.design[k]));
        }
        s.push('\n');
    }
    let rows: [(&str, &dyn Fn(&Evaluation) -> String); 6] = [
        (&problem.energy_names[0], &|e| energy(e.e_in)),
        (&problem.energy_names[1], &|e| energy(e.e_out)),
        ("η_EE", &|e| format!("{:.2} %", 100.0 * e.eta)),
        // A model without `miss_sq` has no trace miss.
        ("RMS trace miss", &|e| {
            if e.miss_rms.is_nan() {
                "—".into()
            } else {
                format!("{:.3} m/s", e.miss_rms)
            }
        }),
        ("feasible", &|e| {
            if e.feasible() {
                "yes".into()
            } else {
                "no".into()
            }
        }),
        ("objective", &|e| format!("{:.6}", e.objective)),
    ];
    for (name, f) in rows {
        let _ = write!(s, "{name:<16}");
        for (_, e) in columns {
            let _ = write!(s, "{:>w$}", f(e));
        }
        s.push('\n');
    }
    for (name, e) in columns {
        for v in &e.violations {
            let _ = writeln!(s, "  {name}: {v}");
        }
        if let Some(f) = e.unusable() {
            let _ = writeln!(s, "  {name}: {f}");
        }
    }
    s
}

/// An energy in kJ, or in J when it is below a kilojoule (a small test model's).
fn energy(joules: f64) -> String {
    if joules.abs() >= 1e3 || !joules.is_finite() {
        format!("{:.0} kJ", joules / 1e3)
    } else {
        format!("{joules:.3} J")
    }
}

/// One line per start of a multi-start search: where it began, where it ended, why, and
/// what it cost; `*` marks the optimum.
pub fn starts(
    problem: &Problem,
    starts: &[Vec<f64>],
    outcomes: &[super::bfgs::Outcome],
    best: usize,
) -> String {
    let mut s = String::new();
    for (k, (x, o)) in starts.iter().zip(outcomes).enumerate() {
        let end = o.best();
        let from: Vec<String> = (problem.vars.iter().zip(x))
            .map(|(v, x)| v.show(*x))
            .collect();
        let to: Vec<String> = (problem.vars.iter().zip(&end.eval.design))
            .map(|(v, x)| v.show(*x))
            .collect();
        let _ = writeln!(
            s,
            "{} {:>2}  from ({})  to ({})  η_EE {:.2} %{}  {} + {} runs: {}",
            if k == best { '*' } else { ' ' },
            k + 1,
            from.join(", "),
            to.join(", "),
            100.0 * end.eval.eta,
            if end.eval.feasible() {
                ""
            } else {
                " (infeasible)"
            },
            o.evaluations,
            o.trials,
            o.reason
        );
    }
    s
}

/// One line per accepted iterate.
pub fn history(problem: &Problem, hist: &[Iterate]) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "{:>4} {:>5} {:>6} {:>12} {:>8} {:>9}",
        "iter", "evals", "trials", "merit", "η_EE %", "miss m/s"
    );
    for v in &problem.vars {
        let _ = write!(s, " {:>12}", v.name);
    }
    s.push('\n');
    for it in hist {
        s.push_str(&line(problem, it));
        s.push('\n');
    }
    s
}

pub fn line(problem: &Problem, it: &Iterate) -> String {
    let e = &it.eval;
    let miss = if e.miss_rms.is_nan() {
        "—".to_string()
    } else {
        format!("{:.3}", e.miss_rms)
    };
    let mut s = format!(
        "{:>4} {:>5} {:>6} {:>12.6} {:>8.3} {miss:>9}",
        it.iteration,
        it.evaluations,
        it.trials,
        it.merit,
        100.0 * e.eta,
    );
    for (k, v) in problem.vars.iter().enumerate() {
        let _ = write!(s, " {:>12}", v.show(e.design[k]));
    }
    if let Some(f) = &e.refused {
        let _ = write!(s, "  (refused: {f})");
    } else if let Some(f) = &e.failure {
        let _ = write!(s, "  (failed: {f})");
    }
    s
}

/// Figure 10 (η against iteration, the infeasible iterates marked, and each design
/// variable's path), Figure 11 (the energies supplied and delivered against time, before
/// and after) and
/// Figure 12 (the input and output power before and after, four panels), in one SVG.
pub fn svg(
    problem: &Problem,
    hist: &[Iterate],
    before: &Evaluation,
    after: &Evaluation,
) -> Result<String, String> {
    let iters: Vec<f64> = hist.iter().map(|h| h.iteration as f64).collect();
    let infeasible: Vec<bool> = hist.iter().map(|h| !h.eval.feasible()).collect();
    let mut eta = Multi::new(
        "eta_EE",
        "1",
        vec![(String::new(), hist.iter().map(|h| h.eval.eta).collect())],
    );
    eta.marked = infeasible.clone();
    eta.marks_mean = "infeasible".into();
    let mut convergence = vec![eta];
    for (k, v) in problem.vars.iter().enumerate() {
        let mut path = Multi::new(
            v.name.clone(),
            v.unit.0.clone(),
            vec![(
                String::new(),
                hist.iter().map(|h| h.eval.design[k] / v.unit.1).collect(),
            )],
        );
        path.marked = infeasible.clone();
        path.marks_mean = "infeasible".into();
        convergence.push(path);
    }
    // Energies on a 1 s grid, so both runs share the abscissa; the powers are their
    // means over each second.
    let grid: Vec<f64> = (0..=problem.t_end.floor() as usize)
        .map(|k| k as f64)
        .collect();
    let at = |e: &Evaluation, which: usize| -> Vec<f64> {
        grid.iter()
            .map(|&t| interpolate(&e.energies, t, which))
            .collect()
    };
    let power = |e: &Evaluation, which: usize| -> Vec<f64> {
        let energy = at(e, which);
        let mut p: Vec<f64> = energy.windows(2).map(|w| w[1] - w[0]).collect();
        p.push(f64::NAN);
        p
    };
    let pair = |name: &str, which: usize| {
        Multi::new(
            name,
            "J",
            vec![
                ("before".into(), at(before, which)),
                ("after".into(), at(after, which)),
            ],
        )
    };
    let alone = |name: &str, e: &Evaluation, which: usize| {
        Multi::new(name, "W", vec![(String::new(), power(e, which))])
    };
    crate::plot::figure(
        "shhs optimize",
        &[
            Section::Heading("Figure 10: convergence of the optimisation".into()),
            Section::Panels {
                axis: ("iteration".into(), String::new()),
                x: iters,
                panels: convergence,
            },
            Section::Heading("Figure 11: energy against time, before and after".into()),
            Section::Panels {
                axis: ("t".into(), "s".into()),
                x: grid.clone(),
                panels: vec![
                    pair(&problem.energy_names[0], 1),
                    pair(&problem.energy_names[1], 2),
                ],
            },
            Section::Heading(
                "Figure 12: input and output power before and after (means over each second)"
                    .into(),
            ),
            Section::Panels {
                axis: ("t".into(), "s".into()),
                x: grid.clone(),
                panels: vec![
                    alone("P_in before", before, 1),
                    alone("P_in after", after, 1),
                    alone("P_out before", before, 2),
                    alone("P_out after", after, 2),
                ],
            },
        ],
        &[],
    )
}

fn interpolate(e: &[(f64, f64, f64)], t: f64, which: usize) -> f64 {
    let v = |r: &(f64, f64, f64)| if which == 1 { r.1 } else { r.2 };
    match e.iter().position(|r| r.0 >= t) {
        None => e.last().map_or(f64::NAN, v),
        Some(0) => e.first().map_or(f64::NAN, v),
        Some(i) => {
            let (a, b) = (&e[i - 1], &e[i]);
            let w = (t - a.0) / (b.0 - a.0).max(1e-300);
            v(a) + w * (v(b) - v(a))
        }
    }
}
