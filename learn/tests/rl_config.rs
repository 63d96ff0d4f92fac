//! `PpoConfig` parsing: defaults, unknown keys and bad values are reported with the dotted path.

use mpcrl_learn::rl::config::{LrSchedule, PpoConfig};
use mpcrl_learn::rl::error::RlError;
use mpcrl_learn::rl::nn::Activation;

#[test]
fn partial_toml_overlays_the_defaults() {
    let c = PpoConfig::from_toml_str(
        "num_steps_per_env = 32\n[actor]\nhidden_dims = [64, 64]\nactivation = \"tanh\"\n\
         [algorithm]\nlearning_rate = 3e-4\nschedule = \"fixed\"\nnum_mini_batches = 2\n",
    )
    .expect("valid");
    assert_eq!(c.num_steps_per_env, 32);
    assert_eq!(c.actor.hidden_dims, vec![64, 64]);
    assert_eq!(c.actor.activation, Activation::Tanh);
    assert_eq!(c.algorithm.learning_rate, 3e-4);
    assert_eq!(c.algorithm.schedule, LrSchedule::Fixed);
    assert_eq!(c.algorithm.num_mini_batches, 2);
    // Untouched keys keep the spec defaults.
    assert_eq!(c.critic.hidden_dims, vec![512, 256, 128]);
    assert_eq!(c.algorithm.gamma, 0.99);
    assert_eq!(c.algorithm.clip_param, 0.2);
}

#[test]
fn unknown_keys_name_their_dotted_path() {
    let e = PpoConfig::from_toml_str("[algorithm]\nclip_parm = 0.1\n").expect_err("unknown key");
    match &e {
        RlError::UnknownKey { path, known } => {
            assert_eq!(path, "algorithm.clip_parm");
            assert!(known.contains("clip_param"), "{known}");
        }
        other => panic!("wrong error {other:?}"),
    }
    assert!(e.to_string().contains("algorithm.clip_parm"));
    let e = PpoConfig::from_toml_str("seed = 3\n").expect_err("unknown top-level key");
    assert!(
        matches!(e, RlError::UnknownKey { ref path, .. } if path == "seed"),
        "{e}"
    );
    let e = PpoConfig::from_json_str(r#"{"critic": {"hidden": [3]}}"#).expect_err("json");
    assert!(
        matches!(e, RlError::UnknownKey { ref path, .. } if path == "critic.hidden"),
        "{e}"
    );
}

fn config_path(e: RlError) -> String {
    match e {
        RlError::Config { path, .. } => path,
        other => panic!("expected a config error, got {other:?}"),
    }
}

#[test]
fn bad_values_name_their_dotted_path() {
    let cases = [
        ("[algorithm]\ngamma = 1.5\n", "algorithm.gamma"),
        (
            "[algorithm]\nlearning_rate = -1.0\n",
            "algorithm.learning_rate",
        ),
        (
            "[algorithm]\nnum_mini_batches = 0\n",
            "algorithm.num_mini_batches",
        ),
        (
            "[algorithm]\nmin_learning_rate = 0.1\n",
            "algorithm.min_learning_rate",
        ),
        (
            "[algorithm]\nclip_param = \"big\"\n",
            "algorithm.clip_param",
        ),
        ("[actor]\nhidden_dims = [64, 0]\n", "actor.hidden_dims[1]"),
        (
            "[actor]\nhidden_dims = [64, \"x\"]\n",
            "actor.hidden_dims[1]",
        ),
        ("[actor]\ninit_noise_std = 0.0\n", "actor.init_noise_std"),
        ("num_steps_per_env = -3\n", "num_steps_per_env"),
        (
            "[critic]\nobs_normalization = 1\n",
            "critic.obs_normalization",
        ),
    ];
    for (text, path) in cases {
        let e = PpoConfig::from_toml_str(text).expect_err(text);
        let msg = e.to_string();
        assert_eq!(config_path(e), path, "{text} → {msg}");
    }
    // Enum variants are checked by serde; the message names the bad variant.
    let e = PpoConfig::from_toml_str("[actor]\nactivation = \"swish\"\n").expect_err("variant");
    assert!(e.to_string().contains("swish"), "{e}");
}

#[test]
fn dotted_overrides_and_round_trips() {
    let mut c = PpoConfig::default();
    c.set_dotted("algorithm.entropy_coef", "0.005")
        .expect("set");
    c.set_dotted("critic.hidden_dims", "[256, 128]")
        .expect("set list");
    c.set_dotted("actor_obs_group", "policy")
        .expect("bare string");
    assert_eq!(c.algorithm.entropy_coef, 0.005);
    assert_eq!(c.critic.hidden_dims, vec![256, 128]);
    assert_eq!(c.actor_obs_group, "policy");
    let e = c.set_dotted("algorithm.lam", "2").expect_err("range");
    assert_eq!(config_path(e), "algorithm.lam");
    assert_eq!(
        c.algorithm.lam, 0.95,
        "a rejected override leaves the config unchanged"
    );
    assert!(matches!(
        c.set_dotted("algorithm.foo", "1"),
        Err(RlError::UnknownKey { .. })
    ));
    let back = PpoConfig::from_toml_str(&c.to_toml_string().expect("toml")).expect("parse");
    assert_eq!(back, c);
    let back = PpoConfig::from_json_str(&c.to_json_string().expect("json")).expect("parse");
    assert_eq!(back, c);
}
