//! The pipeline's growth with the size of a model.

use shhs_compiler::{check, Overrides};

/// Text to state equations and their Jacobian grows linearly with the model (issue 16,
/// item 10: 250 / 500 / 1,000 / 2,000 instances took 0.12 / 0.67 / 3.4 / 8.3 s, each
/// state's derivative a pass over every node and the Jacobian's n² entries all stored).
/// Judged by what the stages build, which does not depend on the machine's load; the
/// time, native code included, is `cargo bench --bench frontend`'s (`compile_chain`, its
/// 10k/1k ratio).
#[test]
fn the_pipeline_scales_linearly_with_the_model() {
    use shhs_compiler::equations::derive;
    use shhs_compiler::MemoryLoader;
    let measure = |n: usize| {
        let text = shhs::generate::chain(n);
        let loader = MemoryLoader::default().with("chain.shhs", &text);
        let graph = check("chain.shhs", &loader, &Overrides::default())
            .unwrap_or_else(|f| panic!("{f:?}"))
            .graph;
        let mut ss = derive(&graph).unwrap_or_else(|_| panic!("derives"));
        let parts = ss.partials(&[]);
        let (nonzeros, nodes) = (parts.dfdx.nonzeros().count(), ss.dag.len());
        (ss.states.len(), nonzeros, nodes)
    };
    let (small, large) = (measure(500), measure(2_000));
    assert_eq!((small.0, large.0), (500, 2_000), "a state per stage");
    // A tridiagonal Jacobian: three entries a state, not n².
    assert!(
        large.1 <= 3 * large.0,
        "{} entries for {} states",
        large.1,
        large.0
    );
    let nodes = large.2 as f64 / small.2 as f64;
    assert!(nodes < 4.5, "the DAG grew {nodes:.2}× for 4× the model");
}
