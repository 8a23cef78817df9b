//! The crate graph is the architecture (docs/architecture.md): which crate may depend on which
//! is checked here from `cargo metadata`, so a dependency that points the wrong way (the
//! runtime on the simulator, the contract on the configuration, a library on the CLI's argument
//! parser) fails the build's tests rather than waiting for a review.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each workspace crate and the workspace crates it may depend on (normal dependencies).
const ALLOWED: &[(&str, &[&str])] = &[
    ("hfpc-msgs", &[]),
    ("hfpc-settings", &[]),
    ("hfpc-rt", &["hfpc-msgs"]),
    ("hfpc-bus", &["hfpc-msgs", "hfpc-rt"]),
    (
        "hfpc-driver",
        &["hfpc-msgs", "hfpc-rt", "hfpc-bus", "hfpc-settings"],
    ),
    ("hfpc-model", &[]),
    ("hfpc-dynamics", &["hfpc-model"]),
    ("hfpc-task", &[]),
    (
        "hfpc-control",
        &["hfpc-model", "hfpc-dynamics", "hfpc-task"],
    ),
    ("hfpc-sim", &["hfpc-model", "hfpc-dynamics", "hfpc-task"]),
    (
        "hfpc-config",
        &[
            "hfpc-settings",
            "hfpc-msgs",
            "hfpc-rt",
            "hfpc-model",
            "hfpc-dynamics",
            "hfpc-task",
            "hfpc-control",
            "hfpc-sim",
        ],
    ),
    (
        "hfpc-nodes",
        &[
            "hfpc-model",
            "hfpc-dynamics",
            "hfpc-task",
            "hfpc-control",
            "hfpc-sim",
            "hfpc-config",
        ],
    ),
    ("hfpc-plots", &["hfpc-nodes"]),
    (
        "hfpc-experiment",
        &[
            "hfpc-model",
            "hfpc-dynamics",
            "hfpc-task",
            "hfpc-sim",
            "hfpc-config",
            "hfpc-nodes",
            "hfpc-plots",
        ],
    ),
    ("hfpc-record", &["hfpc-msgs", "hfpc-bus", "hfpc-rt"]),
    ("hfpc-bridge", &["hfpc-msgs", "hfpc-rt", "hfpc-bus"]),
    (
        "hfpc-view",
        &[
            "hfpc-msgs",
            "hfpc-rt",
            "hfpc-bus",
            "hfpc-record",
            "hfpc-model",
            "hfpc-dynamics",
            "hfpc-task",
            "hfpc-config",
            "hfpc-nodes",
        ],
    ),
    (
        "hfpc-services",
        &[
            "hfpc-msgs",
            "hfpc-rt",
            "hfpc-bus",
            "hfpc-driver",
            "hfpc-model",
            "hfpc-dynamics",
            "hfpc-task",
            "hfpc-control",
            "hfpc-sim",
            "hfpc-config",
            "hfpc-nodes",
        ],
    ),
    (
        "hfpc-bench",
        &[
            "hfpc-msgs",
            "hfpc-rt",
            "hfpc-bus",
            "hfpc-task",
            "hfpc-config",
            "hfpc-services",
            "hfpc-experiment",
            "hfpc-bridge",
        ],
    ),
    ("hfpc-custom-driver", &["hfpc-driver"]),
];

/// Crates of the outside world that only some workspace crates may pull in (directly or not).
const CONFINED: &[(&str, &[&str])] = &[
    ("clap", &["hfpc"]),
    (
        "plotters",
        &["hfpc", "hfpc-plots", "hfpc-experiment", "hfpc-bench"],
    ),
    // The Foxglove SDK depends on mcap itself.
    ("mcap", &["hfpc", "hfpc-record", "hfpc-view"]),
    // The viewer's WebSocket server (and its tokio runtime): never in a real-time service.
    ("foxglove", &["hfpc", "hfpc-view"]),
    // The bridge's Zenoh session (and its tokio runtime) likewise; `hfpc bench bridge` runs it.
    ("zenoh", &["hfpc", "hfpc-bridge", "hfpc-bench"]),
    ("tokio", &["hfpc", "hfpc-view", "hfpc-bridge", "hfpc-bench"]),
];

fn metadata() -> Value {
    let out = Command::new(env!("CARGO"))
        .args(["metadata", "--format-version", "1", "--manifest-path"])
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Package id → name, and the normal-dependency edges of the resolved graph.
struct Graph {
    name: BTreeMap<String, String>,
    edges: BTreeMap<String, Vec<String>>,
    members: BTreeSet<String>,
}

fn graph(m: &Value) -> Graph {
    let name = m["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let id = p["id"].as_str().unwrap().to_string();
            (id, p["name"].as_str().unwrap().to_string())
        })
        .collect::<BTreeMap<_, _>>();
    let members = m["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| name[v.as_str().unwrap()].clone())
        .collect();
    let mut edges = BTreeMap::new();
    for node in m["resolve"]["nodes"].as_array().unwrap() {
        let id = node["id"].as_str().unwrap().to_string();
        let deps = node["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| d["pkg"].as_str().unwrap().to_string())
            .collect();
        edges.insert(id, deps);
    }
    Graph {
        name,
        edges,
        members,
    }
}

impl Graph {
    fn id(&self, crate_name: &str) -> &str {
        self.name
            .iter()
            .find(|(_, n)| n.as_str() == crate_name)
            .map(|(id, _)| id.as_str())
            .unwrap_or_else(|| panic!("no package {crate_name}"))
    }
    /// Names of the direct normal dependencies of `crate_name`.
    fn direct(&self, crate_name: &str) -> BTreeSet<String> {
        self.edges[self.id(crate_name)]
            .iter()
            .map(|id| self.name[id].clone())
            .collect()
    }
    /// Names of every crate `crate_name` pulls in through normal dependencies.
    fn closure(&self, crate_name: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![self.id(crate_name).to_string()];
        while let Some(id) = todo.pop() {
            for d in &self.edges[&id] {
                if seen.insert(self.name[d].clone()) {
                    todo.push(d.clone());
                }
            }
        }
        seen
    }
}

#[test]
fn every_workspace_crate_depends_only_on_the_crates_its_layer_allows() {
    let g = graph(&metadata());
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let mut wrong = Vec::new();
    for member in &g.members {
        if member == "hfpc" {
            continue; // the CLI composes everything
        }
        let Some(ok) = allowed.get(member.as_str()) else {
            wrong.push(format!(
                "{member}: not in the table of docs/architecture.md"
            ));
            continue;
        };
        for d in g.direct(member) {
            if g.members.contains(&d) && !ok.contains(&d.as_str()) {
                wrong.push(format!("{member} -> {d}"));
            }
        }
    }
    assert!(wrong.is_empty(), "edges outside the crate graph: {wrong:?}");
}

#[test]
fn heavy_and_user_facing_crates_stay_where_they_belong() {
    let g = graph(&metadata());
    let mut wrong = Vec::new();
    for member in &g.members {
        let deps = g.closure(member);
        for (outside, only) in CONFINED {
            if deps.contains(*outside) && !only.contains(&member.as_str()) {
                wrong.push(format!("{member} pulls in {outside}"));
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:?}");
}

#[test]
fn a_driver_author_compiles_the_contract_and_the_runtime_only() {
    let g = graph(&metadata());
    let sdk = g.closure("hfpc-driver");
    for banned in [
        "plotters",
        "mcap",
        "clap",
        "urdf-rs",
        "nalgebra",
        "hfpc-sim",
        "hfpc-config",
        "hfpc-control",
        "hfpc-dynamics",
    ] {
        assert!(!sdk.contains(banned), "the driver SDK pulls in {banned}");
    }
    let example = g.direct("hfpc-custom-driver");
    assert_eq!(
        example.into_iter().collect::<Vec<_>>(),
        ["hfpc-driver"],
        "the example driver depends on the SDK alone"
    );
}

#[test]
fn the_workspace_crate_graph_has_no_cycle() {
    // Cargo refuses a cycle of normal dependencies; a dev-dependency cycle it accepts would
    // compile a crate twice and make its types differ between its tests and its users.
    let m = metadata();
    let members: BTreeSet<String> = graph(&m).members;
    let mut dev = BTreeMap::<String, Vec<String>>::new();
    for p in m["packages"].as_array().unwrap() {
        let n = p["name"].as_str().unwrap().to_string();
        if !members.contains(&n) {
            continue;
        }
        for d in p["dependencies"].as_array().unwrap() {
            let dn = d["name"].as_str().unwrap().to_string();
            if members.contains(&dn) {
                dev.entry(n.clone()).or_default().push(dn);
            }
        }
    }
    fn visit(
        n: &str,
        g: &BTreeMap<String, Vec<String>>,
        stack: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) {
        if done.contains(n) {
            return;
        }
        assert!(!stack.iter().any(|s| s == n), "cycle: {stack:?} -> {n}");
        stack.push(n.to_string());
        for d in g.get(n).into_iter().flatten() {
            visit(d, g, stack, done);
        }
        stack.pop();
        done.insert(n.to_string());
    }
    let mut done = BTreeSet::new();
    for n in &members {
        visit(n, &dev, &mut Vec::new(), &mut done);
    }
}

/// The modules of the crate whose sources are in `src`: module path → source text (tests cut).
fn modules(src: &std::path::Path) -> BTreeMap<String, String> {
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    let mut mods = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap().with_extension("");
        let mut parts: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        if matches!(
            parts.last().map(String::as_str),
            Some("lib" | "main" | "mod")
        ) {
            parts.pop();
        }
        let text = std::fs::read_to_string(&f).unwrap();
        // Unit tests may use anything of their module's parent; only the code counts.
        let code = text.split("#[cfg(test)]").next().unwrap_or("");
        let code: String = code
            .lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .collect::<Vec<_>>()
            .join("\n");
        mods.insert(parts.join("::"), code);
    }
    mods
}

/// The modules `code` of module `me` refers to through `crate::` and `super::` paths.
fn module_refs(me: &str, code: &str, mods: &BTreeMap<String, String>) -> BTreeSet<String> {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':';
    let longest = |segs: &[&str], base: &[&str]| -> String {
        for k in (0..=segs.len()).rev() {
            let cand: Vec<&str> = base.iter().chain(&segs[..k]).copied().collect();
            let cand = cand.join("::");
            if mods.contains_key(&cand) {
                return cand;
            }
        }
        String::new()
    };
    let mut out = BTreeSet::new();
    let me_parts: Vec<&str> = if me.is_empty() {
        vec![]
    } else {
        me.split("::").collect()
    };
    for (i, _) in code.match_indices("crate::") {
        if i > 0 && code[..i].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '_' || c == '$')
        {
            continue;
        }
        let rest: String = code[i + 7..].chars().take_while(|&c| ident(c)).collect();
        let segs: Vec<&str> = rest.split("::").filter(|s| !s.is_empty()).collect();
        out.insert(longest(&segs, &[]));
    }
    for (i, _) in code.match_indices("super::") {
        if i >= 2 && &code[i - 2..i] == "::" {
            continue; // counted with the first `super::` of the chain
        }
        let mut rest = &code[i..];
        let mut up = 0;
        while let Some(r) = rest.strip_prefix("super::") {
            up += 1;
            rest = r;
        }
        let base = &me_parts[..me_parts.len().saturating_sub(up)];
        let path: String = rest.chars().take_while(|&c| ident(c)).collect();
        let segs: Vec<&str> = path.split("::").filter(|s| !s.is_empty()).collect();
        out.insert(longest(&segs, base));
    }
    out.remove(me);
    out
}

#[test]
fn no_module_depends_on_itself_through_others() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut srcs = vec![root.join("src"), root.join("tools/hfpc-bench/src")];
    for e in std::fs::read_dir(root.join("crates")).unwrap() {
        srcs.push(e.unwrap().path().join("src"));
    }
    let mut cycles = Vec::new();
    for src in srcs {
        let mods = modules(&src);
        let g: BTreeMap<String, BTreeSet<String>> = mods
            .iter()
            .map(|(m, code)| (m.clone(), module_refs(m, code, &mods)))
            .collect();
        // Depth-first search; a back edge is a cycle.
        fn dfs(
            u: &str,
            g: &BTreeMap<String, BTreeSet<String>>,
            state: &mut BTreeMap<String, u8>,
            stack: &mut Vec<String>,
            found: &mut Vec<String>,
        ) {
            state.insert(u.to_string(), 1);
            stack.push(u.to_string());
            for v in g.get(u).into_iter().flatten() {
                match state.get(v.as_str()) {
                    Some(1) => {
                        let at = stack.iter().position(|s| s == v).unwrap_or(0);
                        found.push(format!("{} -> {v}", stack[at..].join(" -> ")));
                    }
                    Some(_) => {}
                    None => dfs(v, g, state, stack, found),
                }
            }
            stack.pop();
            state.insert(u.to_string(), 2);
        }
        let mut state = BTreeMap::new();
        for m in g.keys() {
            if !state.contains_key(m) {
                let mut found = Vec::new();
                dfs(m, &g, &mut state, &mut Vec::new(), &mut found);
                cycles.extend(found.into_iter().map(|c| format!("{}: {c}", src.display())));
            }
        }
    }
    assert!(cycles.is_empty(), "module cycles: {cycles:#?}");
}
