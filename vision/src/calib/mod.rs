//! Hand-eye calibration of the fixed camera from views of a checkerboard the arm holds
//! (eye-to-hand): the board ([`board`]), its inner corners found in a colour image
//! ([`detect`]), the board's pose in the camera from them ([`pnp`]), and the camera's pose in the
//! arm's base from several such views beside the arm's flange poses ([`hand_eye`]: AX = XB by
//! Park–Martin, then one least-squares refinement of both unknowns on every corner's
//! reprojection); with the camera known, the table's plane in the base from depth ([`table`]).
//!
//! Lens distortion is not modelled: the D435's colour stream is close to pinhole at 640×480
//! (its factory model is Brown–Conrady with coefficients near zero), and the simulator renders
//! an ideal pinhole.

pub mod board;
pub mod detect;
pub mod hand_eye;
mod lm;
pub mod pnp;
pub mod table;

pub use board::Board;
pub use detect::{detect, DetectError};
pub use hand_eye::{solve, HandEye, HandEyeError, View};
pub use pnp::{board_pose, PnpError};
pub use table::{fit_table, TableError, TableFit};
