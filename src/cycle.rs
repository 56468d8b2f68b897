//! `--cycle`: a drive cycle by name (`udds`, `hwfet`, `us06`, `wltc`) or any table file,
//! with its columns named on the command line (`trace.csv:time=t[s],speed=v[km/h]`) or
//! recognised from its header (FASTSim's `cycSecs`/`cycMps`, the EPA's dynamometer
//! schedules `Test Time, secs`/`Target Speed, mph`, `time [s]`/`speed [km/h]`, …).

use shhs_compiler::units::{self, Dim};

/// The standard cycles by name, and the file each is in.
pub const CYCLES: [(&str, &str); 4] = [
    ("udds", "udds.csv"),
    ("hwfet", "hwfet.csv"),
    ("us06", "us06.csv"),
    ("wltc", "wltc_3b.csv"),
];

/// One column of a cycle file: its header and the SI factor of its unit.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub header: String,
    pub factor: f64,
}

/// The file that drives the model's `cycle` input, and its columns where given.
#[derive(Clone, Debug, PartialEq)]
pub struct Cycle {
    pub path: String,
    /// Named on the command line (`:time=…`); else found in the header.
    pub time: Option<Column>,
    pub speed: Option<Column>,
}

impl std::fmt::Display for Cycle {
    /// The path, and the columns where given with their SI factors: what a sweep's
    /// signature compares.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.path)?;
        let mut sep = ':';
        for (key, c) in [("time", &self.time), ("speed", &self.speed)] {
            if let Some(c) = c {
                write!(f, "{sep}{key}={}×{}", c.header, c.factor)?;
                sep = ',';
            }
        }
        Ok(())
    }
}

const TIME: Dim = Dim::new(0, 0, 1, 0);
const SPEED: Dim = Dim::new(1, 0, -1, 0);

/// `--cycle NAME|PATH[:time=COL[UNIT],speed=COL[UNIT]]`: a standard name is looked for
/// in `cycles/` beside the model and above it.
pub fn parse(model: &str, arg: &str) -> Result<Cycle, String> {
    let (path, spec) = match arg.rsplit_once(':') {
        Some((p, s)) if s.contains('=') => (p, Some(s)),
        _ => (arg, None),
    };
    let mut cycle = Cycle {
        path: locate(model, path)?,
        time: None,
        speed: None,
    };
    for item in spec.into_iter().flat_map(|s| s.split(',')) {
        let bad = || {
            format!(
                "--cycle {arg}: `{item}`: name the columns as `time=COLUMN[UNIT]` and `speed=COLUMN[UNIT]`, e.g. `trace.csv:time=t[s],speed=v[km/h]`"
            )
        };
        let (key, column) = item.split_once('=').ok_or_else(bad)?;
        let (dim, slot) = match key.trim() {
            "time" => (TIME, &mut cycle.time),
            "speed" => (SPEED, &mut cycle.speed),
            _ => return Err(bad()),
        };
        let (header, unit) = split_unit(column.trim()).ok_or_else(bad)?;
        let factor = factor_of(unit, dim).map_err(|e| format!("--cycle {arg}: {e}"))?;
        if let Some(first) = slot {
            return Err(format!(
                "--cycle {arg}: `{}` is named twice (`{}` and `{header}`): name it once",
                key.trim(),
                first.header
            ));
        }
        *slot = Some(Column { header, factor });
    }
    Ok(cycle)
}

/// `v[km/h]` → (`v`, `km/h`).
fn split_unit(text: &str) -> Option<(String, &str)> {
    let open = text.rfind('[')?;
    let unit = text[open + 1..].strip_suffix(']')?;
    let header = text[..open].trim();
    (!header.is_empty()).then(|| (header.to_string(), unit.trim()))
}

fn factor_of(unit: &str, dim: Dim) -> Result<f64, String> {
    let u = units::parse_unit_text(unit)?;
    if !u.dim.same(dim) {
        return Err(format!("`{unit}` is not a unit of {dim}"));
    }
    Ok(u.factor)
}

fn locate(model: &str, name: &str) -> Result<String, String> {
    let Some((_, file)) = CYCLES.iter().find(|(n, _)| *n == name) else {
        return if std::path::Path::new(name).is_file() {
            Ok(name.to_string())
        } else {
            let names: Vec<&str> = CYCLES.iter().map(|(n, _)| *n).collect();
            Err(format!(
                "--cycle {name}: no such file, and not one of {}",
                names.join(", ")
            ))
        };
    };
    let dir = std::path::Path::new(model)
        .parent()
        .unwrap_or(std::path::Path::new("."));
    for base in [dir.to_path_buf(), dir.join(".."), dir.join("../..")] {
        let p = base.join("cycles").join(file);
        if p.is_file() {
            return Ok(p.to_string_lossy().into_owned());
        }
    }
    Err(format!(
        "--cycle {name}: cannot find cycles/{file} beside `{model}`"
    ))
}

/// Headers that say what they hold, without a unit of their own.
const KNOWN: [(&str, Dim, f64); 12] = [
    ("cycSecs", TIME, 1.0),
    ("Test Time, secs", TIME, 1.0),
    ("time_s", TIME, 1.0),
    ("seconds", TIME, 1.0),
    ("cycMps", SPEED, 1.0),
    ("Target Speed, mph", SPEED, 0.44704),
    ("speed_mps", SPEED, 1.0),
    ("speed_mph", SPEED, 0.44704),
    ("speed_kmh", SPEED, 1.0 / 3.6),
    ("speed_kph", SPEED, 1.0 / 3.6),
    ("mph", SPEED, 0.44704),
    ("kph", SPEED, 1.0 / 3.6),
];

/// The column of `dim` in these headers: a known header, or one that writes its unit
/// (`time [s]`, `Speed (km/h)`, `v [mph]`) after a name of that quantity. Two that
/// could be it (`speed_kmh` and `speed_mph`) are refused, naming both: the choice is
/// the user's.
pub fn recognise(headers: &[String], dim: Dim) -> Result<Option<Column>, String> {
    let found: Vec<Column> = headers.iter().filter_map(|h| candidate(h, dim)).collect();
    match found.as_slice() {
        [] => Ok(None),
        [one] => Ok(Some(one.clone())),
        many => {
            let names: Vec<String> = many.iter().map(|c| format!("`{}`", c.header)).collect();
            Err(format!(
                "{} columns could be the {}: {}",
                many.len(),
                if dim.same(TIME) { "time" } else { "speed" },
                names.join(" and ")
            ))
        }
    }
}

/// Whether header `h` holds the quantity of `dim`, and its factor.
fn candidate(h: &String, dim: Dim) -> Option<Column> {
    let names: &[&str] = if dim.same(TIME) {
        &["time", "t", "test time", "secs", "seconds"]
    } else {
        &["speed", "v", "velocity", "target speed", "vehicle speed"]
    };
    {
        let known = KNOWN
            .iter()
            .find(|(k, d, _)| k.eq_ignore_ascii_case(h) && d.same(dim));
        if let Some((_, _, factor)) = known {
            return Some(Column {
                header: h.clone(),
                factor: *factor,
            });
        }
        let (name, unit) = split_unit(h).or_else(|| {
            let open = h.rfind('(')?;
            let unit = h[open + 1..].strip_suffix(')')?;
            Some((h[..open].trim().to_string(), unit.trim()))
        })?;
        let named = names
            .iter()
            .any(|n| n.eq_ignore_ascii_case(name.trim_end_matches(',')));
        let factor = factor_of(unit, dim).ok()?;
        named.then(|| Column {
            header: h.clone(),
            factor,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(h: &[&str]) -> Vec<String> {
        h.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn columns_and_units_from_the_command_line() {
        let c = parse("m.shhs", "Cargo.toml:time=t[min],speed=v [km/h]").unwrap();
        assert_eq!(c.path, "Cargo.toml");
        assert_eq!(
            c.time.unwrap(),
            Column {
                header: "t".into(),
                factor: 60.0
            }
        );
        let v = c.speed.unwrap();
        assert_eq!(v.header, "v");
        assert!((v.factor - 1.0 / 3.6).abs() < 1e-15);
        for bad in [
            "Cargo.toml:time=t",
            "Cargo.toml:speed=v[s]",
            "Cargo.toml:grade=g[1]",
        ] {
            assert!(parse("m.shhs", bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn common_headers_are_recognised_with_their_units() {
        let epa = headers(&["Test Time, secs", "Target Speed, mph"]);
        assert_eq!(recognise(&epa, TIME).unwrap().unwrap().factor, 1.0);
        assert_eq!(recognise(&epa, SPEED).unwrap().unwrap().factor, 0.44704);
        let own = headers(&["time [s]", "Speed (km/h)"]);
        assert_eq!(recognise(&own, TIME).unwrap().unwrap().header, "time [s]");
        assert!((recognise(&own, SPEED).unwrap().unwrap().factor - 1.0 / 3.6).abs() < 1e-15);
        let fastsim = headers(&["cycSecs", "cycMps", "cycGrade"]);
        assert_eq!(
            recognise(&fastsim, SPEED).unwrap().unwrap().header,
            "cycMps"
        );
        assert!(recognise(&headers(&["a", "b"]), SPEED).unwrap().is_none());
        // A unit of the wrong quantity is no match.
        assert!(recognise(&headers(&["speed [s]"]), SPEED)
            .unwrap()
            .is_none());
        // Two that could be the speed: the user chooses (issue 31, item 7).
        let both = headers(&["time [s]", "speed_kmh", "speed_mph"]);
        let e = recognise(&both, SPEED).unwrap_err();
        assert_eq!(
            e,
            "2 columns could be the speed: `speed_kmh` and `speed_mph`"
        );
    }

    #[test]
    fn a_column_named_twice_on_the_command_line_is_refused() {
        let e = parse("m.shhs", "Cargo.toml:speed=a[m/s],speed=b[m/s]").unwrap_err();
        assert!(e.contains("`speed` is named twice (`a` and `b`)"), "{e}");
    }
}
