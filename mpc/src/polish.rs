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
    /// A_k, B_k, e_k of every stage and, per column of A_k / B_k, the rows that are nonzero in
    /// some lane; loaded once per solve (one entry for A and e where every lane shares one).
    a_st: Vec<Vec<V>>,
    b_st: Vec<Vec<V>>,
    e_st: Vec<Vec<V>>,
    a_cols_st: Vec<Vec<Vec<usize>>>,
    b_cols_st: Vec<Vec<Vec<usize>>>,
    shared_a: bool,
    shared_e: bool,
    pa: Vec<V>,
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
            a_st: vec![v(nx * nx); n],
            b_st: vec![v(nx * nu); n],
            e_st: vec![v(nx); n],
            a_cols_st: vec![vec![Vec::new(); nx]; n],
            b_cols_st: vec![vec![Vec::new(); nu]; n],
            shared_a: false,
            shared_e: false,
            pa: v(nx * nx),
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

    /// Loads every stage's A_k, B_k, e_k and column patterns (A and e once where all lanes
    /// share one).
    fn load_all(&mut self, probs: &[&MpcProblem; PL]) {
        let (nx, nu) = (self.nx, self.nu);
        self.shared_a = probs.iter().all(|p| p.a.len() == 1);
        self.shared_e = probs.iter().all(|p| p.e.len() == 1);
        let nonzero = |v: &V| v.iter().any(|x| *x != 0.0);
        for k in 0..self.n {
            if k == 0 || !self.shared_a {
                gather(&mut self.a_st[k], &probs.map(|p| at(&p.a, k)));
                for (c, rows) in self.a_cols_st[k].iter_mut().enumerate() {
                    rows.clear();
                    rows.extend((0..nx).filter(|&r| nonzero(&self.a_st[k][r * nx + c])));
                }
            }
            if k == 0 || !self.shared_e {
                gather(&mut self.e_st[k], &probs.map(|p| at(&p.e, k)));
            }
            gather(&mut self.b_st[k], &probs.map(|p| at(&p.b, k)));
            for (c, rows) in self.b_cols_st[k].iter_mut().enumerate() {
                rows.clear();
                rows.extend((0..nx).filter(|&r| nonzero(&self.b_st[k][r * nu + c])));
            }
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
        self.load_all(probs);
        let Group {
            pm,
            pv,
            pn,
            pvn,
            ys,
            chols,
            inv_diags,
            ffwd,
            a_st,
            b_st,
            e_st,
            a_cols_st,
            b_cols_st,
            shared_a,
            shared_e,
            pa,
            t,
            huu,
            hus,
            ht,
            chol,
            inv_diag,
            y,
            rhs,
            gu,
            ph,
            free,
            value,
            q,
            qf,
            r,
            rr,
            lam,
            lam_next,
            s,
            us,
            xs,
            grads,
            ok,
            ..
        } = self;
        let (shared_a, shared_e) = (*shared_a, *shared_e);
        let stage = |k: usize| {
            let ka = if shared_a { 0 } else { k };
            let ke = if shared_e { 0 } else { k };
            (ka, ke)
        };
        gather(q, &probs.map(|p| p.weights.q_diag.as_slice()));
        gather(qf, &probs.map(|p| p.weights.qf_diag.as_slice()));
        gather(r, &probs.map(|p| p.weights.r_diag.as_slice()));
        gather(rr, &probs.map(|p| p.weights.r_rate_diag.as_slice()));
        // V_N(s) = ½(x − r)ᵀQ_f(x − r)
        pm.fill(VZ);
        pv.fill(VZ);
        gather(&mut pv[..nx], &probs.map(|p| at(&p.x_ref, n - 1)));
        for i in 0..nx {
            let (qf, pv) = (qf[i], &mut pv[i]);
            for l in 0..PL {
                pm[i * ns + i][l] = qf[l];
                pv[l] = -qf[l] * pv[l];
            }
        }
        let mut lo = vec![VZ; nu];
        let mut hi = vec![VZ; nu];
        let mut uref = vec![VZ; nu];
        let mut xr = vec![VZ; nx];
        let mut w = vec![VZ; nu];
        for k in (0..n).rev() {
            let (ka, ke) = stage(k);
            let (a, b, e) = (&a_st[ka][..], &b_st[k][..], &e_st[ke][..]);
            let (a_cols, b_cols) = (&a_cols_st[ka][..], &b_cols_st[k][..]);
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
                    free[j][l] = f;
                    value[j][l] = c;
                }
            }
            // ph = P h + p, h = [e; 0]
            for i in 0..ns {
                let mut s = pv[i];
                for c in 0..nx {
                    acc(&mut s, &pm[i * ns + c], &e[c]);
                }
                ph[i] = s;
            }
            // T = BᵀP_xx + P_wx (nu × nx)
            for i in 0..nu {
                for c in 0..nx {
                    let mut s = pm[(nx + i) * ns + c];
                    for &row in &b_cols[i] {
                        acc(&mut s, &b[row * nu + i], &pm[row * ns + c]);
                    }
                    t[i * nx + c] = s;
                }
            }
            // H_uu = R + R_Δ + T B + BᵀP_xw + P_ww (lower triangle, mirrored)
            for i in 0..nu {
                for j in 0..=i {
                    let mut s = pm[(nx + i) * ns + nx + j];
                    for &row in &b_cols[j] {
                        acc(&mut s, &t[i * nx + row], &b[row * nu + j]);
                    }
                    for &row in &b_cols[i] {
                        acc(&mut s, &b[row * nu + i], &pm[row * ns + nx + j]);
                    }
                    if i == j {
                        for l in 0..PL {
                            s[l] += r[i][l] + rr[i][l];
                        }
                    }
                    huu[i * nu + j] = s;
                    huu[j * nu + i] = s;
                }
            }
            // H_us = [T A, −R_Δ]
            for i in 0..nu {
                for c in 0..nx {
                    let mut s = VZ;
                    for &row in &a_cols[c] {
                        acc(&mut s, &t[i * nx + row], &a[row * nx + c]);
                    }
                    hus[i * ns + c] = s;
                }
                for j in 0..nu {
                    hus[i * ns + nx + j] = if i == j { rr[i].map(|v| -v) } else { VZ };
                }
            }
            // g_u = −R u_ref + Bᵀph_x + ph_w
            for i in 0..nu {
                let mut s = ph[nx + i];
                for l in 0..PL {
                    s[l] -= r[i][l] * uref[i][l];
                }
                for &row in &b_cols[i] {
                    acc(&mut s, &b[row * nu + i], &ph[row]);
                }
                gu[i] = s;
            }
            // masked system: fixed rows and columns become identity, their values move to the
            // right-hand side; M H_us has the fixed rows zero
            for i in 0..nu {
                let fi = free[i];
                let mut rv = gu[i];
                for j in 0..nu {
                    let (fj, h) = (free[j], huu[i * nu + j]);
                    let mut m = VZ;
                    for l in 0..PL {
                        m[l] = fi[l] * fj[l] * h[l];
                        rv[l] = fma((1.0 - fj[l]) * h[l], value[j][l], rv[l]);
                    }
                    if i == j {
                        for l in 0..PL {
                            m[l] += 1.0 - fi[l];
                        }
                    }
                    ht[i * nu + j] = m;
                }
                for l in 0..PL {
                    rv[l] = -fi[l] * rv[l] + (1.0 - fi[l]) * value[i][l];
                }
                rhs[i] = rv;
                for c in 0..ns {
                    let h = hus[i * ns + c];
                    y[i * ns + c] = std::array::from_fn(|l| fi[l] * h[l]);
                }
            }
            // Cholesky H̃ = L Lᵀ (lower, row-major)
            for j in 0..nu {
                let mut d = ht[j * nu + j];
                for c in 0..j {
                    let lj = chol[j * nu + c];
                    for l in 0..PL {
                        d[l] = fma(-lj[l], lj[l], d[l]);
                    }
                }
                for l in 0..PL {
                    if !(d[l] > 0.0 && d[l].is_finite()) {
                        ok[l] = false;
                        d[l] = 1.0;
                    }
                }
                let dj = d.map(f64::sqrt);
                let inv = dj.map(|v| 1.0 / v);
                chol[j * nu + j] = dj;
                inv_diag[j] = inv;
                for i in j + 1..nu {
                    let mut s = ht[i * nu + j];
                    for c in 0..j {
                        let (li, lj) = (chol[i * nu + c], chol[j * nu + c]);
                        for l in 0..PL {
                            s[l] = fma(-li[l], lj[l], s[l]);
                        }
                    }
                    for l in 0..PL {
                        s[l] *= inv[l];
                    }
                    chol[i * nu + j] = s;
                }
            }
            // Y = L⁻¹ M H_us (rows), then k = H̃⁻¹ rhs
            // (four columns at a time: eight independent FMA chains). The u_{k−1} columns of
            // M H_us are the diagonal −M R_Δ, so Y's column nx + j is zero in rows < j: those
            // rows are skipped and the sums start at row j.
            for i in 0..nu {
                let inv = inv_diag[i];
                let mut col = 0;
                while col + 4 <= ns {
                    let c0 = col.saturating_sub(nx);
                    if i < c0 {
                        col += 4;
                        continue;
                    }
                    let mut s4: [V; 4] = std::array::from_fn(|m| y[i * ns + col + m]);
                    for c in c0..i {
                        let lic = chol[i * nu + c];
                        for (m, sm) in s4.iter_mut().enumerate() {
                            let yc = y[c * ns + col + m];
                            for l in 0..PL {
                                sm[l] = fma(-lic[l], yc[l], sm[l]);
                            }
                        }
                    }
                    for (m, sm) in s4.iter().enumerate() {
                        y[i * ns + col + m] = std::array::from_fn(|l| sm[l] * inv[l]);
                    }
                    col += 4;
                }
                for col in col..ns {
                    let c0 = col.saturating_sub(nx);
                    if i < c0 {
                        continue;
                    }
                    let mut s = y[i * ns + col];
                    for c in c0..i {
                        let lic = chol[i * nu + c];
                        let yc = y[c * ns + col];
                        for l in 0..PL {
                            s[l] = fma(-lic[l], yc[l], s[l]);
                        }
                    }
                    y[i * ns + col] = std::array::from_fn(|l| s[l] * inv[l]);
                }
            }
            tri_solve(rhs, chol, inv_diag, nu);
            ys[k * nu * ns..(k + 1) * nu * ns].copy_from_slice(&y);
            chols[k * nu * nu..(k + 1) * nu * nu].copy_from_slice(&chol);
            inv_diags[k * nu..(k + 1) * nu].copy_from_slice(&inv_diag);
            ffwd[k * nu..(k + 1) * nu].copy_from_slice(&rhs);
            // P_k = H_ss − YᵀY, H_ss = [Q + AᵀP_xxA, 0; 0, R_Δ]; p_k = g_s + H_usᵀk
            let stage_cost = k >= 1;
            if stage_cost {
                gather(&mut xr, &probs.map(|p| at(&p.x_ref, k - 1)));
            }
            for row in 0..nx {
                for j in 0..nx {
                    let mut s = VZ;
                    for &c in &a_cols[j] {
                        acc(&mut s, &pm[row * ns + c], &a[c * nx + j]);
                    }
                    pa[row * nx + j] = s;
                }
            }
            pn.fill(VZ);
            for i in 0..nx {
                for j in 0..=i {
                    let mut s = VZ;
                    for &row in &a_cols[i] {
                        acc(&mut s, &a[row * nx + i], &pa[row * nx + j]);
                    }
                    if i == j && stage_cost {
                        for l in 0..PL {
                            s[l] += q[i][l];
                        }
                    }
                    pn[i * ns + j] = s;
                }
            }
            for i in 0..nu {
                pn[(nx + i) * ns + nx + i] = rr[i];
            }
            // − YᵀY on the lower triangle, then mirrored (P stays exactly symmetric)
            // (four entries of a row at a time: eight independent FMA chains; Y's column i ≥ nx
            // is zero above row i − nx, so row i's sums start there)
            for i in 0..ns {
                let c0 = i.saturating_sub(nx);
                let mut j = 0;
                while j + 4 <= i + 1 {
                    let mut p4: [V; 4] = std::array::from_fn(|m| pn[i * ns + j + m]);
                    for c in c0..nu {
                        let yi = y[c * ns + i];
                        for (m, pm) in p4.iter_mut().enumerate() {
                            let yj = y[c * ns + j + m];
                            for l in 0..PL {
                                pm[l] = fma(-yi[l], yj[l], pm[l]);
                            }
                        }
                    }
                    for (m, p) in p4.iter().enumerate() {
                        pn[i * ns + j + m] = *p;
                        pn[(j + m) * ns + i] = *p;
                    }
                    j += 4;
                }
                for j in j..=i {
                    let mut p = pn[i * ns + j];
                    for c in c0..nu {
                        let (yi, yj) = (y[c * ns + i], y[c * ns + j]);
                        for l in 0..PL {
                            p[l] = fma(-yi[l], yj[l], p[l]);
                        }
                    }
                    pn[i * ns + j] = p;
                    pn[j * ns + i] = p;
                }
            }
            for i in 0..ns {
                let mut s = VZ;
                if i < nx {
                    if stage_cost {
                        for l in 0..PL {
                            s[l] = -q[i][l] * xr[i][l];
                        }
                    }
                    for &row in &a_cols[i] {
                        acc(&mut s, &a[row * nx + i], &ph[row]);
                    }
                }
                for c in 0..nu {
                    acc(&mut s, &hus[c * ns + i], &rhs[c]);
                }
                pvn[i] = s;
            }
            std::mem::swap(pm, pn);
            std::mem::swap(pv, pvn);
        }
        // forward pass: u_k = K_k s_k + k_k, x_{k+1} = A x_k + B u_k + e_k
        gather(&mut s[..nx], &probs.map(|p| p.x0.as_slice()));
        gather(&mut s[nx..], &probs.map(|p| p.u_prev.as_slice()));
        for k in 0..n {
            let (ka, ke) = stage(k);
            let (a, b, e) = (&a_st[ka][..], &b_st[k][..], &e_st[ke][..]);
            // w = Y_k s_k, u_k = k_k − L_k⁻ᵀ w
            let (ys, ch) = (
                &ys[k * nu * ns..(k + 1) * nu * ns],
                &chols[k * nu * nu..(k + 1) * nu * nu],
            );
            let inv = &inv_diags[k * nu..(k + 1) * nu];
            for (i, wi) in w.iter_mut().enumerate() {
                let mut v = VZ;
                // Y_k's column nx + j is zero in rows < j
                for c in 0..(nx + i + 1).min(ns) {
                    acc(&mut v, &ys[i * ns + c], &s[c]);
                }
                *wi = v;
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
                let (f, wi) = (ffwd[k * nu + i], w[i]);
                us[k * nu + i] = std::array::from_fn(|l| f[l] - wi[l]);
            }
            for i in 0..nx {
                let mut v = e[i];
                for c in 0..nx {
                    acc(&mut v, &a[i * nx + c], &s[c]);
                }
                for c in 0..nu {
                    acc(&mut v, &b[i * nu + c], &us[k * nu + c]);
                }
                xs[k * nx + i] = v;
            }
            s[..nx].copy_from_slice(&xs[k * nx..(k + 1) * nx]);
            s[nx..].copy_from_slice(&us[k * nu..(k + 1) * nu]);
        }
        // adjoint pass: the cost gradient with respect to each u_k (other inputs held)
        gather(&mut xr, &probs.map(|p| at(&p.x_ref, n - 1)));
        for i in 0..nx {
            let x = xs[(n - 1) * nx + i];
            lam[i] = std::array::from_fn(|l| qf[i][l] * (x[l] - xr[i][l]));
        }
        for k in (0..n).rev() {
            let ka = stage(k).0;
            let (a, b) = (&a_st[ka][..], &b_st[k][..]);
            let (a_cols, b_cols) = (&a_cols_st[ka][..], &b_cols_st[k][..]);
            gather(&mut uref, &probs.map(|p| at(&p.u_ref, k)));
            for i in 0..nu {
                let uk = us[k * nu + i];
                let um = if k == 0 {
                    std::array::from_fn(|l| probs[l].u_prev.get(i).copied().unwrap_or(0.0))
                } else {
                    us[(k - 1) * nu + i]
                };
                let mut g: V = std::array::from_fn(|l| {
                    r[i][l] * (uk[l] - uref[i][l]) + rr[i][l] * (uk[l] - um[l])
                });
                if k + 1 < n {
                    let up = us[(k + 1) * nu + i];
                    for l in 0..PL {
                        g[l] -= rr[i][l] * (up[l] - uk[l]);
                    }
                }
                for &row in &b_cols[i] {
                    acc(&mut g, &b[row * nu + i], &lam[row]);
                }
                grads[k * nu + i] = g;
            }
            if k >= 1 {
                gather(&mut xr, &probs.map(|p| at(&p.x_ref, k - 1)));
                for i in 0..nx {
                    let x = xs[(k - 1) * nx + i];
                    let mut v: V = std::array::from_fn(|l| q[i][l] * (x[l] - xr[i][l]));
                    for &c in &a_cols[i] {
                        acc(&mut v, &a[c * nx + i], &lam[c]);
                    }
                    lam_next[i] = v;
                }
                std::mem::swap(lam, lam_next);
            }
        }
        for l in 0..PL {
            let finite = us
                .iter()
                .chain(xs.iter())
                .chain(grads.iter())
                .all(|v| v[l].is_finite());
            ok[l] &= finite;
        }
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

/// `rhs ← H̃⁻¹ rhs` through a stage's factor L (forward, then backward substitution).
#[inline(always)]
fn tri_solve(rhs: &mut [V], chol: &[V], inv_diag: &[V], nu: usize) {
    for i in 0..nu {
        let mut v = rhs[i];
        for c in 0..i {
            let (lic, rc) = (chol[i * nu + c], rhs[c]);
            for l in 0..PL {
                v[l] = fma(-lic[l], rc[l], v[l]);
            }
        }
        let inv = inv_diag[i];
        rhs[i] = std::array::from_fn(|l| v[l] * inv[l]);
    }
    for i in (0..nu).rev() {
        let mut v = rhs[i];
        for c in i + 1..nu {
            let (lci, rc) = (chol[c * nu + i], rhs[c]);
            for l in 0..PL {
                v[l] = fma(-lci[l], rc[l], v[l]);
            }
        }
        let inv = inv_diag[i];
        rhs[i] = std::array::from_fn(|l| v[l] * inv[l]);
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
            .map(|chunk| {
                with_group(nx, nu, n, |g| {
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
                        .collect::<Vec<_>>()
                })
            })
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

thread_local! {
    /// Each rayon worker's group scratch, reused across rounds and calls (every solve
    /// overwrites what it reads, so results do not depend on what a group held before).
    static GROUP: std::cell::RefCell<Option<Group>> = const { std::cell::RefCell::new(None) };
}

/// Runs `f` on this thread's group scratch for dimensions (nx, nu, n), made on first use.
fn with_group<R>(nx: usize, nu: usize, n: usize, f: impl FnOnce(&mut Group) -> R) -> R {
    let fits = |g: &Group| g.nx == nx && g.nu == nu && g.n == n;
    GROUP.with(|cell| match cell.try_borrow_mut() {
        Ok(mut slot) => {
            if !slot.as_ref().is_some_and(fits) {
                *slot = Some(Group::new(nx, nu, n));
            }
            match slot.as_mut() {
                Some(g) => f(g),
                None => f(&mut Group::new(nx, nu, n)),
            }
        }
        Err(_) => f(&mut Group::new(nx, nu, n)),
    })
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
