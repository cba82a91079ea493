//! The `socialstar` command line.
fn main() {}
