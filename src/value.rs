//! Quantities written by people outside a model: `12.5`, `11cc/rev`, `2 bar`, `20 min`
//! (command-line values, parameter files, design bounds).

use shhs_compiler::units::{self, Dim};

/// The SI value and the dimension of its unit, if one is written.
pub fn parse_value(value: &str) -> Result<(f64, Option<Dim>), String> {
    let value = value.trim();
    let split = value
        .char_indices()
        .find(|&(i, c)| {
            c.is_alphabetic()
                && !((c == 'e' || c == 'E')
                    && value[i + 1..]
                        .starts_with(|d: char| d.is_ascii_digit() || d == '-' || d == '+'))
        })
        .map_or(value.len(), |(i, _)| i);
    let (num, unit) = value.split_at(split);
    if num.trim().is_empty() {
        return Err(format!(
            "`{value}` is not a number: write a number and its unit, e.g. `20 s`, `10 L`"
        ));
    }
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("`{}` is not a number", num.trim()))?;
    let (factor, dim) = if unit.trim().is_empty() {
        (1.0, None)
    } else {
        let u = units::parse_unit_text(unit.trim())?;
        (u.factor, Some(u.dim))
    };
    let si = v * factor;
    if !si.is_finite() {
        return Err("the value is not finite".into());
    }
    Ok((si, dim))
}

/// A quantity of dimension `dim` with an optional unit (SI if none), in SI.
pub fn quantity(text: &str, dim: Dim) -> Result<f64, String> {
    let (v, d) = parse_value(text)?;
    if let Some(d) = d {
        if !d.same(dim) {
            return Err(format!("expected a quantity in {dim}, got {d}"));
        }
    }
    Ok(v)
}

/// The dimension of time.
pub const TIME: Dim = Dim::new(0, 0, 1, 0);

/// An optional positive time given as option `--name` (`1369`, `20min`, `0.5 s`).
pub fn positive_time(name: &str, text: Option<&str>) -> Result<Option<f64>, String> {
    let Some(s) = text else { return Ok(None) };
    let t = quantity(s, TIME).map_err(|e| format!("--{name} {s}: {e}"))?;
    if !(t > 0.0) {
        return Err(format!("--{name} {s}: must be positive"));
    }
    Ok(Some(t))
}
