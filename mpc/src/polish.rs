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
//! Rounds after the first are low-rank updates, not new factorizations. The problem is linear
//! in its data, so the solution for a guess that differs from the factored one in m inputs is
//! the factored solution plus a combination of m directions: the factored problem's response
//! to a unit change of a fixed input's value, or of a free input's linear cost. Each direction
//! is one backward pass over the vector part, one forward and one adjoint pass with the stored
//! factors (T_k = BᵀP_xx + P_wx, L_k, the masks), about a tenth of a factorization; an m × m
//! system per env then puts the newly fixed inputs at their bounds and the newly freed ones at
//! zero gradient. A guess more than [`MAX_UPDATES`] inputs away, or a singular system, is
//! factored anew. From the fifth round on, a round changes only the most violated input: the
//! full PDAS update cycles on a few envs.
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
    /// Rounds used: Riccati solves and low-rank updates from one.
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
    active_set_with(problem, |k| at(u, k), tol)
}

/// [`active_set_of`] with stage k's inputs given by `u(k)`.
pub fn active_set_with<'a>(
    problem: &MpcProblem,
    u: impl Fn(usize) -> &'a [f64],
    tol: f64,
) -> Vec<BoundState> {
    let (n, nu) = (problem.horizon_steps, problem.nu);
    let mut set = vec![BoundState::Free; n * nu];
    for k in 0..n {
        let (lo, hi, uk) = (at(&problem.u_min, k), at(&problem.u_max, k), u(k));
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
    /// Per stage: T (nu × nx), the unmasked H_uu (nu × nu) and the free mask (nu) of the
    /// last solve, for the low-rank active-set updates ([`Group::refine`]).
    t_st: Vec<V>,
    huu_st: Vec<V>,
    free_st: Vec<V>,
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
    /// Scratch of the direction passes of [`Group::refine`], their results, and the current
    /// round's solutions (u, x, cost gradient).
    dir: DirScratch,
    store: Vec<PassResult>,
    cur_u: Vec<V>,
    cur_x: Vec<V>,
    cur_g: Vec<V>,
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
            t_st: v(n * nu * nx),
            huu_st: v(n * nu * nu),
            free_st: v(n * nu),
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
            dir: DirScratch::new(nx, nu, n),
            store: Vec::new(),
            cur_u: v(n * nu),
            cur_x: v(n * nx),
            cur_g: v(n * nu),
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
            t_st,
            huu_st,
            free_st,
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
            t_st[k * nu * nx..(k + 1) * nu * nx].copy_from_slice(&t);
            huu_st[k * nu * nu..(k + 1) * nu * nu].copy_from_slice(&huu);
            free_st[k * nu..(k + 1) * nu].copy_from_slice(&free);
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
        let st = Stages {
            nx,
            nu,
            n,
            a_st,
            b_st,
            a_cols_st,
            b_cols_st,
            shared_a,
            q,
            qf,
            r,
            rr,
        };
        adjoint_pass(
            &st,
            us,
            xs,
            Some(probs),
            &mut uref,
            &mut xr,
            lam,
            lam_next,
            grads,
        );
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

/// A group's stage data and weights, borrowed for one pass.
struct Stages<'a> {
    nx: usize,
    nu: usize,
    n: usize,
    a_st: &'a [Vec<V>],
    b_st: &'a [Vec<V>],
    a_cols_st: &'a [Vec<Vec<usize>>],
    b_cols_st: &'a [Vec<Vec<usize>>],
    shared_a: bool,
    q: &'a [V],
    qf: &'a [V],
    r: &'a [V],
    rr: &'a [V],
}

/// The adjoint pass: the cost gradient with respect to each u_k (other inputs held) at the
/// inputs `us` and states `xs` (n × nu, n × nx), into `grads`. `data`: the lanes' problems for
/// u₋₁ and the references; `None` for the homogeneous problem (all zero), whose gradient is
/// H·us. `uref`, `xr`, `lam`, `lam_next` are scratch.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn adjoint_pass(
    st: &Stages,
    us: &[V],
    xs: &[V],
    data: Option<&[&MpcProblem; PL]>,
    uref: &mut [V],
    xr: &mut [V],
    lam: &mut Vec<V>,
    lam_next: &mut Vec<V>,
    grads: &mut [V],
) {
    let (nx, nu, n) = (st.nx, st.nu, st.n);
    let (q, qf, r, rr) = (st.q, st.qf, st.r, st.rr);
    let refs = |dst: &mut [V], pick: &dyn Fn(&MpcProblem) -> &[f64]| match data {
        Some(probs) => gather(dst, &probs.map(pick)),
        None => dst.fill(VZ),
    };
    refs(xr, &|p| at(&p.x_ref, n - 1));
    for i in 0..nx {
        let x = xs[(n - 1) * nx + i];
        lam[i] = std::array::from_fn(|l| qf[i][l] * (x[l] - xr[i][l]));
    }
    for k in (0..n).rev() {
        let ka = if st.shared_a { 0 } else { k };
        let (a, b) = (&st.a_st[ka][..], &st.b_st[k][..]);
        let (a_cols, b_cols) = (&st.a_cols_st[ka][..], &st.b_cols_st[k][..]);
        refs(uref, &|p| at(&p.u_ref, k));
        for i in 0..nu {
            let uk = us[k * nu + i];
            let um = match (k, data) {
                (0, Some(probs)) => {
                    std::array::from_fn(|l| probs[l].u_prev.get(i).copied().unwrap_or(0.0))
                }
                (0, None) => VZ,
                _ => us[(k - 1) * nu + i],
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
            refs(xr, &|p| at(&p.x_ref, k - 1));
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
/// polished), at most `max_rounds` rounds per env. Each round fixes the free inputs that left
/// their box and frees the fixed inputs whose gradient points into it; an env stops when no
/// input changes (its KKT conditions hold: [`Polished::optimal`]) or at the round cap. Envs are
/// solved in SoA groups of [`POLISH_LANES`] in parallel (rayon): a Riccati solve, then rounds
/// of low-rank updates from its factors (module docs); an env whose guess moved too far is
/// re-packed into a new group solve. An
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
                    let lanes = chunk.len().min(PL);
                    let rounds: Vec<u32> = chunk.iter().map(|c| c.2 + 1).collect();
                    let steps = g.refine(&probs, &sets[..lanes], &rounds, max_rounds, tol);
                    chunk
                        .iter()
                        .zip(steps)
                        .map(|((env, _, _), step)| (*env, step))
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

/// At most this many inputs may differ from the factored active set in a low-rank update; a
/// guess further away is factored anew.
pub const MAX_UPDATES: usize = 24;

/// From this round on, a round changes only the most violated input: the full PDAS update
/// cycles on a few envs (24 of the bench's 4096 kept changing their set up to a cap of 24
/// rounds; with single-input rounds after the fourth, all 4096 reach the KKT conditions
/// within 12).
const SINGLE_AFTER: u32 = 4;

/// The PDAS rule on one env's solution for the active set `set`: fix the free inputs that left
/// their box, free the fixed inputs whose cost gradient points into it; with `single`, change
/// only the most violated of them (by its box violation or gradient). Returns the next set and
/// whether any condition is violated.
fn pdas_next(
    problem: &MpcProblem,
    set: &[BoundState],
    u: impl Fn(usize) -> f64,
    grads: impl Fn(usize) -> f64,
    tol: PolishTolerances,
    single: bool,
) -> (Vec<BoundState>, bool) {
    let (nu, n) = (problem.nu, problem.horizon_steps);
    let mut next = set.to_vec();
    let mut changed = false;
    // (input, new state, violation) of the most violated condition
    let mut worst: Option<(usize, BoundState, f64)> = None;
    for k in 0..n {
        let (lo, hi) = (at(&problem.u_min, k), at(&problem.u_max, k));
        for j in 0..nu {
            let i = k * nu + j;
            let Some(s) = next.get_mut(i) else {
                continue;
            };
            let (v, g) = (u(i), grads(i));
            let (lj, hj) = (
                lo.get(j).copied().unwrap_or(f64::NEG_INFINITY),
                hi.get(j).copied().unwrap_or(f64::INFINITY),
            );
            let new = match *s {
                BoundState::Equal => BoundState::Equal,
                BoundState::Free if v < lj - tol.primal => BoundState::Lower,
                BoundState::Free if v > hj + tol.primal => BoundState::Upper,
                BoundState::Lower if g < -tol.dual => BoundState::Free,
                BoundState::Upper if g > tol.dual => BoundState::Free,
                other => other,
            };
            if new != *s {
                let violation = match new {
                    BoundState::Lower => lj - v,
                    BoundState::Upper => v - hj,
                    _ => g.abs(),
                };
                if worst.is_none_or(|w| violation > w.2) {
                    worst = Some((i, new, violation));
                }
            }
            changed |= new != *s;
            if !single {
                *s = new;
            }
        }
    }
    if single
        && let Some((i, new, _)) = worst
        && let Some(s) = next.get_mut(i)
    {
        *s = new;
    }
    (next, changed)
}

/// The bound an input of `set` is fixed at (`None`: free).
fn fixed_value(problem: &MpcProblem, state: BoundState, i: usize) -> Option<f64> {
    let nu = problem.nu.max(1);
    let (k, j) = (i / nu, i % nu);
    match state {
        BoundState::Lower | BoundState::Equal => at(&problem.u_min, k).get(j).copied(),
        BoundState::Upper => at(&problem.u_max, k).get(j).copied(),
        BoundState::Free => None,
    }
}

/// The result of an env's solve (`u`, `x` flat, stage-major), its state bounds checked.
fn finish(
    problem: &MpcProblem,
    u: &[f64],
    x: &[f64],
    rounds: u32,
    kkt: bool,
    tol: PolishTolerances,
) -> Polished {
    let (nx, nu) = (problem.nx, problem.nu);
    let u: Vec<Vec<f64>> = u
        .chunks(nu.max(1))
        .map(|c| c.iter().map(|v| v + 0.0).collect())
        .collect();
    let x: Vec<Vec<f64>> = x
        .chunks(nx.max(1))
        .map(|c| c.iter().map(|v| v + 0.0).collect())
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
    Polished {
        u,
        x,
        rounds,
        optimal: kkt && states_ok,
    }
}

/// A unit change at one input of a lane: `var` (stage-major index) and whether it is a change
/// of a fixed input's value (`true`) or of a free input's linear cost.
#[derive(Clone, Copy)]
struct Unit {
    var: usize,
    value: bool,
}

/// Scratch of the direction passes (struct of arrays, like [`Group`]).
struct DirScratch {
    p: Vec<V>,
    v: Vec<V>,
    pn: Vec<V>,
    rhs: Vec<V>,
    ax: Vec<V>,
    w: Vec<V>,
    lam: Vec<V>,
    lam_next: Vec<V>,
    kff: Vec<V>,
    du: Vec<V>,
    dx: Vec<V>,
    dg: Vec<V>,
}

impl DirScratch {
    fn new(nx: usize, nu: usize, n: usize) -> Self {
        let v = |len: usize| vec![VZ; len];
        Self {
            p: v(nx + nu),
            v: v(nx),
            pn: v(nx),
            rhs: v(nu),
            ax: v(nx),
            w: v(nu),
            lam: v(nx),
            lam_next: v(nx),
            kff: v(n * nu),
            du: v(n * nu),
            dx: v(n * nx),
            dg: v(n * nu),
        }
    }
}

/// One env's state between the rounds of [`Group::refine`] (its solutions stay in the group's
/// struct-of-arrays scratch).
struct LaneRun {
    set: Vec<BoundState>,
    rounds: u32,
    /// The directions solved for this lane: input and the pass that holds it.
    dirs: Vec<(usize, usize)>,
    /// The next guess, its differences from the factored set, and the units still to solve.
    next: Vec<BoundState>,
    changes: Vec<usize>,
    todo: Vec<Unit>,
    done: Option<Step>,
}

/// The solutions of one direction pass (`n × nu`, `n × nx`, `n × nu`, struct of arrays).
struct PassResult {
    du: Vec<V>,
    dx: Vec<V>,
    dg: Vec<V>,
}

/// Solves the dense `m × m` system `mat · α = rhs` (row-major) by Gaussian elimination with
/// partial pivoting; `None` where a pivot is zero or a value is not finite.
fn solve_dense(mut mat: Vec<f64>, mut rhs: Vec<f64>, m: usize) -> Option<Vec<f64>> {
    for c in 0..m {
        let piv = (c..m).max_by(|&i, &j| mat[i * m + c].abs().total_cmp(&mat[j * m + c].abs()))?;
        let pv = mat[piv * m + c];
        if !(pv != 0.0 && pv.is_finite()) {
            return None;
        }
        if piv != c {
            for j in 0..m {
                mat.swap(c * m + j, piv * m + j);
            }
            rhs.swap(c, piv);
        }
        for i in c + 1..m {
            let f = mat[i * m + c] / pv;
            for j in c..m {
                mat[i * m + j] = (-f).mul_add(mat[c * m + j], mat[i * m + j]);
            }
            rhs[i] = (-f).mul_add(rhs[c], rhs[i]);
        }
    }
    for c in (0..m).rev() {
        let mut v = rhs[c];
        for j in c + 1..m {
            v = (-mat[c * m + j]).mul_add(rhs[j], v);
        }
        rhs[c] = v / mat[c * m + c];
    }
    rhs.iter().all(|v| v.is_finite()).then_some(rhs)
}

impl LaneRun {
    /// The next PDAS guess from lane `l`'s current solution in `cur` (u, x, cost gradient);
    /// `false` where the lane is finished (its result in `done`).
    #[allow(clippy::too_many_arguments)]
    fn advance(
        &mut self,
        problem: &MpcProblem,
        base: &[BoundState],
        cur: (&[V], &[V], &[V]),
        l: usize,
        max_rounds: u32,
        tol: PolishTolerances,
    ) -> bool {
        let (cu, cx, cg) = cur;
        let single = self.rounds >= SINGLE_AFTER;
        let (next, changed) =
            pdas_next(problem, &self.set, |i| cu[i][l], |i| cg[i][l], tol, single);
        if !changed || self.rounds >= max_rounds {
            let lane = |src: &[V]| -> Vec<f64> { src.iter().map(|v| v[l]).collect() };
            self.done = Some(Step::Done(finish(
                problem,
                &lane(cu),
                &lane(cx),
                self.rounds,
                !changed,
                tol,
            )));
            return false;
        }
        self.changes = (0..next.len())
            .filter(|&i| next.get(i) != base.get(i))
            .collect();
        if self.changes.len() > MAX_UPDATES {
            self.done = Some(Step::Again(next, self.rounds));
            return false;
        }
        self.todo = self
            .changes
            .iter()
            .filter(|c| !self.dirs.iter().any(|d| d.0 == **c))
            .map(|&var| Unit {
                var,
                value: base.get(var) != Some(&BoundState::Free),
            })
            .collect();
        self.next = next;
        true
    }

    /// The coefficients of lane `l`'s directions that solve `next` exactly from the factored
    /// solution (`u0`, `g0`): the fixed inputs of `next` at their bounds, the free ones at zero
    /// gradient. Writes them into `coef[pass][l]`; `false` (the lane goes back for a group
    /// solve) where the system is singular.
    fn coefficients(
        &mut self,
        problem: &MpcProblem,
        base: (&[V], &[V]),
        store: &[PassResult],
        coef: &mut [V],
        l: usize,
    ) -> bool {
        let (u0, g0) = base;
        let m = self.changes.len();
        let cols: Vec<usize> = self
            .changes
            .iter()
            .filter_map(|c| self.dirs.iter().find(|d| d.0 == *c).map(|d| d.1))
            .collect();
        if cols.len() != m {
            self.done = Some(Step::Again(std::mem::take(&mut self.next), self.rounds));
            return false;
        }
        let mut mat = vec![0.0; m * m];
        let mut rhs = vec![0.0; m];
        for (row, &c) in self.changes.iter().enumerate() {
            let fixed = self.next.get(c).and_then(|s| fixed_value(problem, *s, c));
            for (col, &pass) in cols.iter().enumerate() {
                let Some(d) = store.get(pass) else {
                    continue;
                };
                mat[row * m + col] = match fixed {
                    Some(_) => d.du[c][l],
                    None => d.dg[c][l],
                };
            }
            rhs[row] = match fixed {
                Some(b) => b - u0[c][l],
                None => -g0[c][l],
            };
        }
        let Some(alpha) = solve_dense(mat, rhs, m) else {
            self.done = Some(Step::Again(std::mem::take(&mut self.next), self.rounds));
            return false;
        };
        for (a, &pass) in alpha.iter().zip(&cols) {
            if let Some(cv) = coef.get_mut(pass) {
                cv[l] = *a;
            }
        }
        true
    }

    /// After the combination: the fixed inputs exactly at their bounds, a finiteness check,
    /// and `next` becomes the current set.
    fn settle(&mut self, problem: &MpcProblem, cur: (&mut [V], &[V], &[V]), l: usize) {
        let (cu, cx, cg) = cur;
        let next = std::mem::take(&mut self.next);
        for &c in &self.changes {
            if let Some(b) = next.get(c).and_then(|s| fixed_value(problem, *s, c))
                && let Some(v) = cu.get_mut(c)
            {
                v[l] = b;
            }
        }
        self.rounds += 1;
        let finite = cu
            .iter()
            .chain(cx.iter())
            .chain(cg.iter())
            .all(|v| v[l].is_finite());
        if !finite {
            self.done = Some(Step::Again(next, self.rounds));
            return;
        }
        self.set = next;
    }
}

impl Group {
    /// One direction pass: for every lane with a unit, the factored problem's response to it
    /// (into the scratch's `du`, `dx`, `dg`). The problem is linear in its data, so the
    /// response solves the homogeneous problem (x₀, u₋₁, e, references zero) with the stored
    /// factors: a backward pass over the vector part, a forward and an adjoint pass, no
    /// factorization. With H_us = [TA, −R_Δ]: p_x ← Aᵀ(p_x + Tᵀk), p_w ← −R_Δk backward, and
    /// u = k − H̃⁻¹M(TAx − R_Δu₋) forward. A lane without a unit computes zeros.
    #[inline(always)]
    fn direction_pass(&mut self, units: &[Option<Unit>; PL]) {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let Group {
            chols,
            inv_diags,
            t_st,
            huu_st,
            free_st,
            a_st,
            b_st,
            a_cols_st,
            b_cols_st,
            shared_a,
            q,
            qf,
            r,
            rr,
            dir,
            ..
        } = self;
        let stage_a = |k: usize| if *shared_a { 0 } else { k };
        let DirScratch {
            p,
            v,
            pn,
            rhs,
            ax,
            w,
            lam,
            lam_next,
            kff,
            du,
            dx,
            dg,
        } = dir;
        let at_stage: [Option<(usize, usize, bool)>; PL] =
            units.map(|u| u.map(|u| (u.var / nu, u.var % nu, u.value)));
        let last = at_stage
            .iter()
            .filter_map(|s| s.map(|s| s.0))
            .max()
            .unwrap_or(0)
            .min(n.saturating_sub(1));
        p.fill(VZ);
        kff.fill(VZ);
        // backward: a lane's stages after its unit's see no data (k = 0, p = 0)
        for k in (0..=last).rev() {
            let ka = stage_a(k);
            let (a, b) = (&a_st[ka][..], &b_st[k][..]);
            let (a_cols, b_cols) = (&a_cols_st[ka][..], &b_cols_st[k][..]);
            let free = &free_st[k * nu..(k + 1) * nu];
            let t = &t_st[k * nu * nx..(k + 1) * nu * nx];
            // g_u = p_w + Bᵀp_x
            for i in 0..nu {
                let mut s = p[nx + i];
                for &row in &b_cols[i] {
                    acc(&mut s, &b[row * nu + i], &p[row]);
                }
                rhs[i] = s;
            }
            // the units of this stage: a value change adds its H_uu column, a cost change 1
            let mut val = [[0.0; PL]; 1];
            let mut val_row = [usize::MAX; PL];
            for (l, s) in at_stage.iter().enumerate() {
                if let Some((k0, j0, value)) = *s
                    && k0 == k
                {
                    if value {
                        for (i, ri) in rhs.iter_mut().enumerate() {
                            ri[l] += huu_st[(k * nu + i) * nu + j0][l];
                        }
                        val[0][l] = 1.0;
                        val_row[l] = j0;
                    } else {
                        rhs[j0][l] += 1.0;
                    }
                }
            }
            for (i, ri) in rhs.iter_mut().enumerate() {
                let f = free[i];
                for l in 0..PL {
                    let c = if val_row[l] == i { val[0][l] } else { 0.0 };
                    ri[l] = -f[l] * ri[l] + (1.0 - f[l]) * c;
                }
            }
            let (chol, inv) = (
                &chols[k * nu * nu..(k + 1) * nu * nu],
                &inv_diags[k * nu..(k + 1) * nu],
            );
            tri_solve(rhs, chol, inv, nu);
            kff[k * nu..(k + 1) * nu].copy_from_slice(rhs);
            // v = p_x + Tᵀk
            for (rr_, vr) in v.iter_mut().enumerate() {
                let mut s = p[rr_];
                for c in 0..nu {
                    acc(&mut s, &t[c * nx + rr_], &rhs[c]);
                }
                *vr = s;
            }
            // p_x ← Aᵀv, p_w ← −R_Δk
            for (i, o) in pn.iter_mut().enumerate() {
                let mut s = VZ;
                for &row in &a_cols[i] {
                    acc(&mut s, &a[row * nx + i], &v[row]);
                }
                *o = s;
            }
            p[..nx].copy_from_slice(pn);
            for i in 0..nu {
                p[nx + i] = std::array::from_fn(|l| -rr[i][l] * rhs[i][l]);
            }
        }
        // forward from x₀ = 0, u₋₁ = 0
        for k in 0..n {
            let ka = stage_a(k);
            let (a, b) = (&a_st[ka][..], &b_st[k][..]);
            let (a_cols, b_cols) = (&a_cols_st[ka][..], &b_cols_st[k][..]);
            let free = &free_st[k * nu..(k + 1) * nu];
            let t = &t_st[k * nu * nx..(k + 1) * nu * nx];
            ax.fill(VZ);
            if k > 0 {
                for c in 0..nx {
                    let xc = dx[(k - 1) * nx + c];
                    for &row in &a_cols[c] {
                        acc(&mut ax[row], &a[row * nx + c], &xc);
                    }
                }
            }
            for i in 0..nu {
                let mut s: V = if k == 0 {
                    VZ
                } else {
                    let um = du[(k - 1) * nu + i];
                    std::array::from_fn(|l| -rr[i][l] * um[l])
                };
                for c in 0..nx {
                    acc(&mut s, &t[i * nx + c], &ax[c]);
                }
                w[i] = std::array::from_fn(|l| free[i][l] * s[l]);
            }
            let (chol, inv) = (
                &chols[k * nu * nu..(k + 1) * nu * nu],
                &inv_diags[k * nu..(k + 1) * nu],
            );
            tri_solve(w, chol, inv, nu);
            for i in 0..nu {
                let (f, wi) = (kff[k * nu + i], w[i]);
                du[k * nu + i] = std::array::from_fn(|l| f[l] - wi[l]);
            }
            dx[k * nx..(k + 1) * nx].copy_from_slice(ax);
            for c in 0..nu {
                let uc = du[k * nu + c];
                for &row in &b_cols[c] {
                    acc(&mut dx[k * nx + row], &b[row * nu + c], &uc);
                }
            }
        }
        // adjoint: dg = H du
        let st = Stages {
            nx,
            nu,
            n,
            a_st,
            b_st,
            a_cols_st,
            b_cols_st,
            shared_a: *shared_a,
            q,
            qf,
            r,
            rr,
        };
        adjoint_pass(&st, du, dx, None, rhs, v, lam, lam_next, dg);
    }

    /// The PDAS rounds of a group's lanes after a solve for their sets `sets` (`rounds`: the
    /// rounds each has used, this solve included). A round's guess that differs from the
    /// factored set in at most [`MAX_UPDATES`] inputs is solved exactly from this solve's
    /// factors by a low-rank update: one direction per differing input (solved for all lanes
    /// at once, a pass costing about a tenth of a factorization), a dense system in their
    /// count per lane, and the combination of the directions (struct of arrays). A guess
    /// further away, or an update whose system is singular, goes back for a new group solve.
    /// Each lane's result depends only on its own problem and guess.
    #[inline(always)]
    fn refine_impl(
        &mut self,
        probs: &[&MpcProblem; PL],
        sets: &[&[BoundState]],
        rounds: &[u32],
        max_rounds: u32,
        tol: PolishTolerances,
    ) -> Vec<Step> {
        let mut runs: Vec<LaneRun> = sets
            .iter()
            .zip(rounds)
            .enumerate()
            .map(|(l, (set, &rounds))| LaneRun {
                set: set.to_vec(),
                rounds,
                dirs: Vec::new(),
                next: Vec::new(),
                changes: Vec::new(),
                todo: Vec::new(),
                done: (!self.ok[l]).then_some(Step::Failed),
            })
            .collect();
        self.cur_u.clone_from(&self.us);
        self.cur_x.clone_from(&self.xs);
        self.cur_g.clone_from(&self.grads);
        let mut passes = 0usize;
        loop {
            let mut any = false;
            for (l, run) in runs.iter_mut().enumerate() {
                if run.done.is_none() {
                    let cur = (&self.cur_u[..], &self.cur_x[..], &self.cur_g[..]);
                    any |= run.advance(probs[l], sets[l], cur, l, max_rounds, tol);
                }
            }
            if !any {
                break;
            }
            let todo = runs
                .iter()
                .filter(|r| r.done.is_none())
                .map(|r| r.todo.len())
                .max()
                .unwrap_or(0);
            for j in 0..todo {
                let units: [Option<Unit>; PL] = std::array::from_fn(|l| {
                    runs.get(l)
                        .filter(|r| r.done.is_none())
                        .and_then(|r| r.todo.get(j).copied())
                });
                self.direction_pass(&units);
                if self.store.len() <= passes {
                    let (nx, nu, n) = (self.nx, self.nu, self.n);
                    self.store.push(PassResult {
                        du: vec![VZ; n * nu],
                        dx: vec![VZ; n * nx],
                        dg: vec![VZ; n * nu],
                    });
                }
                if let Some(s) = self.store.get_mut(passes) {
                    s.du.copy_from_slice(&self.dir.du);
                    s.dx.copy_from_slice(&self.dir.dx);
                    s.dg.copy_from_slice(&self.dir.dg);
                }
                for (l, run) in runs.iter_mut().enumerate() {
                    if let Some(Some(u)) = units.get(l) {
                        run.dirs.push((u.var, passes));
                    }
                }
                passes += 1;
            }
            // per lane its coefficients, then u = u₀ + Σ α du (and x, g) for all lanes at once
            let mut coef = vec![VZ; passes];
            let mut used = vec![false; passes];
            for (l, run) in runs.iter_mut().enumerate() {
                if run.done.is_none()
                    && run.coefficients(
                        probs[l],
                        (&self.us, &self.grads),
                        &self.store[..passes],
                        &mut coef,
                        l,
                    )
                {
                    for d in &run.dirs {
                        if let Some(u) = used.get_mut(d.1) {
                            *u = true;
                        }
                    }
                }
            }
            self.cur_u.copy_from_slice(&self.us);
            self.cur_x.copy_from_slice(&self.xs);
            self.cur_g.copy_from_slice(&self.grads);
            for (pass, c) in coef.iter().enumerate() {
                if !used[pass] {
                    continue;
                }
                let Some(s) = self.store.get(pass) else {
                    continue;
                };
                for (dst, src) in [
                    (&mut self.cur_u, &s.du),
                    (&mut self.cur_x, &s.dx),
                    (&mut self.cur_g, &s.dg),
                ] {
                    for (v, d) in dst.iter_mut().zip(src) {
                        acc(v, c, d);
                    }
                }
            }
            for (l, run) in runs.iter_mut().enumerate() {
                if run.done.is_none() {
                    let cur = (&mut self.cur_u[..], &self.cur_x[..], &self.cur_g[..]);
                    run.settle(probs[l], cur, l);
                }
            }
        }
        runs.into_iter()
            .map(|r| r.done.unwrap_or(Step::Failed))
            .collect()
    }

    fn refine(
        &mut self,
        probs: &[&MpcProblem; PL],
        sets: &[&[BoundState]],
        rounds: &[u32],
        max_rounds: u32,
        tol: PolishTolerances,
    ) -> Vec<Step> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            #[allow(unsafe_code)]
            // SAFETY: entered only if AVX2 and FMA were detected at run time.
            return unsafe { refine_avx2_fma(self, probs, sets, rounds, max_rounds, tol) };
        }
        self.refine_impl(probs, sets, rounds, max_rounds, tol)
    }
}

/// [`Group::refine_impl`] compiled with AVX2 and FMA (`mul_add` in both builds: the same
/// bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn refine_avx2_fma(
    g: &mut Group,
    probs: &[&MpcProblem; PL],
    sets: &[&[BoundState]],
    rounds: &[u32],
    max_rounds: u32,
    tol: PolishTolerances,
) -> Vec<Step> {
    g.refine_impl(probs, sets, rounds, max_rounds, tol)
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
