//! Shared test helpers: a tiny deterministic RNG and problem generators.
#![allow(dead_code)]

use mpcrl_mpc::{CentroidalInput, CentroidalParams, EnvSolution, MpcProblem, SolveStatus, Weights};

/// SplitMix64.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// A random stable-ish LTV problem with input boxes that are active part of the time.
pub fn random_ltv(rng: &mut Rng, nx: usize, nu: usize, n: usize) -> MpcProblem {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for _ in 0..n {
        let mut ak = vec![0.0; nx * nx];
        for i in 0..nx {
            for j in 0..nx {
                ak[i * nx + j] = if i == j { 1.0 } else { 0.0 } + rng.uniform(-0.1, 0.1);
            }
        }
        a.push(ak);
        b.push((0..nx * nu).map(|_| rng.uniform(-0.5, 0.5)).collect());
    }
    MpcProblem {
        nx,
        nu,
        horizon_steps: n,
        a,
        b,
        e: vec![(0..nx).map(|_| rng.uniform(-0.05, 0.05)).collect()],
        x0: (0..nx).map(|_| rng.uniform(-1.0, 1.0)).collect(),
        u_prev: (0..nu).map(|_| rng.uniform(-0.2, 0.2)).collect(),
        x_ref: (0..n)
            .map(|_| (0..nx).map(|_| rng.uniform(-0.5, 0.5)).collect())
            .collect(),
        u_ref: vec![vec![0.0; nu]; n],
        weights: Weights {
            q_diag: (0..nx).map(|_| rng.uniform(1.0, 10.0)).collect(),
            qf_diag: (0..nx).map(|_| rng.uniform(10.0, 20.0)).collect(),
            r_diag: (0..nu).map(|_| rng.uniform(0.1, 1.0)).collect(),
            r_rate_diag: (0..nu).map(|_| rng.uniform(0.1, 1.0)).collect(),
        },
        x_min: Vec::new(),
        x_max: Vec::new(),
        u_min: vec![vec![-0.5; nu]; n],
        u_max: vec![vec![0.5; nu]; n],
        cones: None,
    }
}

/// A walking centroidal input with random command, phase and state perturbations.
pub fn random_centroidal_input(rng: &mut Rng, params: &CentroidalParams) -> CentroidalInput {
    let mut inp = CentroidalInput::standing(params);
    let m = params.mass_kg as f32;
    let vx = rng.uniform(-0.5, 1.0) as f32;
    let vy = rng.uniform(-0.5, 0.5) as f32;
    inp.command_body = [vx, vy, rng.uniform(-1.0, 1.0) as f32];
    inp.gait_phase_rad = rng.uniform(0.0, std::f64::consts::TAU) as f32;
    inp.base_yaw_rad = rng.uniform(-3.0, 3.0) as f32;
    inp.com_world_m[0] = rng.uniform(-1.0, 1.0) as f32;
    inp.com_world_m[1] = rng.uniform(-1.0, 1.0) as f32;
    inp.com_world_m[2] += rng.uniform(-0.03, 0.03) as f32;
    let (s, c) = inp.base_yaw_rad.sin_cos();
    let h = params.hip_offset_m as f32;
    for (f, side) in [(0usize, 1.0f32), (1, -1.0)] {
        inp.foot_pos_world_m[f] = [
            inp.com_world_m[0] - side * h * s + rng.uniform(-0.1, 0.1) as f32,
            inp.com_world_m[1] + side * h * c + rng.uniform(-0.1, 0.1) as f32,
            0.0,
        ];
    }
    inp.lin_mom_world_kgmps = [
        m * (vx * c - vy * s) * 0.8,
        m * (vx * s + vy * c) * 0.8,
        rng.uniform(-2.0, 2.0) as f32,
    ];
    inp.ang_mom_world_kgm2ps = [
        rng.uniform(-1.0, 1.0) as f32,
        rng.uniform(-1.0, 1.0) as f32,
        rng.uniform(-0.5, 0.5) as f32,
    ];
    inp
}

/// max_k ‖a_k − b_k‖∞ over a trajectory.
pub fn max_abs_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// `envs` Themis centroidal problems from random inputs (zero previous input).
pub fn centroidal_batch(seed: u64, envs: usize) -> Vec<MpcProblem> {
    let params = CentroidalParams::themis();
    let mut rng = Rng(seed);
    (0..envs)
        .map(|_| {
            mpcrl_mpc::centroidal::build_centroidal_problem(
                &params,
                &random_centroidal_input(&mut rng, &params),
                &[0.0; 12],
            )
            .0
        })
        .collect()
}

/// Every bit a solve returns for one env (status, iterations, residual, inputs and states), for
/// bit-identity assertions.
pub fn solution_bits(s: &EnvSolution) -> (SolveStatus, u32, u64, Vec<u64>) {
    let bits =
        s.u.iter()
            .chain(&s.x)
            .flatten()
            .map(|x| x.to_bits())
            .collect();
    (s.status, s.iterations, s.residual.to_bits(), bits)
}
