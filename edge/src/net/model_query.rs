//! The `model` queryable (a deployment: payload = the .onnx file, attachment = the signed
//! [`ModelPushManifest`]) and the `rollback_model` command, answered on tokio's blocking pool
//! so that loading a session never holds up telemetry.

use crate::deploy::{Check, DeployError, Deployed, Deployer, Swapped};
use agile_shared::wire::{self, CmdReply, Header, ModelPushManifest, ModelReply, WireMessage};
use std::sync::Arc;
use zenoh::query::Query;

fn header<T: WireMessage>() -> Header {
    Header {
        schema: T::SCHEMA,
        stamp_ns: crate::servo::timing::epoch_ns(),
        seq: 0,
    }
}

async fn reply<T: WireMessage>(q: &Query, msg: &T) {
    match wire::encode(msg) {
        Ok(b) => {
            if let Err(e) = q.reply(q.key_expr().clone(), b).await {
                tracing::warn!("replying to a {} query: {e}", T::NAME);
            }
        }
        Err(e) => tracing::error!("encoding a {} reply: {e}", T::NAME),
    }
}

/// Runs `f` on the blocking pool; a panic there is reported as a failed swap, not propagated.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, DeployError> + Send + 'static,
) -> Result<T, DeployError> {
    tokio::task::spawn_blocking(f).await.unwrap_or_else(|e| {
        Err(DeployError {
            check: Check::Swap,
            detail: format!("the deployment task failed: {e}"),
        })
    })
}

/// Checks and swaps in the model `q` carries, then replies with a [`ModelReply`].
pub async fn answer_deploy(q: Query, deployer: Arc<Deployer>) {
    let onnx = q
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let push = match q.attachment().map(|a| a.to_bytes()) {
        None => Err(DeployError {
            check: Check::Manifest,
            detail: "no attachment: send the signed ModelPushManifest as the attachment".into(),
        }),
        Some(a) => wire::decode::<ModelPushManifest>(&a).map_err(|e| DeployError {
            check: Check::Manifest,
            detail: e.to_string(),
        }),
    };
    let d = deployer.clone();
    let result = match push {
        Ok(push) => blocking(move || d.deploy(&onnx, &push)).await,
        Err(e) => Err(e),
    };
    let running_version = deployer.running();
    let msg = match result {
        Ok(Deployed::Live(s)) => ModelReply {
            header: header::<ModelReply>(),
            accepted: true,
            shadow: false,
            running_version,
            failed_check: None,
            detail: format!(
                "{} runs (was {}, kept for rollback); swapped in {:.0} ms",
                s.version, s.previous, s.took_ms
            ),
        },
        Ok(Deployed::Shadow { version, live }) => ModelReply {
            header: header::<ModelReply>(),
            accepted: true,
            shadow: true,
            running_version,
            failed_check: None,
            detail: format!(
                "{version} runs in shadow beside {live}, not acting; the robot's \
                 [deploy.shadow] rule promotes or rolls it back (an event says which)"
            ),
        },
        Err(e) => {
            tracing::warn!("deployment refused: {e}; {running_version} keeps running");
            ModelReply {
                header: header::<ModelReply>(),
                accepted: false,
                shadow: false,
                running_version,
                failed_check: Some(e.check.name().into()),
                detail: e.detail,
            }
        }
    };
    reply(&q, &msg).await;
}

/// Swaps the previous model back in, then replies with a [`CmdReply`].
pub async fn answer_rollback(q: Query, deployer: Arc<Deployer>) {
    let d = deployer.clone();
    let (ok, detail) = match blocking(move || d.rollback()).await {
        Ok::<Swapped, _>(s) => (
            true,
            format!(
                "rolled back to {} ({} kept for rollback)",
                s.version, s.previous
            ),
        ),
        Err(e) => (false, format!("rollback refused: {e}")),
    };
    let msg = CmdReply {
        header: header::<CmdReply>(),
        ok,
        detail,
    };
    reply(&q, &msg).await;
}
