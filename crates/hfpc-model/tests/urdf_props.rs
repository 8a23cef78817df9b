//! Property tests of the URDF loader: the paper's robot file with any attribute value replaced
//! (NaN, ±inf, huge, negative, zero, garbage), any joint type changed, any line removed or the
//! file cut anywhere never panics the loader; every refusal names the link or joint it refused
//! (or is a parse error, or says what the whole model lacks).

use hfpc_model::{load_urdf_str, ModelError};
use proptest::prelude::*;

const PAPER: &str = include_str!("../../../config/robots/paper4dof.urdf");

/// Byte ranges of every attribute value (`name="…"`) in the file.
fn attribute_values() -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let b = PAPER.as_bytes();
    let mut i = 0;
    while let Some(k) = PAPER[i..].find("=\"") {
        let start = i + k + 2;
        let Some(len) = PAPER[start..].find('"') else {
            break;
        };
        // Skip the comment block (values inside <!-- --> are not attributes).
        let before = &PAPER[..start];
        let in_comment = before
            .rfind("<!--")
            .is_some_and(|c| before.rfind("-->").is_none_or(|e| e < c));
        if !in_comment && b[start - 3].is_ascii_alphabetic() {
            out.push((start, start + len));
        }
        i = start + len + 1;
    }
    out
}

fn names() -> Vec<String> {
    let mut out = Vec::new();
    for (s, e) in attribute_values() {
        if PAPER[..s].ends_with("name=\"") {
            out.push(PAPER[s..e].to_string());
        }
    }
    out
}

/// The `name`, `link` attribute values of an edited file (the names a refusal may quote).
fn edited_names(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for key in ["name=\"", "link=\""] {
        let mut rest = text;
        while let Some(k) = rest.find(key) {
            rest = &rest[k + key.len()..];
            if let Some(len) = rest.find('"') {
                out.push(rest[..len].to_string());
            }
        }
    }
    out
}

fn hostile() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("0 0 0".to_string()),
        Just("1 2".to_string()),
        Just(String::new()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        prop_oneof![
            Just("revolute"),
            Just("continuous"),
            Just("prismatic"),
            Just("fixed"),
            Just("floating"),
            Just("planar"),
            Just("spherical")
        ]
        .prop_map(str::to_string),
        "[a-z0-9 ._\\-]{0,10}",
    ]
}

#[derive(Debug, Clone)]
enum Edit {
    Value(usize, String),
    DropLine(usize),
    Cut(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let n = attribute_values().len();
    let lines = PAPER.lines().count();
    prop_oneof![
        6 => (0..n, hostile()).prop_map(|(i, v)| Edit::Value(i, v)),
        2 => (0..lines).prop_map(Edit::DropLine),
        1 => (0..PAPER.len()).prop_map(Edit::Cut),
    ]
}

fn apply(edits: &[Edit]) -> String {
    let spans = attribute_values();
    let mut text = PAPER.to_string();
    // Value edits from the back so the earlier spans stay valid.
    let mut values: Vec<(usize, &String)> = edits
        .iter()
        .filter_map(|e| match e {
            Edit::Value(i, v) => Some((*i, v)),
            _ => None,
        })
        .collect();
    values.sort_by_key(|(i, _)| std::cmp::Reverse(*i));
    values.dedup_by_key(|(i, _)| *i);
    for (i, v) in values {
        let (s, e) = spans[i];
        text.replace_range(s..e, v);
    }
    for e in edits {
        match e {
            Edit::DropLine(l) => {
                text = text
                    .lines()
                    .enumerate()
                    .filter(|(k, _)| k != l)
                    .map(|(_, x)| x)
                    .collect::<Vec<_>>()
                    .join("\n");
            }
            Edit::Cut(at) => {
                let at = (*at).min(text.len());
                let at = (0..=at)
                    .rev()
                    .find(|&i| text.is_char_boundary(i))
                    .unwrap_or(0);
                text.truncate(at);
            }
            Edit::Value(..) => {}
        }
    }
    text
}

// A fixed seed: every run, CI included, tries the same inputs (change it to explore others).
proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed), ..ProptestConfig::default() })]

    #[test]
    fn any_edited_robot_file_is_loaded_or_refused_naming_the_element(edits in prop::collection::vec(edit(), 1..4)) {
        let text = apply(&edits);
        if let Err(e) = load_urdf_str(&text, &[]) {
            let msg = e.to_string();
            // An edit may rename an element: the refusal then names it by its new name.
            let named = names()
                .iter()
                .chain(edited_names(&text).iter())
                .any(|n| msg.contains(&format!("'{n}'")));
            let whole_model = matches!(
                e,
                ModelError::Parse { .. } | ModelError::NoActiveJoints | ModelError::NoLinks { .. }
            ) || msg.contains("no root link") || msg.contains("several root links");
            prop_assert!(named || whole_model, "{edits:?}: {msg}");
        }
    }
}

#[test]
fn the_generator_sees_the_file() {
    // The spans cover the numeric and name attributes of every link and joint.
    assert!(
        attribute_values().len() > 40,
        "{}",
        attribute_values().len()
    );
    assert!(names().iter().any(|n| n == "joint3"));
    assert!(load_urdf_str(&apply(&[]), &[]).is_ok());
}
