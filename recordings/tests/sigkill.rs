//! A writer killed with SIGKILL mid-run leaves a file that reads up to its last complete chunk,
//! in Rust and in the official Python stream reader.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use common::{TempDir, python_mcap_available, python_read};
use mpcrl_recordings::Reader;
use mpcrl_recordings::synthetic::{SyntheticSpec, write_synthetic};

#[test]
fn sigkilled_writer_leaves_every_flushed_chunk_readable() {
    let dir = TempDir::new("sigkill");
    let killed = dir.path("killed.mcap");
    // 2000 steps at 2 ms each: ~4 s if left alone; flushes every 24 steps (~50 ms).
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpcrl-synthetic-writer"))
        .arg(&killed)
        .args(["--steps", "2000", "--sleep-ms", "2"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn writer");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let mut last_flushed = None;
    for line in lines.by_ref() {
        let line = line.expect("line");
        if let Some(step) = line.strip_prefix("flushed ") {
            last_flushed = Some(step.parse::<u64>().expect("step"));
            if last_flushed >= Some(24 * 4 - 1) {
                break;
            }
        }
    }
    child.kill().expect("SIGKILL"); // std sends SIGKILL on Unix
    let status = child.wait().expect("wait");
    assert!(!status.success(), "the writer was killed, not finished");
    let last_flushed = last_flushed.expect("writer flushed at least once");

    let (messages, _, survival) = Reader::open(&killed)
        .expect("open killed file")
        .read_all()
        .expect("read killed file");
    assert!(!survival.complete, "no footer after SIGKILL: {survival:?}");
    assert!(survival.truncated);
    assert!(survival.complete_chunks >= 4, "{survival:?}");
    // Everything up to the last flush the writer reported is there.
    let last_step_time = mpcrl_recordings::synthetic::step_time_ns(last_flushed, 0.02);
    assert!(
        survival
            .time_range_ns
            .is_some_and(|r| r.1 >= last_step_time),
        "{survival:?} vs flushed step {last_flushed}"
    );

    // And it is exactly the prefix of what an uninterrupted run of the same spec writes.
    let full = dir.path("full.mcap");
    write_synthetic(
        &full,
        &SyntheticSpec {
            steps: 2000,
            ..SyntheticSpec::default()
        },
    )
    .expect("reference run");
    let (reference, _, _) = Reader::open(&full).expect("open").read_all().expect("read");
    assert_eq!(messages[..], reference[..messages.len()]);

    if python_mcap_available("sigkilled_writer_leaves_every_flushed_chunk_readable (python part)") {
        let py = python_read(&killed, "stream");
        let total: u64 = py["topics"]
            .as_object()
            .expect("topics")
            .values()
            .map(|t| t["count"].as_u64().unwrap_or(0))
            .sum();
        assert_eq!(
            total,
            messages.len() as u64,
            "python stream reader recovers the same messages"
        );
    }
}
