//! SI dimensions and units.
//!
//! Every literal is converted to SI when the model is resolved. The angle is tracked as
//! a ninth exponent so that `rev` = 2π rad, `rpm` = 2π/60 rad/s and `cc/rev` are
//! converted right, but dimensions are *compared* with the angle ignored, as SI does
//! (the radian is one): torque may be written `N*m`, a wheel radius `m`. The one place
//! the angle is enforced is a displacement between a shaft and a fluid (see `resolve`),
//! where forgetting `/rev` is a silent factor of 2π.

use crate::ast::UnitExpr;
use crate::diagnostic::{did_you_mean, Code, Diagnostic};
use std::f64::consts::PI;
use std::fmt;

/// Exponents of m, kg, s, A, K, mol, cd, and the angle (rad).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Dim(pub [i8; 8]);

const SYMBOLS: [&str; 8] = ["m", "kg", "s", "A", "K", "mol", "cd", "rad"];
const ANGLE: usize = 7;

impl Dim {
    /// Dimensionless.
    pub const NONE: Dim = Dim([0; 8]);

    /// m^m kg^kg s^s A^a.
    pub const fn new(m: i8, kg: i8, s: i8, a: i8) -> Dim {
        Dim([m, kg, s, a, 0, 0, 0, 0])
    }
    /// This dimension with `rad` powers of the angle.
    pub const fn with_angle(self, rad: i8) -> Dim {
        let mut d = self.0;
        d[ANGLE] = rad;
        Dim(d)
    }
    /// The power of the angle.
    pub fn angle(self) -> i8 {
        self.0[ANGLE]
    }
    /// The product's dimension.
    pub fn mul(self, o: Dim) -> Dim {
        let mut d = [0i8; 8];
        for (i, x) in d.iter_mut().enumerate() {
            *x = self.0[i].saturating_add(o.0[i]);
        }
        Dim(d)
    }
    /// The quotient's dimension.
    pub fn div(self, o: Dim) -> Dim {
        self.mul(o.powi(-1))
    }
    /// The dimension of a power.
    pub fn powi(self, n: i32) -> Dim {
        let mut d = [0i8; 8];
        for (i, x) in d.iter_mut().enumerate() {
            *x = (self.0[i] as i32 * n).clamp(i8::MIN as i32, i8::MAX as i32) as i8;
        }
        Dim(d)
    }
    /// The square root, if every exponent is even.
    pub fn sqrt(self) -> Option<Dim> {
        let mut d = [0i8; 8];
        for (i, x) in d.iter_mut().enumerate() {
            if self.0[i] % 2 != 0 {
                return None;
            }
            *x = self.0[i] / 2;
        }
        Some(Dim(d))
    }
    /// Equal as SI compares them: the angle is ignored.
    pub fn same(self, o: Dim) -> bool {
        self.0[..ANGLE] == o.0[..ANGLE]
    }
    /// Equal with the angle too: how a value given for a parameter from outside the
    /// model (`--set`, `--params`, `--var`) must match it, since `14cc` for a
    /// displacement in `cc/rev` is off by 2π and no dimension would notice.
    pub fn same_with_angle(self, o: Dim) -> bool {
        self.0 == o.0
    }
    /// Whether it is dimensionless.
    pub fn is_none(self) -> bool {
        self.same(Dim::NONE)
    }
    /// A name a person would use, if it has one (`pressure`), for messages.
    pub fn quantity(self) -> Option<&'static str> {
        NAMED
            .iter()
            .find(|(d, _, _)| d.same(self))
            .map(|(_, q, _)| *q)
    }
}

/// Common quantities: dimension, name, the SI unit it is shown in.
const NAMED: &[(Dim, &str, &str)] = &[
    (Dim::NONE, "dimensionless", "1"),
    (Dim::new(1, 0, 0, 0), "length", "m"),
    (Dim::new(3, 0, 0, 0), "volume", "m^3"),
    (Dim::new(0, 1, 0, 0), "mass", "kg"),
    (Dim::new(0, 0, 1, 0), "time", "s"),
    (Dim::new(1, 0, -1, 0), "velocity", "m/s"),
    (Dim::new(1, 0, -2, 0), "acceleration", "m/s^2"),
    (Dim::new(3, 0, -1, 0), "volume flow", "m^3/s"),
    (Dim::new(1, 1, -2, 0), "force", "N"),
    (Dim::new(-1, 1, -2, 0), "pressure", "Pa"),
    (Dim::new(2, 1, -2, 0), "torque or energy", "N*m"),
    (Dim::new(2, 1, -3, 0), "power", "W"),
    (Dim::new(1, 1, -1, 0), "momentum", "N*s"),
    (Dim::new(-1, 1, -1, 0), "pressure momentum", "Pa*s"),
    (Dim::new(2, 1, -1, 0), "angular momentum", "N*m*s"),
    (Dim::new(0, 1, -1, 0), "translational damping", "N*s/m"),
    (Dim::new(-4, 1, -1, 0), "hydraulic resistance", "Pa*s/m^3"),
    (Dim::new(4, -1, 2, 0), "hydraulic compliance", "m^3/Pa"),
    (Dim::new(-4, 1, 0, 0), "hydraulic inertance", "kg/m^4"),
    (Dim::new(0, 1, -2, 0), "translational stiffness", "N/m"),
    (Dim::new(2, 1, 0, 0), "moment of inertia", "kg*m^2"),
    (Dim::new(0, 0, -1, 0), "rate", "1/s"),
    (Dim::new(-3, 1, 0, 0), "density", "kg/m^3"),
    (Dim::new(0, 0, 0, 1), "current", "A"),
    (Dim::new(0, 0, 1, 1), "charge", "C"),
    (Dim::new(2, 1, -3, -1), "voltage", "V"),
    (Dim::new(2, 1, -3, -2), "electrical resistance", "ohm"),
    (Dim::new(-2, -1, 4, 2), "capacitance", "F"),
    (Dim::new(2, 1, -2, -2), "inductance", "H"),
    (Dim::new(2, 1, -2, -1), "flux linkage", "Wb"),
    (Dim::new(2, 0, 0, 0), "area", "m^2"),
];

impl fmt::Display for Dim {
    /// The SI form: a named unit where one fits (`Pa`), else base units (`kg*m^2/s`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let angle = self.angle();
        // A torque is energy per radian, shown as SI writes it; energy and power are J
        // and W whatever angle the bookkeeping left on them (a kinetic energy ½·J·ω²
        // of an inertia written in kg·m², a power of a torque written in J), since SI
        // counts the radian as one.
        if self.same(J) {
            return write!(f, "{}", if angle < 0 { "N*m" } else { "J" });
        }
        if self.same(W) {
            return write!(f, "W");
        }
        if angle < 0 && self.same(Dim::new(2, 1, -1, 0)) {
            return write!(f, "N*m*s"); // angular momentum, a shaft's damping
        }
        // A ratio of quantities whose bookkeeping differs by an angle (a force over a
        // force computed through a displacement per radian) is a number: SI's rad is 1.
        if self.is_none() {
            return write!(f, "1");
        }
        let named = NAMED
            .iter()
            .find(|(d, _, _)| d.same(*self))
            .map(|(_, _, u)| *u)
            .filter(|u| angle == 0 || !u.contains('/'));
        let mut num: Vec<String> = Vec::new();
        let mut den: Vec<String> = Vec::new();
        fn push(num: &mut Vec<String>, den: &mut Vec<String>, sym: &str, e: i8) {
            let (list, e) = if e > 0 { (num, e) } else { (den, -e) };
            list.push(if e == 1 {
                sym.to_string()
            } else {
                format!("{sym}^{e}")
            });
        }
        match named {
            Some("1") => {}
            Some(u) => num.push(u.to_string()),
            None => {
                for (i, sym) in SYMBOLS.iter().enumerate().take(ANGLE) {
                    if self.0[i] != 0 {
                        push(&mut num, &mut den, sym, self.0[i]);
                    }
                }
            }
        }
        if angle != 0 {
            push(&mut num, &mut den, "rad", angle);
        }
        let num_s = if num.is_empty() {
            "1".to_string()
        } else {
            num.join("*")
        };
        match den.len() {
            0 => write!(f, "{num_s}"),
            1 => write!(f, "{num_s}/{}", den[0]),
            _ => write!(f, "{num_s}/({})", den.join("*")),
        }
    }
}

/// A factor to SI and a dimension.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unit {
    /// Multiplies a value in this unit into SI.
    pub factor: f64,
    /// Its dimension.
    pub dim: Dim,
}

impl Unit {
    const fn new(factor: f64, dim: Dim) -> Unit {
        Unit { factor, dim }
    }
}

const N: Dim = Dim::new(1, 1, -2, 0);
const PA: Dim = Dim::new(-1, 1, -2, 0);
const J: Dim = Dim::new(2, 1, -2, 0);
const W: Dim = Dim::new(2, 1, -3, 0);
const V: Dim = Dim::new(2, 1, -3, -1);
const RAD: Dim = Dim::NONE.with_angle(1);
const M: Dim = Dim::new(1, 0, 0, 0);
/// Energy per radian: what a shaft's effort is.
pub const TORQUE: Dim = Dim::new(2, 1, -2, 0).with_angle(-1);

/// Units by name; `true` where SI prefixes apply.
const UNITS: &[(&str, f64, Dim, bool)] = &[
    ("m", 1.0, Dim::new(1, 0, 0, 0), true),
    ("g", 1e-3, Dim::new(0, 1, 0, 0), true),
    ("s", 1.0, Dim::new(0, 0, 1, 0), true),
    ("A", 1.0, Dim::new(0, 0, 0, 1), true),
    ("K", 1.0, Dim([0, 0, 0, 0, 1, 0, 0, 0]), true),
    ("mol", 1.0, Dim([0, 0, 0, 0, 0, 1, 0, 0]), true),
    ("cd", 1.0, Dim([0, 0, 0, 0, 0, 0, 1, 0]), false),
    ("rad", 1.0, RAD, true),
    ("N", 1.0, N, true),
    ("Pa", 1.0, PA, true),
    ("J", 1.0, J, true),
    ("W", 1.0, W, true),
    ("V", 1.0, V, true),
    ("ohm", 1.0, Dim::new(2, 1, -3, -2), true),
    ("Ω", 1.0, Dim::new(2, 1, -3, -2), true),
    ("F", 1.0, Dim::new(-2, -1, 4, 2), true),
    ("H", 1.0, Dim::new(2, 1, -2, -2), true),
    ("C", 1.0, Dim::new(0, 0, 1, 1), true),
    ("Wb", 1.0, Dim::new(2, 1, -2, -1), true),
    ("T", 1.0, Dim::new(0, 1, -2, -1), true),
    ("Hz", 1.0, Dim::new(0, 0, -1, 0), true),
    ("S", 1.0, Dim::new(-2, -1, 3, 2), true),
    ("L", 1e-3, Dim::new(3, 0, 0, 0), true),
    ("l", 1e-3, Dim::new(3, 0, 0, 0), true),
    ("cc", 1e-6, Dim::new(3, 0, 0, 0), false),
    ("bar", 1e5, PA, true),
    ("psi", 6894.757293168361, PA, false),
    ("atm", 101325.0, PA, false),
    ("rev", 2.0 * PI, RAD, false),
    ("deg", PI / 180.0, RAD, false),
    (
        "rpm",
        2.0 * PI / 60.0,
        Dim::new(0, 0, -1, 0).with_angle(1),
        false,
    ),
    ("min", 60.0, Dim::new(0, 0, 1, 0), false),
    ("h", 3600.0, Dim::new(0, 0, 1, 0), false),
    ("mph", 0.44704, Dim::new(1, 0, -1, 0), false),
    ("in", 0.0254, Dim::new(1, 0, 0, 0), false),
    ("ft", 0.3048, Dim::new(1, 0, 0, 0), false),
    ("lb", 0.45359237, Dim::new(0, 1, 0, 0), false),
    ("lbf", 4.4482216152605, N, false),
    ("gal", 3.785411784e-3, Dim::new(3, 0, 0, 0), false),
    ("%", 0.01, Dim::NONE, false),
];

const PREFIXES: &[(&str, f64)] = &[
    ("T", 1e12),
    ("G", 1e9),
    ("M", 1e6),
    ("k", 1e3),
    ("h", 1e2),
    ("d", 1e-1),
    ("c", 1e-2),
    ("m", 1e-3),
    ("u", 1e-6),
    ("µ", 1e-6),
    ("n", 1e-9),
    ("p", 1e-12),
];

/// Look up a unit name, with an SI prefix where one applies (`kPa`, `mm`, `kg`).
pub fn lookup(name: &str) -> Option<Unit> {
    if let Some(&(_, f, d, _)) = UNITS.iter().find(|u| u.0 == name) {
        return Some(Unit::new(f, d));
    }
    for &(p, pf) in PREFIXES {
        if let Some(rest) = name.strip_prefix(p) {
            if let Some(&(_, f, d, _)) = UNITS.iter().find(|u| u.0 == rest && u.3) {
                return Some(Unit::new(pf * f, d));
            }
        }
    }
    None
}

/// Every unit name that `lookup` knows without a prefix, for suggestions.
pub fn names() -> impl Iterator<Item = &'static str> {
    UNITS.iter().map(|u| u.0)
}

/// Evaluate a written unit to a factor and a dimension.
pub fn eval(u: &UnitExpr) -> Result<Unit, Diagnostic> {
    Ok(match u {
        UnitExpr::Name(id) => lookup(&id.name).ok_or_else(|| {
            let mut d = Diagnostic::new(Code::UnknownUnit, format!("unknown unit `{}`", id.name))
                .label(id.span, "not a unit shhs knows");
            d = match did_you_mean(&id.name, names()) {
                Some(s) => d.help(format!("did you mean `{s}`?")),
                None => d.help("units are SI names with prefixes (`kPa`, `mm`, `kN`) or `bar`, `psi`, `L`, `cc`, `rev`, `rpm`, `min`, `h`, `mph`; combine them with `*`, `/`, `^`"),
            };
            d
        })?,
        UnitExpr::Pow(b, n, span) => {
            let b = eval(b)?;
            if n.abs() > 12 {
                return Err(Diagnostic::new(Code::UnknownUnit, format!("a unit raised to the power {n}"))
                    .label(*span, "powers of units stop at 12"));
            }
            Unit::new(b.factor.powi(*n), b.dim.powi(*n))
        }
        UnitExpr::Mul(a, b) => {
            let (a, b) = (eval(a)?, eval(b)?);
            let dim = a.dim.mul(b.dim);
            // A force times a lever arm is a torque, energy per radian of turn (SI writes
            // torques N·m and energies J): so a shaft's power, torque × rad/s, is W.
            let lever = |x: Dim, y: Dim| x.same_with_angle(N) && y.same_with_angle(M);
            let dim = if lever(a.dim, b.dim) || lever(b.dim, a.dim) {
                TORQUE
            } else {
                dim
            };
            Unit::new(a.factor * b.factor, dim)
        }
        UnitExpr::Div(a, b) => {
            let (a, b) = (eval(a)?, eval(b)?);
            Unit::new(a.factor / b.factor, a.dim.div(b.dim))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::FileId;

    fn unit(text: &str) -> Unit {
        let src = format!("1 {text}");
        let f = crate::syntax::parse_file(&format!("model M {{ param x = {src} }}"), FileId(0))
            .unwrap();
        let e = f.components[0].params[0].default.clone().unwrap();
        match e.kind {
            crate::ast::ExprKind::Number { unit: Some(u), .. } => eval(&u).unwrap(),
            _ => panic!("no unit in {text}"),
        }
    }

    fn close(a: f64, b: f64) -> bool {
        ((a - b) / b).abs() < 1e-14
    }

    #[test]
    fn conversions_named_in_the_issue() {
        let d = unit("cc/rev");
        assert!(close(11.0 * d.factor, 1.1e-5 / (2.0 * PI)));
        assert_eq!(d.dim, Dim::new(3, 0, 0, 0).with_angle(-1));
        assert!(close(unit("bar").factor, 1e5));
        let rpm = unit("rpm");
        assert!(close(3000.0 * rpm.factor, 314.159_265_358_979_3));
        assert!(close(unit("L/min").factor, 1.0 / 60000.0));
        assert!(unit("L/min").dim.same(Dim::new(3, 0, -1, 0)));
    }

    #[test]
    fn compound_and_prefixed_units() {
        assert!(unit("N*m*s").dim.same(Dim::new(2, 1, -1, 0)));
        assert!(unit("Pa*s/m^3").dim.same(Dim::new(-4, 1, -1, 0)));
        assert!(close(unit("MPa").factor, 1e6));
        assert!(close(unit("GPa").factor, 1e9));
        assert!(close(unit("kg").factor, 1.0));
        assert!(close(unit("mm").factor, 1e-3));
        assert!(close(unit("psi").factor, 6894.757293168361));
        assert!(close(unit("km/h").factor, 1.0 / 3.6));
        assert!(unit("N*m/(rad/s)").dim.same(Dim::new(2, 1, -1, 0)));
        // A torque is energy per radian: a rotational damping is per radian squared.
        assert_eq!(unit("N*m/(rad/s)").dim.angle(), -2);
        assert_eq!(unit("N*m").dim, TORQUE);
        assert_eq!(unit("kN*mm").dim, TORQUE);
        assert_eq!(unit("J").dim.angle(), 0);
        assert_eq!(unit("N*m").dim.mul(unit("rad/s").dim), unit("W").dim);
        assert!(close(unit("s^-1").factor, 1.0));
        assert!(unit("m/s^2").dim.same(Dim::new(1, 0, -2, 0)));
    }

    #[test]
    fn display_names_si_units() {
        assert_eq!(Dim::new(-1, 1, -2, 0).to_string(), "Pa");
        assert_eq!(Dim::new(3, 0, 0, 0).with_angle(-1).to_string(), "m^3/rad");
        assert_eq!(Dim::new(0, 0, -1, 0).with_angle(1).to_string(), "rad/s");
        assert_eq!(Dim::new(5, 1, 0, 0).to_string(), "m^5*kg");
        assert_eq!(Dim::NONE.to_string(), "1");
    }
}

/// A unit written as text (`cc/rev`), for the command line.
pub fn parse_unit_text(text: &str) -> Result<Unit, String> {
    let u = crate::syntax::parse_unit(text, crate::source::FileId(0)).map_err(|d| d.message)?;
    eval(&u).map_err(|d| match d.help {
        Some(h) => format!("{}; {h}", d.message),
        None => d.message,
    })
}
