//! The dashboard's layout: the 3-D cell and the camera on the left, time series and the event
//! log on the right.

use super::paths;
use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, TextLogView,
    TimeSeriesView, Vertical,
};

/// The blueprint every session (live or replayed) is sent with.
pub fn dashboard() -> Blueprint {
    let left: Vec<ContainerLike> = vec![
        Spatial3DView::new("Cell").with_origin(paths::WORLD).into(),
        Spatial2DView::new("Camera")
            .with_origin(paths::IMAGE)
            .into(),
    ];
    let right: Vec<ContainerLike> = vec![
        TimeSeriesView::new("Joint positions (rad)")
            .with_origin(paths::PLOT_JOINTS)
            .into(),
        TimeSeriesView::new("Wrench (N, N·m)")
            .with_origin(paths::PLOT_WRENCH)
            .into(),
        TimeSeriesView::new("Timing: control period error (µs), T_inf (ms)")
            .with_origin(paths::PLOT_TIMING)
            .into(),
        TextLogView::new("Events").with_origin(paths::EVENTS).into(),
    ];
    Blueprint::new(Horizontal::new([
        Vertical::new(left).with_row_shares([0.55, 0.45]).into(),
        Vertical::new(right).into(),
    ]))
    .with_auto_views(false)
}
