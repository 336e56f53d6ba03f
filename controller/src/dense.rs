//! Dense KKT reference (faer): the Newton step at `(x, u)` from the full KKT matrix
//! `[[H, C'], [C, 0]] [Δ; ν] = [-g; 0]`, with `H` and `g` the Hessian and gradient of `J` over
//! `s = [x_0..x_N, u_0..u_{N-1}]` and `C` the linearised constraints
//! `Δx_0 = 0`, `Δx_{k+1} - A Δx_k - B Δu_k = 0`. O((N(nx+nu))^3): a test reference and
//! a benchmark baseline, not the product.

use crate::problem::{Problem, StageDerivatives};
use faer::Mat;
use faer::linalg::solvers::Solve;
use nalgebra::{SMatrix, SVector};

/// The Newton step `(dx, du)` at `(x, u)` by a dense LU solve of the KKT system.
pub fn newton_step<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
) -> (Vec<SVector<f64, NX>>, Vec<SVector<f64, NU>>) {
    let n = pb.horizon;
    let nz = NX * (n + 1) + NU * n;
    let nc = NX * (n + 1);
    let xi = |k: usize| NX * k; // offset of x_k
    let ui = |k: usize| NX * (n + 1) + NU * k; // offset of u_k
    let mut kkt = Mat::<f64>::zeros(nz + nc, nz + nc);
    let mut rhs = Mat::<f64>::zeros(nz + nc, 1);
    let mut d = StageDerivatives::default();
    for k in 0..n {
        pb.stage_derivatives(&x[k], &u[k], &mut d);
        let (q, r, Q, S, R) = (&d.q, &d.r, &d.Q, &d.S, &d.R);
        for i in 0..NX {
            rhs[(xi(k) + i, 0)] = -q[i];
            for j in 0..NX {
                kkt[(xi(k) + i, xi(k) + j)] += Q[(i, j)];
            }
        }
        for i in 0..NU {
            rhs[(ui(k) + i, 0)] = -r[i];
            for j in 0..NU {
                kkt[(ui(k) + i, ui(k) + j)] += R[(i, j)];
            }
            for j in 0..NX {
                kkt[(ui(k) + i, xi(k) + j)] += S[(i, j)];
                kkt[(xi(k) + j, ui(k) + i)] += S[(i, j)];
            }
        }
    }
    let (mut q, mut Q) = (SVector::<f64, NX>::zeros(), SMatrix::<f64, NX, NX>::zeros());
    pb.terminal_derivatives(&x[n], &mut q, &mut Q);
    for i in 0..NX {
        rhs[(xi(n) + i, 0)] = -q[i];
        for j in 0..NX {
            kkt[(xi(n) + i, xi(n) + j)] += Q[(i, j)];
        }
    }
    // Constraints: rows nz.. ; C and C'.
    let mut put = |row: usize, col: usize, v: f64| {
        kkt[(nz + row, col)] += v;
        kkt[(col, nz + row)] += v;
    };
    for i in 0..NX {
        put(i, xi(0) + i, 1.0);
    }
    for k in 0..n {
        for i in 0..NX {
            let row = NX * (k + 1) + i;
            put(row, xi(k + 1) + i, 1.0);
            for j in 0..NX {
                put(row, xi(k) + j, -pb.a[(i, j)]);
            }
            for j in 0..NU {
                put(row, ui(k) + j, -pb.b[(i, j)]);
            }
        }
    }
    let sol = kkt.partial_piv_lu().solve(&rhs);
    let dx = (0..=n)
        .map(|k| SVector::from_fn(|i, _| sol[(xi(k) + i, 0)]))
        .collect();
    let du = (0..n)
        .map(|k| SVector::from_fn(|i, _| sol[(ui(k) + i, 0)]))
        .collect();
    (dx, du)
}
