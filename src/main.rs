//! The `tworotor` binary: parses the command line and hands over to the library crates.

mod cli;

fn main() {
    std::process::exit(cli::main());
}
