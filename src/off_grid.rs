//! Whether a run reads its maps inside their grids. Beyond its grid a map holds its edge
//! value (an engine map says nothing past its data, and a clamped value keeps a model
//! defined there), so a run that goes there — an engine asked for more torque than its
//! map has, or turned faster — gets the edge's figure without a word. `simulate` says
//! which map, along which axis, for how long and how far.

use shhs_compiler::codegen::CompiledModel;
use shhs_compiler::graph::fmt_num;
use shhs_compiler::units::Dim;
use std::fmt;

/// A map read beyond its grid along one of its axes over a run.
#[derive(Clone, Debug, PartialEq)]
pub struct OffGrid {
    /// The map's name.
    pub map: String,
    /// The axis's name, as the map declares it (`speed`).
    pub axis: String,
    /// The axis's dimension (its values are SI).
    pub dim: Dim,
    /// The grid's first and last point on the axis.
    pub grid: (f64, f64),
    /// The time of the recorded steps that ended beyond the grid.
    pub seconds: f64,
    /// The value read furthest beyond the grid, and when.
    pub furthest: f64,
    pub at: f64,
}

/// "map `fuel_rate` is read beyond its grid in `torque` for 12 s (up to 180 N*m at t =
/// 312 s; its grid: 0 to 140 N*m), where it holds its edge value".
impl fmt::Display for OffGrid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let unit = match self.dim.to_string() {
            u if u.is_empty() || u == "1" => String::new(),
            u => format!(" {u}"),
        };
        write!(
            f,
            "map `{}` is read beyond its grid in `{}` for {} s (up to {}{unit} at t = {} s; its grid: {} to {}{unit}), where it holds its edge value",
            self.map,
            self.axis,
            fmt_num(round(self.seconds)),
            fmt_num(round(self.furthest)),
            fmt_num(round(self.at)),
            fmt_num(round(self.grid.0)),
            fmt_num(round(self.grid.1)),
        )
    }
}

/// Six significant digits, for reading.
fn round(v: f64) -> f64 {
    format!("{v:.5e}").parse().unwrap_or(v)
}

/// What is read of each map along each axis, step by step (`observe`), in the order of
/// `CompiledModel::map_reads` and their axes.
pub struct Reach {
    axes: Vec<Axis>,
    /// For every argument of every read in turn, its axis in `axes`.
    of_arg: Vec<usize>,
    last_t: Option<f64>,
    /// Per axis, whether this point's step is counted yet (two reads of one map at
    /// one point count the step once).
    counted: Vec<bool>,
}

struct Axis {
    map: String,
    name: String,
    dim: Dim,
    grid: (f64, f64),
    /// Inside within this: a read on the grid's edge (an idle speed at its first row)
    /// is on the grid.
    slack: f64,
    seconds: f64,
    /// Distance beyond the grid, the value there and when.
    furthest: Option<(f64, f64, f64)>,
}

impl Reach {
    pub fn new(model: &CompiledModel) -> Reach {
        let mut axes: Vec<Axis> = Vec::new();
        let mut of_arg = Vec::new();
        for read in &model.map_reads {
            let m = &model.ss.graph.maps[read.map as usize];
            for (k, column) in m.axes.iter().enumerate().take(read.at.len()) {
                let points = if k == 0 { &m.data.x } else { &m.data.y };
                let found = axes
                    .iter()
                    .position(|a| a.map == m.name && a.name == column.name);
                let i = found.unwrap_or_else(|| {
                    let grid = (points[0], points[points.len() - 1]);
                    axes.push(Axis {
                        map: m.name.clone(),
                        name: column.name.clone(),
                        dim: column.dim,
                        grid,
                        slack: 1e-9 * (grid.1 - grid.0).abs(),
                        seconds: 0.0,
                        furthest: None,
                    });
                    axes.len() - 1
                });
                of_arg.push(i);
            }
        }
        Reach {
            counted: vec![false; axes.len()],
            axes,
            of_arg,
            last_t: None,
        }
    }

    /// How many arguments `Simulation::outputs_and_map_args` writes.
    pub fn args(&self) -> usize {
        self.of_arg.len()
    }

    /// The reads at a recorded point `t` (in increasing order): a point beyond the grid
    /// counts the step that ends there.
    pub fn observe(&mut self, t: f64, args: &[f64]) {
        let dt = self.last_t.map_or(0.0, |t0| t - t0);
        self.last_t = Some(t);
        self.counted.fill(false);
        for (&i, &v) in self.of_arg.iter().zip(args) {
            let a = &mut self.axes[i];
            let beyond = (a.grid.0 - v).max(v - a.grid.1);
            if !(beyond > a.slack) {
                continue;
            }
            if !std::mem::replace(&mut self.counted[i], true) {
                a.seconds += dt;
            }
            if a.furthest.is_none_or(|(d, _, _)| beyond > d) {
                a.furthest = Some((beyond, v, t));
            }
        }
    }

    /// Every axis read beyond its map's grid.
    pub fn off_grid(&self) -> Vec<OffGrid> {
        (self.axes.iter())
            .filter_map(|a| {
                let (_, furthest, at) = a.furthest?;
                Some(OffGrid {
                    map: a.map.clone(),
                    axis: a.name.clone(),
                    dim: a.dim,
                    grid: a.grid,
                    seconds: a.seconds,
                    furthest,
                    at,
                })
            })
            .collect()
    }
}
