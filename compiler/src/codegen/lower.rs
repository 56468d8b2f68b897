//! Lowering: the DAG nodes that some results need, in id (topological) order, become
//! straight-line Cranelift IR; the results are stored to `out`.

use crate::dag::{Bin, Dag, Id, Node, Un};
use cranelift_codegen::ir::condcodes::FloatCC;
use cranelift_codegen::ir::{types, FuncRef, InstBuilder, MemFlagsData, Value};
use cranelift_frontend::FunctionBuilder;
use std::collections::HashMap;

/// The imported math functions, declared in the function being built.
pub struct Imports {
    pub by_name: HashMap<&'static str, FuncRef>,
    pub maps: HashMap<crate::dag::Part, FuncRef>,
}

/// Parameter-only sub-expressions that are read from `p[np + k]` instead of computed.
#[derive(Default)]
pub struct Derived {
    pub np: u32,
    pub slot: HashMap<Id, u32>,
}

/// Emit code computing each `(k, root)` of `outs` into `out[k]`; `args` are the
/// function's parameters `(t, x, p, u, z, out)`. A root that is the constant zero is not
/// stored, nor is any index `outs` leaves out (a Jacobian is mostly zeros, and storing
/// each made its code quadratic in the model's size): the caller zero-fills `out` first
/// (`abi::Function` does, for a function that leaves any out).
pub fn emit(
    b: &mut FunctionBuilder,
    dag: &Dag,
    outs: &[(u32, Id)],
    args: &[Value],
    imports: &Imports,
    derived: &Derived,
) {
    let (t, x, p, u, z, out) = (args[0], args[1], args[2], args[3], args[4], args[5]);
    let mf = MemFlagsData::trusted().with_readonly();
    let roots: Vec<Id> = outs.iter().map(|&(_, r)| r).collect();
    let order = reachable(dag, &roots, derived);
    let mut v: HashMap<Id, Value> = HashMap::with_capacity(order.len());
    let zero = b.ins().f64const(0.0);
    let one = b.ins().f64const(1.0);
    let offset = |i: u32| i32::try_from(8 * i as usize).expect("arrays fit 2 GiB");
    let flag = |b: &mut FunctionBuilder, cc: FloatCC, a: Value, c: Value| {
        let f = b.ins().fcmp(cc, a, c);
        b.ins().select(f, one, zero)
    };
    for id in order {
        if let Some(&k) = derived.slot.get(&id) {
            let val = b.ins().load(types::F64, mf, p, offset(derived.np + k));
            v.insert(id, val);
            continue;
        }
        let val = match dag.node(id) {
            Node::Const(bits, _) => b.ins().f64const(f64::from_bits(bits)),
            Node::Time => t,
            Node::Param(i) => b.ins().load(types::F64, mf, p, offset(i)),
            Node::State(i) => b.ins().load(types::F64, mf, x, offset(i)),
            Node::Input(i) => b.ins().load(types::F64, mf, u, offset(i)),
            Node::Unknown(i) => b.ins().load(types::F64, mf, z, offset(i)),
            Node::Rate(_) => unreachable!("equations::build replaces every Rate"),
            Node::Un(op, a) => {
                let a = v[&a];
                match op {
                    Un::Neg => b.ins().fneg(a),
                    Un::Sqrt => b.ins().sqrt(a),
                    Un::Abs => b.ins().fabs(a),
                    Un::Not => flag(b, FloatCC::Equal, a, zero),
                    Un::Step => flag(b, FloatCC::GreaterThanOrEqual, a, zero),
                    Un::Sign => {
                        let pos = flag(b, FloatCC::GreaterThan, a, zero);
                        let neg = flag(b, FloatCC::LessThan, a, zero);
                        b.ins().fsub(pos, neg)
                    }
                    Un::Exp
                    | Un::Ln
                    | Un::Log10
                    | Un::Sin
                    | Un::Cos
                    | Un::Tan
                    | Un::Tanh
                    | Un::Atan => {
                        let name = match op {
                            Un::Exp => "shhs_exp",
                            Un::Ln => "shhs_ln",
                            Un::Log10 => "shhs_log10",
                            Un::Sin => "shhs_sin",
                            Un::Cos => "shhs_cos",
                            Un::Tan => "shhs_tan",
                            Un::Tanh => "shhs_tanh",
                            _ => "shhs_atan",
                        };
                        let call = b.ins().call(imports.by_name[name], &[a]);
                        b.inst_results(call)[0]
                    }
                }
            }
            Node::Bin(op, a, c_id) => {
                let (a, c) = (v[&a], v[&c_id]);
                match op {
                    Bin::Add => b.ins().fadd(a, c),
                    Bin::Mul => b.ins().fmul(a, c),
                    Bin::Div => b.ins().fdiv(a, c),
                    Bin::Min => b.ins().fmin(a, c),
                    Bin::Max => b.ins().fmax(a, c),
                    Bin::Pow if small_integer(dag, c_id).is_some() => {
                        let n = small_integer(dag, c_id).unwrap_or(1);
                        let m = power(b, a, n.unsigned_abs());
                        if n < 0 {
                            b.ins().fdiv(one, m)
                        } else {
                            m
                        }
                    }
                    Bin::Pow => {
                        let call = b.ins().call(imports.by_name["shhs_pow"], &[a, c]);
                        b.inst_results(call)[0]
                    }
                    Bin::Map(m, part) => {
                        let addr = super::abi::map_address(&dag.maps[m as usize].data);
                        let ptr = b.ins().iconst(types::I64, addr);
                        let call = b.ins().call(imports.maps[&part], &[ptr, a, c]);
                        b.inst_results(call)[0]
                    }
                    Bin::Lt => flag(b, FloatCC::LessThan, a, c),
                    Bin::Le => flag(b, FloatCC::LessThanOrEqual, a, c),
                    Bin::Eq => flag(b, FloatCC::Equal, a, c),
                    Bin::Ne => flag(b, FloatCC::NotEqual, a, c),
                    Bin::And | Bin::Or => {
                        let x1 = b.ins().fcmp(FloatCC::NotEqual, a, zero);
                        let x2 = b.ins().fcmp(FloatCC::NotEqual, c, zero);
                        let r = if op == Bin::And {
                            b.ins().band(x1, x2)
                        } else {
                            b.ins().bor(x1, x2)
                        };
                        b.ins().select(r, one, zero)
                    }
                }
            }
            Node::Select(c, a, e) => {
                let cond = b.ins().fcmp(FloatCC::NotEqual, v[&c], zero);
                b.ins().select(cond, v[&a], v[&e])
            }
        };
        v.insert(id, val);
    }
    let store = MemFlagsData::trusted();
    for &(k, r) in outs {
        if dag.constant(r) != Some(0.0) {
            b.ins().store(store, v[&r], out, offset(k));
        }
    }
}

/// The nodes `roots` need, in id (topological) order, stopping at derived values.
fn reachable(dag: &Dag, roots: &[Id], derived: &Derived) -> Vec<Id> {
    if derived.slot.is_empty() {
        return dag.reachable(roots);
    }
    let mut seen = vec![false; dag.len()];
    let mut stack: Vec<Id> = roots.to_vec();
    while let Some(id) = stack.pop() {
        if std::mem::replace(&mut seen[id as usize], true) || derived.slot.contains_key(&id) {
            continue;
        }
        match dag.node(id) {
            Node::Un(_, a) => stack.push(a),
            Node::Bin(_, a, c) => stack.extend([a, c]),
            Node::Select(c, a, e) => stack.extend([c, a, e]),
            _ => {}
        }
    }
    (0..dag.len() as Id).filter(|&i| seen[i as usize]).collect()
}

/// A constant exponent that is a whole number of modest size: x^n by multiplication,
/// as exact as `powf` to an ulp or two and several times cheaper.
fn small_integer(dag: &Dag, id: Id) -> Option<i32> {
    match dag.node(id) {
        Node::Const(bits, _) => {
            let c = f64::from_bits(bits);
            (c.fract() == 0.0 && c.abs() <= 16.0).then_some(c as i32)
        }
        _ => None,
    }
}

/// a^n by repeated squaring (n ≥ 0).
fn power(b: &mut FunctionBuilder, a: Value, n: u32) -> Value {
    if n == 0 {
        return b.ins().f64const(1.0);
    }
    let mut result: Option<Value> = None;
    let mut base = a;
    let mut e = n;
    loop {
        if e & 1 == 1 {
            result = Some(match result {
                Some(r) => b.ins().fmul(r, base),
                None => base,
            });
        }
        e >>= 1;
        if e == 0 {
            break;
        }
        base = b.ins().fmul(base, base);
    }
    result.unwrap_or(a)
}
