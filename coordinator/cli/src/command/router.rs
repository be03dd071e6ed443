//! `vigna router`: a stand-alone zenoh router, zenoh's own router runtime from the zenoh crate
//! (the same `zenoh::open` in router mode that `zenohd` runs, without its plugin loader), with
//! `deploy/zenoh/router.json5` built in. Routing, liveliness, the link lease and access control
//! are all zenoh's: this command only builds the config, opens the runtime and waits for SIGINT
//! or SIGTERM. `zenohd -c deploy/zenoh/router.json5` from zenoh's own crate is the alternative.

use std::path::PathBuf;

use vigna_net::{SessionSpec, build_config, profiles};

/// `vigna router`'s arguments.
#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// A zenoh JSON5 config file replacing the built-in router profile
    /// (deploy/zenoh/router.json5), e.g. a gateway's or an access-control profile.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Endpoint to listen on (repeatable; default: the config's, tcp/0.0.0.0:7447 built in).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Another router to connect to, e.g. the ground station's from a field gateway
    /// (repeatable; routers chain across networks this way).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Patch the zenoh config: KEY=JSON5 (repeatable).
    #[arg(long = "zenoh-set")]
    pub zenoh_set: Vec<String>,
}

/// Builds the router's zenoh config; the mode is always `router`.
pub fn router_config(args: &RouterArgs) -> anyhow::Result<zenoh::Config> {
    let spec = SessionSpec {
        config_file: args.config.clone(),
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        mode: Some("router".into()),
        patches: args.zenoh_set.clone(),
        ..Default::default()
    };
    Ok(build_config(profiles::ROUTER, &spec)?)
}

/// Runs the router until SIGINT or SIGTERM.
pub async fn run(args: RouterArgs) -> anyhow::Result<()> {
    if !vigna_net::exit_with_parent() {
        return Ok(());
    }
    let config = router_config(&args)?;
    let listen = config
        .get_json("listen/endpoints")
        .unwrap_or_else(|_| "?".into());
    let connect = config
        .get_json("connect/endpoints")
        .unwrap_or_else(|_| "?".into());
    let acl = config
        .get_json("access_control/enabled")
        .is_ok_and(|v| v.trim() == "true");
    let session = vigna_net::open(config).await?;
    tracing::info!(
        zid = %session.zid(),
        listen = %listen,
        connect = %connect,
        access_control = acl,
        "router ready"
    );
    vigna_net::shutdown_signal().await;
    tracing::info!("router stopping");
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the router: {e}"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_profile_and_patches_make_a_router() {
        let args = RouterArgs {
            config: None,
            listen: vec!["tcp/127.0.0.1:17448".into()],
            connect: vec!["tcp/127.0.0.1:17449".into()],
            zenoh_set: vec!["transport/link/tx/lease=1000".into()],
        };
        let c = router_config(&args).unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"router\"");
        assert!(c.get_json("listen/endpoints").unwrap().contains("17448"));
        assert!(c.get_json("connect/endpoints").unwrap().contains("17449"));
    }

    #[test]
    fn a_bad_endpoint_or_file_is_one_line() {
        let args = RouterArgs {
            config: None,
            listen: vec!["tcp/127.0.0.1".into()],
            connect: vec![],
            zenoh_set: vec![],
        };
        let e = router_config(&args).unwrap_err().to_string();
        assert!(e.contains("missing :PORT") && !e.contains('\n'), "{e}");
        let args = RouterArgs {
            config: Some("/nonexistent/router.json5".into()),
            listen: vec![],
            connect: vec![],
            zenoh_set: vec![],
        };
        let e = router_config(&args).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/router.json5"), "{e}");
    }
}
