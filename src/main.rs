//! `hfpc`: the user-facing command line.
fn main() {
    println!("hfpc");
}
