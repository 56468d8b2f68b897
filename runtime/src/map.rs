//! Maps: a quantity tabulated over one or two model variables (an engine's fuel map over
//! speed and torque, a pump's efficiency over speed), interpolated linearly in each axis.
//!
//! A map is read from a CSV in long form, one row per grid point, so every column keeps
//! its name and unit like a drive cycle's. The points must fill a rectangular grid (every
//! x with every y, once each). Outside the grid a map holds its edge value: an engine map
//! says nothing beyond its data, and a clamped value keeps a model defined there.

use crate::table::Table;

/// What is evaluated: the value, or one of the partial derivatives of the bilinear
/// interpolant (∂²/∂x² = ∂²/∂y² = 0 inside a cell, so these four are closed under ∂).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    Value,
    Dx,
    Dy,
    Dxy,
}

/// A bilinear (or, with one axis, linear) interpolant over a rectangular grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    /// Strictly increasing, at least two points.
    pub x: Vec<f64>,
    /// Strictly increasing; `[0.0]` for a map of one variable.
    pub y: Vec<f64>,
    /// `z[i * y.len() + j]` at `(x[i], y[j])`.
    pub z: Vec<f64>,
}

/// The columns of a table that make a map, each with its factor to SI.
pub struct Columns<'a> {
    pub axes: Vec<(&'a str, f64)>,
    pub value: (&'a str, f64),
}

/// Where `v` falls on `axis`: the cell index and the fraction across it, clamped to the
/// grid (beyond an edge the fraction is 0 or 1 and the derivative along the axis zero).
fn locate(axis: &[f64], v: f64) -> (usize, f64, bool) {
    let n = axis.len();
    if n == 1 {
        return (0, 0.0, false);
    }
    if v.is_nan() {
        return (0, f64::NAN, true);
    }
    // On an edge the derivative is the one from inside; beyond it, zero.
    if v < axis[0] {
        return (0, 0.0, false);
    }
    if v > axis[n - 1] {
        return (n - 2, 1.0, false);
    }
    // The cell [axis[i], axis[i+1]) holding v.
    let i = axis.partition_point(|&a| a <= v) - 1;
    let i = i.min(n - 2);
    (i, (v - axis[i]) / (axis[i + 1] - axis[i]), true)
}

impl Map {
    /// The map in `table`'s columns, or what is wrong with them (a row's line where one
    /// is to blame).
    pub fn from_table(table: &Table, cols: &Columns) -> Result<Map, String> {
        let get = |name: &str| {
            table
                .column(name)
                .ok_or_else(|| format!("the file has no column `{name}`"))
        };
        if cols.axes.is_empty() || cols.axes.len() > 2 {
            return Err(format!(
                "a map has one or two axes, not {}",
                cols.axes.len()
            ));
        }
        let scaled = |name: &str, f: f64| get(name).map(|c| c.iter().map(|v| v * f).collect());
        let xs: Vec<f64> = scaled(cols.axes[0].0, cols.axes[0].1)?;
        let ys: Vec<f64> = match cols.axes.get(1) {
            Some(&(name, f)) => scaled(name, f)?,
            None => vec![0.0; xs.len()],
        };
        let zs: Vec<f64> = scaled(cols.value.0, cols.value.1)?;
        let axis = |v: &[f64]| {
            let mut a = v.to_vec();
            a.sort_by(f64::total_cmp);
            a.dedup();
            a
        };
        let (x, y) = (axis(&xs), axis(&ys));
        if x.len() < 2 {
            return Err(format!(
                "the axis `{}` needs at least two distinct values",
                cols.axes[0].0
            ));
        }
        if cols.axes.len() == 2 && y.len() < 2 {
            return Err(format!(
                "the axis `{}` needs at least two distinct values",
                cols.axes[1].0
            ));
        }
        let mut z = vec![f64::NAN; x.len() * y.len()];
        let mut line_of = vec![0usize; z.len()];
        for r in 0..zs.len() {
            let i = x.partition_point(|&a| a < xs[r]);
            let j = y.partition_point(|&a| a < ys[r]);
            let k = i * y.len() + j;
            let line = table.lines.get(r).copied().unwrap_or(0);
            if !z[k].is_nan() {
                return Err(format!(
                    "line {line}: this point was already given on line {}",
                    line_of[k]
                ));
            }
            z[k] = zs[r];
            line_of[k] = line;
        }
        if let Some(k) = z.iter().position(|v| v.is_nan()) {
            let (i, j) = (k / y.len(), k % y.len());
            // In the file's numbers, which the reader can look for.
            let (nx, fx) = cols.axes[0];
            let at = match cols.axes.get(1) {
                Some(&(ny, fy)) => format!("{nx} = {}, {ny} = {}", x[i] / fx, y[j] / fy),
                None => format!("{nx} = {}", x[i] / fx),
            };
            return Err(format!(
                "the grid is not complete: no row for {at} ({} rows for a {}×{} grid)",
                zs.len(),
                x.len(),
                y.len()
            ));
        }
        Ok(Map { x, y, z })
    }

    /// The interpolant or one of its partial derivatives at `(x, y)` (`y` is ignored by a
    /// map of one variable).
    pub fn eval(&self, part: Part, x: f64, y: f64) -> f64 {
        let (i, u, inside_x) = locate(&self.x, x);
        let (j, v, inside_y) = locate(&self.y, y);
        let ny = self.y.len();
        let at = |i: usize, j: usize| self.z[i * ny + j];
        if ny == 1 {
            let (z0, z1) = (at(i, 0), at(i + 1, 0));
            let hx = self.x[i + 1] - self.x[i];
            return match part {
                Part::Value => z0 + u * (z1 - z0),
                Part::Dx if inside_x => (z1 - z0) / hx,
                _ if u.is_nan() => f64::NAN,
                _ => 0.0,
            };
        }
        let (z00, z10, z01, z11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        let hx = self.x[i + 1] - self.x[i];
        let hy = self.y[j + 1] - self.y[j];
        match part {
            Part::Value => {
                let lo = z00 + u * (z10 - z00);
                let hi = z01 + u * (z11 - z01);
                lo + v * (hi - lo)
            }
            Part::Dx if inside_x => ((z10 - z00) + v * ((z11 - z01) - (z10 - z00))) / hx,
            Part::Dy if inside_y => ((z01 - z00) + u * ((z11 - z10) - (z01 - z00))) / hy,
            Part::Dxy if inside_x && inside_y => (z11 - z10 - z01 + z00) / (hx * hy),
            _ if u.is_nan() || v.is_nan() => f64::NAN,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Map {
        // z = 1 + 2x + 3y + 4xy on x ∈ {0, 1, 3}, y ∈ {0, 2}: bilinear, so exact.
        let mut text = String::from("x,y,z\n");
        for &x in &[3.0, 0.0, 1.0] {
            for &y in &[2.0, 0.0] {
                text += &format!("{x},{y},{}\n", 1.0 + 2.0 * x + 3.0 * y + 4.0 * x * y);
            }
        }
        let t = Table::parse(&text).unwrap();
        let cols = Columns {
            axes: vec![("x", 1.0), ("y", 1.0)],
            value: ("z", 1.0),
        };
        Map::from_table(&t, &cols).unwrap()
    }

    #[test]
    fn reproduces_a_bilinear_function_and_its_partials() {
        let m = grid();
        for &(x, y) in &[(0.5, 0.5), (2.0, 1.5), (1.0, 0.0), (2.9, 1.99)] {
            assert!(
                (m.eval(Part::Value, x, y) - (1.0 + 2.0 * x + 3.0 * y + 4.0 * x * y)).abs() < 1e-12
            );
            assert!((m.eval(Part::Dx, x, y) - (2.0 + 4.0 * y)).abs() < 1e-12);
            assert!((m.eval(Part::Dy, x, y) - (3.0 + 4.0 * x)).abs() < 1e-12);
            assert!((m.eval(Part::Dxy, x, y) - 4.0).abs() < 1e-12);
        }
    }

    #[test]
    fn holds_its_edges_outside_the_grid() {
        let m = grid();
        assert_eq!(
            m.eval(Part::Value, -5.0, 1.0),
            m.eval(Part::Value, 0.0, 1.0)
        );
        assert_eq!(m.eval(Part::Value, 9.0, 7.0), m.eval(Part::Value, 3.0, 2.0));
        assert_eq!(m.eval(Part::Dx, -5.0, 1.0), 0.0);
        assert_eq!(m.eval(Part::Dy, 1.0, 7.0), 0.0);
        assert!(m.eval(Part::Value, f64::NAN, 1.0).is_nan());
    }

    #[test]
    fn one_axis() {
        let t = Table::parse("w,eta\n0,0.5\n100,0.9\n200,0.8\n").unwrap();
        let cols = Columns {
            axes: vec![("w", 1.0)],
            value: ("eta", 1.0),
        };
        let m = Map::from_table(&t, &cols).unwrap();
        assert!((m.eval(Part::Value, 150.0, 0.0) - 0.85).abs() < 1e-12);
        assert!((m.eval(Part::Dx, 50.0, 0.0) - 0.004).abs() < 1e-15);
    }

    #[test]
    fn names_a_missing_point_and_a_repeated_one() {
        let t = Table::parse("x,y,z\n0,0,1\n0,1,1\n1,0,1\n").unwrap();
        let cols = Columns {
            axes: vec![("x", 1.0), ("y", 1.0)],
            value: ("z", 1.0),
        };
        let e = Map::from_table(&t, &cols).unwrap_err();
        assert!(e.contains("x = 1, y = 1"), "{e}");
        let t = Table::parse("x,y,z\n0,0,1\n0,1,1\n1,0,1\n1,1,2\n0,1,3\n").unwrap();
        let e = Map::from_table(&t, &cols).unwrap_err();
        assert!(e.starts_with("line 6:") && e.contains("line 3"), "{e}");
    }
}
