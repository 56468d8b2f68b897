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
