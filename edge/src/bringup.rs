//! The edge agent brought up on a rig: the model loaded and checked, perception configured with
//! the camera's calibration, the agent's threads started, the deployer wired to the perception
//! stream, and the link's settings — what `agile-edge run` and `agile demo` start from, whatever
//! the backend.

use crate::agent::perception_stream::PerceptionStage;
use crate::agent::realtime::{Agent, AgentError};
use crate::deploy::shadow::ShadowSetup;
use crate::deploy::Deployer;
use crate::drivers::{Arm, Camera, CellOperator, CellRecovery, Gripper, Rig};
use crate::net::LinkSettings;
use crate::perception::{AnchorModel, ModelError, Perception, SessionSettings};
use agile_shared::config::{EdgeConfig, Invalid};
use agile_shared::keyexpr::RobotId;
use agile_shared::manifest::ModelManifest;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why the edge could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// A configuration value is invalid.
    #[error("config `{}`: {}", .0.key, .0.message)]
    Config(Invalid),
    /// The model could not be loaded.
    #[error("loading model {path}: {source}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// Why.
        #[source]
        source: ModelError,
    },
    /// The simulated cell could not be built.
    #[cfg(feature = "sim")]
    #[error(transparent)]
    Sim(#[from] crate::drivers::sim::SimError),
    /// The agent's threads or the hardware could not start.
    #[error(transparent)]
    Agent(#[from] AgentError),
}

/// A running edge, ready to be served over Zenoh with [`crate::net::serve`].
pub struct Edge {
    /// The agent (its threads run until [`Agent::shutdown`]).
    pub agent: Agent,
    /// What the link needs.
    pub link: LinkSettings,
    /// The model version perception started with.
    pub model_version: String,
}

/// The model's version from the manifest beside it (`X.onnx` → `X.json`), or the file name.
pub fn model_version(model: &Path) -> String {
    let manifest = model.with_extension("json");
    std::fs::read(&manifest)
        .ok()
        .and_then(|b| serde_json::from_slice::<ModelManifest>(&b).ok())
        .map(|m| m.version)
        .unwrap_or_else(|| {
            tracing::warn!(
                "no readable manifest at {}: reporting the file name as the model version",
                manifest.display()
            );
            model.display().to_string()
        })
}

/// Starts the agent on `rig` as `cfg` says; `operator` sets the cell up for tasks where the cell
/// has one (the simulator), `None` on a cell where a person puts the part down; `recovery` is
/// the controller's recovery steps where it has them (a UR's dashboard).
pub fn start<A, G, C>(
    cfg: &EdgeConfig,
    rig: Rig<A, G, C>,
    operator: Option<Box<dyn CellOperator>>,
    recovery: Option<Box<dyn CellRecovery>>,
) -> Result<Edge, StartError>
where
    A: Arm + Send + 'static,
    G: Gripper + Send + 'static,
    C: Camera + Send + 'static,
{
    let robot: RobotId = cfg.robot().map_err(StartError::Config)?;
    let trusted = cfg.deploy.trusted_keys().map_err(StartError::Config)?;
    let model_path = &cfg.perception.model;
    let settings = SessionSettings {
        threads: cfg.perception.threads,
        provider: cfg.perception.execution_provider,
        tensorrt_cache: cfg.perception.tensorrt_cache_dir.clone(),
    };
    let model =
        AnchorModel::load(model_path, settings.clone()).map_err(|source| StartError::Model {
            path: model_path.clone(),
            source,
        })?;
    let version = model_version(model_path);
    // Perception is made with the camera's calibration as the device reports it once up (a
    // networked or real camera knows it only then).
    let perception = &cfg.perception;
    let stage =
        move |camera| PerceptionStage::new(Perception::configured(model, camera, perception));
    let agent = Agent::spawn(cfg, rig, stage, version.clone())?;
    tracing::info!(
        "agent running: control {} Hz, perception {} Hz, model {version}",
        cfg.control.rate_hz,
        cfg.perception.rate_hz
    );
    if trusted.is_empty() {
        tracing::warn!("deploy.trusted_station_keys is empty: model deployments will be refused");
    }
    let shared = agent.handle().shared().clone();
    let deployer = Deployer::new(
        &cfg.deploy,
        robot.clone(),
        trusted,
        settings,
        shared.models.clone(),
        shared.ch.events.clone(),
    )
    .with_shadow(ShadowSetup {
        camera: agent.camera(),
        perception: cfg.perception.clone(),
        rule: cfg.deploy.shadow.clone(),
        feed: shared.shadow.clone(),
        tasks: shared.tasks.clone(),
    });
    let link = LinkSettings {
        robot,
        camera: agent.camera(),
        operator,
        recovery,
        safety: cfg.safety.clone(),
        grip_force_n: cfg.primitives.grip_force_n,
        state_decimation: cfg.telemetry.state_decimation,
        deployer: Arc::new(deployer),
        journal: crate::net::journal::Journal::new(cfg.task.journal.clone()),
    };
    Ok(Edge {
        agent,
        link,
        model_version: version,
    })
}
