//! The unit a plot shows a quantity in: chosen from its SI unit and its size (MPa or bar
//! for pressures, L and L/min for volumes and flows, kW, kJ or MJ, km/h, rpm, % for an
//! efficiency), or as the user asks (`--unit p_acc=bar`, `--unit Pa=bar`).

/// How to show a quantity: its unit's name and the factor from SI (shown = SI × factor).
#[derive(Clone, Debug, PartialEq)]
pub struct Shown {
    pub unit: String,
    pub factor: f64,
}

impl Shown {
    fn si(unit: &str) -> Shown {
        Shown {
            unit: unit.to_string(),
            factor: 1.0,
        }
    }
    fn new(unit: &str, factor: f64) -> Shown {
        Shown {
            unit: unit.to_string(),
            factor,
        }
    }
}

/// A unit asked for: `KEY=UNIT`, KEY an output's name or an SI unit (all quantities in it).
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    pub key: String,
    pub shown: Shown,
    /// The SI unit the asked unit is of (its dimension, as the CSV's headers write it).
    pub si: String,
}

/// `--unit KEY=UNIT` items, each unit checked to be one shhs knows.
pub fn parse_overrides(items: &[String]) -> Result<Vec<Override>, String> {
    items
        .iter()
        .map(|item| {
            let (key, unit) = item.split_once('=').ok_or_else(|| {
                format!(
                    "--unit {item}: write NAME=UNIT, e.g. `--unit p_acc=bar` or `--unit Pa=bar`"
                )
            })?;
            let (key, unit) = (key.trim(), unit.trim());
            let (si_value, dim) = crate::value::parse_value(&format!("1 {unit}"))
                .map_err(|e| format!("--unit {item}: {e}"))?;
            let dim = dim.ok_or_else(|| format!("--unit {item}: `{unit}` is no unit"))?;
            Ok(Override {
                key: key.to_string(),
                shown: Shown::new(unit, 1.0 / si_value),
                si: dim.to_string(),
            })
        })
        .collect()
}

/// Check every override against the quantities a plot may show (name, SI unit): its key
/// names one of them or one of their units, and its unit is of that dimension.
pub fn check(overrides: &[Override], quantities: &[(&str, String)]) -> Result<(), String> {
    for o in overrides {
        let matching: Vec<&String> = (quantities.iter())
            .filter(|(n, u)| *n == o.key || *u == o.key)
            .map(|(_, u)| u)
            .collect();
        let Some(si) = matching.first() else {
            let names = quantities.iter().map(|(n, _)| *n);
            let hint = shhs_compiler::diagnostic::did_you_mean(&o.key, names)
                .map(|n| format!("; did you mean `{n}`?"))
                .unwrap_or_default();
            return Err(format!(
                "--unit {}={}: the plot shows no output and no unit `{}`{hint}",
                o.key, o.shown.unit, o.key
            ));
        };
        if **si != o.si {
            return Err(format!(
                "--unit {}={}: `{}` is in {si}, and {} is not",
                o.key, o.shown.unit, o.key, o.shown.unit
            ));
        }
    }
    Ok(())
}

/// The unit to show `name` (in SI `unit`, its largest magnitude `size`) in; `name` may
/// be a panel's of several outputs (`v_ref, v`), each of which an override may name.
pub fn choose(name: &str, unit: &str, size: f64, overrides: &[Override]) -> Shown {
    // A panel of several outputs is named by them all: `v_ref, v`.
    if let Some(o) = (overrides
        .iter()
        .find(|o| name.split(", ").any(|n| n == o.key)))
    .or_else(|| overrides.iter().find(|o| o.key == unit))
    {
        return o.shown.clone();
    }
    let base = name.rsplit('.').next().unwrap_or(name);
    match unit {
        "Pa" if size >= 1e6 => Shown::new("MPa", 1e-6),
        "Pa" if size >= 1e4 => Shown::new("bar", 1e-5),
        "m^3" if size >= 1e-3 => Shown::new("L", 1e3),
        "m^3" if size > 0.0 => Shown::new("mL", 1e6),
        "m^3/s" => Shown::new("L/min", 6e4),
        "W" if size >= 1e6 => Shown::new("MW", 1e-6),
        "W" if size >= 1e3 => Shown::new("kW", 1e-3),
        "J" if size >= 1e6 => Shown::new("MJ", 1e-6),
        "J" if size >= 1e3 => Shown::new("kJ", 1e-3),
        "m/s" => Shown::new("km/h", 3.6),
        "rad/s" => Shown::new("rpm", 60.0 / std::f64::consts::TAU),
        "1" if base.starts_with("eta") => Shown::new("%", 100.0),
        _ => Shown::si(unit),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_dimension_gets_the_unit_engineers_read() {
        assert_eq!(choose("p_acc", "Pa", 3.2e7, &[]), Shown::new("MPa", 1e-6));
        assert_eq!(choose("p_low", "Pa", 5e5, &[]).unit, "bar");
        assert_eq!(choose("V_oil_acc", "m^3", 6e-3, &[]).unit, "L");
        assert_eq!(choose("q_acc", "m^3/s", 2e-4, &[]).unit, "L/min");
        assert_eq!(choose("P_in", "W", 4e4, &[]).unit, "kW");
        assert_eq!(choose("v", "m/s", 25.0, &[]).unit, "km/h");
        assert_eq!(choose("tm.omega", "rad/s", 200.0, &[]).unit, "rpm");
        assert_eq!(choose("eta_EE", "1", 0.8, &[]).unit, "%");
        assert_eq!(choose("torque", "N*m", 80.0, &[]).unit, "N*m");
    }

    #[test]
    fn the_user_overrides_by_name_or_by_unit_and_is_checked() {
        let o = parse_overrides(&["Pa=bar".into(), "p_acc=kPa".into()]).unwrap();
        assert_eq!(choose("p_acc", "Pa", 3e7, &o).unit, "kPa");
        let v = parse_overrides(&["v=m/s".into()]).unwrap();
        assert_eq!(choose("v_ref, v", "m/s", 20.0, &v).unit, "m/s");
        let bar = choose("p_motor", "Pa", 3e7, &o);
        assert_eq!(bar.unit, "bar");
        assert!((bar.factor - 1e-5).abs() < 1e-18);
        let q = [("p_acc", "Pa".to_string()), ("v", "m/s".to_string())];
        assert!(check(&o, &q).is_ok());
        let wrong = parse_overrides(&["v=bar".into()]).unwrap();
        assert!(check(&wrong, &q).unwrap_err().contains("`v` is in m/s"));
        let typo = parse_overrides(&["p_ac=bar".into()]).unwrap();
        assert!(check(&typo, &q)
            .unwrap_err()
            .contains("did you mean `p_acc`"));
        assert!(parse_overrides(&["p_acc".into()]).is_err());
        assert!(parse_overrides(&["p_acc=furlong".into()]).is_err());
    }
}
