//! The expression DAG of the state equations: hash-consed (one node per distinct
//! expression), constant-folded and simplified as it is built, with an SI dimension per
//! node, and differentiated symbolically.
//!
//! Invariant: a node's children have smaller ids than the node. Walking ids upwards is a
//! topological order, so evaluation, differentiation and substitution are loops, not
//! recursions, however deep the model.

use crate::units::Dim;
use rustc_hash::FxHashMap as HashMap;
pub use shhs_runtime::map::Part;
use std::fmt;
use std::sync::Arc;

/// A node's index in its [`Dag`].
pub type Id = u32;

/// An operation of one operand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Un {
    /// −x.
    Neg,
    /// 1 if x is 0, else 0.
    Not,
    /// √x.
    Sqrt,
    /// |x|.
    Abs,
    /// eˣ.
    Exp,
    /// ln x.
    Ln,
    /// log₁₀ x.
    Log10,
    /// sin x.
    Sin,
    /// cos x.
    Cos,
    /// tan x.
    Tan,
    /// tanh x.
    Tanh,
    /// atan x.
    Atan,
    /// The language's `sign(x)`.
    Sign,
    /// The language's `step(x)`.
    Step,
}

/// An operation of two operands (comparisons and logic give 1 or 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Bin {
    /// a + b.
    Add,
    /// a · b.
    Mul,
    /// a / b.
    Div,
    /// aᵇ.
    Pow,
    /// The smaller.
    Min,
    /// The larger.
    Max,
    /// a < b.
    Lt,
    /// a ≤ b.
    Le,
    /// a = b.
    Eq,
    /// a ≠ b.
    Ne,
    /// Both not 0.
    And,
    /// Either not 0.
    Or,
    /// Map `0` (`Dag::maps`) or one of its partial derivatives at `(a, b)`; `b` is zero
    /// for a map of one variable.
    Map(u32, Part),
}

/// A map the DAG's `Bin::Map` nodes read: its data (shared with the generated code,
/// which is handed the address) and the dimensions of its value and axes.
#[derive(Clone, Debug)]
pub struct DagMap {
    /// Its name in the model.
    pub name: String,
    /// Its grid and values, SI.
    pub data: Arc<shhs_runtime::map::Map>,
    /// The dimension of its value.
    pub value: Dim,
    /// The dimension of its first axis.
    pub x: Dim,
    /// `None` for a map of one variable.
    pub y: Option<Dim>,
}

impl DagMap {
    fn dim(&self, part: Part) -> Dim {
        let y = self.y.unwrap_or(Dim::NONE);
        match part {
            Part::Value => self.value,
            Part::Dx => self.value.div(self.x),
            Part::Dy => self.value.div(y),
            Part::Dxy => self.value.div(self.x).div(y),
        }
    }
}

/// A leaf or an operation. Constants are stored by their bits so nodes can be hashed, and
/// with their dimension, so that `1 m/s` is not the number 1 and survives simplification.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Node {
    /// A number (its bits) and its dimension.
    Const(u64, Dim),
    /// Time.
    Time,
    /// An independent parameter (`StateSpace::params`).
    Param(u32),
    /// A state (`StateSpace::states`).
    State(u32),
    /// A table input's current value (`StateSpace::inputs`).
    Input(u32),
    /// An algebraic unknown solved at run time (`StateSpace::unknowns`).
    Unknown(u32),
    /// The flow of displacement source (`Sq`) element `i` while the equations are built;
    /// replaced by its rate before they leave `equations::build`.
    Rate(u32),
    /// An operation of one node.
    Un(Un, Id),
    /// An operation of two nodes.
    Bin(Bin, Id, Id),
    /// `if c then a else b`
    Select(Id, Id, Id),
}

/// The arena.
#[derive(Clone, Default)]
pub struct Dag {
    nodes: Vec<Node>,
    dims: Vec<Option<Dim>>,
    index: HashMap<Node, Id>,
    /// The maps `Bin::Map` nodes read.
    pub maps: Vec<DagMap>,
}

fn canon(v: f64) -> u64 {
    if v == 0.0 {
        0 // +0 and -0 are one node
    } else {
        v.to_bits()
    }
}

impl Dag {
    /// How many nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }
    /// Whether it holds no node.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
    /// The node `id`.
    pub fn node(&self, id: Id) -> Node {
        self.nodes[id as usize]
    }
    /// The SI dimension, `None` where any dimension fits (zero).
    pub fn dim(&self, id: Id) -> Option<Dim> {
        self.dims[id as usize]
    }
    /// Its value, if `id` is a constant.
    pub fn constant(&self, id: Id) -> Option<f64> {
        match self.nodes[id as usize] {
            Node::Const(b, _) => Some(f64::from_bits(b)),
            _ => None,
        }
    }
    /// Whether `id` is the dimensionless constant `v` (or zero, which has every unit).
    fn is(&self, id: Id, v: f64) -> bool {
        match self.nodes[id as usize] {
            Node::Const(b, d) => f64::from_bits(b) == v && (v == 0.0 || d.is_none()),
            _ => false,
        }
    }

    fn intern(&mut self, n: Node, dim: Option<Dim>) -> Id {
        if let Some(&id) = self.index.get(&n) {
            return id;
        }
        let id = self.nodes.len() as Id;
        self.nodes.push(n);
        self.dims.push(dim);
        self.index.insert(n, id);
        id
    }

    /// A dimensionless constant (zero fits every dimension).
    pub fn num(&mut self, v: f64) -> Id {
        let dim = if v == 0.0 { None } else { Some(Dim::NONE) };
        self.intern(Node::Const(canon(v), Dim::NONE), dim)
    }
    /// A constant with a unit. Zero is zero in every unit, so it is one node.
    pub fn num_dim(&mut self, v: f64, dim: Dim) -> Id {
        if v == 0.0 || dim.is_none() {
            return self.num(v);
        }
        self.intern(Node::Const(canon(v), dim), Some(dim))
    }
    /// A leaf of dimension `dim`.
    pub fn leaf(&mut self, n: Node, dim: Dim) -> Id {
        self.intern(n, Some(dim))
    }

    /// The leaf of run-time unknown `k`, with its dimension set anew (indices are reused
    /// when unknowns are renumbered).
    pub fn fresh_unknown(&mut self, k: u32, dim: Option<Dim>) -> Id {
        let id = self.intern(Node::Unknown(k), dim);
        self.dims[id as usize] = dim;
        id
    }

    /// op(a), folded when `a` is a constant.
    pub fn un(&mut self, op: Un, a: Id) -> Id {
        if let Some(x) = self.constant(a) {
            let dim = match op {
                Un::Neg | Un::Abs => self.dim(a),
                Un::Sqrt => self.dim(a).and_then(|d| d.sqrt()),
                _ => None,
            };
            return self.num_dim(eval_un(op, x), dim.unwrap_or(Dim::NONE));
        }
        match (op, self.node(a)) {
            (Un::Neg, Node::Un(Un::Neg, x)) => return x,
            (Un::Not, Node::Un(Un::Not, x)) => return x,
            (Un::Abs, Node::Un(Un::Abs, _)) => return a,
            _ => {}
        }
        let d = self.dim(a);
        let dim = match op {
            Un::Neg | Un::Abs => d,
            Un::Sqrt => d.and_then(|d| d.sqrt()),
            _ => Some(Dim::NONE),
        };
        self.intern(Node::Un(op, a), dim)
    }

    /// Map `m`'s `part` at `(x, y)` (`y` zero for a map of one variable).
    pub fn map(&mut self, m: u32, part: Part, x: Id, y: Id) -> Id {
        let map = &self.maps[m as usize];
        if map.y.is_none() && matches!(part, Part::Dy | Part::Dxy) {
            return self.num(0.0);
        }
        let dim = map.dim(part);
        if let (Some(a), Some(b)) = (self.constant(x), self.constant(y)) {
            let v = map.data.eval(part, a, b);
            return self.num_dim(v, dim);
        }
        self.intern(Node::Bin(Bin::Map(m, part), x, y), Some(dim))
    }

    /// The value of `a op b`, maps included.
    pub fn apply(&self, op: Bin, a: f64, b: f64) -> f64 {
        match op {
            Bin::Map(m, part) => self.maps[m as usize].data.eval(part, a, b),
            _ => eval_bin(op, a, b),
        }
    }

    /// a op b, folded and simplified where the operands allow.
    pub fn bin(&mut self, op: Bin, a: Id, b: Id) -> Id {
        if let Bin::Map(m, part) = op {
            return self.map(m, part, a, b);
        }
        if let (Some(x), Some(y)) = (self.constant(a), self.constant(b)) {
            let dim = self.bin_dim(op, a, b).unwrap_or(Dim::NONE);
            return self.num_dim(eval_bin(op, x, y), dim);
        }
        // Commutative operations keep their operands in id order, so `a+b` and `b+a` meet.
        let (a, b) = match op {
            Bin::Add | Bin::Mul | Bin::Min | Bin::Max | Bin::Eq | Bin::Ne | Bin::And | Bin::Or
                if b < a =>
            {
                (b, a)
            }
            _ => (a, b),
        };
        match op {
            Bin::Add => {
                if self.is(a, 0.0) {
                    return b;
                }
                if self.is(b, 0.0) {
                    return a;
                }
                if self.node(b) == Node::Un(Un::Neg, a) || self.node(a) == Node::Un(Un::Neg, b) {
                    return self.num(0.0);
                }
            }
            Bin::Mul => {
                if self.is(a, 0.0) || self.is(b, 0.0) {
                    return self.num(0.0);
                }
                if self.is(a, 1.0) {
                    return b;
                }
                if self.is(b, 1.0) {
                    return a;
                }
                if self.is(a, -1.0) {
                    return self.un(Un::Neg, b);
                }
                if self.is(b, -1.0) {
                    return self.un(Un::Neg, a);
                }
                // x · (1/y) = x / y.
                if let Node::Bin(Bin::Div, one, y) = self.node(b) {
                    if self.is(one, 1.0) {
                        return self.div(a, y);
                    }
                }
                if let Node::Bin(Bin::Div, one, y) = self.node(a) {
                    if self.is(one, 1.0) {
                        return self.div(b, y);
                    }
                }
                // Pull negations out: (-x)·y = -(x·y).
                if let Node::Un(Un::Neg, x) = self.node(a) {
                    let m = self.bin(Bin::Mul, x, b);
                    return self.un(Un::Neg, m);
                }
                if let Node::Un(Un::Neg, y) = self.node(b) {
                    let m = self.bin(Bin::Mul, a, y);
                    return self.un(Un::Neg, m);
                }
            }
            Bin::Div => {
                if self.is(a, 0.0) {
                    return self.num(0.0);
                }
                if self.is(b, 1.0) {
                    return a;
                }
                if a == b {
                    return self.num(1.0);
                }
                // x / (1/y) = x · y.
                if let Node::Bin(Bin::Div, one, y) = self.node(b) {
                    if self.is(one, 1.0) {
                        return self.mul(a, y);
                    }
                }
                if let Node::Un(Un::Neg, x) = self.node(a) {
                    let m = self.bin(Bin::Div, x, b);
                    return self.un(Un::Neg, m);
                }
            }
            Bin::Pow => {
                if self.is(b, 1.0) {
                    return a;
                }
                if self.is(b, 0.0) {
                    return self.num(1.0);
                }
            }
            Bin::Min | Bin::Max if a == b => return a,
            _ => {}
        }
        let dim = self.bin_dim(op, a, b);
        self.intern(Node::Bin(op, a, b), dim)
    }

    /// The dimension of `a op b`.
    fn bin_dim(&self, op: Bin, a: Id, b: Id) -> Option<Dim> {
        let (da, db) = (self.dim(a), self.dim(b));
        match op {
            Bin::Add | Bin::Min | Bin::Max => da.or(db),
            Bin::Mul => Some(da.unwrap_or(Dim::NONE).mul(db.unwrap_or(Dim::NONE))),
            Bin::Div => Some(da.unwrap_or(Dim::NONE).div(db.unwrap_or(Dim::NONE))),
            Bin::Pow => match (da, self.constant(b)) {
                (Some(d), Some(k)) if k.fract() == 0.0 && k.abs() < 64.0 => Some(d.powi(k as i32)),
                (Some(d), Some(k)) if (2.0 * k).fract() == 0.0 => {
                    d.sqrt().map(|r| r.powi((2.0 * k) as i32))
                }
                _ => Some(Dim::NONE),
            },
            _ => Some(Dim::NONE),
        }
    }

    /// `if c then a else b`, `c` when it is constant.
    pub fn select(&mut self, c: Id, a: Id, b: Id) -> Id {
        if let Some(x) = self.constant(c) {
            return if x != 0.0 { a } else { b };
        }
        if a == b {
            return a;
        }
        let dim = self.dim(a).or(self.dim(b));
        self.intern(Node::Select(c, a, b), dim)
    }

    /// a + b.
    pub fn add(&mut self, a: Id, b: Id) -> Id {
        self.bin(Bin::Add, a, b)
    }
    /// a − b.
    pub fn sub(&mut self, a: Id, b: Id) -> Id {
        let nb = self.un(Un::Neg, b);
        self.bin(Bin::Add, a, nb)
    }
    /// a · b.
    pub fn mul(&mut self, a: Id, b: Id) -> Id {
        self.bin(Bin::Mul, a, b)
    }
    /// a / b.
    pub fn div(&mut self, a: Id, b: Id) -> Id {
        self.bin(Bin::Div, a, b)
    }
    /// −a.
    pub fn neg(&mut self, a: Id) -> Id {
        self.un(Un::Neg, a)
    }
    /// `a` times ±1.
    pub fn signed(&mut self, sign: f64, a: Id) -> Id {
        if sign < 0.0 {
            self.neg(a)
        } else {
            a
        }
    }
    /// The sum of the terms (0 for none).
    pub fn sum(&mut self, terms: &[Id]) -> Id {
        let mut acc = self.num(0.0);
        for &t in terms {
            acc = self.add(acc, t);
        }
        acc
    }

    /// Whether `id` depends on any leaf that `pred` accepts.
    pub fn depends(&self, root: Id, pred: impl Fn(Node) -> bool) -> bool {
        let mut seen = vec![false; root as usize + 1];
        let mut stack = vec![root];
        while let Some(id) = stack.pop() {
            if seen[id as usize] {
                continue;
            }
            seen[id as usize] = true;
            let n = self.node(id);
            if pred(n) {
                return true;
            }
            match n {
                Node::Un(_, a) => stack.push(a),
                Node::Bin(_, a, b) => stack.extend([a, b]),
                Node::Select(c, a, b) => stack.extend([c, a, b]),
                _ => {}
            }
        }
        false
    }

    /// Whether every root is affine in the leaves `pred` accepts, decided by structure:
    /// sums, negations, products with one factor free of those leaves, quotients by a
    /// free denominator, and `if` with a free condition. Anything else that reaches such a
    /// leaf (`sign`, `abs`, `min`, a power, a comparison, a map) is not, even where its
    /// derivative happens not to depend on them: `sign(z)`'s derivative is zero, and
    /// evaluating it at z = 0 is what made a Coulomb friction vanish.
    pub fn affine_in(&self, roots: &[Id], pred: impl Fn(Node) -> bool) -> bool {
        let order = self.reachable(roots);
        // Per reachable node: (depends on the leaves, affine in them).
        let mut info: HashMap<Id, (bool, bool)> =
            HashMap::with_capacity_and_hasher(order.len(), Default::default());
        for id in order {
            let n = self.node(id);
            let get = |x: Id| info[&x];
            let (dep, aff) = match n {
                Node::Un(op, a) => {
                    let (d, af) = get(a);
                    (d, !d || (op == Un::Neg && af))
                }
                Node::Bin(op, a, b) => {
                    let ((da, fa), (db, fb)) = (get(a), get(b));
                    let dep = da || db;
                    let aff = match op {
                        _ if !dep => true,
                        Bin::Add => fa && fb,
                        Bin::Mul => (!da && fb) || (fa && !db),
                        Bin::Div => fa && !db,
                        _ => false,
                    };
                    (dep, aff)
                }
                Node::Select(c, a, b) => {
                    let ((dc, _), (da, fa), (db, fb)) = (get(c), get(a), get(b));
                    let dep = dc || da || db;
                    (dep, !dep || (!dc && fa && fb))
                }
                leaf => (pred(leaf), true),
            };
            info.insert(id, (dep, aff));
        }
        roots.iter().all(|r| info[r].1)
    }

    /// Whether a root jumps in the leaves `pred` accepts: `sign`, `step` or a comparison
    /// of an expression of them, anywhere below the roots.
    /// One pass in topological order, as `affine_in`.
    pub fn jumps_in(&self, roots: &[Id], pred: impl Fn(Node) -> bool) -> bool {
        let order = self.reachable(roots);
        // Per reachable node: whether it depends on the leaves.
        let mut dep: HashMap<Id, bool> =
            HashMap::with_capacity_and_hasher(order.len(), Default::default());
        for id in order {
            let get = |x: Id| dep[&x];
            let (d, jump) = match self.node(id) {
                Node::Un(op, a) => (get(a), matches!(op, Un::Sign | Un::Step) && get(a)),
                Node::Bin(op, a, b) => {
                    let d = get(a) || get(b);
                    (d, matches!(op, Bin::Lt | Bin::Le | Bin::Eq | Bin::Ne) && d)
                }
                Node::Select(c, a, b) => (get(c) || get(a) || get(b), false),
                leaf => (pred(leaf), false),
            };
            if jump {
                return true;
            }
            dep.insert(id, d);
        }
        false
    }

    /// Every node reachable from `roots`, in increasing (topological) order.
    pub fn reachable(&self, roots: &[Id]) -> Vec<Id> {
        let mut seen = vec![false; self.len()];
        let mut stack: Vec<Id> = roots.to_vec();
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut seen[id as usize], true) {
                continue;
            }
            let (kids, n) = self.children(id);
            stack.extend(&kids[..n]);
        }
        (0..self.len() as Id)
            .filter(|&i| seen[i as usize])
            .collect()
    }

    /// ∂root/∂leaf for each root, where `leaf` is a leaf node. One pass over the nodes
    /// reachable from the roots, in topological order.
    pub fn derivative(&mut self, roots: &[Id], leaf: Node) -> Vec<Id> {
        let order = self.reachable(roots);
        let mut d: HashMap<Id, Id> =
            HashMap::with_capacity_and_hasher(order.len(), Default::default());
        for id in order {
            let dv = self.derive_node(id, leaf, &d);
            d.insert(id, dv);
        }
        roots.iter().map(|r| d[r]).collect()
    }

    /// ∂root/∂leaf for every root and every leaf: one column per leaf, of (root index,
    /// derivative) for the roots that depend on the leaf (every other is zero). Each
    /// column is built over the leaf's forward cone alone (the nodes that depend on it),
    /// so a model whose states each touch a few equations costs time and memory linear in
    /// its size, where a pass over every node per leaf (`derivative`) costs its square.
    pub fn derivatives(&mut self, roots: &[Id], leaves: &[Node]) -> Vec<Vec<(u32, Id)>> {
        let zero = self.num(0.0);
        let order = self.reachable(roots);
        // Parents within the reachable part, by child.
        let mut parents: HashMap<Id, Vec<Id>> =
            HashMap::with_capacity_and_hasher(order.len(), Default::default());
        for &id in &order {
            let kids: &[Id] = match self.node(id) {
                Node::Un(_, a) => &[a],
                Node::Bin(_, a, b) => &[a, b],
                Node::Select(c, a, b) => &[c, a, b],
                _ => &[],
            };
            for &k in kids {
                parents.entry(k).or_default().push(id);
            }
        }
        let reach: HashMap<Id, ()> = order.iter().map(|&i| (i, ())).collect();
        // Which roots a node is (a node may be several).
        let mut root_at: HashMap<Id, Vec<u32>> = HashMap::default();
        for (k, &r) in roots.iter().enumerate() {
            root_at.entry(r).or_default().push(k as u32);
        }
        let mut columns = Vec::with_capacity(leaves.len());
        let mut seen: HashMap<Id, ()> = HashMap::default();
        for &leaf in leaves {
            let Some(&lid) = self.index.get(&leaf).filter(|id| reach.contains_key(id)) else {
                columns.push(Vec::new());
                continue;
            };
            // The cone, in id (topological) order.
            seen.clear();
            let mut stack = vec![lid];
            let mut cone = Vec::new();
            while let Some(id) = stack.pop() {
                if seen.insert(id, ()).is_some() {
                    continue;
                }
                cone.push(id);
                if let Some(ps) = parents.get(&id) {
                    stack.extend(ps.iter().copied());
                }
            }
            cone.sort_unstable();
            let mut d: HashMap<Id, Id> =
                HashMap::with_capacity_and_hasher(cone.len(), Default::default());
            let mut column = Vec::new();
            for id in cone {
                let dv = self.derive_node(id, leaf, &d);
                d.insert(id, dv);
                if dv != zero {
                    for &k in root_at.get(&id).map_or(&[][..], Vec::as_slice) {
                        column.push((k, dv));
                    }
                }
            }
            columns.push(column);
        }
        columns
    }

    fn derive_node(&mut self, id: Id, leaf: Node, d: &HashMap<Id, Id>) -> Id {
        let zero = self.num(0.0);
        let n = self.node(id);
        if n == leaf {
            return self.num(1.0);
        }
        // A child outside the leaf's cone (see `derivatives`) does not depend on it.
        let dd = |x: Id| d.get(&x).copied().unwrap_or(zero);
        match n {
            Node::Const(..)
            | Node::Time
            | Node::Param(_)
            | Node::State(_)
            | Node::Input(_)
            | Node::Unknown(_)
            | Node::Rate(_) => zero,
            Node::Un(op, a) => {
                let da = dd(a);
                if da == zero {
                    return zero;
                }
                let f = match op {
                    Un::Neg => return self.neg(da),
                    Un::Not | Un::Sign | Un::Step => return zero,
                    Un::Sqrt => {
                        let two = self.num(2.0);
                        let t = self.mul(two, id);
                        let one = self.num(1.0);
                        self.div(one, t)
                    }
                    Un::Abs => self.un(Un::Sign, a),
                    Un::Exp => id,
                    Un::Ln => {
                        let one = self.num(1.0);
                        self.div(one, a)
                    }
                    Un::Log10 => {
                        let l = self.num(std::f64::consts::LN_10);
                        let t = self.mul(a, l);
                        let one = self.num(1.0);
                        self.div(one, t)
                    }
                    Un::Sin => self.un(Un::Cos, a),
                    Un::Cos => {
                        let s = self.un(Un::Sin, a);
                        self.neg(s)
                    }
                    Un::Tan => {
                        let c = self.un(Un::Cos, a);
                        let c2 = self.mul(c, c);
                        let one = self.num(1.0);
                        self.div(one, c2)
                    }
                    Un::Tanh => {
                        let t2 = self.mul(id, id);
                        let one = self.num(1.0);
                        self.sub(one, t2)
                    }
                    Un::Atan => {
                        let a2 = self.mul(a, a);
                        let one = self.num(1.0);
                        let den = self.add(one, a2);
                        self.div(one, den)
                    }
                };
                self.mul(f, da)
            }
            Node::Bin(op, a, b) => {
                let (da, db) = (dd(a), dd(b));
                if da == zero && db == zero {
                    return zero;
                }
                match op {
                    Bin::Add => self.add(da, db),
                    Bin::Mul => {
                        let x = self.mul(da, b);
                        let y = self.mul(a, db);
                        self.add(x, y)
                    }
                    Bin::Div => {
                        // (a/b)' = a'/b - a·b'/b²  = (a' - (a/b)·b') / b
                        let q = self.mul(id, db);
                        let num = self.sub(da, q);
                        self.div(num, b)
                    }
                    Bin::Pow => {
                        if db == zero {
                            // k·a^(k-1)·a'
                            let one = self.num(1.0);
                            let km1 = self.sub(b, one);
                            let p = self.bin(Bin::Pow, a, km1);
                            let kp = self.mul(b, p);
                            self.mul(kp, da)
                        } else {
                            // a^b·(b'·ln a + b·a'/a)
                            let ln = self.un(Un::Ln, a);
                            let t1 = self.mul(db, ln);
                            let q = self.div(da, a);
                            let t2 = self.mul(b, q);
                            let s = self.add(t1, t2);
                            self.mul(id, s)
                        }
                    }
                    Bin::Min | Bin::Max => {
                        // The derivative of the operand that is taken.
                        let c = if op == Bin::Min {
                            self.bin(Bin::Le, a, b)
                        } else {
                            self.bin(Bin::Le, b, a)
                        };
                        self.select(c, da, db)
                    }
                    Bin::Lt | Bin::Le | Bin::Eq | Bin::Ne | Bin::And | Bin::Or => zero,
                    // The bilinear interpolant's partials are closed under ∂ (∂²/∂x² = 0).
                    Bin::Map(m, part) => {
                        let (along_x, along_y) = match part {
                            Part::Value => (Some(Part::Dx), Some(Part::Dy)),
                            Part::Dx => (None, Some(Part::Dxy)),
                            Part::Dy => (Some(Part::Dxy), None),
                            Part::Dxy => (None, None),
                        };
                        let mut sum = zero;
                        for (p, dv) in [(along_x, da), (along_y, db)] {
                            if let (Some(p), false) = (p, dv == zero) {
                                let g = self.map(m, p, a, b);
                                let t = self.mul(g, dv);
                                sum = self.add(sum, t);
                            }
                        }
                        sum
                    }
                }
            }
            Node::Select(c, a, b) => {
                let (da, db) = (dd(a), dd(b));
                self.select(c, da, db)
            }
        }
    }

    /// Rebuild `roots` with some leaves replaced, simplifying as it goes. Returns the map
    /// from every old node reachable from `roots` to its new node.
    pub fn substitute(&mut self, roots: &[Id], replace: &HashMap<Node, Id>) -> HashMap<Id, Id> {
        let order = self.reachable(roots);
        let mut m: HashMap<Id, Id> =
            HashMap::with_capacity_and_hasher(order.len(), Default::default());
        for id in order {
            let n = self.node(id);
            let new = if let Some(&r) = replace.get(&n) {
                r
            } else {
                match n {
                    Node::Un(op, a) => {
                        let a = m[&a];
                        self.un(op, a)
                    }
                    Node::Bin(op, a, b) => {
                        let (a, b) = (m[&a], m[&b]);
                        self.bin(op, a, b)
                    }
                    Node::Select(c, a, b) => {
                        let (c, a, b) = (m[&c], m[&a], m[&b]);
                        self.select(c, a, b)
                    }
                    _ => id,
                }
            };
            m.insert(id, new);
        }
        m
    }

    /// A printable view of one expression, with leaf names supplied by `names`.
    pub fn show<'a>(&'a self, id: Id, names: &'a dyn Fn(Node) -> String) -> Show<'a> {
        Show {
            dag: self,
            id,
            names,
            shared: None,
            top: true,
        }
    }

    /// The sub-expressions of `root` that a print names (`Show`), children first, where
    /// its tree (each shared sub-expression printed in full) has more than `PRINTED_NODES`
    /// nodes; else none. Named: those used more than once that are not small.
    fn named(&self, root: Id) -> Vec<Id> {
        if !self.tree_exceeds(root, PRINTED_NODES) {
            return Vec::new();
        }
        let order = self.reachable(&[root]);
        let at = |id: Id| order.binary_search(&id).expect("reachable");
        let mut size = vec![0u64; order.len()];
        let mut uses = vec![0u32; order.len()];
        for (k, &id) in order.iter().enumerate() {
            let (kids, n) = self.children(id);
            size[k] = 1;
            for &c in &kids[..n] {
                let j = at(c);
                size[k] = size[k].saturating_add(size[j]);
                uses[j] += 1;
            }
        }
        (order.iter().enumerate())
            .filter(|&(k, &id)| id != root && uses[k] > 1 && size[k] > 8)
            .map(|(_, &id)| id)
            .collect()
    }

    /// The operands of node `id`, the first `n` of the array.
    fn children(&self, id: Id) -> ([Id; 3], usize) {
        match self.node(id) {
            Node::Un(_, a) => ([a, 0, 0], 1),
            Node::Bin(_, a, b) => ([a, b, 0], 2),
            Node::Select(c, a, b) => ([c, a, b], 3),
            _ => ([0; 3], 0),
        }
    }

    /// Whether `root` printed as a tree (every shared sub-expression in full) has more
    /// than `limit` nodes. Visits at most `limit` distinct nodes: a print of a small
    /// expression of a large model costs what the expression does.
    fn tree_exceeds(&self, root: Id, limit: u64) -> bool {
        let mut size: HashMap<Id, u64> = HashMap::default();
        let mut stack = vec![(root, false)];
        while let Some((id, expanded)) = stack.pop() {
            if size.contains_key(&id) {
                continue;
            }
            let (k, n) = self.children(id);
            if !expanded {
                stack.push((id, true));
                stack.extend(
                    k[..n]
                        .iter()
                        .filter(|c| !size.contains_key(c))
                        .map(|&c| (c, false)),
                );
                continue;
            }
            let s = (k[..n].iter()).fold(1u64, |s, c| s.saturating_add(size[c]));
            if s > limit || size.len() as u64 >= limit {
                return true;
            }
            size.insert(id, s);
        }
        false
    }
}

/// The most nodes an expression is printed with in full; beyond, its shared
/// sub-expressions are named (`$1 = …`) and printed once: a chain of `s·s + s`
/// forty deep is 2⁴⁰ nodes in full.
const PRINTED_NODES: u64 = 20_000;

/// The value of op(x), as every evaluator computes it.
pub fn eval_un(op: Un, x: f64) -> f64 {
    use crate::expr::{eval_func, Func};
    match op {
        Un::Neg => -x,
        Un::Not => f64::from(x == 0.0),
        Un::Sqrt => x.sqrt(),
        Un::Abs => x.abs(),
        Un::Exp => x.exp(),
        Un::Ln => x.ln(),
        Un::Log10 => x.log10(),
        Un::Sin => x.sin(),
        Un::Cos => x.cos(),
        Un::Tan => x.tan(),
        Un::Tanh => x.tanh(),
        Un::Atan => x.atan(),
        Un::Sign => eval_func(Func::Sign, &[x]),
        Un::Step => eval_func(Func::Step, &[x]),
    }
}

/// The value of a op b, as every evaluator computes it.
pub fn eval_bin(op: Bin, a: f64, b: f64) -> f64 {
    use crate::ast::BinOp;
    use crate::expr::eval_bin as e;
    match op {
        Bin::Add => a + b,
        Bin::Mul => a * b,
        Bin::Div => a / b,
        Bin::Pow => a.powf(b),
        Bin::Min => a.min(b),
        Bin::Max => a.max(b),
        Bin::Lt => e(BinOp::Lt, a, b),
        Bin::Le => e(BinOp::Le, a, b),
        Bin::Eq => e(BinOp::Eq, a, b),
        Bin::Ne => e(BinOp::Ne, a, b),
        Bin::And => e(BinOp::And, a, b),
        Bin::Or => e(BinOp::Or, a, b),
        // Maps need their data: `Dag::apply`. Never reached, as no caller folds a map here.
        Bin::Map(..) => f64::NAN,
    }
}

/// `Display` of one expression; shared sub-expressions are printed in full, unless that
/// would be more than `PRINTED_NODES` nodes: then those used more than once are named
/// `$1`, `$2`, … and listed after it (`… where $1 = …; $2 = …`).
pub struct Show<'a> {
    dag: &'a Dag,
    id: Id,
    names: &'a dyn Fn(Node) -> String,
    /// The named sub-expressions, in the order listed.
    shared: Option<&'a [Id]>,
    /// The expression itself (printed, not named), not one inside it.
    top: bool,
}

fn prec(n: Node) -> u8 {
    match n {
        Node::Select(..) => 0,
        Node::Bin(Bin::Or, ..) => 1,
        Node::Bin(Bin::And, ..) => 2,
        Node::Un(Un::Not, _) => 3,
        Node::Bin(Bin::Lt | Bin::Le | Bin::Eq | Bin::Ne, ..) => 4,
        Node::Bin(Bin::Add, ..) => 5,
        Node::Bin(Bin::Mul | Bin::Div, ..) => 6,
        Node::Un(Un::Neg, _) => 7,
        Node::Const(b, _) if f64::from_bits(b) < 0.0 => 7,
        Node::Bin(Bin::Pow, ..) => 8,
        _ => 9,
    }
}

impl Show<'_> {
    fn sub(&self, id: Id, min: u8, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = Show {
            dag: self.dag,
            id,
            names: self.names,
            shared: self.shared,
            top: false,
        };
        let named = self.shared.is_some_and(|n| n.binary_search(&id).is_ok());
        if !named && prec(self.dag.node(id)) < min {
            write!(f, "({s})")
        } else {
            write!(f, "{s}")
        }
    }
}

impl fmt::Display for Show<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(named) = self.shared {
            if let (false, Ok(k)) = (self.top, named.binary_search(&self.id)) {
                return write!(f, "${}", k + 1);
            }
        } else if self.top {
            let named = self.dag.named(self.id);
            if !named.is_empty() {
                let show = |id: Id| Show {
                    dag: self.dag,
                    id,
                    names: self.names,
                    shared: Some(&named),
                    top: true,
                };
                write!(f, "{}", show(self.id))?;
                for (k, &id) in named.iter().enumerate() {
                    let sep = if k == 0 { " where" } else { ";" };
                    write!(f, "{sep} ${} = {}", k + 1, show(id))?;
                }
                return Ok(());
            }
        }
        let n = self.dag.node(self.id);
        match n {
            Node::Const(b, d) if d.is_none() => {
                write!(f, "{}", crate::graph::fmt_num(f64::from_bits(b)))
            }
            // A constant that carries a unit is shown with it, in SI.
            Node::Const(b, d) => write!(f, "({} {d})", crate::graph::fmt_num(f64::from_bits(b))),
            Node::Time => write!(f, "t"),
            Node::Param(_) | Node::State(_) | Node::Input(_) | Node::Unknown(_) | Node::Rate(_) => {
                write!(f, "{}", (self.names)(n))
            }
            Node::Un(Un::Neg, a) => {
                write!(f, "-")?;
                self.sub(a, 8, f)
            }
            Node::Un(Un::Not, a) => {
                write!(f, "not ")?;
                self.sub(a, 4, f)
            }
            Node::Un(op, a) => {
                let name = format!("{op:?}").to_lowercase();
                write!(f, "{name}(")?;
                self.sub(a, 0, f)?;
                write!(f, ")")
            }
            Node::Bin(Bin::Add, a, b) => {
                self.sub(a, 5, f)?;
                match self.dag.node(b) {
                    Node::Un(Un::Neg, nb) => {
                        write!(f, " - ")?;
                        self.sub(nb, 6, f)
                    }
                    _ => {
                        write!(f, " + ")?;
                        self.sub(b, 6, f)
                    }
                }
            }
            Node::Bin(Bin::Map(m, part), a, b) => {
                let map = &self.dag.maps[m as usize];
                let suffix = match part {
                    Part::Value => "",
                    Part::Dx => ".dx",
                    Part::Dy => ".dy",
                    Part::Dxy => ".dxy",
                };
                write!(f, "{}{suffix}(", map.name)?;
                self.sub(a, 0, f)?;
                if map.y.is_some() {
                    write!(f, ", ")?;
                    self.sub(b, 0, f)?;
                }
                write!(f, ")")
            }
            Node::Bin(op @ (Bin::Min | Bin::Max), a, b) => {
                write!(f, "{}(", if op == Bin::Min { "min" } else { "max" })?;
                self.sub(a, 0, f)?;
                write!(f, ", ")?;
                self.sub(b, 0, f)?;
                write!(f, ")")
            }
            Node::Bin(op, a, b) => {
                let (sym, p) = match op {
                    Bin::Mul => ("*", 6),
                    Bin::Div => ("/", 6),
                    Bin::Pow => ("^", 8),
                    Bin::Lt => ("<", 4),
                    Bin::Le => ("<=", 4),
                    Bin::Eq => ("==", 4),
                    Bin::Ne => ("!=", 4),
                    Bin::And => ("and", 2),
                    Bin::Or => ("or", 1),
                    Bin::Add | Bin::Min | Bin::Max | Bin::Map(..) => {
                        unreachable!("printed above")
                    }
                };
                let (lmin, rmin) = if op == Bin::Pow {
                    (p + 1, p)
                } else {
                    (p, p + 1)
                };
                self.sub(a, lmin, f)?;
                write!(f, " {sym} ")?;
                self.sub(b, rmin, f)
            }
            Node::Select(c, a, b) => {
                write!(f, "if ")?;
                self.sub(c, 1, f)?;
                write!(f, " then ")?;
                self.sub(a, 1, f)?;
                write!(f, " else ")?;
                self.sub(b, 0, f)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_consing_and_folding() {
        let mut d = Dag::default();
        let x = d.leaf(Node::State(0), Dim::NONE);
        let y = d.leaf(Node::State(1), Dim::NONE);
        assert_eq!(d.add(x, y), d.add(y, x));
        let two = d.num(2.0);
        let three = d.num(3.0);
        let six = d.mul(two, three);
        assert_eq!(d.constant(six), Some(6.0));
        let zero = d.num(0.0);
        assert_eq!(d.add(x, zero), x);
        assert_eq!(d.mul(x, zero), zero);
        let nx = d.neg(x);
        assert_eq!(d.neg(nx), x);
        assert_eq!(d.add(x, nx), zero);
    }

    #[test]
    fn derivatives_of_products_and_powers() {
        let mut d = Dag::default();
        let x = d.leaf(Node::State(0), Dim::NONE);
        let three = d.num(3.0);
        let p = d.bin(Bin::Pow, x, three); // x^3
        let dp = d.derivative(&[p], Node::State(0))[0];
        // 3·x^2 at x = 2 is 12.
        let names = |_: Node| "x".to_string();
        let text = d.show(dp, &names).to_string();
        assert_eq!(text, "3 * x ^ 2");
    }

    #[test]
    fn a_print_too_large_in_full_names_what_it_shares() {
        // s ← s·s + s: the tree doubles at every level, the DAG grows by two nodes.
        let mut d = Dag::default();
        let x = d.leaf(Node::State(0), Dim::NONE);
        let names = |_: Node| "x".to_string();
        let mut s = x;
        let mut chain = Vec::new();
        for _ in 0..40 {
            let sq = d.mul(s, s);
            s = d.add(s, sq);
            chain.push(s);
        }
        // Three deep, it is printed in full as before.
        let full = d.show(chain[2], &names).to_string();
        assert!(
            !full.contains('$') && full.matches('x').count() == 27,
            "{full}"
        );
        // Forty deep (2^40 leaves in full): each level once, named by the one above; the
        // first level is small enough to print where it is used.
        let text = d.show(s, &names).to_string();
        let (top, defs) = text.split_once(" where ").expect("named");
        assert_eq!(top, "$38 + $38 * $38");
        let defs: Vec<&str> = defs.split("; ").collect();
        assert_eq!(defs.len(), 38, "{text}");
        assert_eq!(defs[0], "$1 = x + x * x + (x + x * x) * (x + x * x)");
        for (k, def) in defs.iter().enumerate().skip(1) {
            assert_eq!(*def, format!("${} = ${k} + ${k} * ${k}", k + 1));
        }
    }
}
