//! `--plot out.svg`: every output of the model against time, one panel each, as a plain
//! SVG that any browser shows.

use std::fmt::Write as _;

/// One series to draw: name, unit, values (one per time).
pub struct Panel<'a> {
    pub name: &'a str,
    pub unit: String,
    pub values: Vec<f64>,
}

/// A panel of several series on one scale, each with its legend label.
pub struct Multi {
    pub name: String,
    pub unit: String,
    pub series: Vec<(String, Vec<f64>)>,
}

const COLORS: [&str; 4] = ["#1f5fa8", "#c0392b", "#2e8b57", "#8e44ad"];

const W: f64 = 960.0;
const H: f64 = 120.0;
const LEFT: f64 = 90.0;
const RIGHT: f64 = 20.0;
const GAP: f64 = 34.0;

fn label(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub fn svg(title: &str, t: &[f64], panels: &[Panel]) -> String {
    let multi: Vec<Multi> = panels
        .iter()
        .map(|p| Multi {
            name: p.name.to_string(),
            unit: p.unit.clone(),
            series: vec![(String::new(), p.values.clone())],
        })
        .collect();
    chart(title, ("t", "s"), t, &multi)
}

/// Panels against a common abscissa `t` named `axis` (name, unit).
pub fn chart(title: &str, axis: (&str, &str), t: &[f64], panels: &[Multi]) -> String {
    let height = GAP + panels.len() as f64 * (H + GAP) + 20.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{height}" viewBox="0 0 {W} {height}" font-family="Helvetica, Arial, sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{LEFT}" y="18" font-size="14" font-weight="bold">{}</text>"#,
        escape(title)
    );
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0),
    );
    let tspan = if t1 > t0 { t1 - t0 } else { 1.0 };
    let pw = W - LEFT - RIGHT;
    for (k, p) in panels.iter().enumerate() {
        let top = GAP + k as f64 * (H + GAP);
        let finite: Vec<f64> = p
            .series
            .iter()
            .flat_map(|(_, v)| v.iter().copied())
            .filter(|v| v.is_finite())
            .collect();
        let (mut lo, mut hi) = finite
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo <= 1e-300 {
            (lo, hi) = (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0));
        }
        let y = |v: f64| top + H - (v - lo) / (hi - lo) * H;
        let x = |tt: f64| LEFT + (tt - t0) / tspan * pw;
        let _ = writeln!(
            s,
            r##"<rect x="{LEFT}" y="{top}" width="{pw}" height="{H}" fill="none" stroke="#999"/>"##
        );
        let _ = writeln!(
            s,
            r#"<text x="{LEFT}" y="{}" font-weight="bold">{} [{}]</text>"#,
            top - 5.0,
            escape(&p.name),
            escape(&p.unit)
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            LEFT - 6.0,
            top + 10.0,
            label(hi)
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            LEFT - 6.0,
            top + H,
            label(lo)
        );
        if lo < 0.0 && hi > 0.0 {
            let _ = writeln!(
                s,
                r##"<line x1="{LEFT}" x2="{}" y1="{y0}" y2="{y0}" stroke="#ccc"/>"##,
                LEFT + pw,
                y0 = y(0.0)
            );
        }
        for (c, (legend, values)) in p.series.iter().enumerate() {
            let color = COLORS[c % COLORS.len()];
            let mut pts = String::new();
            for (tt, v) in t.iter().zip(values) {
                if v.is_finite() {
                    let _ = write!(pts, "{:.1},{:.1} ", x(*tt), y(*v));
                }
            }
            let _ = writeln!(
                s,
                r##"<polyline fill="none" stroke="{color}" stroke-width="1" points="{}"/>"##,
                pts.trim_end()
            );
            if !legend.is_empty() {
                let _ = writeln!(
                    s,
                    r#"<text x="{}" y="{}" fill="{color}" text-anchor="end">{}</text>"#,
                    LEFT + pw - 6.0,
                    top + 14.0 + 13.0 * c as f64,
                    escape(legend)
                );
            }
        }
    }
    let bottom = GAP + panels.len() as f64 * (H + GAP) - GAP + 14.0;
    let (name, unit) = axis;
    let _ = writeln!(
        s,
        r#"<text x="{LEFT}" y="{bottom}">{} {unit}</text>"#,
        label(t0)
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{bottom}" text-anchor="end">{name} = {} {unit}</text>"#,
        LEFT + pw,
        label(t1)
    );
    s.push_str("</svg>\n");
    s
}
