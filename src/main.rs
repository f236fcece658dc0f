//! The `esd-replay` binary: parses the command line and dispatches to the library.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
