//! The edge agent brought up against the simulated cell: the model loaded and checked, the
//! DID-127-sim catalog for the simulated operator, a first part on the table, the agent's
//! threads started, the deployer wired to the perception stream, and the link's settings —
//! what `agile-edge run` and `agile demo` both start from.

use crate::agent::perception_stream::PerceptionStage;
use crate::agent::realtime::{Agent, AgentError, SimRig};
use crate::agent::sim::SimCell;
use crate::deploy::Deployer;
use crate::net::LinkSettings;
use crate::perception::{AnchorModel, ModelError, Perception, SessionSettings};
use agile_shared::config::{EdgeConfig, Invalid};
use agile_shared::keyexpr::RobotId;
use agile_shared::kinematics::UR5E;
use agile_shared::manifest::ModelManifest;
use agile_sim::catalog::{did127, DID127_SEED};
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use agile_sim::workpiece::Workpiece;
use agile_sim::world::World;
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why the simulated edge could not start.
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
    /// The catalog could not be built.
    #[error("building the DID-127-sim catalog: {0}")]
    Catalog(String),
    /// The agent's threads could not start.
    #[error(transparent)]
    Agent(#[from] AgentError),
}

/// A running simulated edge, ready to be served over Zenoh with [`crate::net::serve`].
pub struct SimEdge {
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

/// The DID-127-sim parts the simulated operator can put down.
pub fn catalog_parts() -> Result<Vec<Workpiece>, StartError> {
    let parts: Vec<Workpiece> = did127(DID127_SEED)
        .map_err(|e| StartError::Catalog(e.to_string()))?
        .into_iter()
        .map(|p| p.part)
        .collect();
    if parts.is_empty() {
        return Err(StartError::Catalog("it came out empty".into()));
    }
    Ok(parts)
}

/// Starts the agent on a simulated cell as `cfg` says.
pub fn start(cfg: &EdgeConfig) -> Result<SimEdge, StartError> {
    let robot: RobotId = cfg.robot().map_err(StartError::Config)?;
    let trusted = cfg.deploy.trusted_keys().map_err(StartError::Config)?;
    let model_path = &cfg.perception.model;
    let settings = SessionSettings {
        threads: cfg.perception.threads,
        provider: cfg.perception.execution_provider,
    };
    let model = AnchorModel::load(model_path, settings).map_err(|source| StartError::Model {
        path: model_path.clone(),
        source,
    })?;
    let version = model_version(model_path);
    let camera = cell_camera();
    let stage = PerceptionStage::new(Perception::configured(model, camera, &cfg.perception));
    let parts = catalog_parts()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.backend.sim_seed);
    let first = parts[rng.gen_range(0..parts.len())].clone();
    let pose = random_pose(&mut rng, None);
    tracing::info!(
        "simulated cell: {} at ({:.3}, {:.3}) m, {:?} up",
        first.name(),
        pose.x_m,
        pose.y_m,
        pose.face
    );
    let cell = SimCell::new(World::new(UR5E, cfg.task.home_q_rad, first, pose));
    let agent = Agent::spawn(
        cfg,
        SimRig {
            cell,
            renderer: Arc::new(cell_renderer()),
            look: Look::default(),
            seed: cfg.backend.sim_seed,
        },
        stage,
        camera,
        version.clone(),
    )?;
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
        trusted,
        settings,
        shared.models.clone(),
        shared.ch.events.clone(),
    );
    let link = LinkSettings {
        robot,
        camera,
        parts,
        sim_seed: cfg.backend.sim_seed,
        safety: cfg.safety.clone(),
        grip_force_n: cfg.primitives.grip_force_n,
        deployer: Arc::new(deployer),
    };
    Ok(SimEdge {
        agent,
        link,
        model_version: version,
    })
}
