//! Worst-env CoM error breakdown (diagnostic): `cargo run --release -p mpcrl-mpc --example worst_probe`.
use mpcrl_mpc::bench::random_inputs;
use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::{
    CentroidalParams, ClarabelSettings, MpcProblem, PiMpcSettings, PiMpcSolver, WarmStart,
    solve_clarabel_batch,
};

fn rollout(p: &MpcProblem, u: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let nx = p.nx;
    let nu = p.nu;
    let mut x = p.x0.clone();
    let mut out = Vec::new();
    for (k, uk) in u.iter().enumerate() {
        let a = p.a_k(k);
        let b = &p.b[k];
        let e = p.e_k(k);
        let mut nxt = e.to_vec();
        for i in 0..nx {
            for j in 0..nx {
                nxt[i] += a[i * nx + j] * x[j];
            }
            for j in 0..nu {
                nxt[i] += b[i * nu + j] * uk[j];
            }
        }
        out.push(nxt.clone());
        x = nxt;
    }
    out
}

fn main() {
    let params = CentroidalParams::themis();
    let envs = 48;
    let inputs = random_inputs(&params, envs, 0);
    let problems: Vec<MpcProblem> = inputs
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect();
    let Ok(refs) = solve_clarabel_batch(&problems, &ClarabelSettings::default()) else {
        return;
    };
    let settings = PiMpcSettings {
        eps: 0.0,
        max_iter: 200,
        ..PiMpcSettings::default()
    };
    let Ok(mut s) = PiMpcSolver::<f32>::new(settings, envs, 9, 12, 10) else {
        return;
    };
    let Ok(sols) = s.solve(&problems, WarmStart::Cold) else {
        return;
    };
    let mut worst = (0.0, 0, 0, 0);
    for (e, (a, r)) in sols.iter().zip(&refs).enumerate() {
        for (k, (p, q)) in a.x.iter().zip(&r.x).enumerate() {
            for i in 0..3 {
                let d = (p[i] - q[i]).abs();
                if d > worst.0 {
                    worst = (d, e, k, i);
                }
            }
        }
    }
    let (d, e, k, i) = worst;
    println!(
        "worst CoM err {d:.3} m env {e} stage {k} comp {i}; status {:?}",
        refs[e].status
    );
    println!("x0 {:?}", problems[e].x0);
    println!("ref x_ref[k] {:?}", problems[e].x_ref[k]);
    println!("admm x {:?}", sols[e].x[k]);
    println!("clar x {:?}", refs[e].x[k]);
    let ro = rollout(&problems[e], &sols[e].u);
    println!("admm rollout {:?}", ro[k]);
    let mut max_ro: f64 = 0.0;
    for (a, (r, p)) in sols.iter().zip(refs.iter().zip(&problems)) {
        let ro = rollout(p, &a.u);
        for (x, y) in ro.iter().zip(&r.x) {
            for i in 0..3 {
                max_ro = max_ro.max((x[i] - y[i]).abs());
            }
        }
    }
    println!("max CoM err of the rollout of the ADMM inputs: {max_ro:.4} m");
    for kk in 0..10 {
        println!(
            "stage {kk}: admm u {:?}\n         clar u {:?}",
            sols[e].u[kk]
                .iter()
                .map(|v| (v * 10.0).round() / 10.0)
                .collect::<Vec<_>>(),
            refs[e].u[kk]
                .iter()
                .map(|v| (v * 10.0).round() / 10.0)
                .collect::<Vec<_>>()
        );
    }
}
