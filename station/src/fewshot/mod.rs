//! Few-shot adaptation: labeled shots of a new part (COCO keypoints, [`shots`]), augmentation
//! suited to a fixed camera ([`augment`]), and head fine-tuning into a new registry version
//! ([`adapt`]).

pub mod adapt;
pub mod augment;
pub mod shots;
