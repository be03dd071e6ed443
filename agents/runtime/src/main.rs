//! `vigna-agent`: a thin main around `vigna_agents::cli`.

use std::process::ExitCode;

use clap::Parser;

#[tokio::main]
async fn main() -> ExitCode {
    let args = vigna_agents::cli::AgentArgs::parse();
    vigna_net::init_tracing(vigna_net::SERVICE_LOG);
    match vigna_agents::cli::main_with(args).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vigna-agent: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
