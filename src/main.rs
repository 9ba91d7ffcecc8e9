//! The `dexnet` binary: everything lives in the library; this only hands over to the command line.

fn main() {
    std::process::exit(dexnet::cli::run());
}
