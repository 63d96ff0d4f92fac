//! Active-set polish of a box-constrained problem: fix a guessed set of inputs at their bounds,
//! solve the remaining equality-constrained LQ problem exactly by a Riccati recursion over the
//! stages, check the KKT conditions, and update the guess (primal-dual active set) until they
//! hold.
//!
//! ADMM identifies which inputs sit at their bounds long before its iterates are accurate, and a
//! warm-started closed-loop solve inherits an almost right active set from the previous plan. For
//! a fixed active set the problem is an LQ problem whose exact solution costs about as much as
//! a few ADMM iterations (one backward and one forward pass over the horizon), and its KKT
//! conditions tell whether the guess was right: the free inputs lie inside their boxes and every
//! fixed input's cost gradient points out of its box. Where they hold, the returned solution is
//! the QP optimum to rounding, not an approximation at a residual.
//!
//! The recursion runs on the augmented state s_k = [x_k; u_{k−1}] (the rate cost couples
//! neighbouring inputs). With V_{k+1}(s) = ½sᵀPs + pᵀs the stage's Q-function has
//! H_uu = R + R_Δ + GᵀPG, H_us = [(BᵀP_xx + P_wx)A, −R_Δ], G = [B; I]; a fixed input j contributes
//! its value c_j to the right-hand side and an identity row and column to the masked H̃_uu, so
//! every stage keeps the full input dimension. u_k = K_k s_k + k_k with K = −H̃⁻¹MH_us, and the
//! next value is P = H_ss − YᵀY, Y = L⁻¹MH_us (L the Cholesky factor of H̃), p = g_s + H_usᵀk.
//!
//! Scope: input boxes only. Problems with friction cones are not polished (the cone is not a
//! box); finite state bounds are checked on the result, and a violated one makes the polish
//! fail (the caller keeps its ADMM solution).

use crate::problem::{MpcProblem, NO_BOUND};

/// Where an input component sits in an active-set guess.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoundState {
    /// Strictly inside its box (or with no bound).
    Free,
    /// Fixed at its lower bound.
    Lower,
    /// Fixed at its upper bound.
    Upper,
    /// Lower and upper bound are equal (an input forced to a value, e.g. a swing foot's force).
    Equal,
}

/// Result of [`polish`].
#[derive(Clone, Debug, PartialEq)]
pub struct Polished {
    /// Inputs `u[k]` = u_k.
    pub u: Vec<Vec<f64>>,
    /// States `x[k]` = x_{k+1}.
    pub x: Vec<Vec<f64>>,
    /// Riccati solves used.
    pub rounds: u32,
    /// Whether the KKT conditions hold (to the tolerances) at the returned solution.
    pub optimal: bool,
}

/// Tolerances of the KKT check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolishTolerances {
    /// A free input may leave its box by this much (in its own units) before it is fixed.
    pub primal: f64,
    /// A fixed input's cost gradient may point into its box by this much before it is freed
    /// (cost units per input unit).
    pub dual: f64,
}

impl Default for PolishTolerances {
    fn default() -> Self {
        Self {
            primal: 1e-9,
            dual: 1e-9,
        }
    }
}

fn at<'a>(v: &'a [Vec<f64>], k: usize) -> &'a [f64] {
    v.get(k)
        .or_else(|| v.first())
        .map(Vec::as_slice)
        .unwrap_or(&[])
}

/// The active-set guess of an input trajectory: a component is fixed where it lies within
/// `tol`·max(1, |bound|) of a bound (a box with equal bounds is always [`BoundState::Equal`]).
pub fn active_set_of(problem: &MpcProblem, u: &[Vec<f64>], tol: f64) -> Vec<BoundState> {
    let (n, nu) = (problem.horizon_steps, problem.nu);
    let mut set = vec![BoundState::Free; n * nu];
    for k in 0..n {
        let (lo, hi, uk) = (at(&problem.u_min, k), at(&problem.u_max, k), at(u, k));
        for j in 0..nu {
            let (l, h) = (lo.get(j).copied(), hi.get(j).copied());
            let v = uk.get(j).copied().unwrap_or(0.0);
            set[k * nu + j] = match (l, h) {
                (Some(l), Some(h)) if l == h => BoundState::Equal,
                (Some(l), _) if l > -NO_BOUND && v <= l + tol * l.abs().max(1.0) => {
                    BoundState::Lower
                }
                (_, Some(h)) if h < NO_BOUND && v >= h - tol * h.abs().max(1.0) => {
                    BoundState::Upper
                }
                _ => BoundState::Free,
            };
        }
    }
    set
}

/// Envs per SoA group of the batched Riccati solve (f64 lanes: two 256-bit vectors per lane
/// operation under AVX2).
pub const POLISH_LANES: usize = 8;
const PL: usize = POLISH_LANES;
type V = [f64; PL];
const VZ: V = [0.0; PL];

#[inline(always)]
fn fma(a: f64, b: f64, c: f64) -> f64 {
    a.mul_add(b, c)
}

/// Lane-wise multiply-add `acc += x ∘ y`.
#[inline(always)]
fn acc(acc: &mut V, x: &V, y: &V) {
    for l in 0..PL {
        acc[l] = fma(x[l], y[l], acc[l]);
    }
}

/// Scratch and results of one group's LQ solve (`PL` envs, struct of arrays, env innermost).
struct Group {
    nx: usize,
    nu: usize,
    n: usize,
    pm: Vec<V>,
    pv: Vec<V>,
    pn: Vec<V>,
    pvn: Vec<V>,
    /// Per stage: Y_k = L_k⁻¹MH_us (nu × ns) and L_k (nu × nu); u_k = k_k − L_k⁻ᵀY_k s_k.
    ys: Vec<V>,
    chols: Vec<V>,
    inv_diags: Vec<V>,
    ffwd: Vec<V>,
    /// Rows of each column of A_k / B_k that are nonzero in some lane.
    a_cols: Vec<Vec<usize>>,
    b_cols: Vec<Vec<usize>>,
    a: Vec<V>,
    pa: Vec<V>,
    b: Vec<V>,
    e: Vec<V>,
    t: Vec<V>,
    huu: Vec<V>,
    hus: Vec<V>,
    ht: Vec<V>,
    chol: Vec<V>,
    inv_diag: Vec<V>,
    y: Vec<V>,
    rhs: Vec<V>,
    gu: Vec<V>,
    ph: Vec<V>,
    free: Vec<V>,
    value: Vec<V>,
    q: Vec<V>,
    qf: Vec<V>,
    r: Vec<V>,
    rr: Vec<V>,
    lam: Vec<V>,
    lam_next: Vec<V>,
    s: Vec<V>,
    /// Inputs `n × nu`, states `n × nx`, cost gradients `n × nu` of the last solve.
    us: Vec<V>,
    xs: Vec<V>,
    grads: Vec<V>,
    ok: [bool; PL],
}

/// `dst[i][l] = src_l[i]` for the lanes' vectors (missing entries 0).
fn gather(dst: &mut [V], lanes: &[&[f64]; PL]) {
    for (i, d) in dst.iter_mut().enumerate() {
        for l in 0..PL {
            d[l] = lanes[l].get(i).copied().unwrap_or(0.0);
        }
    }
}

impl Group {
    fn new(nx: usize, nu: usize, n: usize) -> Self {
        let ns = nx + nu;
        let v = |len: usize| vec![VZ; len];
        Self {
            nx,
            nu,
            n,
            pm: v(ns * ns),
            pv: v(ns),
            pn: v(ns * ns),
            pvn: v(ns),
            ys: v(n * nu * ns),
            chols: v(n * nu * nu),
            inv_diags: v(n * nu),
            ffwd: v(n * nu),
            a_cols: vec![Vec::new(); nx],
            b_cols: vec![Vec::new(); nu],
            a: v(nx * nx),
            pa: v(nx * nx),
            b: v(nx * nu),
            e: v(nx),
            t: v(nu * nx),
            huu: v(nu * nu),
            hus: v(nu * ns),
            ht: v(nu * nu),
            chol: v(nu * nu),
            inv_diag: v(nu),
            y: v(nu * ns),
            rhs: v(nu),
            gu: v(nu),
            ph: v(ns),
            free: v(nu),
            value: v(nu),
            q: v(nx),
            qf: v(nx),
            r: v(nu),
            rr: v(nu),
            lam: v(nx),
            lam_next: v(nx),
            s: v(ns),
            us: v(n * nu),
            xs: v(n * nx),
            grads: v(n * nu),
            ok: [true; PL],
        }
    }

    fn load_stage(&mut self, probs: &[&MpcProblem; PL], k: usize) {
        let (nx, nu) = (self.nx, self.nu);
        gather(&mut self.a, &probs.map(|p| at(&p.a, k)));
        gather(&mut self.b, &probs.map(|p| at(&p.b, k)));
        gather(&mut self.e, &probs.map(|p| at(&p.e, k)));
        let nonzero = |v: &V| v.iter().any(|x| *x != 0.0);
        for (c, rows) in self.a_cols.iter_mut().enumerate() {
            rows.clear();
            rows.extend((0..nx).filter(|&r| nonzero(&self.a[r * nx + c])));
        }
        for (c, rows) in self.b_cols.iter_mut().enumerate() {
            rows.clear();
            rows.extend((0..nx).filter(|&r| nonzero(&self.b[r * nu + c])));
        }
    }

    /// The exact solve of every lane's LQ problem with the inputs of its set fixed at their
    /// bounds, into `us`, `xs`, `grads`; `ok[l]` is false where a stage's masked Hessian is not
    /// positive definite or a value is not finite.
    #[inline(always)]
    fn solve_impl(&mut self, probs: &[&MpcProblem; PL], sets: &[&[BoundState]; PL]) {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let ns = nx + nu;
        self.ok = [true; PL];
        gather(&mut self.q, &probs.map(|p| p.weights.q_diag.as_slice()));
        gather(&mut self.qf, &probs.map(|p| p.weights.qf_diag.as_slice()));
        gather(&mut self.r, &probs.map(|p| p.weights.r_diag.as_slice()));
        gather(
            &mut self.rr,
            &probs.map(|p| p.weights.r_rate_diag.as_slice()),
        );
        // V_N(s) = ½(x − r)ᵀQ_f(x − r)
        self.pm.fill(VZ);
        self.pv.fill(VZ);
        gather(&mut self.pv[..nx], &probs.map(|p| at(&p.x_ref, n - 1)));
        for i in 0..nx {
            let (qf, pv) = (self.qf[i], &mut self.pv[i]);
            for l in 0..PL {
                self.pm[i * ns + i][l] = qf[l];
                pv[l] = -qf[l] * pv[l];
            }
        }
        let mut lo = vec![VZ; nu];
        let mut hi = vec![VZ; nu];
        let mut uref = vec![VZ; nu];
        let mut xr = vec![VZ; nx];
        for k in (0..n).rev() {
            self.load_stage(probs, k);
            gather(&mut lo, &probs.map(|p| at(&p.u_min, k)));
            gather(&mut hi, &probs.map(|p| at(&p.u_max, k)));
            gather(&mut uref, &probs.map(|p| at(&p.u_ref, k)));
            for j in 0..nu {
                for l in 0..PL {
                    let (f, c) = match sets[l].get(k * nu + j) {
                        Some(BoundState::Lower | BoundState::Equal) => (0.0, lo[j][l]),
                        Some(BoundState::Upper) => (0.0, hi[j][l]),
                        _ => (1.0, 0.0),
                    };
                    self.free[j][l] = f;
                    self.value[j][l] = c;
                }
            }
            // ph = P h + p, h = [e; 0]
            for i in 0..ns {
                let mut s = self.pv[i];
                for c in 0..nx {
                    acc(&mut s, &self.pm[i * ns + c], &self.e[c]);
                }
                self.ph[i] = s;
            }
            // T = BᵀP_xx + P_wx (nu × nx)
            for i in 0..nu {
                for c in 0..nx {
                    let mut s = self.pm[(nx + i) * ns + c];
                    for &row in &self.b_cols[i] {
                        acc(&mut s, &self.b[row * nu + i], &self.pm[row * ns + c]);
                    }
                    self.t[i * nx + c] = s;
                }
            }
            // H_uu = R + R_Δ + T B + BᵀP_xw + P_ww (lower triangle, mirrored)
            for i in 0..nu {
                for j in 0..=i {
                    let mut s = self.pm[(nx + i) * ns + nx + j];
                    for &row in &self.b_cols[j] {
                        acc(&mut s, &self.t[i * nx + row], &self.b[row * nu + j]);
                    }
                    for &row in &self.b_cols[i] {
                        acc(&mut s, &self.b[row * nu + i], &self.pm[row * ns + nx + j]);
                    }
                    if i == j {
                        for l in 0..PL {
                            s[l] += self.r[i][l] + self.rr[i][l];
                        }
                    }
                    self.huu[i * nu + j] = s;
                    self.huu[j * nu + i] = s;
                }
            }
            // H_us = [T A, −R_Δ]
            for i in 0..nu {
                for c in 0..nx {
                    let mut s = VZ;
                    for &row in &self.a_cols[c] {
                        acc(&mut s, &self.t[i * nx + row], &self.a[row * nx + c]);
                    }
                    self.hus[i * ns + c] = s;
                }
                for j in 0..nu {
                    self.hus[i * ns + nx + j] = if i == j { self.rr[i].map(|v| -v) } else { VZ };
                }
            }
            // g_u = −R u_ref + Bᵀph_x + ph_w
            for i in 0..nu {
                let mut s = self.ph[nx + i];
                for l in 0..PL {
                    s[l] -= self.r[i][l] * uref[i][l];
                }
                for &row in &self.b_cols[i] {
                    acc(&mut s, &self.b[row * nu + i], &self.ph[row]);
                }
                self.gu[i] = s;
            }
            // masked system: fixed rows and columns become identity, their values move to the
            // right-hand side; M H_us has the fixed rows zero
            for i in 0..nu {
                let fi = self.free[i];
                let mut rhs = self.gu[i];
                for j in 0..nu {
                    let (fj, h) = (self.free[j], self.huu[i * nu + j]);
                    let mut m = VZ;
                    for l in 0..PL {
                        m[l] = fi[l] * fj[l] * h[l];
                        rhs[l] = fma((1.0 - fj[l]) * h[l], self.value[j][l], rhs[l]);
                    }
                    if i == j {
                        for l in 0..PL {
                            m[l] += 1.0 - fi[l];
                        }
                    }
                    self.ht[i * nu + j] = m;
                }
                for l in 0..PL {
                    rhs[l] = -fi[l] * rhs[l] + (1.0 - fi[l]) * self.value[i][l];
                }
                self.rhs[i] = rhs;
                for c in 0..ns {
                    let h = self.hus[i * ns + c];
                    self.y[i * ns + c] = std::array::from_fn(|l| fi[l] * h[l]);
                }
            }
            // Cholesky H̃ = L Lᵀ (lower, row-major)
            for j in 0..nu {
                let mut d = self.ht[j * nu + j];
                for c in 0..j {
                    let lj = self.chol[j * nu + c];
                    for l in 0..PL {
                        d[l] = fma(-lj[l], lj[l], d[l]);
                    }
                }
                for l in 0..PL {
                    if !(d[l] > 0.0 && d[l].is_finite()) {
                        self.ok[l] = false;
                        d[l] = 1.0;
                    }
                }
                let dj = d.map(f64::sqrt);
                let inv = dj.map(|v| 1.0 / v);
                self.chol[j * nu + j] = dj;
                self.inv_diag[j] = inv;
                for i in j + 1..nu {
                    let mut s = self.ht[i * nu + j];
                    for c in 0..j {
                        let (li, lj) = (self.chol[i * nu + c], self.chol[j * nu + c]);
                        for l in 0..PL {
                            s[l] = fma(-li[l], lj[l], s[l]);
                        }
                    }
                    for l in 0..PL {
                        s[l] *= inv[l];
                    }
                    self.chol[i * nu + j] = s;
                }
            }
            // Y = L⁻¹ M H_us (rows), then k = H̃⁻¹ rhs
            for i in 0..nu {
                let inv = self.inv_diag[i];
                for col in 0..ns {
                    let mut s = self.y[i * ns + col];
                    for c in 0..i {
                        let lic = self.chol[i * nu + c];
                        let yc = self.y[c * ns + col];
                        for l in 0..PL {
                            s[l] = fma(-lic[l], yc[l], s[l]);
                        }
                    }
                    self.y[i * ns + col] = std::array::from_fn(|l| s[l] * inv[l]);
                }
            }
            self.tri_solve_rhs();
            self.ys[k * nu * ns..(k + 1) * nu * ns].copy_from_slice(&self.y);
            self.chols[k * nu * nu..(k + 1) * nu * nu].copy_from_slice(&self.chol);
            self.inv_diags[k * nu..(k + 1) * nu].copy_from_slice(&self.inv_diag);
            self.ffwd[k * nu..(k + 1) * nu].copy_from_slice(&self.rhs);
            // P_k = H_ss − YᵀY, H_ss = [Q + AᵀP_xxA, 0; 0, R_Δ]; p_k = g_s + H_usᵀk
            let stage_cost = k >= 1;
            if stage_cost {
                gather(&mut xr, &probs.map(|p| at(&p.x_ref, k - 1)));
            }
            for row in 0..nx {
                for j in 0..nx {
                    let mut s = VZ;
                    for &c in &self.a_cols[j] {
                        acc(&mut s, &self.pm[row * ns + c], &self.a[c * nx + j]);
                    }
                    self.pa[row * nx + j] = s;
                }
            }
            self.pn.fill(VZ);
            for i in 0..nx {
                for j in 0..=i {
                    let mut s = VZ;
                    for &row in &self.a_cols[i] {
                        acc(&mut s, &self.a[row * nx + i], &self.pa[row * nx + j]);
                    }
                    if i == j && stage_cost {
                        for l in 0..PL {
                            s[l] += self.q[i][l];
                        }
                    }
                    self.pn[i * ns + j] = s;
                }
            }
            for i in 0..nu {
                self.pn[(nx + i) * ns + nx + i] = self.rr[i];
            }
            // − YᵀY on the lower triangle, then mirrored (P stays exactly symmetric)
            for i in 0..ns {
                for j in 0..=i {
                    let mut p = self.pn[i * ns + j];
                    for c in 0..nu {
                        let (yi, yj) = (self.y[c * ns + i], self.y[c * ns + j]);
                        for l in 0..PL {
                            p[l] = fma(-yi[l], yj[l], p[l]);
                        }
                    }
                    self.pn[i * ns + j] = p;
                    self.pn[j * ns + i] = p;
                }
            }
            for i in 0..ns {
                let mut s = VZ;
                if i < nx {
                    if stage_cost {
                        for l in 0..PL {
                            s[l] = -self.q[i][l] * xr[i][l];
                        }
                    }
                    for &row in &self.a_cols[i] {
                        acc(&mut s, &self.a[row * nx + i], &self.ph[row]);
                    }
                }
                for c in 0..nu {
                    acc(&mut s, &self.hus[c * ns + i], &self.rhs[c]);
                }
                self.pvn[i] = s;
            }
            std::mem::swap(&mut self.pm, &mut self.pn);
            std::mem::swap(&mut self.pv, &mut self.pvn);
        }
        // forward pass: u_k = K_k s_k + k_k, x_{k+1} = A x_k + B u_k + e_k
        gather(&mut self.s[..nx], &probs.map(|p| p.x0.as_slice()));
        gather(&mut self.s[nx..], &probs.map(|p| p.u_prev.as_slice()));
        for k in 0..n {
            self.load_stage(probs, k);
            // w = Y_k s_k, u_k = k_k − L_k⁻ᵀ w
            let (ys, ch) = (
                &self.ys[k * nu * ns..(k + 1) * nu * ns],
                &self.chols[k * nu * nu..(k + 1) * nu * nu],
            );
            let inv = &self.inv_diags[k * nu..(k + 1) * nu];
            let mut w = vec![VZ; nu];
            for (i, wi) in w.iter_mut().enumerate() {
                for c in 0..ns {
                    acc(wi, &ys[i * ns + c], &self.s[c]);
                }
            }
            for i in (0..nu).rev() {
                let mut v = w[i];
                for c in i + 1..nu {
                    let (lci, wc) = (ch[c * nu + i], w[c]);
                    for l in 0..PL {
                        v[l] = fma(-lci[l], wc[l], v[l]);
                    }
                }
                w[i] = std::array::from_fn(|l| v[l] * inv[i][l]);
            }
            for i in 0..nu {
                let (f, wi) = (self.ffwd[k * nu + i], w[i]);
                self.us[k * nu + i] = std::array::from_fn(|l| f[l] - wi[l]);
            }
            for i in 0..nx {
                let mut v = self.e[i];
                for c in 0..nx {
                    acc(&mut v, &self.a[i * nx + c], &self.s[c]);
                }
                for c in 0..nu {
                    acc(&mut v, &self.b[i * nu + c], &self.us[k * nu + c]);
                }
                self.xs[k * nx + i] = v;
            }
            self.s[..nx].copy_from_slice(&self.xs[k * nx..(k + 1) * nx]);
            self.s[nx..].copy_from_slice(&self.us[k * nu..(k + 1) * nu]);
        }
        // adjoint pass: the cost gradient with respect to each u_k (other inputs held)
        gather(&mut xr, &probs.map(|p| at(&p.x_ref, n - 1)));
        for i in 0..nx {
            let x = self.xs[(n - 1) * nx + i];
            self.lam[i] = std::array::from_fn(|l| self.qf[i][l] * (x[l] - xr[i][l]));
        }
        for k in (0..n).rev() {
            self.load_stage(probs, k);
            gather(&mut uref, &probs.map(|p| at(&p.u_ref, k)));
            for i in 0..nu {
                let uk = self.us[k * nu + i];
                let um = if k == 0 {
                    self.s_prev(probs, i)
                } else {
                    self.us[(k - 1) * nu + i]
                };
                let mut g: V = std::array::from_fn(|l| {
                    self.r[i][l] * (uk[l] - uref[i][l]) + self.rr[i][l] * (uk[l] - um[l])
                });
                if k + 1 < n {
                    let up = self.us[(k + 1) * nu + i];
                    for l in 0..PL {
                        g[l] -= self.rr[i][l] * (up[l] - uk[l]);
                    }
                }
                for row in 0..nx {
                    acc(&mut g, &self.b[row * nu + i], &self.lam[row]);
                }
                self.grads[k * nu + i] = g;
            }
            if k >= 1 {
                gather(&mut xr, &probs.map(|p| at(&p.x_ref, k - 1)));
                for i in 0..nx {
                    let x = self.xs[(k - 1) * nx + i];
                    let mut v: V = std::array::from_fn(|l| self.q[i][l] * (x[l] - xr[i][l]));
                    for c in 0..nx {
                        acc(&mut v, &self.a[c * nx + i], &self.lam[c]);
                    }
                    self.lam_next[i] = v;
                }
                std::mem::swap(&mut self.lam, &mut self.lam_next);
            }
        }
        for l in 0..PL {
            let finite = self
                .us
                .iter()
                .chain(&self.xs)
                .chain(&self.grads)
                .all(|v| v[l].is_finite());
            self.ok[l] &= finite;
        }
    }

    /// `rhs ← H̃⁻¹ rhs` through the current stage's factor (forward, then backward).
    #[inline(always)]
    fn tri_solve_rhs(&mut self) {
        let nu = self.nu;
        for i in 0..nu {
            let mut v = self.rhs[i];
            for c in 0..i {
                let (lic, rc) = (self.chol[i * nu + c], self.rhs[c]);
                for l in 0..PL {
                    v[l] = fma(-lic[l], rc[l], v[l]);
                }
            }
            let inv = self.inv_diag[i];
            self.rhs[i] = std::array::from_fn(|l| v[l] * inv[l]);
        }
        for i in (0..nu).rev() {
            let mut v = self.rhs[i];
            for c in i + 1..nu {
                let (lci, rc) = (self.chol[c * nu + i], self.rhs[c]);
                for l in 0..PL {
                    v[l] = fma(-lci[l], rc[l], v[l]);
                }
            }
            let inv = self.inv_diag[i];
            self.rhs[i] = std::array::from_fn(|l| v[l] * inv[l]);
        }
    }

    /// Component `i` of every lane's previous input u_{−1}.
    fn s_prev(&self, probs: &[&MpcProblem; PL], i: usize) -> V {
        std::array::from_fn(|l| probs[l].u_prev.get(i).copied().unwrap_or(0.0))
    }

    fn solve(&mut self, probs: &[&MpcProblem; PL], sets: &[&[BoundState]; PL]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            #[allow(unsafe_code)]
            // SAFETY: entered only if AVX2 and FMA were detected at run time.
            unsafe {
                solve_avx2_fma(self, probs, sets)
            };
            return;
        }
        self.solve_impl(probs, sets);
    }
}

/// [`Group::solve_impl`] compiled with AVX2 and FMA (the lane loops become 256-bit FMAs; the
/// arithmetic is `mul_add` in both builds, so results are the same bit for bit).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn solve_avx2_fma(g: &mut Group, probs: &[&MpcProblem; PL], sets: &[&[BoundState]; PL]) {
    g.solve_impl(probs, sets);
}

/// Whether [`polish`] applies to a problem: no friction cones and a non-empty horizon.
pub fn polishable(problem: &MpcProblem) -> bool {
    problem.cones.is_none() && problem.horizon_steps > 0 && problem.nx > 0
}

/// Primal-dual active-set polish of a batch, each env from its guess `starts[i]` (`None`: not
/// polished), at most `max_rounds` Riccati solves per env. Each round fixes the free inputs that
/// left their box and frees the fixed inputs whose gradient points into it; an env stops when no
/// input changes (its KKT conditions hold: [`Polished::optimal`]) or at the round cap. Envs are
/// solved in SoA groups of [`POLISH_LANES`], re-packed every round, in parallel (rayon); an
/// env's result depends only on its own problem and guess (bit-identical for any batch and
/// thread count). `None` for envs without a guess, with cones, with dimensions other than the
/// first env's, or whose solve failed (a stage Hessian not positive definite, a non-finite
/// value).
pub fn polish_batch(
    problems: &[MpcProblem],
    starts: &[Option<Vec<BoundState>>],
    max_rounds: u32,
    tol: PolishTolerances,
) -> Vec<Option<Polished>> {
    use rayon::prelude::*;
    let mut out: Vec<Option<Polished>> = vec![None; problems.len()];
    let Some(first) = problems.first() else {
        return out;
    };
    let (nx, nu, n) = (first.nx, first.nu, first.horizon_steps);
    // (env, guess, rounds so far)
    let mut pending: Vec<(usize, Vec<BoundState>, u32)> = problems
        .iter()
        .zip(starts)
        .enumerate()
        .filter_map(|(i, (p, s))| {
            let s = s.as_ref()?;
            (polishable(p) && p.nx == nx && p.nu == nu && p.horizon_steps == n && s.len() == n * nu)
                .then(|| (i, s.clone(), 0))
        })
        .collect();
    if max_rounds == 0 {
        return out;
    }
    while !pending.is_empty() {
        let results: Vec<Vec<(usize, Step)>> = pending
            .par_chunks(PL)
            .map_init(
                || Group::new(nx, nu, n),
                |g, chunk| {
                    let pick = |l: usize| chunk.get(l).or(chunk.first());
                    let probs: [&MpcProblem; PL] = std::array::from_fn(|l| {
                        pick(l).and_then(|c| problems.get(c.0)).unwrap_or(first)
                    });
                    let sets: [&[BoundState]; PL] =
                        std::array::from_fn(|l| pick(l).map(|c| c.1.as_slice()).unwrap_or(&[]));
                    g.solve(&probs, &sets);
                    chunk
                        .iter()
                        .enumerate()
                        .filter_map(|(l, (env, set, rounds))| {
                            let p = problems.get(*env)?;
                            let rounds = rounds + 1;
                            if !g.ok[l] {
                                return Some((*env, Step::Failed));
                            }
                            Some((*env, g.update(l, p, set, rounds, max_rounds, tol)))
                        })
                        .collect()
                },
            )
            .collect();
        pending = Vec::new();
        for (env, r) in results.into_iter().flatten() {
            match r {
                Step::Done(pol) => {
                    if let Some(o) = out.get_mut(env) {
                        *o = Some(pol);
                    }
                }
                Step::Failed => {}
                Step::Again(set, rounds) => pending.push((env, set, rounds)),
            }
        }
    }
    out
}

/// What a round does with an env.
enum Step {
    /// Stopped: KKT conditions hold or the round cap was reached.
    Done(Polished),
    /// The next guess and the rounds used so far.
    Again(Vec<BoundState>, u32),
    /// The solve failed (not positive definite, non-finite).
    Failed,
}

impl Group {
    /// One PDAS update of lane `l` after a solve: the next guess (`Err`) or the result.
    fn update(
        &self,
        l: usize,
        problem: &MpcProblem,
        set: &[BoundState],
        rounds: u32,
        max_rounds: u32,
        tol: PolishTolerances,
    ) -> Step {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let mut next = set.to_vec();
        let mut changed = false;
        for k in 0..n {
            let (lo, hi) = (at(&problem.u_min, k), at(&problem.u_max, k));
            for j in 0..nu {
                let (v, g) = (self.us[k * nu + j][l], self.grads[k * nu + j][l]);
                let (lj, hj) = (
                    lo.get(j).copied().unwrap_or(f64::NEG_INFINITY),
                    hi.get(j).copied().unwrap_or(f64::INFINITY),
                );
                let Some(s) = next.get_mut(k * nu + j) else {
                    continue;
                };
                let new = match *s {
                    BoundState::Equal => BoundState::Equal,
                    BoundState::Free if v < lj - tol.primal => BoundState::Lower,
                    BoundState::Free if v > hj + tol.primal => BoundState::Upper,
                    BoundState::Lower if g < -tol.dual => BoundState::Free,
                    BoundState::Upper if g > tol.dual => BoundState::Free,
                    other => other,
                };
                changed |= new != *s;
                *s = new;
            }
        }
        if changed && rounds < max_rounds {
            return Step::Again(next, rounds);
        }
        let u: Vec<Vec<f64>> = (0..n)
            .map(|k| (0..nu).map(|j| self.us[k * nu + j][l] + 0.0).collect())
            .collect();
        let x: Vec<Vec<f64>> = (0..n)
            .map(|k| (0..nx).map(|i| self.xs[k * nx + i][l] + 0.0).collect())
            .collect();
        let states_ok = x.iter().enumerate().all(|(k, xk)| {
            let (lo, hi) = (at(&problem.x_min, k), at(&problem.x_max, k));
            xk.iter().enumerate().all(|(i, v)| {
                lo.get(i)
                    .is_none_or(|b| *b <= -NO_BOUND || *v >= b - tol.primal)
                    && hi
                        .get(i)
                        .is_none_or(|b| *b >= NO_BOUND || *v <= b + tol.primal)
            })
        });
        Step::Done(Polished {
            u,
            x,
            rounds,
            optimal: !changed && states_ok,
        })
    }
}

/// [`polish_batch`] for one problem.
pub fn polish(
    problem: &MpcProblem,
    start: &[BoundState],
    max_rounds: u32,
    tol: PolishTolerances,
) -> Option<Polished> {
    polish_batch(
        std::slice::from_ref(problem),
        &[Some(start.to_vec())],
        max_rounds,
        tol,
    )
    .pop()
    .flatten()
}
