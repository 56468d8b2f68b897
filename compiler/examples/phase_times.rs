// Ad-hoc scaling probe: front end and derivation times for RC ladders of growing size.
use shhs_compiler::{check, equations::derive, MemoryLoader, Overrides};
use std::time::Instant;
fn ladder(n: usize) -> String {
    let mut s = String::from("model Ladder {\n    param R = 1 ohm\n    param C = 1 mF\n");
    s.push_str(
        "    element src: Se(electrical, effort = 1 V)\n    junction j0: 1\n    bond src -> j0\n",
    );
    for k in 0..n / 2 {
        let (a, b) = (format!("j{}", 2 * k), format!("j{}", 2 * k + 1));
        let c = format!("j{}", 2 * k + 2);
        s.push_str(&format!("    element r{k}: R(r = R)\n    junction {b}: 0\n    element c{k}: C(c = C)\n    junction {c}: 1\n    bond {a} -> r{k}\n    bond {a} -> {b} -> c{k}\n    bond {b} -> {c}\n"));
    }
    let last = format!("j{}", 2 * (n / 2));
    s.push_str(&format!(
        "    element end: R(r = R)\n    bond {last} -> end\n}}\n"
    ));
    s
}
fn main() {
    for n in [1000, 10000, 20000, 40000] {
        let text = ladder(n);
        let loader = MemoryLoader::default().with("l.shhs", &text);
        let best = |f: &dyn Fn() -> usize| {
            (0..3)
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let t_check = best(&|| {
            check("l.shhs", &loader, &Overrides::default())
                .ok()
                .unwrap()
                .graph
                .elements
                .len()
        });
        let g = check("l.shhs", &loader, &Overrides::default())
            .ok()
            .unwrap()
            .graph;
        let t_derive = best(&|| derive(&g).ok().unwrap().dxdt.len());
        println!(
            "n={n:6} check {:8.2} ms ({:.2} us/el)  derive {:8.2} ms ({:.2} us/el)",
            t_check * 1e3,
            t_check * 1e6 / n as f64,
            t_derive * 1e3,
            t_derive * 1e6 / n as f64
        );
    }
}
