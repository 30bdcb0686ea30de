//! The `frame` queryable: one full-resolution colour + depth frame, on request, for labeling
//! (few-shot capture). Two replies: the colour image (`rgb8`, row-major) and the depth image
//! (`mono16le`, camera depth units), each with a [`CameraFrameMeta`] attachment. The
//! perception thread hands the frame over only when asked, so steady state copies nothing.

use crate::agent::realtime::Shared;
use agile_shared::wire::{self, CameraFrameMeta, Header, Pose, WireMessage};
use agile_vision::camera::MountedCamera;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::query::Query;

/// How long a request waits for the perception stream's next frame.
const WAIT: Duration = Duration::from_secs(3);

/// Answers one `frame` query.
pub async fn answer_frame(q: Query, shared: Arc<Shared>, camera: MountedCamera) {
    // A frame handed over for an earlier, abandoned request is stale now.
    while shared.captures.pop().is_some() {}
    shared.frame_wanted.store(true, Ordering::Release);
    let end = Instant::now() + WAIT;
    let frame = loop {
        if let Some(f) = shared.captures.pop() {
            break Some(f);
        }
        if Instant::now() >= end {
            break None;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    let Some(f) = frame else {
        shared.frame_wanted.store(false, Ordering::Release);
        let why = format!(
            "no frame within {} s (the camera delivers none while the part is in the fingers)",
            WAIT.as_secs()
        );
        if let Err(e) = q.reply_err(why).await {
            tracing::warn!("replying to a frame query: {e}");
        }
        return;
    };
    let c = &camera.intrinsics;
    let stamp_ns = crate::servo::timing::epoch_ns();
    let meta = |encoding: &str| CameraFrameMeta {
        header: Header {
            schema: CameraFrameMeta::SCHEMA,
            stamp_ns,
            seq: 0,
        },
        width: c.width,
        height: c.height,
        encoding: encoding.into(),
        intrinsics: [c.fx, c.fy, c.cx, c.cy],
        base_from_camera: Some(Pose::from(&camera.world_from_camera)),
        depth_unit_m: Some(c.depth_unit_m),
        table: table_of(&camera),
    };
    let depth: Vec<u8> = f.depth.iter().flat_map(|d| d.to_le_bytes()).collect();
    for (payload, encoding) in [(f.rgb, "rgb8"), (depth, "mono16le")] {
        let attachment = match wire::encode(&meta(encoding)) {
            Ok(a) => a,
            Err(e) => {
                tracing::error!("encoding frame metadata: {e}");
                return;
            }
        };
        if let Err(e) = q
            .reply(q.key_expr().clone(), payload)
            .attachment(attachment)
            .await
        {
            tracing::warn!("replying to a frame query: {e}");
            return;
        }
    }
}

/// The camera's table for frame metadata: `None` for the base's z = 0 (what an older station
/// assumes anyway), else `[z0_m, dz_dx, dz_dy]`.
pub fn table_of(camera: &MountedCamera) -> Option<[f64; 3]> {
    let t = camera.table;
    (t != agile_vision::BaseTable::default()).then_some([t.z0_m, t.dz_dx, t.dz_dy])
}
