//! A series thinned to what a plot can show: at most four points per pixel column.

/// The points `(t, value)` of a series to draw, at most four per pixel column (`column`
/// maps a time to its pixel): where it enters the column, its lowest, its highest and
/// where it leaves, in time order. Peaks survive, and a run of any length draws as a
/// polyline of the plot's width (110,000 steps made a 1.4 MB polyline that some SVG
/// readers refuse). A value that is not finite ends a stretch: the result is one list of
/// points per stretch of finite values, never a line across a gap.
pub fn decimate(t: &[f64], values: &[f64], column: impl Fn(f64) -> f64) -> Vec<Vec<(f64, f64)>> {
    // A point as (its index in the series, t, value).
    type Point = (usize, f64, f64);
    let mut stretches: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut out: Vec<(f64, f64)> = Vec::new();
    // The current column and its points: first, lowest, highest, last.
    let mut current: Option<(i64, [Point; 4])> = None;
    let flush = |out: &mut Vec<(f64, f64)>, c: [Point; 4]| {
        let mut pts = c;
        pts.sort_by_key(|p| p.0);
        let mut last = usize::MAX;
        for (k, tt, v) in pts {
            if k != last {
                out.push((tt, v));
                last = k;
            }
        }
    };
    for (k, (&tt, &v)) in t.iter().zip(values).enumerate() {
        if !v.is_finite() || !tt.is_finite() {
            if let Some((_, pts)) = current.take() {
                flush(&mut out, pts);
            }
            if !out.is_empty() {
                stretches.push(std::mem::take(&mut out));
            }
            continue;
        }
        let col = column(tt).floor() as i64;
        let p = (k, tt, v);
        match &mut current {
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
                if let Some((_, pts)) = current.take() {
                    flush(&mut out, pts);
                }
                current = Some((col, [p; 4]));
            }
        }
    }
    if let Some((_, pts)) = current {
        flush(&mut out, pts);
    }
    if !out.is_empty() {
        stretches.push(out);
    }
    stretches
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
        let parts = decimate(&t, &v, |tt| 1000.0 * tt);
        assert_eq!(parts.len(), 1);
        let pts = &parts[0];
        assert!(pts.len() <= 4 * 1001, "{} points", pts.len());
        assert!(pts.iter().any(|&(_, y)| y == 7.0), "the spike survives");
        assert!(pts.windows(2).all(|w| w[0].0 <= w[1].0), "in order");
        let lo = pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!(lo <= -0.9999, "the troughs survive: {lo}");
    }

    #[test]
    fn a_gap_splits_the_line() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let v = [1.0, 2.0, f64::NAN, 3.0, 4.0];
        let parts = decimate(&t, &v, |tt| 100.0 * tt);
        assert_eq!(
            parts,
            vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 3.0), (4.0, 4.0)]]
        );
    }
}
