//! The anchor model: network, ONNX export, training data from the simulator, training.

pub mod dataset;
pub mod export;
pub mod face_train;
pub mod file;
pub mod im2col;
pub mod import;
pub mod loss;
pub mod net;
pub use agile_vision::onnx_proto;
pub mod train;
