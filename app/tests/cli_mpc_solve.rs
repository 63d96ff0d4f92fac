//! `mpcrl mpc solve` end to end: a centroidal batch written as JSON, solved by π^n MPC with the
//! final polish and by Clarabel through the CLI, and a clear error for a bad flag value.

use std::path::PathBuf;
use std::process::Command;

use mpcrl_mpc::centroidal::build_centroidal_problem;
use mpcrl_mpc::{CentroidalParams, ProblemBatch, SolutionBatch};

fn mpcrl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(args)
        .output()
        .expect("run mpcrl")
}

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Writes a batch of `envs` centroidal problems (the bench's random states, `seed`) to
/// `dir/batch.json`.
fn write_batch(dir: &std::path::Path, envs: usize, seed: u64) -> PathBuf {
    let params = CentroidalParams::themis();
    let inputs = mpcrl_mpc::bench::random_inputs(&params, envs, seed);
    let batch = ProblemBatch {
        problems: inputs
            .iter()
            .map(|i| build_centroidal_problem(&params, i, &[0.0; 12]).0)
            .collect(),
    };
    let path = dir.join("batch.json");
    std::fs::write(&path, serde_json::to_string(&batch).expect("json")).expect("write batch");
    path
}

fn solve(input: &str, output: &str, extra: &[&str]) -> SolutionBatch {
    let mut args = vec!["mpc", "solve", "--input", input, "--output", output];
    args.extend_from_slice(extra);
    let out = mpcrl(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(output).expect("solutions written");
    serde_json::from_str(&text).expect("solutions JSON")
}

#[test]
fn polished_pimpc_solutions_match_clarabel_through_the_cli() {
    let d = dir("cli_mpc_solve");
    let input = write_batch(&d, 6, 3);
    let input = input.to_str().expect("utf-8");
    let (pol, adm, cla) = (d.join("pol.json"), d.join("admm.json"), d.join("cla.json"));
    let admm_flags = ["--rho", "3", "--input-scale", "0.05", "--eps", "0"];
    let mut pol_flags = admm_flags.to_vec();
    pol_flags.extend(["--polish-rounds", "16"]);
    let pol = solve(input, pol.to_str().expect("utf-8"), &pol_flags);
    let admm = solve(input, adm.to_str().expect("utf-8"), &admm_flags);
    let cla = solve(
        input,
        cla.to_str().expect("utf-8"),
        &["--solver", "clarabel"],
    );
    let diff = |a: &[Vec<f64>], b: &[Vec<f64>]| {
        let scale = b.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / scale
    };
    for (i, ((p, a), c)) in pol
        .solutions
        .iter()
        .zip(&admm.solutions)
        .zip(&cla.solutions)
        .enumerate()
    {
        assert!(p.polish_rounds > 0, "env {i} polished");
        assert_eq!(p.iterations, 200, "env {i}");
        // Clarabel's default tolerance leaves its inputs up to ≈ 2.5e-5 inside active bounds
        assert!(diff(&p.u, &c.u) < 1e-4, "env {i}: {}", diff(&p.u, &c.u));
        assert!(
            diff(&a.u, &c.u) > diff(&p.u, &c.u),
            "env {i}: ADMM alone is further off"
        );
    }
}

#[test]
fn out_of_range_polish_rounds_is_a_clear_error() {
    let d = dir("cli_mpc_solve_bad");
    let input = write_batch(&d, 1, 0);
    let output = d.join("out.json");
    let out = mpcrl(&[
        "mpc",
        "solve",
        "--input",
        input.to_str().expect("utf-8"),
        "--output",
        output.to_str().expect("utf-8"),
        "--polish-rounds",
        "5000",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("final_polish_rounds"), "{stderr}");
    assert!(stderr.contains("0..=1000"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!output.exists(), "nothing written on a bad setting");
}

#[test]
fn bench_mpc_prints_the_horizon_scaling_table() {
    let out = mpcrl(&[
        "bench",
        "mpc",
        "--envs",
        "16",
        "--horizon",
        "8,4",
        "--cold-iters",
        "10",
        "--warm-max-iter",
        "20",
        "--polish-rounds",
        "0",
        "--clarabel-sample",
        "2",
        "--scaling-rounds",
        "3",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let header = stdout
        .lines()
        .position(|l| l.starts_with("cold 10 iterations against the horizon: 3 rounds"))
        .unwrap_or_else(|| panic!("no scaling table in\n{stdout}"));
    let rows: Vec<Vec<&str>> = stdout
        .lines()
        .skip(header + 2)
        .map(|l| l.split_whitespace().collect())
        .collect();
    assert_eq!(rows.len(), 2, "{stdout}");
    // envs, N, wall median, ratio median, [min, max], CPU median, ratio median, [min, max], linear
    assert_eq!((rows[0][0], rows[0][1]), ("16", "4"));
    assert_eq!(&rows[0][3..6], ["1.00", "[1.00,", "1.00]"]);
    assert_eq!((rows[1][0], rows[1][1]), ("16", "8"));
    assert_eq!(rows[1].last().copied(), Some("2.00"));
    let ratio: f64 = rows[1][3].parse().expect("ratio");
    assert!(ratio.is_finite() && ratio > 0.0, "{stdout}");
    // the main table came first: cold and warm rows of both horizons
    let main_rows = stdout
        .lines()
        .take(header)
        .filter(|l| l.trim_start().starts_with("16 "))
        .count();
    assert_eq!(main_rows, 4, "{stdout}");
}

#[test]
fn negative_scaling_rounds_is_a_clear_error() {
    let out = mpcrl(&["bench", "mpc", "--envs", "1", "--scaling-rounds=-2"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--scaling-rounds") && stderr.contains("-2"),
        "{stderr}"
    );
}
