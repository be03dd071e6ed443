//! `vigna`: a thin main around `vigna_cli::command`.

use std::process::ExitCode;

use clap::Parser;

#[tokio::main]
async fn main() -> ExitCode {
    let cli = vigna_cli::command::Cli::parse();
    vigna_net::init_tracing(if cli.command.is_service() {
        vigna_net::SERVICE_LOG
    } else {
        vigna_net::COMMAND_LOG
    });
    match vigna_cli::command::main_with(cli).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vigna: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
