//! Writes the synthetic recording, optionally slowly, printing `flushed <step>` after each durable
//! flush. The SIGKILL test spawns it and kills it mid-run; it is also handy for making sample files.
//!
//! Usage: `mpcrl-synthetic-writer OUT.mcap [--steps N] [--envs E] [--bodies B] [--seed S]
//! [--sleep-ms MS] [--perturb-step K --perturb-env E]`

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use mpcrl_recordings::synthetic::{Perturbation, SyntheticSpec, write_synthetic_paced};

fn parse_args() -> Result<(String, SyntheticSpec, u64), String> {
    let mut args = std::env::args().skip(1);
    let mut spec = SyntheticSpec::default();
    let mut out = None;
    let mut sleep_ms = 0u64;
    let mut perturb_step = None;
    let mut perturb_env = 0u32;
    while let Some(arg) = args.next() {
        let mut value = |name: &str| -> Result<u64, String> {
            let v = args.next().ok_or_else(|| format!("{name} needs a value"))?;
            v.parse::<u64>().map_err(|e| format!("{name} `{v}`: {e}"))
        };
        match arg.as_str() {
            "--steps" => spec.steps = value("--steps")?,
            "--envs" => {
                spec.num_envs = u32::try_from(value("--envs")?).map_err(|e| e.to_string())?
            }
            "--bodies" => {
                spec.bodies_per_env =
                    u32::try_from(value("--bodies")?).map_err(|e| e.to_string())?
            }
            "--seed" => spec.seed = value("--seed")?,
            "--sleep-ms" => sleep_ms = value("--sleep-ms")?,
            "--perturb-step" => perturb_step = Some(value("--perturb-step")?),
            "--perturb-env" => {
                perturb_env = u32::try_from(value("--perturb-env")?).map_err(|e| e.to_string())?
            }
            other if out.is_none() && !other.starts_with("--") => out = Some(other.to_string()),
            other => return Err(format!("unexpected argument `{other}`")),
        }
    }
    if let Some(step) = perturb_step {
        spec.perturbation = Some(Perturbation {
            step,
            env: perturb_env,
            body: 0,
            delta_m: 0.01,
        });
    }
    let out = out.ok_or("missing OUT.mcap")?;
    Ok((out, spec, sleep_ms))
}

fn main() -> ExitCode {
    let (out, spec, sleep_ms) = match parse_args() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut stdout = std::io::stdout();
    let result = write_synthetic_paced(&out, &spec, Duration::from_millis(sleep_ms), &mut |step| {
        let _ = writeln!(stdout, "flushed {step}");
        let _ = stdout.flush();
    });
    match result {
        Ok(summary) => {
            println!(
                "finished {} bytes in {} chunks",
                summary.file_bytes, summary.chunks
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
