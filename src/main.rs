//! The `vslam` command: `cargo run --release` runs the embedded default scenario into
//! `out/`; see `vslam --help` for `sim`, `montecarlo`, `scenario` and `mrclam`.

// The binary is the one place that talks to the user: printing is its job.
#![allow(clippy::print_stdout, clippy::print_stderr)]

mod cli;

fn main() -> std::process::ExitCode {
    match cli::main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line: the error and its causes.
            eprintln!("vslam: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
