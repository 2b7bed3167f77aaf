//! The feasibility correction of a stationary iterate: where a warm SQP iterate already meets
//! the KKT tolerance with the last QP's multipliers and misses the feasibility tolerance by at
//! most [`CORRECTION_MAX_VIOLATION`] (along the loops of Section VI: the second-order defects
//! of the dynamics (6) that its last full step left, a step of size `|d|` leaving defects of
//! order `|d|^2`), the inputs are rolled out from the measured `x_0` and the four terminal
//! inputs corrected onto `x*` (the Gauss–Newton steps of [`Ocp::correct_terminal`]). If the
//! corrected iterate passes both tolerances with the same multipliers, it is a KKT point to
//! tolerance and the solve ends there, without the QP that would otherwise remove those
//! defects. Otherwise the iterate and its evaluation are restored exactly, and the solve goes
//! on with the same iterates as without the correction (only later in time).
//!
//! [`Ocp::correct_terminal`]: crate::ocp::Ocp::correct_terminal

use super::SqpSolver;

/// The largest constraint violation at which the correction is tried (above it the defects are
/// not those of a converging Newton step, and the next QP is needed anyway). In traces of the
/// noisy N = 1 and N = 5 loops of Section VI the corrections taken started from violations
/// of about 1e-9 to 3e-9.
pub(super) const CORRECTION_MAX_VIOLATION: f64 = 1e-6;

/// Gauss–Newton steps of the terminal correction: the miss it removes is at most
/// [`CORRECTION_MAX_VIOLATION`], from where Gauss–Newton converges quadratically (the terminal
/// repair of the controller's shift, which starts from misses up to the state noise, takes 3).
const CORRECTION_STEPS: usize = 2;

/// The outcome of [`SqpSolver::correct_feasibility`].
pub(super) struct Corrected {
    /// Cost at the corrected iterate.
    pub(super) cost: f64,
    /// Its constraint violation and KKT residual (the last QP's multipliers).
    pub(super) max_violation: f64,
    pub(super) kkt_residual: f64,
}

impl SqpSolver {
    /// Try the feasibility correction at the current (evaluated) iterate. On success the
    /// corrected iterate is the current one, evaluated with first derivatives (no Hessians: it
    /// ends the run), and meets [`super::SqpSettings::kkt_tolerance`] and
    /// [`super::SqpSettings::feasibility_tolerance`]; `None` if the terminal correction does
    /// not reach `x*` or the corrected iterate fails a tolerance: the iterate and its
    /// evaluation are then those before the call.
    pub(super) fn correct_feasibility(&mut self) -> Option<Corrected> {
        let m = self.lay.m;
        for k in 0..m {
            self.corr_inputs[k] = self.lay.input(&self.w, k);
        }
        if !self.ocp.correct_terminal(
            &self.x0,
            &mut self.corr_inputs,
            &mut self.corr_states,
            CORRECTION_STEPS,
        ) {
            return None;
        }
        self.w_saved.copy_from_slice(&self.w);
        // x_0 and x_M keep their values: the start and terminal rows are unchanged (where they
        // are violated, the corrected iterate fails the test and is undone)
        for k in 0..m {
            let (xi, ui) = (self.lay.x(k), self.lay.u(k));
            if k > 0 {
                self.w[xi..xi + 3].copy_from_slice(self.corr_states[k].as_slice());
            }
            self.w[ui..ui + 2].copy_from_slice(self.corr_inputs[k].as_slice());
        }
        // the evaluation of the iterate is kept aside (an undone correction swaps it back), and
        // the corrected iterate is evaluated to first order only: the KKT test reads the
        // gradient and the Jacobians, which the Hessians do not change
        self.swap_evaluation();
        let cost = self.evaluate(true, false);
        let max_violation = self.violation();
        let kkt_residual = self.kkt_residual();
        if max_violation <= self.settings.feasibility_tolerance
            && kkt_residual <= self.settings.kkt_tolerance
            && cost.is_finite()
        {
            return Some(Corrected {
                cost,
                max_violation,
                kkt_residual,
            });
        }
        self.w.copy_from_slice(&self.w_saved);
        self.swap_evaluation();
        // the constraint slots and the residual scratch as the iterate's evaluation left them
        self.kkt_residual();
        None
    }

    /// Swap the evaluation (constraint values, gradient, stage derivatives) with the one kept
    /// aside for the feasibility correction.
    fn swap_evaluation(&mut self) {
        std::mem::swap(&mut self.cons, &mut self.corr_cons);
        std::mem::swap(&mut self.grad, &mut self.corr_grad);
        std::mem::swap(&mut self.stages, &mut self.corr_stages);
    }
}
