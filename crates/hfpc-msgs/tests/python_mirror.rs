//! The committed Python mirror is what the declarations generate.

#[test]
fn committed_python_mirror_is_generated_from_the_declarations() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../python/hfpc_contract/messages.py"
    );
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    let generated = hfpc_msgs::python::module();
    if committed != generated {
        let line = committed
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .map_or_else(|| "the end".to_string(), |i| format!("line {}", i + 1));
        panic!(
            "{path} differs from the declarations (first at {line}); regenerate it with\n    {}",
            hfpc_msgs::python::REGENERATE
        );
    }
}
