//! `dtsil-bridge`: carries this host's iceoryx2 services of a run to and from its other
//! hosts over zenoh (see the `bridge` crate).

use bridge::{Credentials, Keys, Link};
use clap::{Args, Parser, Subcommand};
use experiment::report as cli;
use ipc::Endpoint;
use protocol::RunId;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dtsil-bridge",
    version,
    about = "Carries a host's services of a DTSIL run to and from its other hosts over zenoh"
)]
struct Cli {
    #[command(subcommand)]
    side: Side,
}

#[derive(Subcommand)]
enum Side {
    /// On the host with the buffer service and the learner: listen for actor hosts.
    Hub {
        #[command(flatten)]
        common: Common,
        /// The zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (loopback only without
        /// credentials).
        #[arg(long, value_name = "ENDPOINT")]
        listen: String,
        /// Where the credentials' dictionary is written [default: runs/RUN].
        #[arg(long, value_name = "DIR")]
        run_dir: Option<PathBuf>,
    },
    /// On an actor host: connect to the hub.
    Host {
        #[command(flatten)]
        common: Common,
        /// The hub's zenoh endpoint, e.g. tcp/hub.example:7447.
        #[arg(long, value_name = "ENDPOINT")]
        connect: String,
    },
}

#[derive(Args)]
struct Common {
    /// Run id of this host's processes (the iceoryx2 prefix).
    #[arg(long)]
    run: RunId,
    /// The run's id on zenoh, the same on every host [default: --run].
    #[arg(long, value_name = "RUN")]
    key: Option<RunId>,
    /// The user every host of the run presents (with --password-file).
    #[arg(long, requires = "password_file")]
    user: Option<String>,
    /// A file whose first line is the password (with --user).
    #[arg(long, value_name = "FILE", requires = "user")]
    password_file: Option<PathBuf>,
}

impl Common {
    fn link(&self, endpoint: &str) -> Result<Link, String> {
        let credentials = match (&self.user, &self.password_file) {
            (Some(user), Some(file)) => {
                Some(Credentials::read(user, file).map_err(|e| e.to_string())?)
            }
            _ => None,
        };
        Ok(Link {
            endpoint: endpoint.to_owned(),
            credentials,
        })
    }

    fn keys(&self) -> Keys {
        Keys::of(self.key.as_ref().unwrap_or(&self.run))
    }
}

fn main() -> ExitCode {
    cli::init_logging();
    let cli = Cli::parse();
    cli::run_main(|| match &cli.side {
        Side::Hub {
            common,
            listen,
            run_dir,
        } => {
            let dir = run_dir
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(common.run.as_str()));
            std::fs::create_dir_all(&dir)
                .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
            let session = common
                .link(listen)?
                .listen(&dir)
                .map_err(|e| e.to_string())?;
            let endpoint = Endpoint::join(&common.run, "bridge").map_err(|e| e.to_string())?;
            tracing::info!("hub bridge of run {} listening on {listen}", common.run);
            let counts = bridge::hub::run_hub(&endpoint, &session, &common.keys())
                .map_err(|e| e.to_string())?;
            tracing::info!("hub bridge stopped: {counts:?}");
            Ok(())
        }
        Side::Host { common, connect } => {
            let session = common.link(connect)?.connect().map_err(|e| e.to_string())?;
            let endpoint = Endpoint::join(&common.run, "bridge").map_err(|e| e.to_string())?;
            tracing::info!("host bridge of run {} connecting to {connect}", common.run);
            let counts = bridge::host::run_host(&endpoint, &session, &common.keys())
                .map_err(|e| e.to_string())?;
            tracing::info!("host bridge stopped: {counts:?}");
            Ok(())
        }
    })
}
