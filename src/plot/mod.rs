//! The SVG figures of `simulate --plot`, `optimize --plot` and `compare --plot`, drawn
//! with plotters: panels stacked in one document, each with ticks at round numbers, a
//! light grid on both axes, its quantity in a unit engineers read (`units`) and, where
//! several series share it, a legend. Every series is thinned to at most four points per
//! pixel column (`decimate`), so a figure of any run stays small.

mod decimate;
pub mod units;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
pub use units::Override;

/// A panel of one or more series on one scale, against the section's abscissa.
pub struct Multi {
    pub name: String,
    /// The series' SI unit (as the CSV's headers write it); the panel shows them in the
    /// unit `units::choose` gives.
    pub unit: String,
    /// Each series' legend label (empty: no legend) and values, one per abscissa point.
    pub series: Vec<(String, Vec<f64>)>,
    /// Points to mark with a cross (as long as the abscissa, or empty for none), with
    /// what the marks mean in the legend: the infeasible iterates of a search.
    pub marked: Vec<bool>,
    pub marks_mean: String,
}

impl Multi {
    pub fn new(
        name: impl Into<String>,
        unit: impl Into<String>,
        series: Vec<(String, Vec<f64>)>,
    ) -> Multi {
        Multi {
            name: name.into(),
            unit: unit.into(),
            series,
            marked: Vec::new(),
            marks_mean: String::new(),
        }
    }
}

/// A bar panel: a value per (group, series), e.g. fuel per (cycle, model).
pub struct Bars {
    pub name: String,
    /// SI, as for `Multi::unit`.
    pub unit: String,
    pub groups: Vec<String>,
    pub legend: Vec<String>,
    /// `values[series][group]`; NaN where there is none.
    pub values: Vec<Vec<f64>>,
}

/// A part of a figure, top to bottom.
pub enum Section {
    /// A heading across the figure (a figure of the paper's, a cycle's name).
    Heading(String),
    Bars(Bars),
    /// Panels sharing an abscissa `axis` (name, unit) with values `x`.
    Panels {
        axis: (String, String),
        x: Vec<f64>,
        panels: Vec<Multi>,
    },
}

const W: u32 = 960;
const PANEL: u32 = 170;
const BAR: u32 = 190;
const HEADING: u32 = 30;
const TITLE: u32 = 36;
/// The plotting area's width in pixels, about: the decimation's columns.
const COLUMNS: f64 = 860.0;
const FONT: &str = "sans-serif";

const COLORS: [RGBColor; 6] = [
    RGBColor(0x1f, 0x5f, 0xa8),
    RGBColor(0xc0, 0x39, 0x2b),
    RGBColor(0x2e, 0x8b, 0x57),
    RGBColor(0x8e, 0x44, 0xad),
    RGBColor(0xd3, 0x8b, 0x10),
    RGBColor(0x55, 0x55, 0x55),
];
const GRID: RGBColor = RGBColor(0xe0, 0xe0, 0xe0);
const GRID_BOLD: RGBColor = RGBColor(0xcc, 0xcc, 0xcc);
const MARK: RGBColor = RGBColor(0xe0, 0x10, 0x10);

/// The figure as an SVG document.
pub fn figure(title: &str, sections: &[Section], overrides: &[Override]) -> Result<String, String> {
    let height: u32 = TITLE
        + (sections.iter())
            .map(|s| match s {
                Section::Heading(_) => HEADING,
                Section::Bars(_) => BAR,
                Section::Panels { panels, .. } => PANEL * panels.len() as u32,
            })
            .sum::<u32>()
        + 10;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, height)).into_drawing_area();
        root.fill(&WHITE).map_err(fail)?;
        let (head, mut rest) = root.split_vertically(TITLE);
        head.draw(&Text::new(
            title.to_string(),
            (12, 10),
            (FONT, 19).into_font().style(FontStyle::Bold),
        ))
        .map_err(fail)?;
        for s in sections {
            match s {
                Section::Heading(text) => {
                    let (area, below) = rest.split_vertically(HEADING);
                    area.draw(&Text::new(
                        text.clone(),
                        (12, 8),
                        (FONT, 17).into_font().style(FontStyle::Bold),
                    ))
                    .map_err(fail)?;
                    rest = below;
                }
                Section::Bars(b) => {
                    let (area, below) = rest.split_vertically(BAR);
                    bars(&area, b, overrides)?;
                    rest = below;
                }
                Section::Panels { axis, x, panels } => {
                    for (k, p) in panels.iter().enumerate() {
                        let (area, below) = rest.split_vertically(PANEL);
                        // Every panel has its abscissa's ticks; the last names it.
                        let named = k + 1 == panels.len();
                        panel(&area, axis, x, p, named, overrides)?;
                        rest = below;
                    }
                }
            }
        }
        root.present().map_err(fail)?;
    }
    Ok(svg)
}

/// A panel's heading: the quantity and its unit (none for a unit not given).
fn caption(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} [{unit}]")
    }
}

fn fail(e: impl std::fmt::Display) -> String {
    format!("the plot could not be drawn: {e}")
}

/// A tick's label: as many decimals as the ticks' spacing (about `span / 8`) needs, and
/// up to two more where the value has them (a tick at 0.25).
fn tick(v: f64, span: f64) -> String {
    let step = span / 8.0;
    let base = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 9.0) as usize
    } else {
        3
    };
    let mut digits = base;
    while digits < base + 2 {
        let shown: f64 = format!("{v:.digits$}").parse().unwrap_or(v);
        if (shown - v).abs() <= 1e-6 * step.abs() {
            break;
        }
        digits += 1;
    }
    let text = format!("{v:.digits$}");
    // No "-0".
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// `v` to `n` significant digits (a bar's value: 5.57, 112, 0.0412).
fn significant(v: f64, n: i32) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (n - 1 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// The range a panel shows: its values' with a margin, or around the one value.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        let d = 0.5 * hi.abs().max(1.0);
        return (lo - d, hi + d);
    }
    let m = 0.05 * (hi - lo);
    (lo - m, hi + m)
}

fn largest(values: impl Iterator<Item = f64>) -> f64 {
    values
        .filter(|v| v.is_finite())
        .fold(0.0, |a, v| a.max(v.abs()))
}

fn panel(
    area: &DrawingArea<SVGBackend, Shift>,
    axis: &(String, String),
    x: &[f64],
    p: &Multi,
    named: bool,
    overrides: &[Override],
) -> Result<(), String> {
    let all = || p.series.iter().flat_map(|(_, v)| v.iter().copied());
    let shown = units::choose(&p.name, &p.unit, largest(all()), overrides);
    let (x0, x1) = range_x(x);
    let (lo, hi) = range(all().map(|v| v * shown.factor));
    let mut chart = ChartBuilder::on(area)
        .caption(caption(&p.name, &shown.unit), (FONT, 15))
        .margin_left(12)
        .margin_right(24)
        .margin_top(2)
        .x_label_area_size(if named { 34 } else { 20 })
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, lo..hi)
        .map_err(fail)?;
    let (xspan, yspan) = (x1 - x0, hi - lo);
    let whole = x.iter().all(|v| v.fract() == 0.0) && xspan <= 12.0;
    let xfmt = |v: &f64| {
        if whole {
            format!("{v:.0}")
        } else {
            tick(*v, xspan)
        }
    };
    let yfmt = |v: &f64| tick(*v, yspan);
    let x_desc = if axis.1.is_empty() {
        axis.0.clone()
    } else {
        format!("{} [{}]", axis.0, axis.1)
    };
    // Whole numbers (iterations) get a tick each, up to 12; others 12 round ones.
    let mut mesh = chart.configure_mesh();
    // A light grid line at every tick, none between them.
    mesh.light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .x_labels(if whole { xspan as usize + 1 } else { 12 })
        .y_labels(6)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FONT, 13));
    if named {
        mesh.x_desc(x_desc);
    }
    mesh.draw().map_err(fail)?;
    let column = |t: f64| (t - x0) / (x1 - x0).max(1e-300) * COLUMNS;
    let mut legend = false;
    for (c, (label, values)) in p.series.iter().enumerate() {
        let color = COLORS[c % COLORS.len()];
        let scaled: Vec<f64> = values.iter().map(|v| v * shown.factor).collect();
        let stretches = decimate::decimate(x, &scaled, column);
        for (k, pts) in stretches.into_iter().enumerate() {
            let drawn = chart
                .draw_series(LineSeries::new(pts, color.stroke_width(1)))
                .map_err(fail)?;
            if k == 0 && !label.is_empty() {
                legend = true;
                drawn.label(label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            }
        }
        if !p.marked.is_empty() {
            let marks = (x.iter().zip(&scaled).zip(&p.marked))
                .filter(|((_, v), m)| **m && v.is_finite())
                .map(|((t, v), _)| Cross::new((*t, *v), 4, MARK.stroke_width(2)));
            let drawn = chart.draw_series(marks).map_err(fail)?;
            if c == 0 && p.marked.iter().any(|m| *m) {
                legend = true;
                drawn
                    .label(p.marks_mean.clone())
                    .legend(|(x, y)| Cross::new((x + 9, y), 4, MARK.stroke_width(2)));
            }
        }
    }
    if legend {
        legend_box(&mut chart)?;
    }
    Ok(())
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series' legend in the upper right, over a light box.
fn legend_box<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(GRID_BOLD)
        .label_font((FONT, 13))
        .draw()
        .map_err(fail)
}

fn range_x(x: &[f64]) -> (f64, f64) {
    let (a, b) = (
        x.first().copied().unwrap_or(0.0),
        x.last().copied().unwrap_or(1.0),
    );
    if b > a && a.is_finite() && b.is_finite() {
        (a, b)
    } else {
        (a.min(0.0), a.max(0.0) + 1.0)
    }
}

/// Bars per group, a colour per series, each bar's value above it, the groups named on
/// the abscissa (at the half-integers of a 0..groups axis).
fn bars(
    area: &DrawingArea<SVGBackend, Shift>,
    b: &Bars,
    overrides: &[Override],
) -> Result<(), String> {
    let all = || b.values.iter().flatten().copied();
    let shown = units::choose(&b.name, &b.unit, largest(all()), overrides);
    let top = all()
        .map(|v| v * shown.factor)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let low = all()
        .map(|v| v * shown.factor)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::min);
    // Head room for the values above the bars, and for the legend of several series.
    let room = if b.legend.len() > 1 { 1.7 } else { 1.18 };
    let (lo, hi) = (
        if low < 0.0 { 1.15 * low } else { 0.0 },
        if top > 0.0 { room * top } else { 1.0 },
    );
    let n = b.groups.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(caption(&b.name, &shown.unit), (FONT, 15))
        .margin_left(12)
        .margin_right(24)
        .margin_top(2)
        .x_label_area_size(24)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..n as f64, lo..hi)
        .map_err(fail)?;
    let span = hi - lo;
    let groups = b.groups.clone();
    let xfmt = move |v: &f64| {
        let k = v - 0.5;
        if (k - k.round()).abs() < 1e-9 && k >= 0.0 {
            groups.get(k.round() as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let yfmt = |v: &f64| tick(*v, span);
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .x_labels(2 * n + 1)
        .y_labels(6)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FONT, 13))
        .draw()
        .map_err(fail)?;
    let per = b.legend.len().max(1) as f64;
    let width = 0.8 / per;
    for (m, values) in b.values.iter().enumerate() {
        let color = COLORS[m % COLORS.len()];
        let rects = (values.iter().enumerate())
            .filter(|(_, v)| v.is_finite())
            .map(|(g, v)| {
                let x = g as f64 + 0.1 + m as f64 * width;
                Rectangle::new(
                    [(x, 0.0), (x + 0.9 * width, v * shown.factor)],
                    color.filled(),
                )
            });
        let drawn = chart.draw_series(rects).map_err(fail)?;
        if let Some(name) = b.legend.get(m) {
            drawn.label(name.clone()).legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
            });
        }
        let texts = (values.iter().enumerate())
            .filter(|(_, v)| v.is_finite())
            .map(|(g, v)| {
                let x = g as f64 + 0.1 + (m as f64 + 0.45) * width;
                let y = v * shown.factor;
                Text::new(
                    significant(y, 3),
                    (x, y.max(0.0) + 0.02 * span),
                    (FONT, 12).into_font().color(&BLACK).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Bottom,
                        ),
                    ),
                )
            });
        chart.draw_series(texts).map_err(fail)?;
    }
    if b.legend.len() > 1 {
        legend_box(&mut chart)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_have_the_decimals_their_spacing_needs() {
        assert_eq!(tick(1200.0, 1400.0), "1200");
        assert_eq!(tick(0.25, 1.0), "0.25");
        assert_eq!(tick(-0.0, 1.0), "0.0");
        assert_eq!(tick(12.5, 30.0), "12.5");
        assert_eq!(significant(5.5693, 3), "5.57");
        assert_eq!(significant(111.94, 3), "112");
        assert_eq!(significant(0.041234, 3), "0.0412");
    }

    #[test]
    fn a_figure_is_one_svg_with_its_names_and_units() {
        let x: Vec<f64> = (0..=100).map(f64::from).collect();
        let p: Vec<f64> = x.iter().map(|t| 1e7 + 1e5 * t).collect();
        let mut panel = Multi::new("p_acc", "Pa", vec![("p_acc".into(), p)]);
        panel.marked = x.iter().map(|t| *t == 50.0).collect();
        panel.marks_mean = "infeasible".into();
        let svg = figure(
            "a test",
            &[
                Section::Heading("Figure 0".into()),
                Section::Bars(Bars {
                    name: "E_in".into(),
                    unit: "J".into(),
                    groups: vec!["udds".into(), "hwfet".into()],
                    legend: vec!["a".into(), "b".into()],
                    values: vec![vec![2e6, 3e6], vec![f64::NAN, 1e6]],
                }),
                Section::Panels {
                    axis: ("t".into(), "s".into()),
                    x,
                    panels: vec![panel],
                },
            ],
            &[],
        )
        .unwrap();
        assert!(svg.starts_with("<svg"), "{svg}");
        for text in [
            "a test",
            "Figure 0",
            "p_acc [MPa]",
            "E_in [MJ]",
            "udds",
            "hwfet",
            "t [s]",
            "infeasible",
        ] {
            assert!(svg.contains(text), "no {text}");
        }
    }
}
