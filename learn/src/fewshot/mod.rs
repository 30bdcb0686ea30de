//! Few-shot adaptation: labeled shots of a new part (COCO keypoints, [`shots`]), augmentation
//! suited to a fixed camera ([`augment`]), and head fine-tuning into a new registry version
//! ([`adapt`], asked for and failing as [`settings`] says): the heatmap head trained on frozen features ([`head_adapt`]) beside the face head's adaptation ([`face_adapt`]), and the shots' face memory ([`face_memory`]); what it did ([`report`]); held-out metrics ([`evaluate`]); which parts are new to a base ([`unseen`]); with the `cli` feature, what the `adapt` commands share ([`cli`]).

pub mod adapt;
pub mod augment;
#[cfg(feature = "cli")]
pub mod cli;
pub mod evaluate;
pub mod face_adapt;
pub mod face_memory;
pub mod head_adapt;
pub mod propose;
pub mod report;
pub mod settings;
pub mod shots;
pub mod shots_camera;
pub mod unseen;
