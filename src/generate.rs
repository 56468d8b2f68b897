//! Models generated for scale tests and benchmarks.

/// An RC ladder with `n` elements (C and R alternating), each on its own junction.
pub fn ladder(n: usize) -> String {
    let mut s = String::from("model Ladder {\n    param R = 1 ohm\n    param C = 1 mF\n");
    s.push_str(
        "    element src: Se(electrical, effort = 1 V)\n    junction j0: 1\n    bond src -> j0\n",
    );
    for k in 0..n / 2 {
        let (a, b) = (format!("j{}", 2 * k), format!("j{}", 2 * k + 1));
        let c = format!("j{}", 2 * k + 2);
        s.push_str(&format!(
            "    element r{k}: R(r = R)\n    junction {b}: 0\n    element c{k}: C(c = C)\n    junction {c}: 1\n    bond {a} -> r{k}\n    bond {a} -> {b} -> c{k}\n    bond {b} -> {c}\n"
        ));
    }
    let last = format!("j{}", 2 * (n / 2));
    s.push_str(&format!(
        "    element end: R(r = R)\n    bond {last} -> end\n}}\n"
    ));
    s
}

/// A model of `n` instances of one component in a chain: a flow source, `n` stages
/// (each a resistance into a node with a compliance on it), a resistance to tank. Its
/// size grows as `n` (3 elements, 4 bonds a stage); what compiles it should too.
pub fn chain(n: usize) -> String {
    let mut s = String::from(
        "component Stage {\n    port a: hydraulic\n    port b: hydraulic\n    junction n: 0\n    element r: R(hydraulic, through, r = 1e9 Pa*s/m^3)\n    element c: C(hydraulic, c = 1e-12 m^3/Pa)\n    bond a -> r -> n -> b\n    bond n -> c\n}\n",
    );
    s.push_str("model Chain {\n    element src: Sf(hydraulic, flow = 1e-4 m^3/s)\n    element sink: R(hydraulic, r = 1e9 Pa*s/m^3)\n");
    for k in 0..n {
        s.push_str(&format!("    s{k} = Stage()\n"));
    }
    s.push_str("    bond src -> s0.a\n");
    for k in 1..n {
        s.push_str(&format!("    bond s{}.b -> s{k}.a\n", k - 1));
    }
    s.push_str(&format!(
        "    bond s{}.b -> sink\n    output p_end = s{}.n.e\n}}\n",
        n.saturating_sub(1),
        n.saturating_sub(1)
    ));
    s
}
