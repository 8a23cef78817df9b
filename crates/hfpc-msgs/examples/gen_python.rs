//! Writes the Python mirror of the contract, `python/hfpc_contract/messages.py`, from the
//! declarations in this crate (`hfpc_msgs::python`).
//!
//!     cargo run -p hfpc-msgs --example gen_python --features json

use std::path::Path;

fn main() -> std::io::Result<()> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(hfpc_msgs::python::PATH);
    std::fs::write(&path, hfpc_msgs::python::module())?;
    println!("wrote {}", path.display());
    Ok(())
}
