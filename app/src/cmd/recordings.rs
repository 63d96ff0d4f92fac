//! `mpcrl compare` and `mpcrl inspect`: thin shells over `mpcrl_recordings`.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use mpcrl_recordings::{Tolerances, compare, inspect, recover};

/// `mpcrl compare a.mcap b.mcap [--tolerances tol.toml]`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// First recording (e.g. the golden one).
    pub a: PathBuf,
    /// Second recording.
    pub b: PathBuf,
    /// Tolerances TOML (per topic and field, `abs`/`rel`); default: exact.
    #[arg(long, value_name = "TOL.toml")]
    pub tolerances: Option<PathBuf>,
    /// Print only the verdict line.
    #[arg(long)]
    pub quiet: bool,
}

impl CompareArgs {
    /// Exit 0 within tolerance, 1 not within, 2 when a file cannot be read.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let tolerances = match &self.tolerances {
            Some(path) => match Tolerances::from_file(path) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("error: {e}");
                    return Ok(ExitCode::from(2));
                }
            },
            None => Tolerances::exact(),
        };
        let report = match compare(&self.a, &self.b, &tolerances) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("error: {e}");
                return Ok(ExitCode::from(2));
            }
        };
        if self.quiet {
            match report.first_divergence() {
                None if report.within_tolerance() => println!("within tolerance"),
                None => println!("NOT within tolerance"),
                Some((topic, field, d)) => println!("NOT within tolerance: {topic} {field} {d}"),
            }
        } else {
            print!("{report}");
        }
        Ok(ExitCode::from(if report.within_tolerance() {
            0
        } else {
            1
        }))
    }
}

/// `mpcrl inspect run.mcap`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Recording to summarise.
    pub file: PathBuf,
    /// Also rewrite the readable part of a truncated recording as a finished MCAP at this path.
    #[arg(long, value_name = "OUT.mcap")]
    pub recover: Option<PathBuf>,
}

impl InspectArgs {
    /// Prints channels, counts, time range, config and truncation; exit 2 when unreadable.
    pub fn run(self) -> anyhow::Result<ExitCode> {
        match inspect(&self.file) {
            Ok(report) => {
                print!("{report}");
                if let Some(out) = &self.recover {
                    match recover(&self.file, out) {
                        Ok(s) => {
                            println!("recovered {} messages into {}", s.messages, out.display())
                        }
                        Err(e) => {
                            eprintln!("error: {e}");
                            return Ok(ExitCode::from(2));
                        }
                    }
                }
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => {
                eprintln!("error: {e}");
                Ok(ExitCode::from(2))
            }
        }
    }
}
