//! The `System` trait: what an integrator needs of a model.

use std::fmt;

/// A right-hand side that could not be evaluated (an algebraic loop that did not solve).
#[derive(Clone, Debug, PartialEq)]
pub struct RhsError {
    pub message: String,
}

impl fmt::Display for RhsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// An ordinary differential equation dx/dt = f(t, x), with its Jacobian.
///
/// Implementations hold their own parameters and inputs; they are called many times per
/// step and must not allocate.
pub trait System {
    /// The number of states.
    fn len(&self) -> usize;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// dx/dt at (t, x).
    fn rhs(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) -> Result<(), RhsError>;

    /// ∂f/∂x at (t, x), column-major n×n (`jac[i + n*j]` = ∂fᵢ/∂xⱼ). The default is a
    /// forward difference, for systems without an analytic Jacobian.
    fn jacobian(&mut self, t: f64, x: &[f64], jac: &mut [f64]) -> Result<(), RhsError> {
        let n = self.len();
        let mut f0 = vec![0.0; n];
        let mut f1 = vec![0.0; n];
        let mut xp = x.to_vec();
        self.rhs(t, x, &mut f0)?;
        for j in 0..n {
            let h = f64::EPSILON.sqrt() * x[j].abs().max(1e-8);
            xp[j] = x[j] + h;
            self.rhs(t, &xp, &mut f1)?;
            xp[j] = x[j];
            for i in 0..n {
                jac[i + n * j] = (f1[i] - f0[i]) / h;
            }
        }
        Ok(())
    }

    /// The Jacobian has the block structure of forward sensitivities: `b` blocks of
    /// m = `len() / b` states, block-lower-triangular with one diagonal block J repeated,
    /// and coupling blocks only in the first column:
    ///
    /// ```text
    /// [ J            ]
    /// [ L₁  J        ]
    /// [ L₂      J    ]   jacobian() fills J, then L₁ … L_{b−1}, each m×m column-major.
    /// ```
    ///
    /// An implicit method then factorises one m×m matrix instead of an (mb)×(mb) one.
    fn jacobian_blocks(&self) -> usize {
        1
    }

    /// How many of the last states are quadratures: no derivative depends on them (their
    /// Jacobian columns are zero), like a model's energy integrals. An implicit method
    /// factorises only the leading block and gets the quadratures' increments by
    /// substitution. Only with one Jacobian block (`jacobian_blocks() == 1`).
    fn quadratures(&self) -> usize {
        0
    }

    /// A factor on the tolerance of each state (`atol + rtol·|x|`), or `None` for 1 on
    /// all; `f64::INFINITY` leaves a state out of the error control (a quantity nothing
    /// depends on and nobody reads, e.g. an unused forward sensitivity).
    fn tolerance_scale(&self) -> Option<&[f64]> {
        None
    }

    /// States nothing reads back and nothing but they depend on (the energy audit's
    /// integrals), `true` at their indices (or empty for none). Every method leaves them
    /// out of its error control, BDF too (which keeps the states `tolerance_scale` leaves
    /// out), so that watching them does not change the run.
    fn unread(&self) -> &[bool] {
        &[]
    }

    /// `rhs` at (t, x), leaving no trace on later evaluations: a model whose algebraic
    /// loops start Newton from their last solution puts that start back, so that the
    /// evaluations the method itself makes come out as they would without this one (BDF
    /// evaluates the quadratures so, at points of its own).
    fn rhs_aside(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) -> Result<(), RhsError> {
        self.rhs(t, x, dxdt)
    }

    /// Times at which the right-hand side has a kink or a jump (the samples of a table
    /// input): no step is taken across one.
    fn breakpoints(&self) -> &[f64] {
        &[]
    }

    /// How many zero-crossing functions mark discontinuities of the right-hand side (the
    /// conditions of `if … then … else`).
    fn conditions_len(&self) -> usize {
        0
    }

    /// The zero-crossing functions at (t, x). A step in which one changes sign is cut
    /// at the crossing, so no step integrates across a jump.
    fn conditions(&mut self, _t: f64, _x: &[f64], _g: &mut [f64]) -> Result<(), RhsError> {
        Ok(())
    }

    /// A name for state `i`, for messages.
    fn state_name(&self, i: usize) -> String {
        format!("x{i}")
    }
}
