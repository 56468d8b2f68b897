//! Connection: join bonds through ports, expand `through` elements, check how many bonds
//! each element has, and infer the domain of every bond.

use super::*;
use crate::graph::Bond;

impl<'a> Resolver<'a> {
    pub(super) fn connect(&mut self) {
        for end in std::mem::take(&mut self.broken_ends) {
            self.taint(end);
        }
        let through_ports = self.join_ports();
        self.expand_through();
        self.check_arity();
        self.infer_domains(&through_ports);
    }

    /// Check every port is bonded once inside and once outside, with power passing through,
    /// then contract the chains of raw bonds into final bonds. Returns, per final bond, the
    /// ports it passes through (for domain inference).
    fn join_ports(&mut self) -> Vec<Vec<u32>> {
        let mut port_in: Vec<Option<u32>> = vec![None; self.ports.len()];
        let mut port_out: Vec<Option<u32>> = vec![None; self.ports.len()];
        for p in 0..self.ports.len() {
            let port = PortView {
                name: self.ports[p].name.clone(),
                span: self.ports[p].span,
            };
            let o = &self.scopes[self.ports[p].owner];
            let owner = OwnerView {
                component: o.component.clone(),
                prefix: o.prefix.clone(),
                instance_span: o.instance_span,
            };
            let short = port
                .name
                .rsplit('.')
                .next()
                .unwrap_or(&port.name)
                .to_string();
            let (inside, outside) = (self.ports[p].inside.clone(), self.ports[p].outside.clone());
            if self.ports[p].tainted {
                continue; // its error is reported where it began
            }
            let mut ok = true;
            if inside.is_empty() {
                self.error(
                    Diagnostic::new(
                        Code::UnconnectedPort,
                        format!(
                            "port `{short}` of `{}` is not bonded to anything inside it",
                            owner.component
                        ),
                    )
                    .label(port.span, "declared here")
                    .help(format!(
                        "add a bond inside the component, e.g. `bond {short} -> j`"
                    )),
                );
                ok = false;
            }
            if outside.is_empty() {
                let mut d = Diagnostic::new(
                    Code::UnconnectedPort,
                    format!("port `{}` is not connected", port.name),
                );
                if let Some(s) = owner.instance_span {
                    d = d.label(
                        s,
                        format!(
                            "`{}` is used here without a bond to `{}`",
                            owner.prefix, port.name
                        ),
                    );
                }
                d = d
                    .label(port.span, "the port")
                    .help(format!("add a bond such as `bond x -> {}`", port.name));
                self.error(d);
                ok = false;
            }
            for (side, list) in [("inside its component", &inside), ("outside", &outside)] {
                if list.len() > 1 {
                    let mut d = Diagnostic::new(
                        Code::PortConnectedTwice,
                        format!("port `{}` is bonded {} times {side}", port.name, list.len()),
                    );
                    for (k, b) in list.iter().enumerate() {
                        let text = if k == 0 { "first bond" } else { "another bond" };
                        d = d.label(self.raw_bonds[*b as usize].span, text);
                    }
                    d = d.help("a port joins exactly one bond inside to one outside; to branch, bond the port to a junction");
                    self.error(d);
                    ok = false;
                }
            }
            if !ok {
                self.taint(End::Port(p as u32));
                continue;
            }
            let (bi, bo) = (inside[0], outside[0]);
            let here = End::Port(p as u32);
            let into = |b: &RawBond| b.to == here;
            let (ri, ro) = (&self.raw_bonds[bi as usize], &self.raw_bonds[bo as usize]);
            match (into(ri), into(ro)) {
                (true, false) => {
                    port_in[p] = Some(bi);
                    port_out[p] = Some(bo);
                }
                (false, true) => {
                    port_in[p] = Some(bo);
                    port_out[p] = Some(bi);
                }
                (both_in, _) => {
                    let way = if both_in { "into" } else { "out of" };
                    self.error(
                        Diagnostic::new(
                            Code::PortDirection,
                            format!("power flows {way} port `{}` from both sides", self.ports[p].name),
                        )
                        .label(self.raw_bonds[bo as usize].span, "the bond outside")
                        .label(self.raw_bonds[bi as usize].span, "the bond inside")
                        .help("a bond's half-arrow is its sign convention: turn one of the two around (`->` ↔ `<-`)"),
                    );
                    self.taint(End::Port(p as u32));
                }
            }
        }

        // Contract chains node → port → … → port → node into one bond each.
        let mut through = Vec::new();
        for start in 0..self.raw_bonds.len() {
            let End::Node(from) = self.raw_bonds[start].from else {
                continue;
            };
            let mut cur = start;
            let mut depth = self.raw_bonds[start].depth;
            let mut span = self.raw_bonds[start].span;
            let mut ports = Vec::new();
            let mut steps = 0;
            let to = loop {
                match self.raw_bonds[cur].to {
                    End::Node(n) => break Some(n),
                    End::Port(p) => {
                        ports.push(p);
                        steps += 1;
                        match port_out[p as usize] {
                            Some(next) if steps <= self.raw_bonds.len() => cur = next as usize,
                            _ => break None,
                        }
                        let rb = &self.raw_bonds[cur];
                        if rb.depth < depth {
                            depth = rb.depth;
                            span = rb.span;
                        }
                    }
                }
            };
            let Some(to) = to else { continue };
            if from == to {
                self.error(
                    Diagnostic::new(
                        Code::Arity,
                        format!(
                            "a bond from `{}` to itself, through ports",
                            self.elements[from as usize].name
                        ),
                    )
                    .label(span, "joins an element to itself"),
                );
                continue;
            }
            let id = self.bonds.len() as u32;
            for &p in &ports {
                self.ports[p as usize].bond = Some(id);
            }
            // Placeholder domain; `infer_domains` sets the real one.
            self.bonds.push(Bond {
                from,
                to,
                domain: Domain::Hydraulic,
                span,
            });
            self.elements[from as usize].bonds.push(id);
            self.elements[to as usize].bonds.push(id);
            through.push(ports);
        }
        through
    }

    /// `R(through)`: an element between two nodes becomes a 1-junction with the element on it.
    fn expand_through(&mut self) {
        for e in 0..self.elements.len() {
            let el = &self.elements[e];
            if !el.through {
                continue;
            }
            if !(el.kind.is_resistor() || el.kind.is_storage()) {
                let span = el.span;
                let kind = el.kind.name_as(el.modulated);
                self.error(
                    Diagnostic::new(
                        Code::BadArgument,
                        format!("`through` applies to R, MR, C and I, not {kind}"),
                    )
                    .label(span, "here"),
                );
                continue;
            }
            let ins = el
                .bonds
                .iter()
                .filter(|&&b| self.bonds[b as usize].to == e as u32)
                .count();
            if el.bonds.len() != 2 || ins != 1 {
                self.error(
                    Diagnostic::new(
                        Code::Arity,
                        format!(
                            "`{}` is a `through` element: it needs one bond in and one bond out",
                            el.name
                        ),
                    )
                    .label(
                        el.span,
                        format!("has {} bonds, {ins} of them in", el.bonds.len()),
                    ),
                );
                continue;
            }
            let j = self.elements.len() as u32;
            let (name, scope, span, domain) =
                (format!("{}.j", el.name), el.scope, el.span, el.domain);
            let old = std::mem::take(&mut self.elements[e].bonds);
            for &b in &old {
                let bond = &mut self.bonds[b as usize];
                if bond.from == e as u32 {
                    bond.from = j;
                } else {
                    bond.to = j;
                }
            }
            let nb = self.bonds.len() as u32;
            self.bonds.push(Bond {
                from: j,
                to: e as u32,
                domain: Domain::Hydraulic,
                span,
            });
            self.elements[e].bonds = vec![nb];
            let mut jb = old;
            jb.push(nb);
            self.elements.push(ElementSlot {
                name,
                kind: Kind::One,
                modulated: false,
                decl: None,
                scope,
                span,
                bonds: jb,
                domain,
                through: false,
                initial: None,
                law: None,
                name_span: span,
                instance: self.elements[e].instance,
                tainted: false,
            });
        }
    }

    fn check_arity(&mut self) {
        for e in 0..self.elements.len() {
            let el = &self.elements[e];
            let n = el.bonds.len();
            let ins = el
                .bonds
                .iter()
                .filter(|&&b| self.bonds[b as usize].to == e as u32)
                .count();
            let (kind, written) = (el.kind, el.kind.name_as(el.modulated));
            let (name, span) = (el.name.clone(), el.name_span);
            if (el.through && n != 1) || el.tainted {
                continue; // reported already
            }
            let problem = if kind.is_junction() {
                (n < 2).then(|| {
                    format!(
                        "junction `{name}` has {n} bond{}; a junction joins two or more",
                        plural(n)
                    )
                })
            } else if kind.is_two_port() {
                if n != 2 {
                    Some(format!(
                        "{} `{name}` has {n} bond{}; it takes exactly two, one in and one out",
                        written,
                        plural(n)
                    ))
                } else if ins != 1 {
                    let way = if ins == 2 { "into" } else { "out of" };
                    Some(format!("both bonds of {} `{name}` point {way} it; power passes through a two-port: one bond in, one out", written))
                } else {
                    None
                }
            } else if n != 1 {
                Some(if n == 0 {
                    format!("{} `{name}` is not bonded to anything", written)
                } else {
                    format!(
                        "{} `{name}` has {n} bonds; it is a one-port and takes exactly one",
                        written
                    )
                })
            } else {
                None
            };
            if let Some(msg) = problem {
                self.elements[e].tainted = true;
                let mut d = Diagnostic::new(Code::Arity, msg).label(span, "declared here");
                for &b in &self.elements[e].bonds {
                    d = d.label(self.bonds[b as usize].span, "a bond");
                }
                if !kind.is_junction() && !kind.is_two_port() && n > 1 {
                    d = d.help("to join several bonds put a junction there; for an R or C between two nodes write `R(through, …)`");
                }
                self.error(d);
                continue;
            }
            if kind.is_two_port() {
                // Order the bonds [input, output].
                let el = &mut self.elements[e];
                if self.bonds[el.bonds[0] as usize].to != e as u32 {
                    el.bonds.swap(0, 1);
                }
            }
        }
    }

    /// Union-find over bonds: junctions and 1-ports share a domain across their bonds;
    /// declarations (ports, element flags) fix it. Conflicts name both declarations.
    fn infer_domains(&mut self, through_ports: &[Vec<u32>]) {
        let n = self.bonds.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        for el in &self.elements {
            if el.kind.is_junction() || el.through {
                for w in el.bonds.windows(2) {
                    let (a, b) = (
                        find(&mut parent, w[0] as usize),
                        find(&mut parent, w[1] as usize),
                    );
                    parent[a] = b;
                }
            }
        }
        // (bond, domain, span of the declaration, what it is)
        let mut fixes: Vec<(usize, Domain, Span, String)> = Vec::new();
        for (b, ports) in through_ports.iter().enumerate() {
            for &p in ports {
                let port = &self.ports[p as usize];
                if let Some(d) = port.domain {
                    fixes.push((b, d, port.span, format!("port `{}`", port.name)));
                }
            }
        }
        for el in &self.elements {
            let Some(decl) = el.decl else { continue };
            if el.kind.is_two_port() {
                let doms: Vec<&ast::Ident> =
                    decl.flags.iter().filter(|f| f.name != "through").collect();
                if doms.len() == 2 && el.bonds.len() == 2 {
                    for (k, f) in doms.iter().enumerate() {
                        if let Some(d) = Domain::from_name(&f.name) {
                            fixes.push((
                                el.bonds[k] as usize,
                                d,
                                f.span,
                                format!("side {} of `{}`", k + 1, el.name),
                            ));
                        }
                    }
                }
            } else if let (Some(d), Some(&b)) = (el.domain, el.bonds.first()) {
                let span = decl
                    .flags
                    .iter()
                    .find(|f| f.name == d.name())
                    .map_or(el.span, |f| f.span);
                fixes.push((b as usize, d, span, format!("`{}`", el.name)));
            }
        }
        let mut class_dom: BTreeMap<usize, (Domain, Span, String)> = BTreeMap::new();
        let mut reported: std::collections::BTreeSet<usize> = Default::default();
        // Classes touching an element already in error report nothing more.
        for el in &self.elements {
            if el.tainted {
                for &b in &el.bonds {
                    reported.insert(find(&mut parent, b as usize));
                }
            }
        }
        let mut conflicted: std::collections::BTreeSet<usize> = Default::default();
        for (b, d, span, what) in fixes {
            let c = find(&mut parent, b);
            match class_dom.get(&c) {
                None => {
                    class_dom.insert(c, (d, span, what));
                }
                Some((d0, s0, w0)) if *d0 != d => {
                    conflicted.insert(c);
                    if reported.insert(c) {
                        let msg = format!(
                            "domain mismatch: {w0} is {} but {what} is {}, and they are bonded together",
                            d0.name(),
                            d.name()
                        );
                        self.diags.push(
                            Diagnostic::new(Code::DomainMismatch, msg)
                                .label(span, format!("{} here", d.name()))
                                .label(*s0, format!("{} here", d0.name()))
                                .help("a bond carries one kind of power; put a transformer (TF) or gyrator (GY) between different domains"),
                        );
                    }
                }
                Some(_) => {}
            }
        }
        let mut known = vec![false; n];
        for b in 0..n {
            let c = find(&mut parent, b);
            match class_dom.get(&c) {
                Some(_) if conflicted.contains(&c) => {}
                Some((d, _, _)) => {
                    self.bonds[b].domain = *d;
                    known[b] = true;
                }
                None => {
                    if reported.insert(c) {
                        let bond = &self.bonds[b];
                        self.diags.push(
                            Diagnostic::new(
                                Code::DomainMismatch,
                                format!(
                                    "cannot tell the domain of the bond `{}` -> `{}`",
                                    self.elements[bond.from as usize].name,
                                    self.elements[bond.to as usize].name
                                ),
                            )
                            .label(bond.span, "hydraulic, rotational, translational or electrical?")
                            .help("declare it on an element next to it, e.g. `C(hydraulic, c = …)`, or on a port"),
                        );
                    }
                }
            }
        }
        self.bond_known = known;
        for el in &mut self.elements {
            el.domain = None;
            if !el.kind.is_two_port() {
                if let Some(&b) = el.bonds.first() {
                    if self.bond_known[b as usize] {
                        el.domain = Some(self.bonds[b as usize].domain);
                    }
                }
            }
        }
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

struct PortView {
    name: String,
    span: Span,
}

struct OwnerView {
    component: String,
    prefix: String,
    instance_span: Option<Span>,
}
