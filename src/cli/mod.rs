//! The command line: clap's definitions of the commands and their options, and the one
//! place an error becomes text on stderr and an exit code (`Error::exit_code`).

mod args;
mod commands;

use args::{Emit, Format, ModelArgs, SweepMethod, Tolerances};
use clap::{CommandFactory, Parser, Subcommand};
use std::io::IsTerminal;

#[derive(Parser)]
#[command(
    name = "shhs",
    version,
    about = "Compile and simulate power bond graph models of hydraulic powertrains"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a model: parse, resolve, flatten, check units and domains.
    Check {
        file: String,
        /// Print an intermediate form: `graph` (the flattened bond graph).
        #[arg(long, value_name = "FORM")]
        emit: Option<Emit>,
        #[command(flatten)]
        model: ModelArgs,
    },
    /// Assign causality and derive the state equations; print them.
    Equations {
        file: String,
        #[command(flatten)]
        model: ModelArgs,
    },
    /// Compile to native code and integrate; write a CSV and print a summary.
    Simulate(commands::SimulateArgs),
    /// Optimise the design: projected BFGS with exact gradients (forward sensitivities)
    /// and/or Nelder–Mead, over the design variables' bounds.
    Optimize(commands::OptimizeArgs),
    /// Simulate every design of the variables' grid on all cores, streaming results to CSV.
    Sweep(commands::SweepArgs),
    /// Simulate several models over the same cycles; one table and one SVG across them.
    Compare {
        /// The models (each with a `cycle` input).
        #[arg(required = true)]
        files: Vec<String>,
        /// A cycle (`udds`, `hwfet`, `us06`, `wltc` or a CSV path); repeat for several.
        #[arg(long = "cycle", value_name = "CYCLE", default_value = "udds")]
        cycles: Vec<String>,
        /// Bars of fuel, E_in and η_EE, and the output power against time, as SVG.
        #[arg(long, value_name = "SVG")]
        plot: Option<String>,
        /// The name of a model in the table and the SVG, once per model in their order
        /// (to tell two runs of one model apart).
        #[arg(long = "label", value_name = "NAME")]
        labels: Vec<String>,
        /// A parameter file: once for every model, or once per model in their order
        /// (`-` for none).
        #[arg(long = "params", value_name = "FILE")]
        params: Vec<String>,
        /// `NAME=VALUE` (units accepted) for every model; each model must have NAME.
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// The integrator.
        #[arg(long, value_enum, default_value = "bdf")]
        method: SweepMethod,
        #[command(flatten)]
        tolerances: Tolerances,
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
        /// Hold storages in equilibrium, as for `simulate`, in every model that has them:
        /// each name must select a storage in at least one of the models.
        #[arg(long = "quasi-static", value_name = "STORAGES", value_delimiter = ',')]
        quasi_static: Vec<String>,
    },
    /// Join the result files of a sharded sweep into the file of one whole run.
    Merge {
        /// The shard files.
        #[arg(required = true)]
        inputs: Vec<String>,
        #[arg(short = 'o', long = "output", value_name = "CSV")]
        output: String,
        /// `text`, or `json`: one object, as every command's `--format json` (see the README).
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
    },
    /// Export the model as an FMU (FMI 2.0 or 3.0, model exchange and co-simulation) that
    /// other tools simulate.
    Fmu(commands::FmuArgs),
    /// Print the shell's completion script: `shhs completions bash > ~/.local/share/bash-completion/completions/shhs`.
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the flattened bond graph as Graphviz DOT.
    Graph {
        file: String,
        #[command(flatten)]
        model: ModelArgs,
    },
}

/// Run the command line; the process's exit code.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() {
                crate::error::EXIT_USAGE
            } else {
                0
            };
            let _ = e.print();
            return code;
        }
    };
    let result = match cli.command {
        Command::Check { file, emit, model } => commands::check(&file, emit, &model),
        Command::Equations { file, model } => commands::equations(&file, &model),
        Command::Simulate(a) => commands::simulate(&a),
        Command::Optimize(a) => commands::optimize(&a),
        Command::Sweep(a) => commands::sweep(&a),
        Command::Compare {
            files,
            cycles,
            plot,
            labels,
            params,
            set,
            method,
            tolerances,
            format,
            quasi_static,
        } => tolerances.checked().and_then(|(rtol, atol)| {
            let req = crate::compare::Request {
                files: &files,
                labels: &labels,
                params: &params,
                set: &set,
                method: method.into(),
                cycles: &cycles,
                rtol,
                atol,
                quasi_static: &quasi_static,
                plot: plot.as_deref(),
            };
            commands::compare(&req, format == Format::Json)
        }),
        Command::Merge {
            inputs,
            output,
            format,
        } => crate::study::merge(&inputs, &output)
            .map(|r| commands::print_report(&r, format == Format::Json)),
        Command::Graph { file, model } => commands::graph(&file, &model),
        Command::Fmu(a) => commands::fmu(&a),
        Command::Completions { shell } => {
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "shhs", &mut script);
            commands::print(&String::from_utf8_lossy(&script));
            Ok(())
        }
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            let color = colored(
                std::io::stderr().is_terminal(),
                std::env::var_os("NO_COLOR"),
            );
            eprint!("{}", e.render(color));
            e.exit_code()
        }
    }
}

/// Diagnostics in colour on a terminal, unless `NO_COLOR` is set to something
/// (no-color.org).
fn colored(terminal: bool, no_color: Option<std::ffi::OsString>) -> bool {
    terminal && no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_color_set_to_anything_turns_colour_off() {
        assert!(colored(true, None));
        assert!(colored(true, Some("".into())));
        assert!(!colored(true, Some("1".into())));
        assert!(!colored(false, None));
    }

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }
}
