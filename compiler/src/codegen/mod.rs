//! Native code: the state equations JIT-compiled with Cranelift into functions of one ABI
//! (`abi`), and a [`Simulation`] that runs them as a `runtime::System`.
//!
//! First the partial derivatives are built in the DAG; then each group of results (the
//! right-hand side, the Jacobian blocks, the residuals, the outputs, the sensitivities) is
//! lowered into one function; then the module is finalised and the pointers kept beside
//! the module that owns their code.

pub mod abi;
mod lower;
mod sensitivity;
mod simulation;

pub use abi::{Function, Lens};
pub use sensitivity::Sensitivity;
pub use simulation::{Series, Settling, Simulation};

use crate::dag::Id;
use crate::equations::{Sparse, StateSpace};
use cranelift_codegen::ir::{types, AbiParam, InstBuilder};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{Linkage, Module};
use std::collections::HashMap;
use std::fmt;

/// What to compile besides the model's own functions.
#[derive(Clone, Debug, Default)]
pub struct CompileOptions {
    /// Also compile ∂f/∂p, ∂r/∂p and ∂x(0)/∂p for these parameters (indices into
    /// `StateSpace::params`, columns in this order), for gradients.
    pub sensitivities: Vec<usize>,
    /// Run Cranelift's IR verifier after every pass (a tenth of the compile time). Debug
    /// builds always do; the tests that hold the JIT to the interpreter ask for it, so
    /// that it runs whatever profile the tests are built in.
    pub verify: bool,
}

/// Code generation failed (a Cranelift error: a bug, or a model beyond its limits).
#[derive(Debug, Clone)]
pub struct CodegenError(pub String);

impl fmt::Display for CodegenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "code generation failed: {}", self.0)
    }
}

impl std::error::Error for CodegenError {}

/// The compiled functions of one model. Matrices are column-major.
pub struct Functions {
    /// dx/dt.
    pub rhs: Function,
    /// ∂f/∂x (nx×nx), ∂f/∂z (nx×nz), ∂r/∂x (nz×nx), ∂r/∂z (nz×nz).
    pub dfdx: Function,
    /// ∂f/∂z, when the model has run-time unknowns.
    pub dfdz: Option<Function>,
    /// ∂r/∂x.
    pub drdx: Option<Function>,
    /// ∂r/∂z.
    pub drdz: Option<Function>,
    /// Per run-time block (`StateSpace::blocks`), what its Newton iteration evaluates.
    pub blocks: Vec<BlockFunctions>,
    /// The outputs (`StateSpace::outputs`).
    pub outputs: Function,
    /// The arguments of every map read (`CompiledModel::map_reads`, their `at` in turn),
    /// when the model reads a map.
    pub map_args: Option<Function>,
    /// Initial states from parameters.
    pub initial: Function,
    /// Zero-crossing functions of the discontinuities (`StateSpace::conditions`).
    pub conditions: Option<Function>,
    /// ∂f/∂p (nx×k), ∂r/∂p (nz×k) and ∂x(0)/∂p (nx×k) for the k parameters of
    /// `CompileOptions::sensitivities`.
    pub dfdp: Option<Function>,
    /// ∂r/∂p.
    pub drdp: Option<Function>,
    /// ∂x(0)/∂p.
    pub dx0dp: Option<Function>,
    /// `CompileOptions::sensitivities`: the parameters of those columns.
    pub sensitivities: Vec<usize>,
    /// The parameter-only sub-expressions (`Lens::derived`) from the parameters.
    derived: Function,
}

/// The Newton iteration's functions of one block of m unknowns: only its residuals, and
/// its residuals followed by its own m×m ∂r/∂z (column-major) in one pass, sharing the
/// work the two have in common (a valve law's exponential and its derivative's).
#[derive(Clone, Copy)]
pub struct BlockFunctions {
    /// r(z) alone, for the line search.
    pub residuals: Function,
    /// r(z) and ∂r/∂z, for a Newton step.
    pub system: Function,
}

/// A model compiled to native code. Owns the JIT module, so its functions stay valid.
pub struct CompiledModel {
    /// The state-space form it was compiled from.
    pub ss: StateSpace,
    /// Its compiled functions.
    pub fns: Functions,
    /// How many of the last states are quadratures: no derivative and no residual reads
    /// them (energies, as a rule), so their Jacobian columns are zero
    /// (`runtime::System::quadratures`).
    pub quadratures: usize,
    /// Where a run reads its maps (`StateSpace::map_reads`): `Functions::map_args`
    /// evaluates their arguments.
    pub map_reads: Vec<crate::equations::MapRead>,
    /// Keeps the code alive; never read.
    _module: abi::CodeOwner,
}

/// What a function stores: (index into `out`, node), and how long `out` is.
struct Out {
    len: usize,
    at: Vec<(u32, Id)>,
}

impl Out {
    /// `out[k] = roots[k]`.
    fn dense(roots: Vec<Id>) -> Out {
        Out {
            len: roots.len(),
            at: roots
                .into_iter()
                .enumerate()
                .map(|(k, r)| (k as u32, r))
                .collect(),
        }
    }
    /// A matrix, column-major, its zeros not stored (the caller's buffer is zero-filled).
    fn column_major(m: &Sparse) -> Out {
        Out {
            len: m.rows * m.cols,
            at: m
                .nonzeros()
                .map(|(i, j, e)| ((i + m.rows * j) as u32, e))
                .collect(),
        }
    }
}

impl CompiledModel {
    /// Compile `ss` to native code: every function of [`Functions`], the sensitivities asked for in `opts`.
    pub fn new(ss: &StateSpace, opts: &CompileOptions) -> Result<CompiledModel, CodegenError> {
        let err = |e: &dyn fmt::Display| CodegenError(e.to_string());
        let mut ss = ss.clone();
        let parts = ss.partials(&opts.sensitivities);
        let unknowns: Vec<Id> = ss.unknowns.iter().map(|u| u.residual).collect();
        let initial: Vec<Id> = ss.states.iter().map(|s| s.initial).collect();
        let outputs: Vec<Id> = ss.outputs.iter().map(|o| o.value).collect();
        let has_z = !ss.unknowns.is_empty();
        let quadratures = (0..ss.states.len())
            .rev()
            .take_while(|&j| parts.dfdx.column_is_zero(j) && parts.drdx.column_is_zero(j))
            .count();
        let conditions = ss.conditions();
        let mut groups: Vec<(Key, Out)> = Vec::new();
        let mut group = |key: Key, out: Out| groups.push((key, out));
        if !conditions.is_empty() {
            group(Key::Conditions, Out::dense(conditions));
        }
        group(Key::Rhs, Out::dense(ss.dxdt.clone()));
        group(Key::Dfdx, Out::column_major(&parts.dfdx));
        group(Key::Outputs, Out::dense(outputs));
        let map_reads = ss.map_reads();
        if !map_reads.is_empty() {
            let args = map_reads.iter().flat_map(|r| r.at.iter().copied());
            group(Key::MapArgs, Out::dense(args.collect()));
        }
        group(Key::Initial, Out::dense(initial));
        if has_z {
            group(Key::Dfdz, Out::column_major(&parts.dfdz));
            group(Key::Drdx, Out::column_major(&parts.drdx));
            group(Key::Drdz, Out::column_major(&parts.drdz));
        }
        for (bi, block) in ss.blocks.iter().enumerate() {
            let r: Vec<Id> = block
                .unknowns
                .iter()
                .map(|&k| unknowns[k as usize])
                .collect();
            let mut system = r.clone();
            for &kb in &block.unknowns {
                for &ka in &block.unknowns {
                    system.push(parts.drdz.get(ka as usize, kb as usize));
                }
            }
            group(Key::BlockResiduals(bi), Out::dense(r));
            group(Key::BlockSystem(bi), Out::dense(system));
        }
        if !opts.sensitivities.is_empty() {
            group(Key::Dfdp, Out::column_major(&parts.dfdp));
            group(Key::Dx0dp, Out::column_major(&parts.dx0dp));
            if has_z {
                group(Key::Drdp, Out::column_major(&parts.drdp));
            }
        }
        let all: Vec<Id> = groups
            .iter()
            .flat_map(|(_, o)| o.at.iter().map(|&(_, r)| r))
            .collect();
        let hoisted = parameter_only(&ss.dag, &all);
        let derived = lower::Derived {
            np: ss.params.len() as u32,
            slot: hoisted
                .iter()
                .enumerate()
                .map(|(k, &id)| (id, k as u32))
                .collect(),
        };
        let lens = Lens {
            x: ss.states.len(),
            p: ss.params.len(),
            u: ss.inputs.len(),
            z: ss.unknowns.len(),
            derived: hoisted.len(),
        };

        let mut flags = settings::builder();
        flags.set("opt_level", "speed").map_err(|e| err(&e))?;
        // A release build trusts the lowering its tests verify.
        let verify = if cfg!(debug_assertions) || opts.verify {
            "true"
        } else {
            "false"
        };
        flags.set("enable_verifier", verify).map_err(|e| err(&e))?;
        flags
            .set("use_colocated_libcalls", "false")
            .map_err(|e| err(&e))?;
        flags.set("is_pic", "false").map_err(|e| err(&e))?;
        let isa = cranelift_native::builder()
            .map_err(|e| err(&e))?
            .finish(settings::Flags::new(flags))
            .map_err(|e| err(&e))?;
        let mut jb = JITBuilder::with_isa(isa, cranelift_module::default_libcall_names());
        for (name, addr, _) in abi::SYMBOLS {
            jb.symbol(name, addr);
        }
        for (name, addr, _) in abi::MAP_SYMBOLS {
            jb.symbol(name, addr);
        }
        let mut module = JITModule::new(jb);
        let mut g = Gen {
            module: &mut module,
            ctx: FunctionBuilderContext::new(),
            pending: Vec::new(),
        };

        // The derived values are computed from the parameters alone, without derived values.
        g.function(
            Key::Derived,
            &ss,
            &Out::dense(hoisted.clone()),
            &lower::Derived::default(),
        )?;
        for &(key, ref out) in &groups {
            g.function(key, &ss, out, &derived)?;
        }
        let pending = std::mem::take(&mut g.pending);
        module.finalize_definitions().map_err(|e| err(&e))?;
        let mut made: HashMap<Key, Function> = HashMap::new();
        for (key, id, n, zeros) in pending {
            let code = module.get_finalized_function(id);
            // SAFETY: `code` was generated by `Gen::function` with the ABI of `abi` for
            // these lengths, and `module`, which owns it, is kept in the `CompiledModel`.
            made.insert(key, unsafe { Function::new(code, lens, n, zeros) });
        }
        // Every function is made above when it is needed: those always needed, a block's
        // for every block.
        let needed = |k: Key| made[&k];
        let fns = Functions {
            rhs: needed(Key::Rhs),
            dfdx: needed(Key::Dfdx),
            dfdz: made.get(&Key::Dfdz).copied(),
            drdx: made.get(&Key::Drdx).copied(),
            drdz: made.get(&Key::Drdz).copied(),
            blocks: (0..ss.blocks.len())
                .map(|bi| BlockFunctions {
                    residuals: needed(Key::BlockResiduals(bi)),
                    system: needed(Key::BlockSystem(bi)),
                })
                .collect(),
            outputs: needed(Key::Outputs),
            map_args: made.get(&Key::MapArgs).copied(),
            initial: needed(Key::Initial),
            conditions: made.get(&Key::Conditions).copied(),
            dfdp: made.get(&Key::Dfdp).copied(),
            drdp: made.get(&Key::Drdp).copied(),
            dx0dp: made.get(&Key::Dx0dp).copied(),
            sensitivities: opts.sensitivities.clone(),
            derived: needed(Key::Derived),
        };
        Ok(CompiledModel {
            ss,
            fns,
            quadratures,
            map_reads,
            _module: abi::CodeOwner::new(module),
        })
    }

    /// The lengths every function of the model is compiled for.
    pub fn lens(&self) -> Lens {
        self.fns.rhs.lens
    }

    /// The `p` argument of every function for these parameters (`StateSpace::params`
    /// order): the parameters followed by their derived values.
    pub fn params(&self, params: &[f64]) -> Vec<f64> {
        let mut p = params.to_vec();
        p.resize(params.len() + self.lens().derived, 0.0);
        self.refresh(&mut p);
        p
    }

    /// Recompute the derived values of `p` after its parameters changed.
    pub fn refresh(&self, p: &mut [f64]) {
        let l = self.lens();
        let mut d = vec![0.0; l.derived];
        let (x, u, z) = (vec![0.0; l.x], vec![0.0; l.u], vec![0.0; l.z]);
        self.fns.derived.call(0.0, &x, p, &u, &z, &mut d);
        p[l.p..].copy_from_slice(&d);
    }
}

/// The largest sub-expressions of `roots` that depend on parameters and constants only
/// (not leaves themselves), in id order: they are computed once per parameter set.
fn parameter_only(dag: &crate::dag::Dag, roots: &[Id]) -> Vec<Id> {
    use crate::dag::Node;
    let mut pure = vec![false; dag.len()];
    for id in 0..dag.len() as Id {
        pure[id as usize] = match dag.node(id) {
            Node::Const(..) | Node::Param(_) => true,
            Node::Time | Node::State(_) | Node::Input(_) | Node::Unknown(_) | Node::Rate(_) => {
                false
            }
            Node::Un(_, a) => pure[a as usize],
            Node::Bin(_, a, b) => pure[a as usize] && pure[b as usize],
            Node::Select(c, a, b) => pure[c as usize] && pure[a as usize] && pure[b as usize],
        };
    }
    let mut seen = vec![false; dag.len()];
    let mut hoisted = Vec::new();
    let mut stack: Vec<Id> = roots.to_vec();
    while let Some(id) = stack.pop() {
        if std::mem::replace(&mut seen[id as usize], true) {
            continue;
        }
        let node = dag.node(id);
        if pure[id as usize] {
            if !matches!(node, Node::Const(..) | Node::Param(_)) {
                hoisted.push(id);
            }
            continue;
        }
        match node {
            Node::Un(_, a) => stack.push(a),
            Node::Bin(_, a, b) => stack.extend([a, b]),
            Node::Select(c, a, b) => stack.extend([c, a, b]),
            _ => {}
        }
    }
    hoisted.sort_unstable();
    hoisted
}

/// Which generated function: each has one key, and a symbol in the module from it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Key {
    /// The parameters' derived values (`parameter_only`), from the parameters alone.
    Derived,
    Conditions,
    Rhs,
    Dfdx,
    Outputs,
    MapArgs,
    Initial,
    Dfdz,
    Drdx,
    Drdz,
    /// Block `bi`'s residuals, and its residuals then its ∂r/∂z.
    BlockResiduals(usize),
    BlockSystem(usize),
    Dfdp,
    Dx0dp,
    Drdp,
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Key::Derived => write!(f, "derived"),
            Key::Conditions => write!(f, "conditions"),
            Key::Rhs => write!(f, "rhs"),
            Key::Dfdx => write!(f, "dfdx"),
            Key::MapArgs => write!(f, "map_args"),
            Key::Outputs => write!(f, "outputs"),
            Key::Initial => write!(f, "initial"),
            Key::Dfdz => write!(f, "dfdz"),
            Key::Drdx => write!(f, "drdx"),
            Key::Drdz => write!(f, "drdz"),
            Key::BlockResiduals(bi) => write!(f, "block{bi}_r"),
            Key::BlockSystem(bi) => write!(f, "block{bi}_system"),
            Key::Dfdp => write!(f, "dfdp"),
            Key::Dx0dp => write!(f, "dx0dp"),
            Key::Drdp => write!(f, "drdp"),
        }
    }
}

/// Declares and defines functions in the module; their ids wait for finalisation.
struct Gen<'m> {
    module: &'m mut JITModule,
    ctx: FunctionBuilderContext,
    /// (key, id, results, whether some results are zeros the code does not store)
    pending: Vec<(Key, cranelift_module::FuncId, usize, bool)>,
}

impl Gen<'_> {
    /// Build, declare and define the function `key`, computing `out`.
    fn function(
        &mut self,
        key: Key,
        ss: &StateSpace,
        out: &Out,
        derived: &lower::Derived,
    ) -> Result<(), CodegenError> {
        let name = key.to_string();
        let err = |e: &dyn fmt::Display| CodegenError(format!("{name}: {e}"));
        let ptr = self.module.target_config().pointer_type();
        let mut ctx = self.module.make_context();
        ctx.func.signature.params.push(AbiParam::new(types::F64));
        for _ in 0..5 {
            ctx.func.signature.params.push(AbiParam::new(ptr));
        }
        let mut math = self.module.make_signature();
        math.params.push(AbiParam::new(types::F64));
        math.returns.push(AbiParam::new(types::F64));
        let mut math2 = math.clone();
        math2.params.push(AbiParam::new(types::F64));
        let mut ids = Vec::new();
        for (sym, _, arity) in abi::SYMBOLS {
            let sig = if arity == 1 { &math } else { &math2 };
            let id = self
                .module
                .declare_function(sym, Linkage::Import, sig)
                .map_err(|e| err(&e))?;
            ids.push((sym, id));
        }
        let mut lookup = self.module.make_signature();
        lookup.params.push(AbiParam::new(ptr));
        lookup.params.push(AbiParam::new(types::F64));
        lookup.params.push(AbiParam::new(types::F64));
        lookup.returns.push(AbiParam::new(types::F64));
        let mut map_ids = Vec::new();
        for (sym, _, part) in abi::MAP_SYMBOLS {
            let id = self
                .module
                .declare_function(sym, Linkage::Import, &lookup)
                .map_err(|e| err(&e))?;
            map_ids.push((part, id));
        }
        {
            let mut b = FunctionBuilder::new(&mut ctx.func, &mut self.ctx);
            let block = b.create_block();
            b.append_block_params_for_function_params(block);
            b.switch_to_block(block);
            b.seal_block(block);
            let args = b.block_params(block).to_vec();
            let mut by_name = HashMap::new();
            for (sym, id) in ids {
                by_name.insert(sym, self.module.declare_func_in_func(id, b.func));
            }
            let mut maps = HashMap::new();
            for (part, id) in map_ids {
                maps.insert(part, self.module.declare_func_in_func(id, b.func));
            }
            lower::emit(
                &mut b,
                &ss.dag,
                &out.at,
                &args,
                &lower::Imports { by_name, maps },
                derived,
            );
            b.ins().return_(&[]);
            b.finalize(self.module.target_config());
        }
        let id = self
            .module
            .declare_function(&name, Linkage::Local, &ctx.func.signature)
            .map_err(|e| err(&e))?;
        self.module
            .define_function(id, &mut ctx)
            .map_err(|e| err(&e))?;
        self.module.clear_context(&mut ctx);
        // Entries the code leaves alone: absent from a sparse matrix, or constant zeros.
        let stored = (out.at.iter())
            .filter(|(_, r)| ss.dag.constant(*r) != Some(0.0))
            .count();
        self.pending.push((key, id, out.len, stored < out.len));
        Ok(())
    }
}

#[cfg(test)]
mod thread_safety {
    fn sync<T: Sync + Send>() {}
    #[test]
    fn a_compiled_model_is_shared_between_threads() {
        sync::<super::CompiledModel>();
    }
}
