//! The MPC problem as a second-order-cone program for Clarabel: an independent solver for
//! the same optimum, and the benchmark baseline.
//!
//! Variables `z = [x_0..x_N, u_0..u_{N-1}, aux]`. Dynamics and `x_0 = x̂` are equalities
//! (zero cone). A quadratic term `w v²` (v = a·z) goes into `P` as `2 w a a'` (Clarabel
//! minimises `½ z'Pz + q'z`); the terminal `x_N'Px_N` as `2P`. A quartic term `w v⁴` becomes
//! `v² ≤ s`, `s² ≤ t`, cost `w t`, each `y² ≤ s` the rotated cone
//! `‖(s - 1, 2y)‖ ≤ s + 1` (power 8 chains once more). Other powers are not representable
//! this way and are refused.
#![allow(dead_code)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::SVector;
use stance_controller::{Problem, StageTermKind};

/// Clarabel's answer.
pub struct SocpSolution<const NU: usize> {
    /// Optimal inputs.
    pub u: Vec<SVector<f64, NU>>,
    /// Clarabel's objective.
    pub objective: f64,
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// A prepared SOCP (built once, solved many times in the benchmark).
pub struct Socp {
    n_var: usize,
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    u_offset: usize,
    nu: usize,
    horizon: usize,
    tight: bool,
}

struct Builder {
    n_var: usize,
    p: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    rows: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

impl Builder {
    fn new_var(&mut self) -> usize {
        self.q.push(0.0);
        self.n_var += 1;
        self.n_var - 1
    }
    fn quad(&mut self, a: &[(usize, f64)], w: f64) {
        for &(i, ai) in a {
            for &(j, aj) in a {
                if i <= j {
                    self.p.push((i, j, 2.0 * w * ai * aj));
                }
            }
        }
    }
    /// `y² ≤ s` with `y = a·z`, `s` a variable.
    fn square_below(&mut self, a: &[(usize, f64)], s: usize) {
        self.rows.push(vec![(s, -1.0)]);
        self.b.push(1.0);
        self.rows.push(vec![(s, -1.0)]);
        self.b.push(-1.0);
        self.rows
            .push(a.iter().map(|&(i, v)| (i, -2.0 * v)).collect());
        self.b.push(0.0);
        self.cones.push(SupportedConeT::SecondOrderConeT(3));
    }
    fn power_term(&mut self, a: &[(usize, f64)], w: f64, p: u32) -> Result<(), String> {
        match p {
            2 => self.quad(a, w),
            4 | 8 => {
                // Fold the weight into the form, w v^p = (w^{1/p} v)^p, so the cones see
                // O(1) numbers whatever the units (SI weights span 1e-1 to 1e10 here).
                let f = w.powf(1.0 / p as f64);
                let w = 1.0;
                let mut y: Vec<(usize, f64)> = a.iter().map(|&(i, v)| (i, v * f)).collect();
                let mut k = p;
                while k > 2 {
                    let s = self.new_var();
                    self.square_below(&y, s);
                    y = vec![(s, 1.0)];
                    k /= 2;
                }
                // y holds v^(p/2) bound: cost w y² for the last level.
                let s = self.new_var();
                self.square_below(&y, s);
                self.q[s] += w;
            }
            _ => return Err(format!("power {p} has no SOC form here (2, 4, 8 only)")),
        }
        Ok(())
    }
}

impl Socp {
    /// Builds the SOCP of `pb` from `x0`. `tight` asks Clarabel for 1e-12 tolerances.
    pub fn new<const NX: usize, const NU: usize>(
        pb: &Problem<NX, NU>,
        x0: &SVector<f64, NX>,
        tight: bool,
    ) -> Result<Socp, String> {
        let n = pb.horizon;
        let xi = |k: usize| NX * k;
        let u_offset = NX * (n + 1);
        let ui = |k: usize| u_offset + NU * k;
        let n0 = NX * (n + 1) + NU * n;
        let mut bl = Builder {
            n_var: n0,
            p: Vec::new(),
            q: vec![0.0; n0],
            rows: Vec::new(),
            b: Vec::new(),
            cones: Vec::new(),
        };
        // Equalities first (one zero cone).
        for i in 0..NX {
            bl.rows.push(vec![(xi(0) + i, 1.0)]);
            bl.b.push(x0[i]);
        }
        for k in 0..n {
            for i in 0..NX {
                let mut row = vec![(xi(k + 1) + i, 1.0)];
                for j in 0..NX {
                    row.push((xi(k) + j, -pb.a[(i, j)]));
                }
                for j in 0..NU {
                    row.push((ui(k) + j, -pb.b[(i, j)]));
                }
                bl.rows.push(row);
                bl.b.push(0.0);
            }
        }
        bl.cones.push(SupportedConeT::ZeroConeT(NX * (n + 1)));
        for k in 0..=n {
            for t in &pb.terms {
                let a: Vec<(usize, f64)> = match &t.kind {
                    StageTermKind::State(i) => vec![(xi(k) + i, 1.0)],
                    StageTermKind::Input(i) if k < n => vec![(ui(k) + i, 1.0)],
                    StageTermKind::Input(_) => continue,
                    StageTermKind::Linear(c, e) => {
                        if k == n && e.iter().any(|&v| v != 0.0) {
                            continue;
                        }
                        let mut a: Vec<(usize, f64)> = (0..NX)
                            .filter(|&j| c[j] != 0.0)
                            .map(|j| (xi(k) + j, c[j]))
                            .collect();
                        if k < n {
                            a.extend((0..NU).filter(|&j| e[j] != 0.0).map(|j| (ui(k) + j, e[j])));
                        }
                        a
                    }
                };
                if t.weight > 0.0 {
                    bl.power_term(&a, t.weight, t.power)?;
                }
            }
        }
        // The terms of x_N alone (a `tail` terminal's), each a state or a form of the state.
        for t in &pb.terminal_terms {
            let a: Vec<(usize, f64)> = match &t.kind {
                StageTermKind::State(i) => vec![(xi(n) + i, 1.0)],
                StageTermKind::Linear(c, _) => (0..NX)
                    .filter(|&j| c[j] != 0.0)
                    .map(|j| (xi(n) + j, c[j]))
                    .collect(),
                StageTermKind::Input(_) => return Err("a terminal term of an input".into()),
            };
            if t.weight > 0.0 {
                bl.power_term(&a, t.weight, t.power)?;
            }
        }
        if let Some(p) = &pb.terminal {
            for i in 0..NX {
                for j in i..NX {
                    bl.p.push((xi(n) + i, xi(n) + j, 2.0 * p[(i, j)]));
                }
            }
        }
        let nv = bl.n_var;
        let (pi, pj, pv): (Vec<_>, Vec<_>, Vec<_>) =
            bl.p.iter()
                .fold((vec![], vec![], vec![]), |mut acc, &(i, j, v)| {
                    acc.0.push(i);
                    acc.1.push(j);
                    acc.2.push(v);
                    acc
                });
        let mut ai = vec![];
        let mut aj = vec![];
        let mut av = vec![];
        for (r, row) in bl.rows.iter().enumerate() {
            for &(c, v) in row {
                ai.push(r);
                aj.push(c);
                av.push(v);
            }
        }
        Ok(Socp {
            n_var: nv,
            p: CscMatrix::new_from_triplets(nv, nv, pi, pj, pv),
            q: bl.q,
            a: CscMatrix::new_from_triplets(bl.rows.len(), nv, ai, aj, av),
            b: bl.b,
            cones: bl.cones,
            u_offset,
            nu: NU,
            horizon: n,
            tight,
        })
    }

    /// Solves with Clarabel (setup included, as a user of Clarabel would).
    pub fn solve<const NU: usize>(&self) -> SocpSolution<NU> {
        let mut sb = DefaultSettingsBuilder::<f64>::default();
        sb.verbose(false);
        if self.tight {
            sb.tol_gap_abs(1e-12)
                .tol_gap_rel(1e-12)
                .tol_feas(1e-12)
                .tol_ktratio(1e-10)
                .max_iter(400);
        }
        let settings = sb.build().expect("valid Clarabel settings");
        let mut solver =
            DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &self.cones, settings)
                .expect("valid SOCP data");
        solver.solve();
        let x = &solver.solution.x;
        let u = (0..self.horizon)
            .map(|k| SVector::<f64, NU>::from_fn(|i, _| x[self.u_offset + NU * k + i]))
            .collect();
        let _ = self.nu;
        SocpSolution {
            u,
            objective: solver.solution.obj_val,
            status: solver.solution.status,
            iterations: solver.solution.iterations,
        }
    }
}
