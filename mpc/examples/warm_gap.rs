//! How far a shifted warm start is from the next problem's solution:
//! `cargo run --release -p mpcrl-mpc --example warm_gap -- [envs] [eps]` — the bench's
//! centroidal family (ρ = 3, input scale 0.05), a cold solve to `eps` (default 2.5e-2), one
//! MPC step along the plans, Clarabel on both problems. Prints the previous exact solution
//! shifted by a stage against the new exact one (per stage: median CoM error, median input
//! difference), then the warm-started solve after k iterations (median residual, median
//! relative u₀ error, median CoM error, envs within the 5e-3 / 1 mm).
use mpcrl_mpc::bench::{errors_against, next_problems, random_inputs};
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::{
    CentroidalParams, ClarabelSettings, EnvSolution, MpcProblem, PiMpcSettings, PiMpcSolver,
    WarmStart, solve_clarabel_batch,
};

fn med(mut v: Vec<f64>) -> f64 {
    v.retain(|x| !x.is_nan());
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}
fn shifted(s: &EnvSolution) -> EnvSolution {
    let mut o = s.clone();
    o.u.remove(0);
    o.u.push(o.u.last().cloned().unwrap_or_default());
    o.x.remove(0);
    o.x.push(o.x.last().cloned().unwrap_or_default());
    o
}
fn stats(tag: &str, a: &[EnvSolution], r: &[EnvSolution]) {
    let (mut u, mut c) = (vec![], vec![]);
    let mut ok = 0;
    for (s, e) in a.iter().zip(r) {
        let (uu, cc) = errors_against(s, e).unwrap_or((f64::NAN, f64::NAN));
        if uu <= 5e-3 && cc <= 1e-3 {
            ok += 1;
        }
        u.push(uu);
        c.push(cc);
    }
    println!(
        "{tag:<24} u0 med {:.2e} CoM med {:.3} mm  on target {ok}/{}",
        med(u),
        med(c) * 1e3,
        a.len()
    );
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let envs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(256);
    let eps0: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2.5e-2);
    let params = CentroidalParams::themis();
    let mut inputs = random_inputs(&params, envs, 0);
    let p0: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let cs = ClarabelSettings::default();
    let Ok(r0) = solve_clarabel_batch(&p0, &cs) else {
        return;
    };
    let base = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        eps: eps0,
        max_iter: 200,
        ..PiMpcSettings::default()
    };
    let Ok(mut solver) = PiMpcSolver::<f32>::new(base, envs, NX, 12, 10) else {
        return;
    };
    let Ok(first) = solver.solve(&p0, WarmStart::Cold).map(<[_]>::to_vec) else {
        return;
    };
    stats("first vs exact0", &first, &r0);
    let p1 = next_problems(&params, &mut inputs, &first);
    let Ok(r1) = solve_clarabel_batch(&p1, &cs) else {
        return;
    };
    let sh0: Vec<EnvSolution> = r0.iter().map(shifted).collect();
    stats("shifted exact0", &sh0, &r1);
    let shf: Vec<EnvSolution> = first.iter().map(shifted).collect();
    stats("shifted first", &shf, &r1);
    for k in 0..10 {
        let e: Vec<f64> = sh0
            .iter()
            .zip(&r1)
            .map(|(a, b)| {
                (0..3)
                    .map(|i| (a.x[k][i] - b.x[k][i]).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        let eu: Vec<f64> = sh0
            .iter()
            .zip(&r1)
            .map(|(a, b)| {
                (0..12)
                    .map(|i| (a.u[k][i] - b.u[k][i]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        println!(
            "stage {k}: CoM err med {:.3} mm, |du| med {:.2} N",
            med(e) * 1e3,
            med(eu)
        );
    }
    for k in [1u32, 2, 5, 10, 20, 30, 40, 60, 80, 100, 150, 200] {
        let Ok(mut s2) = PiMpcSolver::<f32>::new(base, envs, NX, 12, 10) else {
            return;
        };
        let _ = s2.solve(&p0, WarmStart::Cold);
        let _ = s2.set_settings(PiMpcSettings {
            eps: 0.0,
            max_iter: k,
            ..base
        });
        let Ok(w) = s2.solve(&p1, WarmStart::Shifted).map(<[_]>::to_vec) else {
            return;
        };
        let res = med(w.iter().map(|s| s.residual).collect());
        stats(&format!("warm {k} it (res {res:.1e})"), &w, &r1);
    }
}
