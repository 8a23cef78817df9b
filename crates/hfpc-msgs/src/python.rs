//! The Python mirror of the contract (`python/hfpc_contract/messages.py`), generated from the
//! declarations: ctypes structures with the same layout and type names as the Rust
//! `#[repr(C)]` structs, the contract constants, and the service names. The generated module
//! checks at import that every structure has the size and field offsets Rust computed.
//!
//! Regenerate with [`REGENERATE`]; a test fails when the committed file differs.

use crate::declare::{plain, Constant, StructLayout};
use crate::messages::*;
use crate::names::*;
use crate::validate::Refusal;
use std::fmt::Write;

/// The command that writes the generated file.
pub const REGENERATE: &str = "cargo run -p hfpc-msgs --example gen_python --features json";

/// Path of the generated file, relative to the repository root.
pub const PATH: &str = "python/hfpc_contract/messages.py";

/// Every bus struct, nested ones before the messages that hold them.
pub const STRUCTS: [StructLayout; 8] = [
    Header::LAYOUT,
    JointState::LAYOUT,
    ForceSensor::LAYOUT,
    MotorCommand::LAYOUT,
    AdaptationSignals::LAYOUT,
    ParameterEstimate::LAYOUT,
    Percentiles::LAYOUT,
    NodeDiagnostics::LAYOUT,
];

/// Every table of contract constants.
pub const CONSTANTS: [&[Constant]; 7] = [
    CAPACITIES,
    ESTIMATE_FLAGS,
    FAULT_BITS,
    FAULT_MASKS,
    STATUS_FLAGS,
    SAFETY_EVENTS,
    QOS,
];

/// The ctypes type of a Rust field type of a declaration.
fn ctype(rust: &str) -> String {
    let t: String = rust.chars().filter(|c| !c.is_whitespace()).collect();
    let scalar = |s: &str| match s {
        "u32" => Some("ctypes.c_uint32".to_string()),
        "u64" => Some("ctypes.c_uint64".to_string()),
        "f64" => Some("ctypes.c_double".to_string()),
        _ => None,
    };
    if let Some(inner) = t.strip_prefix('[').and_then(|x| x.strip_suffix(']')) {
        if let Some((elem, len)) = inner.split_once(';') {
            if let Some(e) = scalar(elem) {
                // ctypes multiplies left to right: a computed length needs parentheses
                // (`c_double * 2 * N` would be N arrays of 2, not one of 2N).
                let len = len.replace('*', " * ");
                return if len.contains(' ') {
                    format!("{e} * ({len})")
                } else {
                    format!("{e} * {len}")
                };
            }
        }
    }
    if let Some(s) = scalar(&t) {
        return s;
    }
    if STRUCTS.iter().any(|s| s.name == t) {
        return t;
    }
    // A declaration with a field type the mirror cannot express must not compile into a
    // silently wrong layout; the generator test reports this.
    panic!("no ctypes mirror for the Rust type `{rust}`")
}

/// The paragraphs of a doc comment, links reduced to their text, each re-wrapped to fit in
/// `width` columns.
fn paragraphs(doc: &[&str], width: usize) -> Vec<Vec<String>> {
    let mut paras: Vec<Vec<String>> = Vec::new();
    let mut words: Vec<String> = Vec::new();
    let flush = |words: &mut Vec<String>, paras: &mut Vec<Vec<String>>| {
        if words.is_empty() {
            return;
        }
        let mut lines = vec![String::new()];
        for w in words.drain(..) {
            let last = lines.last_mut().expect("one line at least");
            if !last.is_empty() && last.len() + 1 + w.len() > width {
                lines.push(w);
            } else {
                if !last.is_empty() {
                    last.push(' ');
                }
                last.push_str(&w);
            }
        }
        paras.push(lines);
    };
    for line in doc {
        let line = plain(line.trim());
        if line.is_empty() {
            flush(&mut words, &mut paras);
        } else {
            words.extend(line.split_whitespace().map(str::to_string));
        }
    }
    flush(&mut words, &mut paras);
    paras
}

fn comment(out: &mut String, indent: &str, marker: &str, doc: &[&str]) {
    let width = 99 - indent.len() - marker.len() - 1;
    for (i, para) in paragraphs(doc, width).iter().enumerate() {
        if i > 0 {
            let _ = writeln!(out, "{indent}{marker}");
        }
        for line in para {
            let _ = writeln!(out, "{indent}{marker} {line}");
        }
    }
}

fn docstring(out: &mut String, indent: &str, doc: &[&str]) {
    let paras = paragraphs(doc, 92 - indent.len());
    let lines: Vec<String> = paras
        .iter()
        .enumerate()
        .flat_map(|(i, p)| {
            let gap = (i > 0).then(String::new);
            gap.into_iter().chain(p.iter().cloned())
        })
        .collect();
    let _ = match lines.as_slice() {
        [] => writeln!(out, "{indent}\"\"\"\"\"\""),
        [one] => writeln!(out, "{indent}\"\"\"{one}\"\"\""),
        [first, rest @ ..] => {
            let _ = writeln!(out, "{indent}\"\"\"{first}");
            for l in rest {
                if l.is_empty() {
                    let _ = writeln!(out);
                } else {
                    let _ = writeln!(out, "{indent}{l}");
                }
            }
            writeln!(out, "{indent}\"\"\"")
        }
    };
}

fn constant(out: &mut String, name: &str, value: u64, doc: &[&str]) {
    comment(out, "", "#:", doc);
    let _ = writeln!(out, "{name} = {value}");
}

fn upper(name: &str) -> String {
    name.to_ascii_uppercase()
}

/// The text of `python/hfpc_contract/messages.py`.
pub fn module() -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "# GENERATED from the declarations of crates/hfpc-msgs; do not edit.\n\
         # Regenerate: {REGENERATE}"
    );
    o.push_str(
        "\"\"\"The hfpc bus contract for Python: ctypes mirrors of the Rust `#[repr(C)]` \
         messages\n(docs/bus.md).\n\n\
         Each structure has the layout of its Rust struct and a `type_name()` static method \
         returning\nthe same versioned iceoryx2 type name, so iceoryx2's Python bindings \
         (`pip install\niceoryx2==0.10.0`) connect to the Rust services. The sizes and field \
         offsets are checked\nagainst Rust's at import.\n\"\"\"\n\nimport ctypes\n",
    );

    o.push_str(
        "\n# --- Constants ----------------------------------------------------------------\n",
    );
    for table in CONSTANTS {
        for c in table {
            o.push('\n');
            constant(&mut o, c.name, c.value, c.doc);
        }
    }
    o.push_str("\n# Roles (`NodeDiagnostics.role`).\n");
    for r in Role::ALL {
        let _ = writeln!(o, "ROLE_{} = {}", upper(r.name()), r as u32);
    }
    o.push_str("\n# Service states (`NodeDiagnostics.state`).\n");
    for s in ServiceState::ALL {
        let _ = writeln!(o, "STATE_{} = {}", upper(s.name()), s as u32);
    }
    o.push_str("\n# Refusal codes (`NodeDiagnostics.last_refusal`, 0 = none).\n");
    let mut code = 1;
    while Refusal::code_name(code) != "unknown" {
        let _ = writeln!(o, "REFUSAL_{} = {code}", upper(Refusal::code_name(code)));
        code += 1;
    }

    o.push_str(
        "\n\n# --- Messages -----------------------------------------------------------------\n",
    );
    for s in STRUCTS {
        let _ = writeln!(o, "\n\nclass {}(ctypes.Structure):", s.name);
        docstring(&mut o, "    ", s.doc);
        o.push_str("\n    _fields_ = [\n");
        for f in s.fields {
            comment(&mut o, "        ", "#", f.doc);
            let _ = writeln!(o, "        (\"{}\", {}),", f.name, ctype(f.rust_type));
        }
        o.push_str("    ]\n\n    @staticmethod\n    def type_name() -> str:\n");
        let _ = writeln!(o, "        return \"{}\"", s.type_name);
    }

    o.push_str(
        "\n\n# --- Service names ------------------------------------------------------------\n",
    );
    o.push_str(
        "\n\nclass ServiceNames:\n    \"\"\"Service names under `runtime.service_root` (e.g. \
         `hfpc/paper4dof`).\"\"\"\n\n    def __init__(self, root: str):\n        \
         self.root = root.strip(\"/\")\n",
    );
    for (name, doc) in ServiceNames::SERVICES {
        let _ = writeln!(o, "\n    def {name}(self) -> str:");
        docstring(&mut o, "        ", doc);
        let _ = writeln!(o, "        return f\"{{self.root}}/{name}\"");
    }
    let _ = writeln!(
        o,
        "\n    def diagnostics(self, role: str) -> str:\n        \
         \"\"\"`<root>/{DIAGNOSTICS_DIR}/<role>` (`NodeDiagnostics`; role: plant, \
         controller, estimator).\"\"\"\n        return f\"{{self.root}}/{DIAGNOSTICS_DIR}/{{role}}\""
    );

    o.push_str(
        "\n\n# --- Layout check -------------------------------------------------------------\n",
    );
    o.push_str("\n#: Size and field offsets (bytes) of every structure, as Rust lays them out.\n");
    o.push_str("RUST_LAYOUTS = {\n");
    for s in STRUCTS {
        let offsets: Vec<String> = s
            .fields
            .iter()
            .map(|f| format!("\"{}\": {}", f.name, f.offset))
            .collect();
        let _ = writeln!(o, "    \"{}\": ({}, {{", s.name, s.size);
        for offset in offsets {
            let _ = writeln!(o, "        {offset},");
        }
        o.push_str("    }),\n");
    }
    o.push_str("}\n");
    o.push_str(
        "\n\ndef _check_layouts() -> None:\n    \
         for name, (size, offsets) in RUST_LAYOUTS.items():\n        \
         cls = globals()[name]\n        \
         if ctypes.sizeof(cls) != size:\n            \
         raise ImportError(f\"hfpc_contract: ctypes {name} has {ctypes.sizeof(cls)} \"\n                              \
         f\"bytes, Rust {size}\")\n        \
         for field, offset in offsets.items():\n            \
         if getattr(cls, field).offset != offset:\n                \
         raise ImportError(f\"hfpc_contract: {name}.{field} at byte \"\n                                  \
         f\"{getattr(cls, field).offset}, Rust {offset}\")\n\n\n\
         _check_layouts()\n",
    );
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_lengths_keep_their_grouping_in_ctypes() {
        assert_eq!(ctype("[f64; MAX_JOINTS]"), "ctypes.c_double * MAX_JOINTS");
        assert_eq!(
            ctype("[f64; 2 * MAX_BASE_PARAMS]"),
            "ctypes.c_double * (2 * MAX_BASE_PARAMS)"
        );
        assert_eq!(ctype("u32"), "ctypes.c_uint32");
        assert_eq!(ctype("Percentiles"), "Percentiles");
    }

    #[test]
    fn every_constant_table_entry_is_in_the_module() {
        let m = module();
        for table in CONSTANTS {
            for c in table {
                assert!(
                    m.contains(&format!("\n{} = {}\n", c.name, c.value)),
                    "{}",
                    c.name
                );
            }
        }
        assert!(m.contains("\nFAULT_DRIVE = 1024\n"));
        assert!(m.contains("\nREFUSAL_NO_SEQUENCE = 6\n"));
        assert!(m.contains("\nSTATE_STOPPING = 5\n"));
    }
}
