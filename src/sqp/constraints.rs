//! Constraint values and Jacobians of OCP (18) at the current iterate: dynamics (6), U (4), D
//! (11), g of (12) in C, X (3) and E (14). The rows of U, D and E come from the set types.

use super::SqpSolver;
use crate::cost::CostEval;
use crate::model::xi_derivatives;
use crate::sets::{aux_point_defined, aux_point_derivatives, aux_point_unchecked};
use nalgebra::{Matrix2x5, Matrix3x5, Matrix5, Vector2};

/// Per-stage derivative data at the current iterate.
#[derive(Debug, Clone, Copy)]
pub(super) struct StageEval {
    pub(super) cost: CostEval,
    pub(super) f_jac: Matrix3x5<f64>,
    pub(super) f_hess: [Matrix5<f64>; 2],
    pub(super) g_jac: Matrix2x5<f64>,
    pub(super) g_hess: [Matrix5<f64>; 2],
}

impl SqpSolver {
    /// Evaluate cost, constraint values, and (if `derivs`) all derivatives at `self.w`.
    pub(super) fn evaluate(&mut self, derivs: bool, exact: bool) -> f64 {
        let lay = &self.lay;
        let ocp = &self.ocp;
        let dt = ocp.model().dt();
        let mut cost = 0.0;
        let target = *ocp.target();
        let ws = ocp.workspace();
        let (uset, dset, eset) = (ocp.input_set(), ocp.turn_rate_set(), ocp.heading_set());
        let w = &self.w;
        let st = |k: usize| lay.state(w, k);
        let inp = |k: usize| lay.input(w, k);
        // equality residuals c (A d = -c)
        let x0 = st(0);
        for i in 0..3 {
            self.cons[i] = x0[i] - self.x0[i];
        }
        let xm = st(lay.m);
        for i in 0..3 {
            self.cons[lay.terminal_row() + i] = xm[i] - target[i];
        }
        self.grad.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..lay.m {
            let x = st(k);
            let u = inp(k);
            let kind = ocp.stage_kind(k);
            let (f, g);
            if derivs {
                let ce = ocp.cost().eval(&x, &u, kind, exact);
                cost += ce.value;
                for j in 0..5 {
                    self.grad[lay.x(k) + j] += ce.grad[j];
                }
                let fd = xi_derivatives(dt, &x, &u, exact);
                let (gv, gj, gh) = aux_point_derivatives(dt, &x, &u, exact);
                f = fd.value;
                g = gv;
                self.stages[k] = StageEval {
                    cost: ce,
                    f_jac: fd.jac,
                    f_hess: fd.hess,
                    g_jac: gj,
                    g_hess: gh,
                };
            } else {
                cost += ocp.cost().value(&x, &u, kind);
                f = ocp.model().f(&x, &u);
                g = if aux_point_defined(dt, &u) {
                    aux_point_unchecked(dt, &x, &u)
                } else {
                    Vector2::new(f64::INFINITY, f64::INFINITY)
                };
            }
            let xn = st(k + 1);
            for i in 0..3 {
                self.cons[lay.dyn_row(k) + i] = f[i] - xn[i];
            }
            let (u_row, d_row, g_row, x_row, e_row) = lay.stage_rows(k);
            if let Some(r) = u_row {
                self.cons[r..r + 4].copy_from_slice(&uset.constraint_values(&u));
            }
            self.cons[d_row..d_row + 2].copy_from_slice(&dset.constraint_values(&u));
            for (i, (nrm, off)) in ws.normals().iter().zip(ws.offsets()).enumerate() {
                self.cons[g_row + i] = nrm.dot(&g) - off;
            }
            if k >= 1 {
                let p = x.xy();
                for (i, (nrm, off)) in ws.normals().iter().zip(ws.offsets()).enumerate() {
                    self.cons[x_row + i] = nrm.dot(&p) - off;
                }
                self.cons[e_row..e_row + 2].copy_from_slice(&eset.constraint_values(&x));
            }
        }
        if !cost.is_finite() {
            return f64::INFINITY;
        }
        cost
    }

    /// Write the variable entries of A (dynamics and g Jacobians) into the slots.
    pub(super) fn fill_a_slots(&mut self) {
        let ws = self.ocp.workspace();
        for k in 0..self.lay.m {
            let se = &self.stages[k];
            let sl = &self.slots[k];
            for i in 0..3 {
                for j in 0..5 {
                    self.qp.a_slots[sl.dyn_jac + 5 * i + j] = se.f_jac[(i, j)];
                }
            }
            for (i, nrm) in ws.normals().iter().enumerate() {
                for j in 0..5 {
                    self.qp.a_slots[sl.g_rows + 5 * i + j] =
                        nrm[0] * se.g_jac[(0, j)] + nrm[1] * se.g_jac[(1, j)];
                }
            }
        }
    }
}
