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
    let mut s = header(title, height);
    time_panels(&mut s, 0.0, axis, t, panels);
    s.push_str("</svg>\n");
    s
}

/// One bar panel: a value per (group, series), e.g. fuel per (cycle, model).
pub struct Bars {
    pub name: String,
    pub unit: String,
    /// `values[series][group]`; NaN where there is none.
    pub values: Vec<Vec<f64>>,
}

/// Bar panels over `groups` with a bar per entry of `legend`, then time panels below.
pub fn bars_and_chart(
    title: &str,
    groups: &[String],
    legend: &[String],
    bars: &[Bars],
    axis: (&str, &str),
    t: &[f64],
    panels: &[Multi],
) -> String {
    let bar_height = bars.len() as f64 * (H + GAP);
    let height = GAP + bar_height + panels.len() as f64 * (H + GAP) + 20.0;
    let mut s = header(title, height);
    let pw = W - LEFT - RIGHT;
    for (k, b) in bars.iter().enumerate() {
        let top = GAP + k as f64 * (H + GAP);
        let hi = b
            .values
            .iter()
            .flatten()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |a, &v| a.max(v));
        let hi = if hi > 0.0 { hi * 1.15 } else { 1.0 };
        let _ = writeln!(
            s,
            r##"<rect x="{LEFT}" y="{top}" width="{pw}" height="{H}" fill="none" stroke="#999"/>"##
        );
        let _ = writeln!(
            s,
            r#"<text x="{LEFT}" y="{}" font-weight="bold">{} [{}]</text>"#,
            top - 5.0,
            escape(&b.name),
            escape(&b.unit)
        );
        let gw = pw / groups.len().max(1) as f64;
        let bw = 0.8 * gw / legend.len().max(1) as f64;
        for (g, group) in groups.iter().enumerate() {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                LEFT + (g as f64 + 0.5) * gw,
                top + H + 13.0,
                escape(group)
            );
            for (m, values) in b.values.iter().enumerate() {
                let v = values.get(g).copied().unwrap_or(f64::NAN);
                if !v.is_finite() {
                    continue;
                }
                let x = LEFT + g as f64 * gw + 0.1 * gw + m as f64 * bw;
                let h = (v.max(0.0) / hi) * H;
                let color = COLORS[m % COLORS.len()];
                let _ = writeln!(
                    s,
                    r#"<rect x="{x:.1}" y="{:.1}" width="{:.1}" height="{h:.1}" fill="{color}"/>"#,
                    top + H - h,
                    0.9 * bw
                );
                let _ = writeln!(
                    s,
                    r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="9">{}</text>"#,
                    x + 0.45 * bw,
                    top + H - h - 3.0,
                    label(v)
                );
            }
        }
        if k == 0 {
            for (m, name) in legend.iter().enumerate() {
                let _ = writeln!(
                    s,
                    r#"<text x="{}" y="{}" fill="{}" text-anchor="end">{}</text>"#,
                    LEFT + pw - 6.0,
                    top + 14.0 + 13.0 * m as f64,
                    COLORS[m % COLORS.len()],
                    escape(name)
                );
            }
        }
    }
    time_panels(&mut s, bar_height, axis, t, panels);
    s.push_str("</svg>\n");
    s
}

fn header(title: &str, height: f64) -> String {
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
    s
}

/// Time panels starting `offset` below the top.
fn time_panels(s: &mut String, offset: f64, axis: (&str, &str), t: &[f64], panels: &[Multi]) {
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0),
    );
    let tspan = if t1 > t0 { t1 - t0 } else { 1.0 };
    let pw = W - LEFT - RIGHT;
    for (k, p) in panels.iter().enumerate() {
        let top = offset + GAP + k as f64 * (H + GAP);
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
            *s,
            r##"<rect x="{LEFT}" y="{top}" width="{pw}" height="{H}" fill="none" stroke="#999"/>"##
        );
        let _ = writeln!(
            *s,
            r#"<text x="{LEFT}" y="{}" font-weight="bold">{} [{}]</text>"#,
            top - 5.0,
            escape(&p.name),
            escape(&p.unit)
        );
        let _ = writeln!(
            *s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            LEFT - 6.0,
            top + 10.0,
            label(hi)
        );
        let _ = writeln!(
            *s,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            LEFT - 6.0,
            top + H,
            label(lo)
        );
        if lo < 0.0 && hi > 0.0 {
            let _ = writeln!(
                *s,
                r##"<line x1="{LEFT}" x2="{}" y1="{y0}" y2="{y0}" stroke="#ccc"/>"##,
                LEFT + pw,
                y0 = y(0.0)
            );
        }
        for (c, (legend, values)) in p.series.iter().enumerate() {
            let color = COLORS[c % COLORS.len()];
            let mut pts = String::new();
            for (px, v) in decimate(t, values, x) {
                let _ = write!(pts, "{px:.1},{:.1} ", y(v));
            }
            let _ = writeln!(
                *s,
                r##"<polyline fill="none" stroke="{color}" stroke-width="1" points="{}"/>"##,
                pts.trim_end()
            );
            if !legend.is_empty() {
                let _ = writeln!(
                    *s,
                    r#"<text x="{}" y="{}" fill="{color}" text-anchor="end">{}</text>"#,
                    LEFT + pw - 6.0,
                    top + 14.0 + 13.0 * c as f64,
                    escape(legend)
                );
            }
        }
    }
    let bottom = offset + GAP + panels.len() as f64 * (H + GAP) - GAP + 14.0;
    let (name, unit) = axis;
    let _ = writeln!(
        *s,
        r#"<text x="{LEFT}" y="{bottom}">{} {unit}</text>"#,
        label(t0)
    );
    let _ = writeln!(
        *s,
        r#"<text x="{}" y="{bottom}" text-anchor="end">{name} = {} {unit}</text>"#,
        LEFT + pw,
        label(t1)
    );
}

/// The points of a series to draw, at most four per pixel column: where it enters the
/// column, its lowest, its highest and where it leaves, in time order. Peaks survive,
/// and a run of any length draws as a polyline of the plot's width (110,000 steps made a
/// 1.4 MB polyline that some SVG readers refuse).
fn decimate(t: &[f64], values: &[f64], x: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
    // A point as (its index in the series, x, value).
    type Point = (usize, f64, f64);
    let mut out: Vec<(f64, f64)> = Vec::new();
    // The current column and its points: first, lowest, highest, last.
    let mut column: Option<(i64, [Point; 4])> = None;
    let flush = |out: &mut Vec<(f64, f64)>, c: [Point; 4]| {
        let mut pts = c;
        pts.sort_by_key(|p| p.0);
        let mut last = usize::MAX;
        for (k, px, v) in pts {
            if k != last {
                out.push((px, v));
                last = k;
            }
        }
    };
    for (k, (&tt, &v)) in t.iter().zip(values).enumerate() {
        if !v.is_finite() {
            continue;
        }
        let px = x(tt);
        let col = px.floor() as i64;
        let p = (k, px, v);
        match &mut column {
            Some((c, pts)) if *c == col => {
                if v < pts[1].2 {
                    pts[1] = p;
                }
                if v > pts[2].2 {
                    pts[2] = p;
                }
                pts[3] = p;
            }
            _ => {
                if let Some((_, pts)) = column.take() {
                    flush(&mut out, pts);
                }
                column = Some((col, [p; 4]));
            }
        }
    }
    if let Some((_, pts)) = column {
        flush(&mut out, pts);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::decimate;

    #[test]
    fn decimation_keeps_peaks_and_bounds_the_points() {
        let n = 100_000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / n as f64).collect();
        let mut v: Vec<f64> = t.iter().map(|x| (20.0 * x).sin()).collect();
        v[54_321] = 7.0; // one sample's spike
        let pts = decimate(&t, &v, |tt| 1000.0 * tt);
        assert!(pts.len() <= 4 * 1001, "{} points", pts.len());
        assert!(pts.iter().any(|&(_, y)| y == 7.0), "the spike survives");
        assert!(pts.windows(2).all(|w| w[0].0 <= w[1].0), "in order");
        let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(lo <= -0.9999, "the troughs survive: {lo}");
    }
}
