//! The `shhs` command-line program: the only place that reads files and prints.

mod cli;

fn main() {
    std::process::exit(cli::run());
}
