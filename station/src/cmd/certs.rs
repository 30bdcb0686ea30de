//! `agile-station certs`: the cell's CA and its nodes' certificates, for `[zenoh.tls]`.

use agile_station::certs::{self, Role};
use anyhow::Result;
use std::path::PathBuf;

/// `certs` subcommands.
#[derive(clap::Subcommand)]
pub enum CertsCommand {
    /// Create the cell's certificate authority (`ca.pem`, and `ca.key` 0600) in a new folder.
    #[command(after_help = "Example:\n  agile-station certs init --dir certs")]
    Init {
        /// The folder (created 0700; an existing CA in it is never replaced).
        #[arg(long, default_value = "certs")]
        dir: PathBuf,
        /// The CA's common name.
        #[arg(long, default_value = "agile-cell-ca")]
        name: String,
    },
    /// Issue one node's certificate from the CA: `<name>.pem` and `<name>.key` (0600).
    #[command(
        after_help = "Examples:\n  agile-station certs issue --dir certs --robot cell-1 --san 10.0.0.21\n  agile-station certs issue --dir certs --station station\n  agile-station certs issue --dir certs --viewer dashboard-1\n  agile-station certs issue --dir certs --operator pendant-1\n  agile-station certs issue --dir certs --router router --san router"
    )]
    Issue {
        /// The folder holding the CA.
        #[arg(long, default_value = "certs")]
        dir: PathBuf,
        /// An edge agent's certificate; its common name is the robot id.
        #[arg(long, group = "who")]
        robot: Option<String>,
        /// A station's certificate (what robots list in `[zenoh.access] stations`).
        #[arg(long, group = "who")]
        station: Option<String>,
        /// A read-only viewer's certificate (`[zenoh.access] viewers`).
        #[arg(long, group = "who")]
        viewer: Option<String>,
        /// An operator's certificate (`[zenoh.access] operators`): any robot's e-stop, and
        /// telemetry.
        #[arg(long, group = "who")]
        operator: Option<String>,
        /// A camera node's certificate; its common name is the camera id.
        #[arg(long, group = "who")]
        camera: Option<String>,
        /// A zenohd router's certificate (a fleet: cells and station connect to it); give the
        /// host name the others dial with --san.
        #[arg(long, group = "who")]
        router: Option<String>,
        /// Host names or IP addresses peers dial this node by (besides its name and loopback);
        /// repeat or separate with commas.
        #[arg(long, value_delimiter = ',')]
        san: Vec<String>,
        /// Days the certificate is valid.
        #[arg(long, default_value_t = 365)]
        days: i64,
    },
}

pub fn run(c: &CertsCommand) -> Result<()> {
    match c {
        CertsCommand::Init { dir, name } => {
            let out = certs::init(dir, name)?;
            println!("CA {} (key {})", out.cert.display(), out.key.display());
        }
        CertsCommand::Issue {
            dir,
            robot,
            station,
            viewer,
            operator,
            camera,
            router,
            san,
            days,
        } => {
            let named = [
                (Role::Robot, robot),
                (Role::Station, station),
                (Role::Viewer, viewer),
                (Role::Operator, operator),
                (Role::Camera, camera),
                (Role::Router, router),
            ];
            let Some((role, name)) = named
                .into_iter()
                .find_map(|(role, n)| n.as_ref().map(|n| (role, n)))
            else {
                anyhow::bail!(
                    "name the node: --robot ID, --station NAME, --viewer NAME, --operator NAME, \
                     --camera ID or --router NAME"
                );
            };
            let out = certs::issue(dir, role, name, san, *days)?;
            println!(
                "{role:?} {name}: certificate {} (key {})",
                out.cert.display(),
                out.key.display()
            );
        }
    }
    Ok(())
}
