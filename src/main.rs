//! The estimate command-line tool.
fn main() {}
