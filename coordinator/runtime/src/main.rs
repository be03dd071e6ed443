//! `vigna`: a thin main around `vigna_coordinator::cli`.

use std::process::ExitCode;

use clap::Parser;

#[tokio::main]
async fn main() -> ExitCode {
    let cli = vigna_coordinator::cli::Cli::parse();
    use vigna_coordinator::cli::Command;
    let service = matches!(cli.command, Command::Coordinator(_) | Command::Demo { .. });
    vigna_net::init_tracing(if service {
        vigna_net::SERVICE_LOG
    } else {
        vigna_net::COMMAND_LOG
    });
    match vigna_coordinator::cli::main_with(cli).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vigna: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
