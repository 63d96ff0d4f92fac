//! A hash of every bit the batched solver returns, over a fixed set of cases (f32 and f64;
//! cold, shifted warm and unshifted warm; boxes, pyramid and second-order cones; compaction on
//! and off; adaptive ρ; over-relaxation; sparse and dense kernels; the portable kernels; the
//! low-rank and the dense x̄ and Δu steps), one line per case and a total. Two builds that
//! print the same lines compute bit-identical solutions:
//! `cargo run --release -p mpcrl-mpc --example solution_hash`.
use mpcrl_mpc::bench::random_inputs;
use mpcrl_mpc::centroidal::{NX, build_centroidal_problem};
use mpcrl_mpc::{
    CentroidalParams, EnvSolution, FrictionConeMode, MpcProblem, PiMpcSettings, PiMpcSolver, Real,
    StepForm, WarmStart,
};

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    fn solution(&mut self, s: &EnvSolution) {
        self.word(s.status as u64);
        self.word(u64::from(s.iterations));
        self.word(s.residual.to_bits());
        for v in s.u.iter().chain(&s.x).flatten() {
            self.word(v.to_bits());
        }
    }
}

fn problems(cone: FrictionConeMode, envs: usize, seed: u64) -> Vec<MpcProblem> {
    let params = CentroidalParams {
        friction_cone: cone,
        ..CentroidalParams::themis()
    };
    random_inputs(&params, envs, seed)
        .iter()
        .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
        .collect()
}

/// Cold solve, then a shifted and an unshifted warm solve of the next problems (hashed).
fn case<T: Real>(settings: PiMpcSettings, cone: FrictionConeMode, envs: usize) -> u64 {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let Ok(mut solver) = PiMpcSolver::<T>::new(settings, envs, NX, 12, 10) else {
        return 0;
    };
    for (seed, mode) in [
        (1, WarmStart::Cold),
        (2, WarmStart::Shifted),
        (2, WarmStart::Unshifted),
    ] {
        match solver.solve(&problems(cone, envs, seed), mode) {
            Ok(sols) => sols.iter().for_each(|s| h.solution(s)),
            Err(e) => {
                eprintln!("solve failed: {e}");
                h.word(u64::MAX);
            }
        }
    }
    h.0
}

fn main() {
    let base = PiMpcSettings {
        rho: 3.0,
        input_scale: 0.05,
        eps: 3e-2,
        max_iter: 150,
        ..PiMpcSettings::default()
    };
    let cases: Vec<(&str, PiMpcSettings, FrictionConeMode)> = vec![
        ("default", base, FrictionConeMode::Box),
        (
            "no-compaction",
            PiMpcSettings {
                compact: false,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "dense-kernels",
            PiMpcSettings {
                sparse_kernels: false,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "portable",
            PiMpcSettings {
                portable_kernels: true,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "dense-x-step",
            PiMpcSettings {
                state_step: StepForm::Dense,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "dense-x-portable",
            PiMpcSettings {
                state_step: StepForm::Dense,
                portable_kernels: true,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "adaptive-rho",
            PiMpcSettings {
                adaptive_rho: true,
                rho_adapt_interval: 10,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "relaxation-1.6",
            PiMpcSettings {
                relaxation: 1.6,
                ..base
            },
            FrictionConeMode::Box,
        ),
        ("pyramid", base, FrictionConeMode::Pyramid),
        ("soc", base, FrictionConeMode::SecondOrderCone),
        (
            "cold-200-eps0",
            PiMpcSettings {
                eps: 0.0,
                max_iter: 200,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "low-rank-u-step",
            PiMpcSettings {
                input_step: StepForm::LowRank,
                ..base
            },
            FrictionConeMode::Box,
        ),
        (
            "low-rank-u-port",
            PiMpcSettings {
                input_step: StepForm::LowRank,
                portable_kernels: true,
                ..base
            },
            FrictionConeMode::Box,
        ),
    ];
    let mut total = Fnv(0xcbf2_9ce4_8422_2325);
    for (name, s, cone) in cases {
        for (prec, h) in [
            ("f32", case::<f32>(s, cone, 67)),
            ("f64", case::<f64>(s, cone, 67)),
        ] {
            println!("{name:>16} {prec}: {h:016x}");
            total.word(h);
        }
    }
    println!("{:>16} all: {:016x}", "total", total.0);
}
