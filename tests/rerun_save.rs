//! `--rerun-save` on the real `mpcrl` binary, read back by rerun's own Python package
//! (`rerun-sdk`, `scripts/rerun_rrd_dump.py`) and checked against the MCAP recording of the same
//! run (read with `mpcrl_recordings`): entity paths, timelines, body transforms, reward terms,
//! MPC CoM paths and training curves. `rerun rrd verify` (the pip package's CLI) must pass.
//!
//! Needs `target/release/mpcrl` (`cargo build --release -p mpcrl-app`) and `python3` with
//! `rerun-sdk==0.36.3`; without them the tests skip with a message, unless
//! `MPCRL_REQUIRE_PYTHON_CHECKS=1` (CI), where they fail.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mpcrl_recordings::{Payload, Reader};
use serde_json::Value;

const TASK: &str = "MPC-Guided-Locomotion-Biped";

fn required() -> bool {
    std::env::var_os("MPCRL_REQUIRE_PYTHON_CHECKS").is_some()
}

fn mpcrl_binary() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let bin = exe.parent()?.parent()?.join("mpcrl");
    bin.exists().then_some(bin)
}

/// The binary and a Python with rerun, or `None` after printing why the test skips.
fn prerequisites(test: &str) -> Option<PathBuf> {
    let Some(mpcrl) = mpcrl_binary() else {
        assert!(
            !required(),
            "{test}: target/release/mpcrl not built, and checks are required"
        );
        println!("{test}: SKIPPED (target/release/mpcrl not built)");
        return None;
    };
    let ok = Command::new("python3")
        .args(["-c", "import rerun, rerun.experimental, pyarrow"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            !required(),
            "{test}: python3 with rerun-sdk (scripts/requirements-test.txt) missing, and checks are required"
        );
        println!(
            "{test}: SKIPPED (python3 -c 'import rerun' failed; pip install -r scripts/requirements-test.txt)"
        );
        return None;
    }
    Some(mpcrl)
}

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("mpcrl-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("run mpcrl");
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `rerun rrd verify` from the pip package (analytics state kept in `dir`).
fn verify(rrd: &Path, dir: &Path) {
    let out = Command::new("python3")
        .args(["-m", "rerun", "rrd", "verify"])
        .arg(rrd)
        .env("XDG_CONFIG_HOME", dir)
        .env("XDG_DATA_HOME", dir)
        .output()
        .expect("python3 -m rerun");
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "rerun rrd verify {}: {text}",
        rrd.display()
    );
    assert!(text.contains("verified without error"), "{text}");
}

/// The rerun package's view of the file.
fn dump(rrd: &Path) -> Value {
    let script = manifest_dir().join("../scripts/rerun_rrd_dump.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(rrd)
        .output()
        .expect("python3 dump");
    assert!(
        out.status.success(),
        "rerun_rrd_dump.py {}: {}",
        rrd.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("dump JSON")
}

fn entity<'a>(d: &'a Value, path: &str) -> &'a Value {
    d["entities"]
        .get(path)
        .unwrap_or_else(|| panic!("entity {path} missing; have {:?}", keys(&d["entities"])))
}

fn keys(v: &Value) -> Vec<String> {
    v.as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default()
}

fn rows<'a>(d: &'a Value, path: &str) -> &'a Vec<Value> {
    d["rows"][path]
        .as_array()
        .unwrap_or_else(|| panic!("no rows for {path}"))
}

fn timelines(d: &Value, path: &str) -> Vec<String> {
    entity(d, path)["timelines"]
        .as_array()
        .expect("timelines")
        .iter()
        .filter_map(|t| t.as_str().map(str::to_string))
        .collect()
}

/// The single 3-vector of a one-instance cell, as the f32 that was logged.
fn vec_f32(cell: &Value) -> Vec<f32> {
    let inner = match cell.as_array().and_then(|a| a.first()) {
        Some(first) if first.is_array() => first,
        _ => cell,
    };
    inner
        .as_array()
        .expect("vector")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

fn scalar(row: &Value) -> f64 {
    row["scalars"][0].as_f64().expect("scalar")
}

/// What the MCAP recording holds, keyed by log time (ns).
#[derive(Default)]
struct Mcap {
    body_names: Vec<String>,
    term_names: Vec<String>,
    bodies: BTreeMap<u64, (Vec<f32>, Vec<f32>, usize)>,
    terms: BTreeMap<u64, Vec<f32>>,
    /// time → (env ids, predicted states, horizon)
    plans: BTreeMap<u64, (Vec<u32>, Vec<f32>, usize)>,
    iterations: Vec<mpcrl_recordings::IterationMetrics>,
}

fn read_mcap(path: &Path) -> Mcap {
    let mut m = Mcap::default();
    let mut reader = Reader::open(path).expect("open mcap");
    while let Some(msg) = reader.next_message().expect("message") {
        let t = msg.log_time_ns;
        match msg.payload(path).expect("decode") {
            Payload::BodyNames(b) => m.body_names = b.names,
            Payload::TermNames(n) => m.term_names = n.names,
            Payload::Bodies(b) => {
                m.bodies.insert(
                    t,
                    (b.position_m, b.orientation_xyzw, b.bodies_per_env as usize),
                );
            }
            Payload::RewardTerms(r) => {
                m.terms.insert(t, r.raw);
            }
            Payload::MpcPlans(p) => {
                m.plans
                    .insert(t, (p.env_ids, p.predicted_states, p.horizon as usize));
            }
            Payload::Iteration(i) => m.iterations.push(i),
            _ => {}
        }
    }
    m
}

#[test]
fn record_rrd_holds_the_mcap_runs_bodies_rewards_and_plans() {
    let Some(mpcrl) = prerequisites("rerun_save record") else {
        return;
    };
    let dir = TempDir::new("rerun-record");
    let (mcap, rrd) = (dir.0.join("run.mcap"), dir.0.join("run.rrd"));
    let steps = 12u64;
    run(Command::new(&mpcrl)
        .args([
            "record",
            TASK,
            "--seed",
            "5",
            "--steps",
            &steps.to_string(),
            "-o",
        ])
        .arg(&mcap)
        .arg("--rerun-save")
        .arg(&rrd)
        .args(["--rerun-max-envs", "2", "--env.scene.num-envs", "3"]));
    verify(&rrd, &dir.0);
    let d = dump(&rrd);
    assert_eq!(d["recordings"][0]["application_id"], "mpcrl");
    let m = read_mcap(&mcap);
    assert!(!m.body_names.is_empty() && !m.term_names.is_empty());
    assert_eq!(
        m.bodies.len(),
        steps as usize,
        "one MCAP body message per step"
    );

    // Only the first two of three envs are logged.
    assert!(
        keys(&d["entities"])
            .iter()
            .all(|e| !e.starts_with("/envs/2/"))
    );
    let times: Vec<u64> = m.bodies.keys().copied().collect();
    for env in 0..2usize {
        for (b, name) in m.body_names.iter().enumerate() {
            let path = format!("/envs/{env}/bodies/{name}");
            let tl = timelines(&d, &path);
            assert!(
                tl.contains(&"step".into()) && tl.contains(&"sim_time".into()),
                "{path}: {tl:?}"
            );
            let rs = rows(&d, &path);
            assert_eq!(rs.len(), steps as usize, "{path}: one transform per step");
            for (k, row) in rs.iter().enumerate() {
                // Step s (1-based) is at sim time s·dt, the MCAP log time of that step.
                assert_eq!(row["step"].as_u64(), Some(k as u64 + 1), "{path}");
                let t = row["sim_time"].as_u64().expect("sim_time");
                assert_eq!(
                    t,
                    times[k],
                    "{path}: sim_time = the MCAP log time of step {}",
                    k + 1
                );
                let (pos, quat, per_env) = &m.bodies[&t];
                let i = env * per_env + b;
                assert_eq!(
                    vec_f32(&row["translation"]),
                    pos[3 * i..3 * i + 3].to_vec(),
                    "{path} step {}",
                    k + 1
                );
                assert_eq!(
                    vec_f32(&row["quaternion"]),
                    quat[4 * i..4 * i + 4].to_vec(),
                    "{path} step {}",
                    k + 1
                );
            }
        }
        // The visual shapes are static children of the bodies.
        let shapes: Vec<String> = keys(&d["entities"])
            .into_iter()
            .filter(|e| e.starts_with(&format!("/envs/{env}/bodies/")) && e.contains("/shapes/"))
            .collect();
        assert!(!shapes.is_empty(), "env {env} has shapes");
        for s in &shapes {
            let e = entity(&d, s);
            assert_eq!(e["static"], true, "{s}");
            let comps = e["components"].to_string();
            assert!(
                ["Boxes3D", "Ellipsoids3D", "Capsules3D", "Cylinders3D"]
                    .iter()
                    .any(|k| comps.contains(k)),
                "{s}: {comps}"
            );
        }
        // Raw reward terms, as /learn/reward_terms.
        let nt = m.term_names.len();
        for (t_idx, term) in m.term_names.iter().enumerate() {
            let path = format!("/envs/{env}/reward/{term}");
            let rs = rows(&d, &path);
            assert_eq!(rs.len(), steps as usize, "{path}");
            for (k, row) in rs.iter().enumerate() {
                let raw = m.terms[&times[k]][env * nt + t_idx];
                assert_eq!(scalar(row) as f32, raw, "{path} step {}", k + 1);
            }
        }
        assert_eq!(
            rows(&d, &format!("/envs/{env}/reward/total")).len(),
            steps as usize
        );
        assert_eq!(
            rows(&d, &format!("/envs/{env}/contact_forces")).len(),
            steps as usize
        );
        assert!(!rows(&d, &format!("/envs/{env}/mpc/planned_forces")).is_empty());
        // CoM path = [measured CoM, planned CoM of stages 1…N] = the c part of the MCAP plan.
        let com = rows(&d, &format!("/envs/{env}/mpc/com_path"));
        assert_eq!(com.len(), m.plans.len(), "one CoM path per MPC solve");
        for row in com {
            let t = row["sim_time"].as_u64().expect("sim_time");
            let (ids, states, horizon) = &m.plans[&t];
            let slot = ids
                .iter()
                .position(|i| *i as usize == env)
                .expect("env in plan");
            let strip = row["strips"][0].as_array().expect("strip");
            assert_eq!(strip.len(), horizon + 1);
            for (k, p) in strip.iter().enumerate() {
                let base = (slot * (horizon + 1) + k) * 9;
                assert_eq!(
                    vec_f32(p),
                    states[base..base + 3].to_vec(),
                    "env {env} stage {k}"
                );
            }
        }
    }
    assert!(!m.plans.is_empty(), "the MPC solved in 12 steps");
}

#[test]
fn rerun_failures_are_reported_once_and_the_run_goes_on() {
    let Some(mpcrl) = prerequisites("rerun_save failures") else {
        return;
    };
    let dir = TempDir::new("rerun-fail");
    let mcap = dir.0.join("run.mcap");
    let unwritable = dir.0.join("no-such-dir").join("x.rrd");
    let out = run(Command::new(&mpcrl)
        .args(["record", TASK, "--steps", "6", "-o"])
        .arg(&mcap)
        .arg("--rerun-save")
        .arg(&unwritable)
        .args(["--env.scene.num-envs", "2"]));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("warning: rerun:").count(), 1, "{err}");
    assert!(
        err.contains("no-such-dir"),
        "the message names the file: {err}"
    );
    assert!(mcap.is_file() && !unwritable.exists());

    // No viewer listens on a just-freed port, and no `rerun` is on PATH to spawn.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let out = run(Command::new(&mpcrl)
        .args(["record", TASK, "--steps", "6", "-o"])
        .arg(&mcap)
        .args(["--rerun", &url, "--env.scene.num-envs", "2"])
        .env("PATH", "/usr/bin:/bin"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("warning: rerun:").count(), 1, "{err}");
    assert!(
        err.contains("no rerun viewer") && err.contains(&url),
        "{err}"
    );

    // Exclusive flags and bad addresses are refused up front (exit 2, flag named).
    let out = Command::new(&mpcrl)
        .args(["record", TASK, "--steps", "1", "-o"])
        .arg(&mcap)
        .args(["--rerun", "http://127.0.0.1:9876"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("rerun+http://HOST:PORT/proxy"));
}

#[test]
fn train_rrd_holds_the_training_curves_and_play_is_unchanged_by_the_sink() {
    let Some(mpcrl) = prerequisites("rerun_save train") else {
        return;
    };
    let dir = TempDir::new("rerun-train");
    let runs = dir.0.join("runs");
    let rrd = dir.0.join("train.rrd");
    run(Command::new(&mpcrl)
        .args([
            "train",
            TASK,
            "--env.scene.num-envs",
            "2",
            "--agent.max-iterations",
            "2",
        ])
        .args([
            "--agent.num-steps-per-env",
            "8",
            "--agent.save-interval",
            "1",
            "--no-progress",
        ])
        .arg("--runs-dir")
        .arg(&runs)
        .arg("--rerun-save")
        .arg(&rrd));
    verify(&rrd, &dir.0);
    let run_dir = std::fs::read_dir(runs.join(TASK))
        .expect("experiment dir")
        .flatten()
        .next()
        .expect("one run")
        .path();
    let m = read_mcap(&run_dir.join("recording.mcap"));
    assert_eq!(m.iterations.len(), 2);
    let d = dump(&rrd);
    // Training curves: one row per iteration, on the iteration and step timelines, with the
    // values of the MCAP's /learn/iteration.
    type Field = fn(&mpcrl_recordings::IterationMetrics) -> f64;
    let curves: [(&str, Field); 4] = [
        ("policy_loss", |i| i.policy_loss),
        ("value_loss", |i| i.value_loss),
        ("learning_rate", |i| i.learning_rate),
        ("env_steps", |i| i.env_steps as f64),
    ];
    for (name, get) in curves {
        let path = format!("/train/{name}");
        let tl = timelines(&d, &path);
        assert!(
            tl.contains(&"iteration".into()) && tl.contains(&"step".into()),
            "{path}: {tl:?}"
        );
        let rs = rows(&d, &path);
        assert_eq!(rs.len(), 2, "{path}");
        for (row, it) in rs.iter().zip(&m.iterations) {
            assert_eq!(row["iteration"].as_u64(), Some(it.iteration), "{path}");
            // Iteration i ends after 8 i policy steps.
            assert_eq!(row["step"].as_u64(), Some(8 * it.iteration), "{path}");
            assert_eq!(scalar(row), get(it), "{path} iteration {}", it.iteration);
        }
    }
    let events: Vec<String> = rows(&d, "/events")
        .iter()
        .map(|r| r["text"].to_string())
        .collect();
    assert!(
        events.iter().any(|e| e.contains("model_1.pt")),
        "{events:?}"
    );
    let body = format!("/envs/1/bodies/{}", m.body_names[0]);
    assert_eq!(rows(&d, &body).len(), 16, "2 iterations × 8 steps");

    // play with and without the sink prints the same table (the hook only reads).
    let ck = run_dir.join("model_2.pt");
    let play = |extra: &[&std::ffi::OsStr]| {
        let out = run(Command::new(&mpcrl)
            .args(["play", TASK, "--checkpoint"])
            .arg(&ck)
            .args(["--steps", "10", "--env.scene.num-envs", "2"])
            .args(extra));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let prrd = dir.0.join("play.rrd");
    let plain = play(&[]);
    let logged = play(&["--rerun-save".as_ref(), prrd.as_os_str()]);
    assert!(plain.contains("RMSE vx"), "{plain}");
    assert_eq!(plain, logged);
    let pd = dump(&prrd);
    assert_eq!(rows(&pd, &body).len(), 10);
}

/// `mpcrl gui <task> --train --no-window --rerun-save`: the session's trainer logs the same
/// curves as `mpcrl train` (checked against the run's own MCAP) and its bodies every step.
#[test]
fn gui_train_rrd_holds_the_sessions_curves_and_bodies() {
    let Some(mpcrl) = prerequisites("rerun_save gui --train") else {
        return;
    };
    let dir = TempDir::new("rerun-gui-train");
    let runs = dir.0.join("runs");
    let rrd = dir.0.join("gui.rrd");
    run(Command::new(&mpcrl)
        .args([
            "gui",
            TASK,
            "--train",
            "--no-window",
            "--exit-after-iterations",
            "2",
            "--envs",
            "2",
        ])
        .arg("--runs-dir")
        .arg(&runs)
        .arg("--rerun-save")
        .arg(&rrd)
        .args([
            "--agent.num-steps-per-env",
            "8",
            "--agent.save-interval",
            "1",
        ]));
    verify(&rrd, &dir.0);
    let run_dir = std::fs::read_dir(runs.join(TASK))
        .expect("experiment dir")
        .flatten()
        .next()
        .expect("one run")
        .path();
    let m = read_mcap(&run_dir.join("recording.mcap"));
    assert_eq!(m.iterations.len(), 2);
    let d = dump(&rrd);
    let rs = rows(&d, "/train/value_loss");
    assert_eq!(rs.len(), 2);
    for (row, it) in rs.iter().zip(&m.iterations) {
        assert_eq!(row["iteration"].as_u64(), Some(it.iteration));
        assert_eq!(scalar(row), it.value_loss, "iteration {}", it.iteration);
    }
    let body = format!("/envs/1/bodies/{}", m.body_names[0]);
    assert_eq!(rows(&d, &body).len(), 16, "2 iterations × 8 steps");
}

/// A rerun gRPC server (the pip package's native binary) that saves what it receives; killed on
/// drop.
struct Server(std::process::Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The native `rerun` binary the rerun-sdk wheel ships (`rerun_cli/rerun`).
fn rerun_native_binary() -> PathBuf {
    let out = Command::new("python3")
        .args([
            "-c",
            "import os, rerun_cli; print(os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun'))",
        ])
        .output()
        .expect("python3");
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

#[test]
fn rerun_flag_streams_the_run_to_a_live_grpc_server() {
    let Some(mpcrl) = prerequisites("rerun_save connect") else {
        return;
    };
    let dir = TempDir::new("rerun-connect");
    let viewer = rerun_native_binary();
    assert!(
        viewer.is_file(),
        "rerun-sdk ships its native binary: {}",
        viewer.display()
    );
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let got = dir.0.join("got.rrd");
    let _server = Server(
        Command::new(&viewer)
            .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
            .arg(&got)
            .env("XDG_CONFIG_HOME", &dir.0)
            .env("XDG_DATA_HOME", &dir.0)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("start the rerun server"),
    );
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    let up = (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(100));
        std::net::TcpStream::connect_timeout(&addr, std::time::Duration::from_millis(100)).is_ok()
    });
    assert!(up, "the rerun server listens on {addr}");
    let mcap = dir.0.join("run.mcap");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let out = run(Command::new(&mpcrl)
        .args(["record", TASK, "--seed", "2", "--steps", "8", "-o"])
        .arg(&mcap)
        .args(["--rerun", &url, "--env.scene.num-envs", "1"]));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("warning: rerun"));
    let m = read_mcap(&mcap);
    let pelvis = format!("/envs/0/bodies/{}", m.body_names[0]);
    // The server writes what it received as it arrives; wait for all 8 steps.
    let mut rows_seen = 0;
    for _ in 0..50 {
        if got.is_file() {
            let d = dump(&got);
            rows_seen = d["rows"][&pelvis].as_array().map_or(0, Vec::len);
            if rows_seen == 8 {
                assert_eq!(d["recordings"][0]["application_id"], "mpcrl");
                for (k, (row, (pos, _, _))) in
                    rows(&d, &pelvis).iter().zip(m.bodies.values()).enumerate()
                {
                    assert_eq!(
                        vec_f32(&row["translation"]),
                        pos[..3].to_vec(),
                        "step {}",
                        k + 1
                    );
                }
                return;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    panic!("the server received {rows_seen} of 8 steps of {pelvis}");
}

#[test]
fn same_seed_gives_the_same_rrd_by_rerun_rrd_compare() {
    let Some(mpcrl) = prerequisites("rerun_save compare") else {
        return;
    };
    let dir = TempDir::new("rerun-compare");
    let record = |name: &str, seed: &str| {
        let rrd = dir.0.join(format!("{name}.rrd"));
        run(Command::new(&mpcrl)
            .args(["record", TASK, "--seed", seed, "--steps", "8", "-o"])
            .arg(dir.0.join(format!("{name}.mcap")))
            .arg("--rerun-save")
            .arg(&rrd)
            .args(["--env.scene.num-envs", "2"]));
        rrd
    };
    let (a, b, c) = (record("a", "4"), record("b", "4"), record("c", "9"));
    let compare = |x: &Path, y: &Path| {
        Command::new("python3")
            .args(["-m", "rerun", "rrd", "compare", "--unordered"])
            .args([x, y])
            .env("XDG_CONFIG_HOME", &dir.0)
            .env("XDG_DATA_HOME", &dir.0)
            .output()
            .expect("rerun rrd compare")
            .status
            .code()
    };
    // No wall-clock timeline is logged, so one seed gives the same data; another seed differs.
    assert_eq!(compare(&a, &b), Some(0), "same seed");
    assert_eq!(compare(&a, &c), Some(1), "different seed");
    let d = dump(&a);
    let tl = timelines(&d, "/envs/0/reward/total");
    assert_eq!(tl, vec!["sim_time".to_string(), "step".to_string()]);
}

/// Kills the process whose id a spawned script wrote to `pid_file`, on drop.
struct KillPidFile(PathBuf);

impl Drop for KillPidFile {
    fn drop(&mut self) {
        if let Ok(pid) = std::fs::read_to_string(&self.0) {
            let _ = Command::new("kill").arg(pid.trim()).status();
        }
    }
}

#[test]
fn rerun_spawns_the_viewer_on_path_bound_to_loopback_when_none_listens() {
    let Some(mpcrl) = prerequisites("rerun_save spawn") else {
        return;
    };
    let dir = TempDir::new("rerun-spawn");
    let viewer = rerun_native_binary().display().to_string();
    // A `rerun` on PATH that records its arguments and runs the real binary as a saving server.
    let bin = dir.0.join("bin");
    std::fs::create_dir_all(&bin).expect("bin dir");
    let (args, pid, got) = (
        dir.0.join("args.txt"),
        dir.0.join("pid.txt"),
        dir.0.join("got.rrd"),
    );
    let script = format!(
        "#!/bin/sh\necho \"$@\" > '{}'\necho $$ > '{}'\nexec '{viewer}' \"$@\" --save '{}'\n",
        args.display(),
        pid.display(),
        got.display()
    );
    let exe = bin.join("rerun");
    std::fs::write(&exe, script).expect("script");
    run(Command::new("chmod").arg("+x").arg(&exe));
    let _kill = KillPidFile(pid.clone());
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let out = run(Command::new(&mpcrl)
        .args(["record", TASK, "--steps", "6", "-o"])
        .arg(dir.0.join("run.mcap"))
        .args(["--rerun", &url, "--env.scene.num-envs", "1"])
        .env("PATH", format!("{}:/usr/bin:/bin", bin.display()))
        .env("XDG_CONFIG_HOME", &dir.0)
        .env("XDG_DATA_HOME", &dir.0));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("warning: rerun"));
    let spawned_with = std::fs::read_to_string(&args).expect("the viewer was spawned");
    assert!(
        spawned_with.contains("--bind 127.0.0.1")
            && spawned_with.contains(&format!("--port {port}")),
        "{spawned_with}"
    );
    let root = format!(
        "/envs/0/bodies/{}",
        read_mcap(&dir.0.join("run.mcap")).body_names[0]
    );
    for _ in 0..50 {
        if got.is_file() {
            let d = dump(&got);
            if d["rows"][&root].as_array().map_or(0, Vec::len) == 6 {
                return;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    panic!("the spawned viewer did not receive the 6 steps");
}

/// The package directory: Cargo's run-time value first, which stays right when a build cache
/// made at another checkout path is reused, else the compile-time one.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(
        || env!("CARGO_MANIFEST_DIR").into(),
        std::path::PathBuf::from,
    )
}
