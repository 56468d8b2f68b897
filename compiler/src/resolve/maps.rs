//! Maps: `map name = table("file.csv", axis = column [unit], …, value = column [unit])`.
//! The file is read and the grid checked when the model is checked, so a missing point
//! is a diagnostic at the declaration, not a NaN in the middle of a simulation.

use super::{Lazy, Resolver};
use crate::diagnostic::{Code, Diagnostic};
use crate::graph::{Column, Map};
use shhs_runtime::map::{Columns, Map as Grid};
use shhs_runtime::table::Table;
use std::sync::Arc;

impl<'a> Resolver<'a> {
    /// Map `id`, read and checked on first use; `None` if it failed (reported once).
    pub(super) fn map(&mut self, id: u32) -> Option<&Map> {
        let i = id as usize;
        if matches!(self.maps[i].value, Lazy::Todo) {
            self.maps[i].value = Lazy::Busy;
            let def = self.read_map(i);
            self.maps[i].value = Lazy::Done(def);
        }
        match &self.maps[i].value {
            Lazy::Done(Some(m)) => Some(m),
            _ => None,
        }
    }

    fn read_map(&mut self, i: usize) -> Option<Map> {
        let decl = self.maps[i].decl;
        let tab = &decl.table;
        let name = self.maps[i].name.clone();
        let path = crate::source::join_relative(
            &self.prog.sources.get(tab.path_span.file).path,
            &tab.path,
        );
        let fail = |message: String, help: &str| {
            Diagnostic::new(Code::BadTable, message)
                .label(tab.path_span, "read from here")
                .help(help.to_string())
        };
        let text = match self.loader.load(&path) {
            Ok(t) => t,
            Err(why) => {
                self.error(fail(
                    format!("cannot read the map `{path}`: {why}"),
                    "map paths are relative to the model file",
                ));
                return None;
            }
        };
        let table = match Table::parse(&text) {
            Ok(t) => t,
            Err(e) => {
                self.error(fail(
                    format!("`{path}` {e}"),
                    "a map file is a CSV with a header, one row per grid point",
                ));
                return None;
            }
        };
        if tab.columns.len() < 2 || tab.columns.len() > 3 {
            self.error(
                Diagnostic::new(
                    Code::BadTable,
                    format!(
                        "a map has one or two axes and a value, but {} column{} mapped",
                        tab.columns.len(),
                        if tab.columns.len() == 1 { " is" } else { "s are" }
                    ),
                )
                .label(tab.span, "here")
                .help("`map eta = table(\"f.csv\", speed = w [rad/s], eta = eta)`: the last column is the value"),
            );
            return None;
        }
        let mut cols = Vec::new();
        for c in &tab.columns {
            let (factor, dim) = self.column(&path, c, &table.headers)?;
            cols.push(Column {
                name: c.name.name.clone(),
                column: c.column.name.clone(),
                factor,
                dim,
            });
        }
        let value = cols.pop().expect("two or three columns");
        let grid = Grid::from_table(
            &table,
            &Columns {
                axes: cols.iter().map(|c| (c.column.as_str(), c.factor)).collect(),
                value: (value.column.as_str(), value.factor),
            },
        );
        match grid {
            Ok(data) => Some(Map {
                name,
                path,
                axes: cols,
                value,
                data: Arc::new(data),
                span: decl.span,
            }),
            Err(e) => {
                self.error(fail(
                    format!("`{path}` is not a map: {e}"),
                    "a map's rows must fill a grid: every value of one axis with every value of the other, once",
                ));
                None
            }
        }
    }
}
