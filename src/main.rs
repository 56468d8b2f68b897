//! The `shhs` command-line program.

fn main() {
    std::process::exit(shhs::cli::run());
}
