//! Dotted command-line overrides (`--env.scene.num-envs 64`, `--agent.resume True`), applied to
//! the TOML value tree of a resolved config *before* it is deserialised, so every field is
//! overridable and an unknown path is an error that names it.
//!
//! Rules: segments may be kebab- or snake-case (`num-envs` = `num_envs`); `--a.b=v` and
//! `--a.b v` are both accepted; the value is converted to the type of the value it replaces
//! (booleans accept `true/false/True/False/1/0`); arrays and tables take TOML inline syntax
//! (`[256, 128]`) or, for arrays, a comma list (`256,128`); `--seed S` is `--agent.seed S`.
use toml::Value;

use super::error::ConfigError;

/// One parsed override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The flag as written (for messages).
    pub flag: String,
    /// Path segments, snake_case.
    pub path: Vec<String>,
    /// The value text.
    pub value: String,
}

impl Override {
    /// The dotted path, snake_case.
    pub fn dotted(&self) -> String {
        self.path.join(".")
    }
}

/// Top-level short flags and the dotted path they stand for.
const ALIASES: &[(&str, &str)] = &[
    ("seed", "agent.seed"),
    ("num_envs", "env.scene.num_envs"),
    ("max_iterations", "agent.max_iterations"),
    ("experiment_name", "agent.experiment_name"),
    ("resume", "agent.resume"),
    ("load_run", "agent.load_run"),
    ("load_checkpoint", "agent.load_checkpoint"),
];

/// Parses `--dotted.path value` / `--dotted.path=value` pairs.
pub fn parse_overrides(args: &[String]) -> Result<Vec<Override>, ConfigError> {
    let mut out = Vec::new();
    let mut i = 0;
    while let Some(arg) = args.get(i) {
        let Some(body) = arg.strip_prefix("--") else {
            return Err(ConfigError::BadOverride {
                flag: arg.clone(),
                message: "expected a flag `--section.field value`".to_string(),
            });
        };
        let (key, value) = match body.split_once('=') {
            Some((k, v)) => (k.to_string(), v.to_string()),
            None => {
                i += 1;
                let Some(v) = args.get(i) else {
                    return Err(ConfigError::BadOverride {
                        flag: arg.clone(),
                        message: "missing value".to_string(),
                    });
                };
                (body.to_string(), v.clone())
            }
        };
        if key.is_empty() {
            return Err(ConfigError::BadOverride {
                flag: arg.clone(),
                message: "empty path".to_string(),
            });
        }
        let snake = key.replace('-', "_");
        let dotted = ALIASES
            .iter()
            .find(|(a, _)| *a == snake)
            .map(|(_, full)| full.to_string())
            .unwrap_or(snake);
        let path: Vec<String> = dotted.split('.').map(str::to_string).collect();
        if path.iter().any(String::is_empty) {
            return Err(ConfigError::BadOverride {
                flag: arg.clone(),
                message: "empty path segment".to_string(),
            });
        }
        out.push(Override {
            flag: arg.clone(),
            path,
            value,
        });
        i += 1;
    }
    Ok(out)
}

/// Applies overrides in order to a config tree. Every path must already exist in the tree.
pub fn apply_overrides(tree: &mut toml::Table, overrides: &[Override]) -> Result<(), ConfigError> {
    for o in overrides {
        apply_one(tree, o)?;
    }
    Ok(())
}

fn apply_one(tree: &mut toml::Table, o: &Override) -> Result<(), ConfigError> {
    let Some((last, parents)) = o.path.split_last() else {
        return Err(ConfigError::BadOverride {
            flag: o.flag.clone(),
            message: "empty path".into(),
        });
    };
    let mut table = tree;
    let mut walked: Vec<&str> = Vec::new();
    for seg in parents {
        let parent = if walked.is_empty() {
            "<root>".to_string()
        } else {
            walked.join(".")
        };
        let next = match table.get_mut(seg.as_str()) {
            Some(Value::Table(t)) => t,
            Some(_) => {
                return Err(ConfigError::BadOverride {
                    flag: o.flag.clone(),
                    message: format!("`{}` is a value, not a section", join(&walked, seg)),
                });
            }
            None => {
                return Err(ConfigError::UnknownPath {
                    path: o.dotted(),
                    segment: seg.clone(),
                    parent,
                });
            }
        };
        walked.push(seg);
        table = next;
    }
    let parent = if walked.is_empty() {
        "<root>".to_string()
    } else {
        walked.join(".")
    };
    let Some(old) = table.get(last.as_str()) else {
        return Err(ConfigError::UnknownPath {
            path: o.dotted(),
            segment: last.clone(),
            parent,
        });
    };
    let new = convert(old, &o.value).map_err(|message| ConfigError::Invalid {
        path: o.dotted(),
        got: o.value.clone(),
        expected: message,
    })?;
    table.insert(last.clone(), new);
    Ok(())
}

fn join(walked: &[&str], seg: &str) -> String {
    if walked.is_empty() {
        seg.to_string()
    } else {
        format!("{}.{seg}", walked.join("."))
    }
}

/// Parses `text` as a TOML value (`key = <text>`).
fn parse_inline(text: &str) -> Option<Value> {
    let doc = format!("v = {text}");
    let mut t: toml::Table = toml::from_str(&doc).ok()?;
    t.remove("v")
}

fn parse_bool(text: &str) -> Option<bool> {
    match text {
        "true" | "True" | "TRUE" | "1" | "yes" => Some(true),
        "false" | "False" | "FALSE" | "0" | "no" => Some(false),
        _ => None,
    }
}

fn convert(old: &Value, text: &str) -> Result<Value, String> {
    match old {
        Value::Boolean(_) => parse_bool(text)
            .map(Value::Boolean)
            .ok_or_else(|| "a boolean (True/False)".to_string()),
        Value::Integer(_) => text
            .trim()
            .parse::<i64>()
            .map(Value::Integer)
            .map_err(|_| "an integer".to_string()),
        Value::Float(_) => {
            let t = text.trim();
            t.parse::<f64>()
                .map(Value::Float)
                .map_err(|_| "a number".to_string())
        }
        Value::String(_) => Ok(Value::String(text.to_string())),
        Value::Array(items) => {
            let parsed = match parse_inline(text) {
                Some(v @ Value::Array(_)) => Some(v),
                _ => parse_inline(&format!("[{text}]")),
            };
            match parsed {
                Some(Value::Array(mut new)) => {
                    // Convert elements to the element type of the old array (ints → floats).
                    if let Some(proto) = items.first() {
                        for v in &mut new {
                            if let (Value::Float(_), Value::Integer(i)) = (proto, &*v) {
                                *v = Value::Float(*i as f64);
                            }
                        }
                    }
                    Ok(Value::Array(new))
                }
                _ => Err("an array like [1, 2] or 1,2".to_string()),
            }
        }
        Value::Table(_) => match parse_inline(text) {
            Some(v @ Value::Table(_)) => Ok(v),
            _ => Err("an inline table like { kind = \"...\" }".to_string()),
        },
        Value::Datetime(_) => parse_inline(text).ok_or_else(|| "a TOML date-time".to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &[&str]) -> Vec<String> {
        s.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn parses_kebab_equals_and_aliases() {
        let o = parse_overrides(&args(&[
            "--env.scene.num-envs",
            "64",
            "--agent.resume=True",
            "--seed",
            "7",
        ]))
        .unwrap();
        assert_eq!(o[0].dotted(), "env.scene.num_envs");
        assert_eq!(o[0].value, "64");
        assert_eq!(o[1].dotted(), "agent.resume");
        assert_eq!(o[1].value, "True");
        assert_eq!(o[2].dotted(), "agent.seed");
    }

    #[test]
    fn missing_value_is_an_error() {
        let e = parse_overrides(&args(&["--agent.seed"])).unwrap_err();
        assert!(e.to_string().contains("missing value"), "{e}");
    }

    #[test]
    fn converts_to_the_replaced_type() {
        let mut t: toml::Table =
            toml::from_str("[a]\nflag = false\nn = 3\nx = 0.5\ns = \"q\"\nv = [1.0, 2.0]\n")
                .unwrap();
        let o = parse_overrides(&args(&[
            "--a.flag", "True", "--a.n", "10", "--a.x", "2", "--a.s", "123", "--a.v", "3,4",
        ]))
        .unwrap();
        apply_overrides(&mut t, &o).unwrap();
        let a = t["a"].as_table().unwrap();
        assert_eq!(a["flag"], Value::Boolean(true));
        assert_eq!(a["n"], Value::Integer(10));
        assert_eq!(a["x"], Value::Float(2.0));
        assert_eq!(a["s"], Value::String("123".into()));
        assert_eq!(
            a["v"],
            Value::Array(vec![Value::Float(3.0), Value::Float(4.0)])
        );
    }

    #[test]
    fn unknown_path_names_segment_and_parent() {
        let mut t: toml::Table = toml::from_str("[a.b]\nc = 1\n").unwrap();
        let o = parse_overrides(&args(&["--a.b.d", "1"])).unwrap();
        let e = apply_overrides(&mut t, &o).unwrap_err();
        assert_eq!(
            e,
            ConfigError::UnknownPath {
                path: "a.b.d".into(),
                segment: "d".into(),
                parent: "a.b".into()
            }
        );
        let o = parse_overrides(&args(&["--zz.c", "1"])).unwrap();
        let e = apply_overrides(&mut t, &o).unwrap_err();
        assert!(
            e.to_string().contains("`zz.c`") && e.to_string().contains("<root>"),
            "{e}"
        );
    }

    #[test]
    fn bad_value_names_path_and_type() {
        let mut t: toml::Table = toml::from_str("[a]\nn = 1\n").unwrap();
        let o = parse_overrides(&args(&["--a.n", "many"])).unwrap();
        let e = apply_overrides(&mut t, &o).unwrap_err();
        assert!(
            e.to_string().contains("`a.n`") && e.to_string().contains("an integer"),
            "{e}"
        );
    }
}
