//! `vigna-agent`: the same as `vigna agent`, under its own name for deployments (systemd units,
//! a vehicle's companion computer).

use std::process::ExitCode;

use clap::Parser;

#[tokio::main]
async fn main() -> ExitCode {
    let args = vigna_cli::command::agent::AgentArgs::parse();
    vigna_net::init_tracing(vigna_net::SERVICE_LOG);
    match vigna_cli::command::agent::run(args).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vigna-agent: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
