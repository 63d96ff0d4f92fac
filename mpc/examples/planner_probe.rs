//! Planner (compact biped, 256 envs, warm, its tolerance) in a closed loop with model mismatch:
//! CPU ms per solve and iterations, and the accuracy of the last re-plan of 128 envs against
//! Clarabel (median relative u₀ error, median of each env's max CoM error).
use mpcrl_mpc::bench::{advance_along_plans, process_cpu_secs, random_inputs};
use mpcrl_mpc::{
    CentroidalInput, CentroidalParams, CentroidalPlanner, ClarabelSettings, solve_clarabel,
};

/// `planner_probe [eps] [max_iter] [variant]` (defaults 1e-2, the planner's cap, its settings). The
/// RL training setting is `planner_probe 2.5e-2 100` (biped preset: eps 2.5e-2, cap 100).
fn main() {
    let arg = |i: usize| std::env::args().nth(i).and_then(|s| s.parse::<f64>().ok());
    let eps: f64 = arg(1).unwrap_or(1e-2);
    let mut p = CentroidalParams::compact_biped();
    p.solver.eps = eps;
    if let Some(cap) = arg(2) {
        p.solver.max_iter = cap as u32;
    }
    // arg 3: settings variant, e.g. `relax=1.6,adaptive,interval=10,tol=2,rho=4,polish=8`
    for part in std::env::args().nth(3).unwrap_or_default().split(',') {
        let (k, v) = part.split_once('=').unwrap_or((part, ""));
        let num = v.parse::<f64>().ok();
        match (k, num) {
            ("relax", Some(a)) => p.solver.relaxation = a,
            ("adaptive", _) => p.solver.adaptive_rho = true,
            ("interval", Some(i)) => p.solver.rho_adapt_interval = i as u32,
            ("tol", Some(t)) => p.solver.rho_adapt_tolerance = t,
            ("rho", Some(r)) => p.solver.rho = r,
            ("polish", Some(r)) => p.solver.polish_rounds = r as u32,
            _ => {}
        }
    }
    let envs = 256;
    let solves = 40;
    let Ok(mut planner) = CentroidalPlanner::new(p.clone(), envs) else {
        return;
    };
    let mut inputs: Vec<CentroidalInput> = random_inputs(&p, envs, 3);
    let mut rng = 12345u64;
    let mut uni = move || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let (mut secs, mut wall, mut its, mut n, mut capped) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut all_its = Vec::new();
    let (mut rel, mut com) = (Vec::new(), Vec::new());
    for k in 0..solves {
        let (t, w) = (process_cpu_secs(), std::time::Instant::now());
        let Ok(plans) = planner.plan(&inputs) else {
            break;
        };
        if k >= 5 {
            secs += process_cpu_secs() - t;
            wall += w.elapsed().as_secs_f64();
            for pl in plans {
                its += pl.iterations as f64;
                n += 1.0;
                all_its.push(pl.iterations);
                if pl.iterations >= p.solver.max_iter {
                    capped += 1.0;
                }
            }
        }
        if k >= 15 && k % 5 == 4 {
            accuracy(&planner, &mut rel, &mut com);
        }
        let plans = planner.plans();
        advance_along_plans(&p, &mut inputs, plans, 0.1, 0.05, &mut uni);
    }
    let m = (solves - 5) as f64;
    rel.sort_by(f64::total_cmp);
    com.sort_by(f64::total_cmp);
    let med = |v: &[f64]| v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "re-plans 20, 25, …, 40 vs Clarabel (64 envs each): median rel u0 error {:.2e}, median CoM error {:.2} mm",
        med(&rel),
        med(&com) * 1e3
    );
    all_its.sort_unstable();
    let q = |f: f64| {
        all_its
            .get(((all_its.len().max(1) - 1) as f64 * f) as usize)
            .copied()
            .unwrap_or(0)
    };
    println!(
        "planner 256 envs eps {eps} cap {}: {:.2} ms CPU, {:.2} ms wall per solve, {:.1} mean iterations (median {}, p90 {}, {:.1} % at the cap)",
        p.solver.max_iter,
        secs / m * 1e3,
        wall / m * 1e3,
        its / n,
        q(0.5),
        q(0.9),
        100.0 * capped / n.max(1.0)
    );
}

/// Accuracy of the planner's last re-plan against the exact solution (64 envs): the relative
/// first-input error and each env's max CoM error, appended to `rel` and `com`.
fn accuracy(planner: &CentroidalPlanner, rel: &mut Vec<f64>, com: &mut Vec<f64>) {
    for (i, (prob, plan)) in planner
        .last_problems()
        .iter()
        .zip(planner.plans())
        .take(64)
        .enumerate()
    {
        let Ok(r) = solve_clarabel(prob, i, &ClarabelSettings::default()) else {
            continue;
        };
        let (Some(u0), Some(w0)) = (r.u.first(), plan.foot_wrenches.first()) else {
            continue;
        };
        let ua: Vec<f64> = w0.iter().flatten().map(|v| *v as f64).collect();
        let d = ua
            .iter()
            .zip(u0)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        rel.push(d / u0.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0));
        let e = plan
            .states
            .iter()
            .zip(&r.x)
            .flat_map(|(a, b)| a.iter().zip(b).take(3).map(|(p, q)| (*p as f64 - q).abs()))
            .fold(0.0, f64::max);
        com.push(e);
    }
}
