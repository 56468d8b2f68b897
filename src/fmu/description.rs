//! An FMU's variables and its `modelDescription.xml` (FMI 2.0 or 3.0), from the state
//! space.
//!
//! Value references, in this order: the independent parameters (`StateSpace::params`),
//! the states, their derivatives, the outputs; then, listed by FMI 3.0 only, the time and
//! the event indicators. The export writes the description and the
//! runtime serves the variables from one `Layout`, and the GUID (a digest of the
//! manifest and of this listing) is checked at instantiation, so the two cannot drift.

use crate::error::Error;
use crate::simulate::unit_of;
use shhs_compiler::equations::StateSpace;
use shhs_compiler::graph::fmt_num;
use shhs_compiler::units::Dim;
use std::fmt::Write as _;

/// The FMI interface types an FMU offers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    ModelExchange,
    CoSimulation,
    Both,
}

impl Kind {
    pub fn me(self) -> bool {
        self != Kind::CoSimulation
    }
    pub fn cs(self) -> bool {
        self != Kind::ModelExchange
    }
}

/// The FMI version an FMU follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Version {
    Fmi2,
    Fmi3,
}

impl Version {
    /// The folder of the zip the shared library goes in (x86-64 Linux).
    pub fn binaries(self) -> &'static str {
        match self {
            Version::Fmi2 => "binaries/linux64",
            Version::Fmi3 => "binaries/x86_64-linux",
        }
    }
}

/// The name FMI 3.0 gives the independent variable.
pub const TIME: &str = "time";

/// What a value reference stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Parameter(usize),
    State(usize),
    Derivative(usize),
    Output(usize),
    /// The independent variable (FMI 3.0 lists it; FMI 2.0 leaves it implicit).
    Time,
    /// A zero-crossing function of the model's switches (FMI 3.0 lists each as a
    /// variable; FMI 2.0 counts them).
    Event(usize),
}

/// How many variables of each role, and so their value references: parameters, states,
/// derivatives, outputs, then time and the event indicators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub params: usize,
    pub states: usize,
    pub outputs: usize,
    pub events: usize,
}

impl Layout {
    /// `events`: the number of zero-crossing functions (the compiled model's conditions).
    pub fn of(ss: &StateSpace, events: usize) -> Layout {
        Layout {
            params: ss.params.len(),
            states: ss.states.len(),
            outputs: ss.outputs.len(),
            events,
        }
    }

    /// The variables both FMI versions list: parameters, states, derivatives, outputs.
    pub fn len(&self) -> usize {
        self.params + 2 * self.states + self.outputs
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn role(&self, vr: u32) -> Option<Role> {
        let mut k = vr as usize;
        for (n, role) in [
            (self.params, Role::Parameter as fn(usize) -> Role),
            (self.states, Role::State),
            (self.states, Role::Derivative),
            (self.outputs, Role::Output),
            (1, |_| Role::Time),
            (self.events, Role::Event),
        ] {
            if k < n {
                return Some(role(k));
            }
            k -= n;
        }
        None
    }

    pub fn vr(&self, role: Role) -> u32 {
        let (p, x, n) = (self.params, self.states, self.len());
        (match role {
            Role::Parameter(k) => k,
            Role::State(k) => p + k,
            Role::Derivative(k) => p + x + k,
            Role::Output(k) => p + 2 * x + k,
            Role::Time => n,
            Role::Event(k) => n + 1 + k,
        }) as u32
    }
}

/// One variable as the description lists it.
pub struct Variable {
    pub name: String,
    pub role: Role,
    /// The unit's name (`Pa`), or none for a number.
    pub unit: Option<String>,
    pub dim: Dim,
    pub description: String,
}

/// Every variable, in value-reference order.
pub fn variables(ss: &StateSpace) -> Vec<Variable> {
    let unit = |name: String| (name != "1").then_some(name);
    let mut v = Vec::with_capacity(ss.params.len() + 2 * ss.states.len() + ss.outputs.len());
    for (k, p) in ss.params.iter().enumerate() {
        v.push(Variable {
            name: p.name.clone(),
            role: Role::Parameter(k),
            unit: unit(p.dim.to_string()),
            dim: p.dim,
            description: String::new(),
        });
    }
    for (k, s) in ss.states.iter().enumerate() {
        v.push(Variable {
            name: s.name.clone(),
            role: Role::State(k),
            unit: unit(unit_of(s)),
            dim: s.dim,
            description: s.meaning.clone(),
        });
    }
    for (k, s) in ss.states.iter().enumerate() {
        let per_second = s.dim.div(Dim::new(0, 0, 1, 0));
        v.push(Variable {
            name: format!("der({})", s.name),
            role: Role::Derivative(k),
            unit: unit(match unit_of(s).as_str() {
                "J" => "W".to_string(),
                _ => per_second.to_string(),
            }),
            dim: per_second,
            description: format!("the rate of change of {}", s.meaning),
        });
    }
    for (k, o) in ss.outputs.iter().enumerate() {
        v.push(Variable {
            name: o.name.clone(),
            role: Role::Output(k),
            unit: unit(o.dim.to_string()),
            dim: o.dim,
            description: String::new(),
        });
    }
    v
}

/// Names the FMU cannot carry: FMI asks each variable's name to be unique.
pub fn check_names(ss: &StateSpace, version: Version) -> Result<(), Error> {
    let vars = variables(ss);
    let mut seen = std::collections::BTreeMap::new();
    if version == Version::Fmi3 {
        seen.insert(TIME, Role::Time);
    }
    for v in &vars {
        if let Some(other) = seen.insert(v.name.as_str(), v.role) {
            return Err(Error::Model(format!(
                "`{}` names both a {} and a {} of model `{}`, and an FMU's variables need names of their own: rename one",
                v.name,
                role_word(other),
                role_word(v.role),
                ss.name
            )));
        }
    }
    Ok(())
}

fn role_word(r: Role) -> &'static str {
    match r {
        Role::Parameter(_) => "parameter",
        Role::State(_) => "state",
        Role::Derivative(_) => "derivative",
        Role::Output(_) => "output",
        Role::Time => "time",
        Role::Event(_) => "event indicator",
    }
}

/// The model's name as a C identifier: the FMU's `modelIdentifier`, the name of its
/// shared library.
pub fn identifier(name: &str) -> String {
    let mut s: String = (name.chars())
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        s.insert(0, '_');
    }
    s
}

/// The FMU's GUID: a digest (FNV-1a, 128 bits) of the manifest and of the variables'
/// names and roles, which the runtime recomputes from what it loaded.
pub fn guid(manifest: &str, ss: &StateSpace) -> String {
    let mut listing = String::from(manifest);
    for v in variables(ss) {
        let _ = writeln!(listing, "{} {:?}", v.name, v.role);
    }
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    for b in listing.bytes() {
        h ^= u128::from(b);
        h = h.wrapping_mul(0x0000000001000000000000000000013B);
    }
    let x = format!("{h:032x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..]
    )
}

/// The experiment an importer runs unless told otherwise.
pub struct Experiment {
    pub stop: f64,
    pub tolerance: f64,
    pub step: f64,
}

/// The units engineers read these quantities in, beside SI: (name, factor) with
/// display = factor × SI.
fn display_units(unit: &str) -> &'static [(&'static str, f64)] {
    match unit {
        "Pa" => &[
            ("bar", 1e-5),
            ("MPa", 1e-6),
            ("psi", 1.0 / 6894.757293168361),
        ],
        "m^3" => &[("L", 1e3), ("cm3", 1e6)],
        "m^3/s" => &[("L/min", 6e4)],
        "m/s" => &[("km/h", 3.6), ("mph", 1.0 / 0.44704)],
        "rad/s" => &[("rpm", 30.0 / std::f64::consts::PI)],
        "W" => &[("kW", 1e-3)],
        "J" => &[("kJ", 1e-3), ("kWh", 1.0 / 3.6e6)],
        "m^3/rad" => &[("cm3/rev", 2e6 * std::f64::consts::PI)],
        _ => &[],
    }
}

/// `modelDescription.xml`.
/// `events`: the number of zero-crossing functions (the compiled model's conditions).
#[allow(clippy::too_many_arguments)]
pub fn xml(
    ss: &StateSpace,
    version: Version,
    kind: Kind,
    guid: &str,
    nominals: &[f64],
    events: usize,
    e: &Experiment,
) -> String {
    match version {
        Version::Fmi2 => xml2(ss, kind, guid, nominals, events, e),
        Version::Fmi3 => xml3(ss, kind, guid, nominals, events, e),
    }
}

fn xml2(
    ss: &StateSpace,
    kind: Kind,
    guid: &str,
    nominals: &[f64],
    events: usize,
    e: &Experiment,
) -> String {
    let vars = variables(ss);
    let layout = Layout::of(ss, events);
    let mut x = String::new();
    let common = r#"canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false""#;
    opening(
        &mut x,
        ss,
        kind,
        "2.0",
        &format!(r#"guid="{guid}""#),
        &format!(r#"numberOfEventIndicators="{events}""#),
        &format!(r#"completedIntegratorStepNotNeeded="true" {common}"#),
        &format!(
            r#"canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" {common}"#
        ),
    );
    unit_definitions(&mut x, &[], &vars);
    default_experiment(&mut x, e);
    let _ = writeln!(x, "  <ModelVariables>");
    for v in &vars {
        let vr = layout.vr(v.role);
        let (attrs, real) = match v.role {
            Role::Parameter(k) => (
                r#"causality="parameter" variability="tunable" initial="exact""#.to_string(),
                format!(r#" start="{}""#, num(ss.params[k].value)),
            ),
            Role::State(k) => (
                r#"causality="local" variability="continuous" initial="calculated""#.to_string(),
                format!(
                    r#" nominal="{}""#,
                    num(nominals.get(k).copied().unwrap_or(1.0))
                ),
            ),
            Role::Derivative(k) => (
                r#"causality="local" variability="continuous" initial="calculated""#.to_string(),
                format!(r#" derivative="{}""#, layout.vr(Role::State(k)) + 1),
            ),
            Role::Output(_) => (
                r#"causality="output" variability="continuous" initial="calculated""#.to_string(),
                String::new(),
            ),
            Role::Time | Role::Event(_) => continue,
        };
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{vr}"{} {attrs}><Real{}{real}/></ScalarVariable>"#,
            esc(&v.name),
            description_attr(v),
            unit_attr(v),
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let list = |x: &mut String, tag: &str, roles: &mut dyn Iterator<Item = Role>| {
        let items: Vec<u32> = roles.map(|r| layout.vr(r) + 1).collect();
        if items.is_empty() {
            return;
        }
        let _ = writeln!(x, "    <{tag}>");
        for i in items {
            let _ = writeln!(x, r#"      <Unknown index="{i}"/>"#);
        }
        let _ = writeln!(x, "    </{tag}>");
    };
    let (nx, no) = (layout.states, layout.outputs);
    list(&mut x, "Outputs", &mut (0..no).map(Role::Output));
    list(&mut x, "Derivatives", &mut (0..nx).map(Role::Derivative));
    // Everything calculated at initialisation, in index order: states, derivatives,
    // outputs.
    list(
        &mut x,
        "InitialUnknowns",
        &mut (0..nx)
            .map(Role::State)
            .chain((0..nx).map(Role::Derivative))
            .chain((0..no).map(Role::Output)),
    );
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// FMI 3.0: the same variables as `Float64`s, referenced by value reference, with the
/// time and the event indicators listed as variables of their own.
fn xml3(
    ss: &StateSpace,
    kind: Kind,
    token: &str,
    nominals: &[f64],
    events: usize,
    e: &Experiment,
) -> String {
    let vars = variables(ss);
    let layout = Layout::of(ss, events);
    let mut x = String::new();
    let common = r#"canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false""#;
    opening(
        &mut x,
        ss,
        kind,
        "3.0",
        &format!(r#"instantiationToken="{token}""#),
        "",
        &format!(r#"needsCompletedIntegratorStep="false" {common}"#),
        &format!(
            r#"canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" hasEventMode="false" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" {common}"#
        ),
    );
    // The time's unit, which FMI 3.0 lists as a variable's.
    unit_definitions(&mut x, &[("s", Dim::new(0, 0, 1, 0))], &vars);
    default_experiment(&mut x, e);
    let _ = writeln!(x, "  <ModelVariables>");
    let _ = writeln!(
        x,
        r#"    <Float64 name="{TIME}" valueReference="{}" description="time" causality="independent" variability="continuous" unit="s"/>"#,
        layout.vr(Role::Time)
    );
    for v in &vars {
        let vr = layout.vr(v.role);
        let attrs = match v.role {
            Role::Parameter(k) => format!(
                r#"causality="parameter" variability="tunable"{} start="{}""#,
                unit_attr(v),
                num(ss.params[k].value)
            ),
            Role::State(k) => format!(
                r#"causality="local" variability="continuous" initial="calculated"{} nominal="{}""#,
                unit_attr(v),
                num(nominals.get(k).copied().unwrap_or(1.0))
            ),
            Role::Derivative(k) => format!(
                r#"causality="local" variability="continuous" initial="calculated"{} derivative="{}""#,
                unit_attr(v),
                layout.vr(Role::State(k))
            ),
            Role::Output(_) => format!(
                r#"causality="output" variability="continuous" initial="calculated"{}"#,
                unit_attr(v)
            ),
            Role::Time | Role::Event(_) => continue,
        };
        let _ = writeln!(
            x,
            r#"    <Float64 name="{}" valueReference="{vr}"{} {attrs}/>"#,
            esc(&v.name),
            description_attr(v),
        );
    }
    for k in 0..events {
        let _ = writeln!(
            x,
            r#"    <Float64 name="{}" valueReference="{}" description="the zero-crossing function of switch condition {}" causality="local" variability="continuous" initial="calculated"/>"#,
            event_name(k),
            layout.vr(Role::Event(k)),
            k + 1
        );
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let (nx, no) = (layout.states, layout.outputs);
    let mut list = |tag: &str, roles: &mut dyn Iterator<Item = Role>| {
        for r in roles {
            let _ = writeln!(x, r#"    <{tag} valueReference="{}"/>"#, layout.vr(r));
        }
    };
    list("Output", &mut (0..no).map(Role::Output));
    list(
        "ContinuousStateDerivative",
        &mut (0..nx).map(Role::Derivative),
    );
    list(
        "InitialUnknown",
        &mut (0..nx)
            .map(Role::State)
            .chain((0..nx).map(Role::Derivative))
            .chain((0..no).map(Role::Output)),
    );
    list("EventIndicator", &mut (0..events).map(Role::Event));
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

/// The XML declaration, the root element's opening and the interface elements, which both
/// versions write alike but for their attributes: `identity` (the GUID or the token) after
/// the model's name, `more` at the end; `me` and `cs` those of the `ModelExchange` and
/// `CoSimulation` elements after `modelIdentifier`.
#[allow(clippy::too_many_arguments)]
fn opening(
    x: &mut String,
    ss: &StateSpace,
    kind: Kind,
    version: &str,
    identity: &str,
    more: &str,
    me: &str,
    cs: &str,
) {
    let id = identifier(&ss.name);
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="{version}" modelName="{}" {identity} description="{}" generationTool="shhs {}" variableNamingConvention="flat"{}>"#,
        esc(&ss.name),
        esc(&format!("bond graph model {} compiled by shhs", ss.name)),
        env!("CARGO_PKG_VERSION"),
        if more.is_empty() {
            String::new()
        } else {
            format!(" {more}")
        },
    );
    if kind.me() {
        let _ = writeln!(x, r#"  <ModelExchange modelIdentifier="{id}" {me}/>"#);
    }
    if kind.cs() {
        let _ = writeln!(x, r#"  <CoSimulation modelIdentifier="{id}" {cs}/>"#);
    }
}

/// The name of event indicator `k` (FMI 3.0): brackets, which no name of a model has.
pub fn event_name(k: usize) -> String {
    format!("eventIndicator[{}]", k + 1)
}

fn unit_attr(v: &Variable) -> String {
    (v.unit.as_ref())
        .map(|u| format!(r#" unit="{}""#, esc(u)))
        .unwrap_or_default()
}

fn description_attr(v: &Variable) -> String {
    if v.description.is_empty() {
        String::new()
    } else {
        format!(r#" description="{}""#, esc(&v.description))
    }
}

/// `<UnitDefinitions>`, the same in both versions: one definition per unit name, in the
/// order first used.
/// `first`: units to define whether a variable uses them or not.
fn unit_definitions(x: &mut String, first: &[(&str, Dim)], vars: &[Variable]) {
    let mut units: Vec<(&str, Dim)> = first.to_vec();
    for v in vars {
        if let Some(u) = &v.unit {
            if !units.iter().any(|(n, _)| n == u) {
                units.push((u, v.dim));
            }
        }
    }
    if units.is_empty() {
        return;
    }
    let _ = writeln!(x, "  <UnitDefinitions>");
    for (name, dim) in &units {
        let _ = write!(x, r#"    <Unit name="{}"><BaseUnit"#, esc(name));
        for (k, sym) in ["m", "kg", "s", "A", "K", "mol", "cd", "rad"]
            .iter()
            .enumerate()
        {
            // The radian is one (SI): only a unit that writes it counts it.
            if dim.0[k] != 0 && (k < 7 || name.contains("rad")) {
                let _ = write!(x, r#" {sym}="{}""#, dim.0[k]);
            }
        }
        let _ = write!(x, "/>");
        for (d, f) in display_units(name) {
            let _ = write!(
                x,
                r#"<DisplayUnit name="{}" factor="{}"/>"#,
                esc(d),
                num(*f)
            );
        }
        let _ = writeln!(x, "</Unit>");
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
}

fn default_experiment(x: &mut String, e: &Experiment) {
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0" stopTime="{}" tolerance="{}" stepSize="{}"/>"#,
        num(e.stop),
        num(e.tolerance),
        num(e.step)
    );
}

/// A number as XML reads it back exactly.
fn num(v: f64) -> String {
    let s = fmt_num(v);
    if v.is_finite() {
        s
    } else {
        "0".into()
    }
}

/// Text for an XML attribute.
fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 => {
                let _ = write!(o, "&#{};", c as u32);
            }
            c => o.push(c),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_references_and_roles_are_one_map() {
        let l = Layout {
            params: 3,
            states: 2,
            outputs: 4,
            events: 2,
        };
        let all = l.len() as u32 + 1 + 2;
        for vr in 0..all {
            assert_eq!(l.vr(l.role(vr).unwrap()), vr);
        }
        assert_eq!(l.role(all), None);
        assert_eq!(l.role(5), Some(Role::Derivative(0)));
        assert_eq!(l.role(l.len() as u32), Some(Role::Time));
        assert_eq!(l.role(l.len() as u32 + 2), Some(Role::Event(1)));
    }

    #[test]
    fn an_identifier_is_a_c_name() {
        assert_eq!(identifier("SeriesHybrid"), "SeriesHybrid");
        assert_eq!(identifier("2-masses"), "_2_masses");
    }

    #[test]
    fn attributes_are_escaped() {
        assert_eq!(esc(r#"a<b & "c""#), "a&lt;b &amp; &quot;c&quot;");
    }
}
