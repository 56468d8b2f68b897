//! Solving the algebraic unknowns: blocks by strongly connected components, small linear
//! blocks symbolically, the rest left to the run-time Newton iteration.

use super::build::{Builder, UnkOrigin};
use super::*;
use rustc_hash::FxHashMap as HashMap;

/// Linear blocks up to this size are solved symbolically; larger ones at run time.
const SYMBOLIC_LIMIT: usize = 4;

impl Builder<'_> {
    pub(super) fn finish(mut self) -> StateSpace {
        let n = self.unknowns.len();
        let residual: Vec<Id> = self
            .unknowns
            .iter()
            .map(|u| u.residual.expect("every unknown has a residual"))
            .collect();
        let blocks = components(&self.dag, &residual);

        let mut subst: HashMap<Node, Id> = HashMap::default();
        // (unknowns, linear, jumps)
        let mut numeric: Vec<(Vec<u32>, bool, bool)> = Vec::new();
        let mut solution: Vec<Option<LoopSolution>> = vec![None; n];
        let mut current = residual.clone();
        for block in blocks {
            // Earlier symbolic solutions go in first.
            let roots: Vec<Id> = block.iter().map(|&u| current[u as usize]).collect();
            let m = self.dag.substitute(&roots, &subst);
            for (&u, r) in block.iter().zip(&roots) {
                current[u as usize] = m[r];
            }
            let res: Vec<Id> = block.iter().map(|&u| current[u as usize]).collect();
            let in_block = |n: Node| matches!(n, Node::Unknown(u) if block.contains(&u));
            // Decided by structure: a Jacobian free of z also comes from sign(z) or step(z).
            let linear = self.dag.affine_in(&res, in_block);
            // The backward evaluation's demand is always solved at run time, where its
            // range holds: solved here, a demand that enters linearly left its range
            // without a word (−0.838 against a minimum of −0.8, and no shortfall).
            let demand = block
                .iter()
                .any(|&u| matches!(self.unknowns[u as usize].origin, UnkOrigin::Demand(_)));
            let solved = if linear && !demand && block.len() <= SYMBOLIC_LIMIT {
                let jac: Vec<Vec<Id>> = {
                    let cols: Vec<Vec<Id>> = block
                        .iter()
                        .map(|&u| self.dag.derivative(&res, Node::Unknown(u)))
                        .collect();
                    (0..block.len())
                        .map(|i| cols.iter().map(|c| c[i]).collect())
                        .collect()
                };
                // r(z) = J z + r(0) = 0  ⇒  J z = -r(0).
                let zero: HashMap<Node, Id> = block
                    .iter()
                    .map(|&u| (Node::Unknown(u), self.dag.num(0.0)))
                    .collect();
                let m0 = self.dag.substitute(&res, &zero);
                let rhs: Vec<Id> = res.iter().map(|r| self.dag.neg(m0[r])).collect();
                gauss(&mut self.dag, jac, rhs)
            } else {
                None
            };
            match solved {
                Some(z) => {
                    for (&u, z) in block.iter().zip(z) {
                        subst.insert(Node::Unknown(u), z);
                        solution[u as usize] = Some(LoopSolution::Symbolic);
                    }
                }
                None => {
                    let block = self.peel(block, &mut current, &mut subst, &mut solution);
                    let res: Vec<Id> = block.iter().map(|&u| current[u as usize]).collect();
                    let in_block = |n: Node| matches!(n, Node::Unknown(u) if block.contains(&u));
                    let linear = self.dag.affine_in(&res, in_block);
                    let jumps = self.dag.jumps_in(&res, in_block);
                    for &u in &block {
                        solution[u as usize] = Some(LoopSolution::Newton { linear });
                    }
                    numeric.push((block, linear, jumps));
                }
            }
        }

        // Everything else, with the symbolic solutions in.
        let mut roots: Vec<Id> = self.dxdt.clone();
        roots.extend(self.outputs.iter().map(|o| o.value));
        roots.extend(self.eliminated.iter().flat_map(|e| [e.effort, e.flow]));
        roots.extend(
            numeric
                .iter()
                .flat_map(|(b, ..)| b.iter().map(|&u| current[u as usize])),
        );
        let m = self.dag.substitute(&roots, &subst);

        // Renumber the run-time unknowns 0..k in solve order.
        let mut renumber: HashMap<Node, Id> = HashMap::default();
        let mut unknowns = Vec::new();
        let mut blocks = Vec::new();
        let mut order: Vec<u32> = Vec::new();
        for (b, linear, jumps) in &numeric {
            let mut ids = Vec::new();
            for &u in b {
                let k = order.len() as u32;
                order.push(u);
                ids.push(k);
                let info = &self.unknowns[u as usize];
                let leaf = self.dag.leaf(
                    Node::Unknown(1_000_000_000 + k),
                    info.dim.unwrap_or(Dim::NONE),
                );
                renumber.insert(Node::Unknown(u), leaf);
            }
            blocks.push(Block {
                unknowns: ids,
                linear: *linear,
                jumps: *jumps,
            });
        }
        let roots2: Vec<Id> = roots.iter().map(|r| m[r]).collect();
        let m2 = self.dag.substitute(&roots2, &renumber);
        // Second pass: the temporary indices to their final ones.
        let mut fin: HashMap<Node, Id> = HashMap::default();
        for (k, &u) in order.iter().enumerate() {
            let dim = self.unknowns[u as usize].dim;
            let leaf = self.dag.fresh_unknown(k as u32, dim);
            fin.insert(Node::Unknown(1_000_000_000 + k as u32), leaf);
        }
        let roots3: Vec<Id> = roots2.iter().map(|r| m2[r]).collect();
        let m3 = self.dag.substitute(&roots3, &fin);
        let map = |id: Id| m3[&m2[&m[&id]]];

        let demand = (order.iter())
            .position(|&u| matches!(self.unknowns[u as usize].origin, UnkOrigin::Demand(_)))
            .map(|k| k as u32);
        let dxdt: Vec<Id> = self.dxdt.iter().map(|&d| map(d)).collect();
        let outputs: Vec<OutputInfo> = self
            .outputs
            .iter()
            .map(|o| OutputInfo {
                name: o.name.clone(),
                value: map(o.value),
                dim: o.dim,
            })
            .collect();
        let eliminated: Vec<EliminatedInfo> = self
            .eliminated
            .iter()
            .map(|e| EliminatedInfo {
                element: e.element,
                coupled: e.coupled.clone(),
                effort: map(e.effort),
                flow: map(e.flow),
            })
            .collect();
        for &u in &order {
            let info = &self.unknowns[u as usize];
            unknowns.push(UnknownInfo {
                name: info.name.clone(),
                dim: info.dim,
                residual: map(current[u as usize]),
                held: match info.origin {
                    UnkOrigin::Steady(element) => Some(element),
                    _ => None,
                },
            });
        }

        // Loops for the listing: the torn and inverted variables of one block together.
        let mut loops: Vec<LoopInfo> = Vec::new();
        let mut block_of = vec![usize::MAX; n];
        for (bi, b) in components(&self.dag, &residual).iter().enumerate() {
            for &u in b {
                block_of[u as usize] = bi;
            }
        }
        // A block is Newton's if any of its unknowns is left to the iteration.
        let mut newton_block = vec![false; n.max(1)];
        for (u, s) in solution.iter().enumerate() {
            if matches!(s, Some(LoopSolution::Newton { .. })) {
                newton_block[block_of[u]] = true;
            }
        }
        let mut seen: Vec<usize> = Vec::new();
        for (u, x) in self.unknowns.iter().enumerate() {
            let elements: Vec<String> = match x.origin {
                UnkOrigin::Loop(k) => self.loops[k].1.clone(),
                UnkOrigin::Inverse(r) | UnkOrigin::Steady(r) | UnkOrigin::Demand(r) => {
                    vec![self.g.elements[r as usize].name.clone()]
                }
                UnkOrigin::Derivative(_) => continue,
            };
            let solution = solution[u].clone().expect("every unknown is solved");
            // Peeled out of a Newton block: explicit, but the loop is still Newton's.
            let peeled = solution == LoopSolution::Symbolic && newton_block[block_of[u]];
            match seen.iter().position(|&b| b == block_of[u]) {
                Some(i) => {
                    if solution != LoopSolution::Symbolic {
                        loops[i].solution = solution;
                    }
                    loops[i].explicit += peeled as usize;
                    loops[i].torn.push(x.name.clone());
                    loops[i].elements.extend(elements);
                    loops[i].elements.sort();
                    loops[i].elements.dedup();
                }
                None => {
                    seen.push(block_of[u]);
                    let mut elements = elements;
                    elements.sort();
                    loops.push(LoopInfo {
                        torn: vec![x.name.clone()],
                        elements,
                        solution,
                        explicit: peeled as usize,
                    });
                }
            }
        }

        StateSpace {
            name: self.g.name.clone(),
            graph: self.g.clone(),
            causality: self.c,
            dag: self.dag,
            params: self.params,
            inputs: self.inputs,
            states: self.states,
            dxdt,
            unknowns,
            blocks,
            outputs,
            loops,
            eliminated,
            quasi_static: self.quasi,
            demand,
        }
    }
}

impl Builder<'_> {
    /// Tear a block that Newton must solve down to what it must: an unknown whose own
    /// residual is `c·z + h` with c a non-zero constant and h free of z (a torn variable
    /// that another simply equals, a flow that a valve law gives outright) is solved for
    /// and substituted into the rest, repeatedly. The four-way junction of the series
    /// hybrid goes from five Newton unknowns to three. Failing that, another block
    /// residual of that form in z serves (a quasi-static storage's flow balance gives the
    /// flow of the hose it feeds): z is solved from it, and the unknown that residual
    /// belonged to takes z's own residual instead. Returns the unknowns left.
    fn peel(
        &mut self,
        mut block: Vec<u32>,
        current: &mut [Id],
        subst: &mut HashMap<Node, Id>,
        solution: &mut [Option<LoopSolution>],
    ) -> Vec<u32> {
        loop {
            let solvable = |dag: &mut Dag, r: Id, u: u32| {
                if !dag.affine_in(&[r], |n| n == Node::Unknown(u)) {
                    return false;
                }
                let d = dag.derivative(&[r], Node::Unknown(u))[0];
                dag.constant(d).is_some_and(|c| c != 0.0 && c.is_finite())
            };
            // The backward evaluation's demand keeps its own residual (the effort its
            // source still has to give, read as the shortfall) and stays in the
            // iteration, which brackets it when the powertrain saturates.
            let demand: Vec<u32> = (block.iter().copied())
                .filter(|&u| matches!(self.unknowns[u as usize].origin, UnkOrigin::Demand(_)))
                .collect();
            // (the residual's owner, the unknown solved from it)
            let mut found = None;
            for &u in block.iter().filter(|u| !demand.contains(u)) {
                if solvable(&mut self.dag, current[u as usize], u) {
                    found = Some((u, u));
                    break;
                }
            }
            if found.is_none() {
                'pairs: for &v in block.iter().filter(|u| !demand.contains(u)) {
                    for &u in block.iter().filter(|u| !demand.contains(u)) {
                        if u != v && solvable(&mut self.dag, current[v as usize], u) {
                            found = Some((v, u));
                            break 'pairs;
                        }
                    }
                }
            }
            let Some((owner, u)) = found else {
                return block;
            };
            if block.len() == 1 {
                return block; // a single equation is solved as well by Newton's first step
            }
            let r = current[owner as usize];
            // The owner keeps a residual: the one u leaves behind.
            current[owner as usize] = current[u as usize];
            block.retain(|&w| w != u);
            let d = self.dag.derivative(&[r], Node::Unknown(u))[0];
            let c = self.dag.constant(d).unwrap_or(1.0);
            // z = −(r with z = 0)/c.
            let zero: HashMap<Node, Id> = [(Node::Unknown(u), self.dag.num(0.0))]
                .into_iter()
                .collect();
            let h = self.dag.substitute(&[r], &zero)[&r];
            let k = self.dag.num(-1.0 / c);
            let z = self.dag.mul(k, h);
            let one: HashMap<Node, Id> = [(Node::Unknown(u), z)].into_iter().collect();
            let rest: Vec<Id> = block.iter().map(|&v| current[v as usize]).collect();
            let m = self.dag.substitute(&rest, &one);
            for (&v, r) in block.iter().zip(&rest) {
                current[v as usize] = m[r];
            }
            // Earlier substitutions may mention u: close them over its solution.
            let keys: Vec<Node> = subst.keys().copied().collect();
            let vals: Vec<Id> = keys.iter().map(|k| subst[k]).collect();
            let mv = self.dag.substitute(&vals, &one);
            for (k, v) in keys.iter().zip(&vals) {
                subst.insert(*k, mv[v]);
            }
            subst.insert(Node::Unknown(u), z);
            solution[u as usize] = Some(LoopSolution::Symbolic);
        }
    }
}

/// Blocks of unknowns that must be solved together, dependencies first (Tarjan).
fn components(dag: &Dag, residual: &[Id]) -> Vec<Vec<u32>> {
    let n = residual.len();
    let deps: Vec<Vec<u32>> = residual
        .iter()
        .map(|&r| {
            let mut d: Vec<u32> = dag
                .reachable(&[r])
                .into_iter()
                .filter_map(|id| {
                    if let Node::Unknown(u) = dag.node(id) {
                        Some(u)
                    } else {
                        None
                    }
                })
                .collect();
            d.sort();
            d
        })
        .collect();
    struct T<'a> {
        deps: &'a [Vec<u32>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<u32>,
        next: usize,
        out: Vec<Vec<u32>>,
    }
    fn visit(t: &mut T, v: u32) {
        t.index[v as usize] = Some(t.next);
        t.low[v as usize] = t.next;
        t.next += 1;
        t.stack.push(v);
        t.on[v as usize] = true;
        for &w in &t.deps[v as usize] {
            match t.index[w as usize] {
                None => {
                    visit(t, w);
                    t.low[v as usize] = t.low[v as usize].min(t.low[w as usize]);
                }
                Some(i) if t.on[w as usize] => t.low[v as usize] = t.low[v as usize].min(i),
                _ => {}
            }
        }
        if Some(t.low[v as usize]) == t.index[v as usize] {
            let mut c = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on[w as usize] = false;
                c.push(w);
                if w == v {
                    break;
                }
            }
            c.sort();
            t.out.push(c);
        }
    }
    let mut t = T {
        deps: &deps,
        index: vec![None; n],
        low: vec![0; n],
        on: vec![false; n],
        stack: Vec::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in 0..n as u32 {
        if t.index[v as usize].is_none() {
            visit(&mut t, v);
        }
    }
    t.out
}

/// Solve `a z = b` symbolically by Gaussian elimination; `None` if no pivot is found.
fn gauss(dag: &mut Dag, mut a: Vec<Vec<Id>>, mut b: Vec<Id>) -> Option<Vec<Id>> {
    let n = b.len();
    for col in 0..n {
        // A constant pivot is safest; otherwise any that is not the constant zero.
        let pivot = (col..n)
            .find(|&r| dag.constant(a[r][col]).is_some_and(|v| v != 0.0))
            .or_else(|| (col..n).find(|&r| dag.constant(a[r][col]) != Some(0.0)))?;
        a.swap(col, pivot);
        b.swap(col, pivot);
        for r in col + 1..n {
            if dag.constant(a[r][col]) == Some(0.0) {
                continue;
            }
            let factor = dag.div(a[r][col], a[col][col]);
            for k in col..n {
                let t = dag.mul(factor, a[col][k]);
                a[r][k] = dag.sub(a[r][k], t);
            }
            let t = dag.mul(factor, b[col]);
            b[r] = dag.sub(b[r], t);
        }
    }
    let mut z = vec![0; n];
    for r in (0..n).rev() {
        let mut acc = b[r];
        for k in r + 1..n {
            let t = dag.mul(a[r][k], z[k]);
            acc = dag.sub(acc, t);
        }
        z[r] = dag.div(acc, a[r][r]);
    }
    Some(z)
}
