//! The `vslam` command: `cargo run --release` runs the embedded default scenario into
//! `out/`; see `vslam --help` for `sim`, `montecarlo`, `scenario` and `mrclam`.

mod cli;

fn main() -> std::process::ExitCode {
    match cli::main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line: the error and its causes.
            #[allow(clippy::print_stderr)]
            {
                eprintln!("vslam: error: {e:#}");
            }
            std::process::ExitCode::FAILURE
        }
    }
}
