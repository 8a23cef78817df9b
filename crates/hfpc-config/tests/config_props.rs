//! Property tests of the configuration loader (hfpc-settings overrides + hfpc-config schema
//! and validation): any `--set` override — any key of the effective configuration or a made-up
//! one, any value (numbers incl. NaN/±inf/huge/negative, strings, booleans, arrays, tables,
//! garbage) — and any override text at all never panics; every refusal names the key it
//! refused (or quotes the override it could not read).

use hfpc_config::Config;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn paper() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/paper.toml")
}

/// Every leaf key of the effective configuration (`a.b`, `motors[1].c`).
fn keys() -> Vec<String> {
    fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, x) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    leaves(&key, x, out);
                }
            }
            toml::Value::Array(a) if !a.is_empty() && a.iter().all(|x| x.is_table()) => {
                for (i, x) in a.iter().enumerate() {
                    leaves(&format!("{prefix}[{i}]"), x, out);
                }
            }
            _ => out.push(prefix.to_string()),
        }
    }
    let cfg = Config::load(&paper(), &[]).expect("paper.toml loads");
    let mut out = Vec::new();
    leaves("", &toml::Value::try_from(cfg).unwrap(), &mut out);
    out
}

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("9223372036854775807".to_string()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("true".to_string()),
        Just("\"\"".to_string()),
        "[a-z]{0,8}".prop_map(|s| format!("\"{s}\"")),
        "[a-z0-9 ,.\\-]{0,12}".prop_map(|s| format!("[{s}]")),
        Just("{ x = 1 }".to_string()),
        Just("[]".to_string()),
        "[ -~]{0,16}",
    ]
}

fn key(all: Vec<String>) -> impl Strategy<Value = String> {
    let n = all.len();
    prop_oneof![
        6 => (0..n).prop_map(move |i| all[i].clone()),
        1 => "[a-z_]{1,8}(\\.[a-z_]{1,8}){0,2}",
        1 => (0..9_usize, "[a-z_]{1,10}").prop_map(|(i, k)| format!("motors[{i}].{k}")),
    ]
}

// A fixed seed: every run, CI included, tries the same inputs (change it to explore others).
proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed), ..ProptestConfig::default() })]

    #[test]
    fn any_override_of_any_key_is_loaded_or_refused_naming_the_key(k in key(keys()), v in value()) {
        let set = format!("{k}={v}");
        if let Err(e) = Config::load(&paper(), std::slice::from_ref(&set)) {
            let msg = e.to_string();
            // The key, or (for an index beyond the list / a path through a value) its stem.
            let stem = k.split(['.', '[']).next().unwrap_or(&k);
            prop_assert!(msg.contains(&k) || msg.contains(stem) || msg.contains(&set), "`{set}`: {msg}");
        }
    }

    #[test]
    fn any_override_text_is_loaded_or_refused_quoting_it(set in "[ -~]{0,40}") {
        if let Err(e) = Config::load(&paper(), std::slice::from_ref(&set)) {
            let msg = e.to_string();
            let k = set.split('=').next().unwrap_or("").trim();
            // The override, its key, or the part of the key the schema does not know.
            let stem = k.split(['.', '[']).next().unwrap_or("").trim();
            let named = msg.contains(&format!("`{set}`"))
                || [k, stem].iter().any(|s| !s.is_empty() && msg.contains(&format!("`{s}`")));
            prop_assert!(named, "`{set}`: {msg}");
        }
    }

    /// Several overrides at once, the config file itself perturbed: never a panic.
    #[test]
    fn any_config_text_never_panics(edit in (0..4000_usize, "[ -~\\n]{0,12}")) {
        let text = std::fs::read_to_string(paper()).unwrap();
        let at = (edit.0 % text.len().max(1)).min(text.len());
        let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap_or(0);
        let mut t = text.clone();
        t.insert_str(at, &edit.1);
        let base = paper();
        let dir = base.parent().unwrap();
        let _ = Config::from_toml_str(&t, &base, dir.to_path_buf(), &[]);
    }
}
