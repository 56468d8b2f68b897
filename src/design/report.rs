//! What an optimisation prints and draws: the designs side by side (initial, paper,
//! optimum), the iteration history, the convergence (Figure 10) and the energies against
//! time before and after (Figure 11).

use super::bfgs::Iterate;
use super::evaluate::Evaluation;
use super::problem::Problem;
use crate::plot::{chart, Multi};
use std::fmt::Write as _;

/// Table 5 of the paper: its optimum (V_a, D_mp, D_tm, P0), in SI.
pub const TABLE5: [(&str, f64); 4] = [
    ("V_a", 0.008),
    ("D_mp", 1.4e-5 / std::f64::consts::TAU),
    ("D_tm", 8e-6 / std::f64::consts::TAU),
    ("P0", 9.4e6),
];

/// Table 3 of the paper: its initial design (V_a, D_mp, D_tm, P0), in SI.
pub const TABLE3: [(&str, f64); 4] = [
    ("V_a", 0.015),
    ("D_mp", 1.1e-5 / std::f64::consts::TAU),
    ("D_tm", 8.3e-6 / std::f64::consts::TAU),
    ("P0", 9e6),
];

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
        ("E_in", &|e| energy(e.e_in)),
        ("E_out", &|e| energy(e.e_out)),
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
        if let Some(f) = &e.failure {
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
    if let Some(f) = &e.failure {
        let _ = write!(s, "  (failed: {f})");
    }
    s
}

/// Figure 10 (η against iteration, with each design variable's path) and Figure 11
/// (E_in and E_out against time, before and after), in one SVG.
pub fn svg(problem: &Problem, hist: &[Iterate], before: &Evaluation, after: &Evaluation) -> String {
    let iters: Vec<f64> = hist.iter().map(|h| h.iteration as f64).collect();
    let mut panels = vec![Multi {
        name: "η_EE".into(),
        unit: "%".into(),
        series: vec![(
            "η_EE".into(),
            hist.iter().map(|h| 100.0 * h.eval.eta).collect(),
        )],
    }];
    for (k, v) in problem.vars.iter().enumerate() {
        panels.push(Multi {
            name: v.name.clone(),
            unit: v.unit.0.clone(),
            series: vec![(
                v.name.clone(),
                hist.iter().map(|h| h.eval.design[k] / v.unit.1).collect(),
            )],
        });
    }
    let mut s = chart(
        "Convergence of the optimisation (Figure 10)",
        ("iteration", ""),
        &iters,
        &panels,
    );
    // Energies on a 1 s grid, so both runs share the abscissa.
    let t_end = problem.t_end;
    let grid: Vec<f64> = (0..=t_end.floor() as usize).map(|k| k as f64).collect();
    let at = |e: &Evaluation, which: usize| -> Vec<f64> {
        grid.iter()
            .map(|&t| interpolate(&e.energies, t, which) / 1e3)
            .collect()
    };
    let energy = chart(
        "Energy against time before and after (Figure 11)",
        ("t", "s"),
        &grid,
        &[
            Multi {
                name: "E_in".into(),
                unit: "kJ".into(),
                series: vec![
                    ("before".into(), at(before, 1)),
                    ("after".into(), at(after, 1)),
                ],
            },
            Multi {
                name: "E_out".into(),
                unit: "kJ".into(),
                series: vec![
                    ("before".into(), at(before, 2)),
                    ("after".into(), at(after, 2)),
                ],
            },
        ],
    );
    // Two figures stacked in one document.
    let h1 = height(&s);
    let h2 = height(&energy);
    let inner1 = inner(&s);
    let inner2 = inner(&energy);
    s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"960\" height=\"{}\" viewBox=\"0 0 960 {}\">\n<g>\n{inner1}</g>\n<g transform=\"translate(0 {h1})\">\n{inner2}</g>\n</svg>\n",
        h1 + h2,
        h1 + h2
    );
    s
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

fn height(svg: &str) -> f64 {
    svg.split("height=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .and_then(|h| h.parse().ok())
        .unwrap_or(0.0)
}

/// The body of an SVG document, without its `<svg …>` and `</svg>` lines.
fn inner(svg: &str) -> String {
    let mut lines: Vec<&str> = svg.lines().collect();
    if !lines.is_empty() {
        lines.remove(0);
    }
    if lines.last() == Some(&"</svg>") {
        lines.pop();
    }
    let mut s = lines.join("\n");
    s.push('\n');
    s
}
