//! ONNX export checked by the real ONNX tooling: `onnx.checker.check_model(full_check=True)`
//! accepts the file and onnxruntime's output equals the Rust actor's mean action within 1e-5
//! (max absolute difference) — for the default 512-256-128 ELU network with observation
//! normalisation and for small ReLU/Tanh networks. Skips (with a message) when Python's onnx or
//! onnxruntime is missing, unless `MPCRL_REQUIRE_PYTHON_CHECKS=1`.

use std::path::Path;
use std::process::Command;

use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::nn::Activation;
use mpcrl_learn::rl::onnx::export_actor_onnx;
use mpcrl_learn::rl::ppo::ActorCritic;
use mpcrl_learn::rl::rng::Rng;

const CHECKER: &str = r#"
import sys, numpy as np, onnx, onnxruntime as ort
model_path, obs_path, out_path, batch, dim = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
m = onnx.load(model_path)
onnx.checker.check_model(m, full_check=True)
sess = ort.InferenceSession(model_path, providers=["CPUExecutionProvider"])
obs = np.fromfile(obs_path, dtype="<f4").reshape(batch, dim)
(out,) = sess.run(["actions"], {"obs": obs})
np.asarray(out, dtype="<f4").tofile(out_path)
print("onnx ok", out.shape)
"#;

fn python_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import onnx, onnxruntime, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() == Ok("1") {
            panic!(
                "python3 with onnx, onnxruntime and numpy is required (MPCRL_REQUIRE_PYTHON_CHECKS=1)"
            );
        }
        println!("SKIPPED: python3 modules onnx/onnxruntime/numpy not available");
    }
    ok
}

fn check(policy: &ActorCritic, obs_dim: usize, batch: usize, dir: &Path, tag: &str, rng: &mut Rng) {
    let model = dir.join(format!("{tag}.onnx"));
    export_actor_onnx(policy, &model).expect("export");
    let obs: Vec<f32> = (0..batch * obs_dim)
        .map(|_| rng.normal_f32() * 2.0 + 0.5)
        .collect();
    let obs_path = dir.join(format!("{tag}.obs.f32"));
    let out_path = dir.join(format!("{tag}.out.f32"));
    std::fs::write(
        &obs_path,
        obs.iter()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
    .expect("write obs");
    let out = Command::new("python3")
        .args(["-c", CHECKER])
        .arg(&model)
        .arg(&obs_path)
        .arg(&out_path)
        .arg(batch.to_string())
        .arg(obs_dim.to_string())
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{tag}: onnx checker/runtime failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&out_path).expect("read output");
    let ort: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let rust = policy.act_inference(&obs, batch).expect("rust actor");
    assert_eq!(ort.len(), rust.len(), "{tag}: output size");
    let max_diff = ort
        .iter()
        .zip(&rust)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    let max_abs = rust.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
    println!("{tag}: max |onnxruntime − rust| = {max_diff:.3e} (max |action| {max_abs:.3})");
    assert!(max_diff <= 1e-5, "{tag}: max difference {max_diff}");
}

#[test]
fn onnx_actor_matches_rust_in_onnxruntime() {
    if !python_available() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("mpcrl-rl-onnx-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut rng = Rng::seed_from_u64(21);

    // Default network (95 → 512-256-128 → 12), ELU, with a non-trivial normaliser.
    let mut cfg = PpoConfig::default();
    cfg.actor.obs_normalization = true;
    let mut policy = ActorCritic::new(&cfg, 95, 116, 12, &mut rng);
    let data: Vec<f32> = (0..64 * 95)
        .map(|i| rng.normal_f32() * (1.0 + (i % 95) as f32 * 0.1) + 0.3)
        .collect();
    if let Some(n) = policy.actor_normalizer.as_mut() {
        n.update(&data);
    }
    check(&policy, 95, 33, &dir, "default_elu_normalized", &mut rng);

    for (act, tag) in [(Activation::Relu, "relu"), (Activation::Tanh, "tanh")] {
        let mut c = PpoConfig::default();
        c.actor.hidden_dims = vec![16, 8];
        c.actor.activation = act;
        let p = ActorCritic::new(&c, 7, 7, 3, &mut rng);
        check(&p, 7, 5, &dir, tag, &mut rng);
    }
    std::fs::remove_dir_all(&dir).ok();
}
