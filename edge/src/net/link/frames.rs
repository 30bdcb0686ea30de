//! The camera's side of a flush: colour frames (JPEG) and, where configured, their depth
//! (16-bit PNG), each with its metadata as the attachment; and a shadow's reports, with
//! whether a station records them.

use super::Link;
use crate::net::frame_query::table_of;
use crate::servo::timing::monotonic_ns;
use agile_shared::keyexpr::Topic;
use agile_shared::wire::{CameraFrameMeta, Pose, ShadowMsg};

impl Link {
    /// Publishes the JPEG frames (and depth frames) the perception thread queued.
    pub(super) async fn flush_frames(&mut self) {
        let shared = self.handle.shared().clone();
        for _ in 0..shared.frames.len() {
            let Some(f) = shared.frames.pop() else {
                break;
            };
            let c = self.s.camera.intrinsics;
            let intrinsics = [c.fx, c.fy, c.cx, c.cy];
            let base_from_camera = Some(Pose::from(&self.s.camera.world_from_camera));
            let table = table_of(&self.s.camera);
            let meta = |header, encoding: &str, depth_unit_m| CameraFrameMeta {
                header,
                width: f.width,
                height: f.height,
                encoding: encoding.into(),
                intrinsics,
                base_from_camera,
                depth_unit_m,
                table,
            };
            self.put(
                Topic::CameraColor,
                f.capture_ns,
                |h| meta(h, "jpeg", None),
                Some(f.jpeg),
            )
            .await;
            if let Some(png) = f.depth_png {
                let unit = Some(c.depth_unit_m);
                self.put(
                    Topic::CameraDepth,
                    f.capture_ns,
                    |h| meta(h, "png16", unit),
                    Some(png),
                )
                .await;
            }
        }
    }

    /// Publishes a shadow's reports, and tells it whether a station listens to them.
    pub(super) async fn flush_shadow(&mut self) {
        let feed = self.handle.shared().shadow.clone();
        if feed.active() {
            let recorded = self
                .pubs
                .shadow
                .matching_status()
                .await
                .is_ok_and(|m| m.matching());
            if recorded {
                feed.heard(monotonic_ns());
            }
            if recorded != self.shadow_recorded {
                if recorded {
                    tracing::info!("a station records the shadow's reports");
                } else {
                    tracing::warn!("no station records the shadow's reports");
                }
                self.shadow_recorded = recorded;
            }
        } else {
            self.shadow_recorded = false;
        }
        for _ in 0..feed.reports_waiting() {
            let Some(r) = feed.pop_report() else {
                break;
            };
            // The shadow stamps a report with its frame's capture time (monotonic).
            let at = r.header.stamp_ns;
            self.put(Topic::Shadow, at, |header| ShadowMsg { header, ..r }, None)
                .await;
        }
    }
}
