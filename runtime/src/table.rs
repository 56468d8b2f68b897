//! CSV tables: drive cycles and other inputs given as samples over time.
//!
//! The reader takes a UTF-8 byte-order mark, `\r\n` and lone `\r` line ends, blank
//! lines and `#` comment lines, and splits cells with the `csv` crate (quoted cells,
//! tab-separated files); a malformed row is reported by its line number.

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

/// The lines that hold cells, with their 1-based numbers in the file: a line ends at
/// `\n`, `\r\n` or a lone `\r` (classic Mac OS); blank lines and `#` comments are
/// skipped, and a byte-order mark.
fn lines(text: &str) -> Vec<(usize, &str)> {
    text.trim_start_matches('\u{feff}')
        .split('\n')
        .flat_map(|l| l.strip_suffix('\r').unwrap_or(l).split('\r'))
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .collect()
}

/// The cells of each line, by the `csv` crate: comma-separated, or tab-separated where
/// the first line has tabs and no commas; cells trimmed, quotes honoured (`"Test Time,
/// secs"`). A quoted cell may not span lines.
fn records(kept: &[(usize, &str)]) -> Result<Vec<(usize, Vec<String>)>, TableError> {
    let first = kept.first().map_or("", |(_, l)| l);
    let delimiter = if !first.contains(',') && first.contains('\t') {
        b'\t'
    } else {
        b','
    };
    let joined: Vec<&str> = kept.iter().map(|(_, l)| *l).collect();
    let joined = joined.join("\n");
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .delimiter(delimiter)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(joined.as_bytes());
    let mut out = Vec::with_capacity(kept.len());
    for (k, record) in reader.records().enumerate() {
        let line = kept.get(k).map_or(0, |(n, _)| *n);
        let record = record.map_err(|e| TableError {
            line,
            message: format!("not a readable row: {e}"),
        })?;
        out.push((line, record.iter().map(str::to_string).collect()));
    }
    if out.len() != kept.len() {
        let line = kept.get(out.len().saturating_sub(1)).map_or(0, |(n, _)| *n);
        return Err(TableError {
            line,
            message: "a quoted cell runs over the end of its line".into(),
        });
    }
    Ok(out)
}

/// The header of a CSV text: its column names.
pub fn header(text: &str) -> Result<Vec<String>, TableError> {
    let kept = lines(text);
    match records(&kept[..kept.len().min(1)])?.into_iter().next() {
        Some((_, cells)) => Ok(cells),
        None => Err(TableError {
            line: 0,
            message: "the file is empty".into(),
        }),
    }
}

impl Table {
    pub fn parse(text: &str) -> Result<Table, TableError> {
        let mut records = records(&lines(text))?.into_iter();
        let headers = match records.next() {
            Some((_, cells)) => cells,
            None => {
                return Err(TableError {
                    line: 0,
                    message: "the file is empty".into(),
                })
            }
        };
        let mut columns = vec![Vec::new(); headers.len()];
        let mut rows = Vec::new();
        for (line, cells) in records {
            rows.push(line);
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
    fn quoted_headers_and_tabs() {
        let epa = "\"Test Time, secs\",\"Target Speed, mph\"\n0,0\n1,\"3.0\"\n";
        let t = Table::parse(epa).unwrap();
        assert_eq!(t.headers, ["Test Time, secs", "Target Speed, mph"]);
        assert_eq!(t.column("Target Speed, mph").unwrap(), [0.0, 3.0]);
        let t = Table::parse("# tab-separated\ntime\tspeed\n0\t0\n1\t2\n").unwrap();
        assert_eq!(t.column("speed").unwrap(), [0.0, 2.0]);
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
