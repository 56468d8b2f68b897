// Ad-hoc: time the phases of the front end on a generated ladder.
use shhs_compiler::{check, MemoryLoader, Overrides};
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
    for n in [1000, 10000] {
        let text = ladder(n);
        let t = Instant::now();
        use shhs_grammar::{Parser, Rule, ShhsParser};
        let p = ShhsParser::parse(Rule::file, &text).unwrap();
        let c = p.flatten().count();
        let t_pest = t.elapsed();
        let t = Instant::now();
        let f = shhs_compiler::syntax::parse_file(&text, shhs_compiler::source::FileId(0)).unwrap();
        let t_ast = t.elapsed();
        let loader = MemoryLoader::default().with("l.shhs", &text);
        let t = Instant::now();
        let r = check("l.shhs", &loader, &Overrides::default())
            .ok()
            .unwrap();
        let t_all = t.elapsed();
        println!("n={n} pairs={c} pest={t_pest:?} parse+lower={t_ast:?} check={t_all:?} elements={} comps={}", r.graph.elements.len(), f.components.len());
    }
}
