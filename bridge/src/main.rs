//! `bridge`: carries one navfleet run's iceoryx2 channels between hosts over zenoh (started by
//! the launcher: `serve` on the learner host with `launcher train --listen`, `member` on each
//! host of `launcher join`). Exit codes: 0 when the run ended, 2 when this host was refused
//! (another protocol version, config hash or too many actors), 1 on other errors.

use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use navfleet_bridge::link::Security;
use navfleet_bridge::{member, serve};
use navfleet_protocol as proto;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Debug, Parser)]
#[command(
    name = "bridge",
    about = "navfleet host-to-host bridge (started by the launcher)"
)]
struct Cli {
    #[command(subcommand)]
    role: RoleCmd,
}

/// How the link is secured (shared by both roles).
#[derive(Debug, Args)]
struct LinkArgs {
    /// CA certificate (PEM) both hosts' certificates are signed by.
    #[arg(long)]
    tls_ca: Option<PathBuf>,
    /// This host's certificate (PEM).
    #[arg(long)]
    tls_cert: Option<PathBuf>,
    /// This host's private key (PEM).
    #[arg(long)]
    tls_key: Option<PathBuf>,
    /// Plain TCP without authentication (say so explicitly; only on a trusted network).
    #[arg(long)]
    insecure_tcp: bool,
    /// zenoh's close time for a stuck peer on lossless streams, ms.
    #[arg(long, default_value_t = 1000)]
    close_after_ms: u64,
    /// Inherited pipe holding this host's run secret (the launcher passes it).
    #[arg(long)]
    secret_fd: Option<i32>,
}

#[derive(Debug, Subcommand)]
enum RoleCmd {
    /// The learner host's bridge: listens for actor hosts.
    Serve {
        /// The run's resolved config file.
        #[arg(long)]
        config: PathBuf,
        /// iceoryx2 run prefix.
        #[arg(long)]
        prefix: String,
        /// Endpoint to listen on, e.g. tls/0.0.0.0:7447.
        #[arg(long)]
        listen: String,
        /// Actor ids below this are the learner host's own.
        #[arg(long)]
        local_actors: u32,
        /// Per-host counts (JSON), rewritten every second.
        #[arg(long)]
        stats: Option<PathBuf>,
        /// Milliseconds a remote batch may wait for the local learner before it is counted dropped.
        #[arg(long, default_value_t = 1000)]
        relay_timeout_ms: u64,
        /// The run does not train (`launcher bench`): hosts with synthetic actors may join.
        #[arg(long)]
        bench: bool,
        #[command(flatten)]
        link: LinkArgs,
    },
    /// An actor host's bridge: joins the learner host.
    Member {
        /// The learner host's endpoint, e.g. tls/10.0.0.1:7447.
        #[arg(long)]
        connect: String,
        /// This host's run directory (config.toml, join.json and bridge.json are written here).
        #[arg(long)]
        run_dir: PathBuf,
        /// This host's iceoryx2 run prefix.
        #[arg(long)]
        prefix: String,
        /// This host's name on the learner host (its allocation's key).
        #[arg(long)]
        name: String,
        /// Actors this host runs.
        #[arg(long)]
        actors: u32,
        /// Seconds to keep trying to reach the learner host.
        #[arg(long, default_value_t = 30.0)]
        join_timeout_s: f64,
        /// Seconds the learner host may be gone after the join before this host gives up
        /// (exit code 3): long enough to ride out a partition, short enough that a run which
        /// ended while the link was down does not keep this host waiting for ever.
        #[arg(long, default_value_t = 300.0)]
        learner_gone_timeout_s: f64,
        /// Announce another protocol version (only for the test of the refusal).
        #[arg(long, hide = true)]
        test_protocol_version: Option<u32>,
        /// This host's actors run `--synthetic` (a bench run's learner host takes them, a
        /// training run's refuses them).
        #[arg(long)]
        synthetic: bool,
        #[command(flatten)]
        link: LinkArgs,
    },
}

fn security(endpoint: &str, l: &LinkArgs) -> Result<Security> {
    Ok(Security::from_options(
        endpoint,
        l.tls_ca.clone(),
        l.tls_cert.clone(),
        l.tls_key.clone(),
        l.insecure_tcp,
    )?)
}

fn run(cli: Cli) -> Result<()> {
    navfleet_core::signals::install();
    match cli.role {
        RoleCmd::Serve {
            config,
            prefix,
            listen,
            local_actors,
            stats,
            relay_timeout_ms,
            bench,
            link,
        } => {
            let security = security(&listen, &link)?;
            proto::auth::install(proto::auth::read_secret_fd(link.secret_fd, "bridge")?)?;
            serve::run(serve::ServeOptions {
                config,
                prefix,
                listen,
                security,
                local_actors,
                stats,
                relay_timeout: Duration::from_millis(relay_timeout_ms),
                close_after_ms: link.close_after_ms,
                bench,
            })
        }
        RoleCmd::Member {
            connect,
            run_dir,
            prefix,
            name,
            actors,
            join_timeout_s,
            learner_gone_timeout_s,
            test_protocol_version,
            synthetic,
            link,
        } => {
            let security = security(&connect, &link)?;
            proto::auth::install(proto::auth::read_secret_fd(link.secret_fd, "bridge")?)?;
            member::run(member::MemberOptions {
                connect,
                security,
                run_dir,
                prefix,
                name,
                actors,
                join_timeout: Duration::from_secs_f64(join_timeout_s.clamp(0.1, 3600.0)),
                learner_gone_timeout: gone_timeout(learner_gone_timeout_s)?,
                close_after_ms: link.close_after_ms,
                protocol_version: test_protocol_version.unwrap_or(proto::PROTOCOL_VERSION),
                synthetic,
            })
        }
    }
}

/// `--learner-gone-timeout-s`: at least a second (a link's lease is 10 s), at most a day.
fn gone_timeout(s: f64) -> Result<Duration> {
    if !(1.0..=86_400.0).contains(&s) {
        anyhow::bail!("--learner-gone-timeout-s {s}: must be between 1 and 86400 seconds");
    }
    Ok(Duration::from_secs_f64(s))
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        navfleet_core::elog!("bridge: error: {e:#}");
        let code = if e.downcast_ref::<member::Refused>().is_some() {
            2
        } else if e.downcast_ref::<member::LearnerGone>().is_some() {
            3
        } else {
            1
        };
        std::process::exit(code);
    }
}
