//! The `tworotor` binary: parses the command line and hands over to `tworotor::cli`.

fn main() {
    std::process::exit(tworotor::cli::main());
}
