//! CSV tables: drive cycles and other inputs given as samples over time.
//!
//! The reader takes a UTF-8 byte-order mark, `\r\n` line ends, blank lines and `#`
//! comment lines; a malformed row is reported by its line number.

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub struct TableError {
    /// 1-based line in the file; 0 for the file as a whole.
    pub line: usize,
    pub message: String,
}

impl fmt::Display for TableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}", self.message)
        } else {
            write!(f, "line {}: {}", self.line, self.message)
        }
    }
}

impl std::error::Error for TableError {}

/// A table of numbers with named columns; every row has every column.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub headers: Vec<String>,
    /// Column-major: `columns[c][row]`.
    pub columns: Vec<Vec<f64>>,
    /// The file's line of each row, for messages about a row.
    pub lines: Vec<usize>,
}

fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    // A line ends at `\n`, `\r\n` or a lone `\r` (classic Mac OS).
    text.trim_start_matches('\u{feff}')
        .split('\n')
        .flat_map(|l| l.strip_suffix('\r').unwrap_or(l).split('\r'))
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// The header of a CSV text: its column names.
pub fn header(text: &str) -> Result<Vec<String>, TableError> {
    let (_, h) = lines(text).next().ok_or(TableError {
        line: 0,
        message: "the file is empty".into(),
    })?;
    Ok(h.split(',')
        .map(|s| s.trim().trim_matches('"').to_string())
        .collect())
}

impl Table {
    pub fn parse(text: &str) -> Result<Table, TableError> {
        let headers = header(text)?;
        let mut columns = vec![Vec::new(); headers.len()];
        let mut rows = Vec::new();
        for (line, l) in lines(text).skip(1) {
            rows.push(line);
            let cells: Vec<&str> = l.split(',').map(str::trim).collect();
            if cells.len() != headers.len() {
                return Err(TableError {
                    line,
                    message: format!(
                        "{} values where the header names {} columns",
                        cells.len(),
                        headers.len()
                    ),
                });
            }
            for (c, cell) in cells.iter().enumerate() {
                let v: f64 = cell.parse().map_err(|_| TableError {
                    line,
                    message: format!("`{cell}` in column `{}` is not a number", headers[c]),
                })?;
                if !v.is_finite() {
                    return Err(TableError {
                        line,
                        message: format!("`{cell}` in column `{}` is not finite", headers[c]),
                    });
                }
                columns[c].push(v);
            }
        }
        if rows.is_empty() {
            // A header alone would read as a table of zeros.
            return Err(TableError {
                line: 0,
                message: "the file has a header but no rows of numbers".into(),
            });
        }
        Ok(Table {
            headers,
            columns,
            lines: rows,
        })
    }

    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.headers
            .iter()
            .position(|h| h == name)
            .map(|i| self.columns[i].as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_bom_crlf_and_comments() {
        let t = Table::parse("\u{feff}time,speed\r\n# a comment\r\n0,0\r\n1,2.5\r\n\r\n").unwrap();
        assert_eq!(t.headers, ["time", "speed"]);
        assert_eq!(t.column("speed").unwrap(), [0.0, 2.5]);
    }

    #[test]
    fn reports_a_bad_row_by_its_line() {
        let e = Table::parse("a,b\n0,1\n2,x\n").unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.message.contains("`x`"));
        let e = Table::parse("a,b\n0,1,2\n").unwrap_err();
        assert_eq!(e.line, 2);
    }

    #[test]
    fn lone_carriage_returns_end_lines() {
        let t = Table::parse("time,speed\r# c\r0,0\r1,2.5\r").unwrap();
        assert_eq!(t.column("speed").unwrap(), [0.0, 2.5]);
        assert_eq!(t.lines, [3, 4]);
    }

    #[test]
    fn a_header_alone_is_no_table() {
        for text in ["a,b\n", "a,b\n# only a comment\n\n"] {
            let e = Table::parse(text).unwrap_err();
            assert!(e.message.contains("no rows"), "{e}");
        }
    }
}
