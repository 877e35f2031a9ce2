//! `cargo xtask <command>`: the transsc-rs driver (see the `xtask` library).

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = xtask::Cli::parse();
    match xtask::dispatch(cli.command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
