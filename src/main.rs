//! The `shhs` command-line program.

fn main() {
    // Every command on a thread whose stack holds what a model nests (`stack`).
    std::process::exit(shhs::stack::deep(shhs::cli::run));
}
