//! The calibration target: a checkerboard of `cols × rows` inner corners printed on a plate with
//! a white margin. Its frame has the origin at the first inner corner, x along the `cols`
//! corners, y along the `rows`, z out of the printed face.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// A checkerboard target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Board {
    /// Inner corners along x.
    pub cols: usize,
    /// Inner corners along y.
    pub rows: usize,
    /// Side of a square (m).
    pub square_m: f64,
    /// White border around the outer squares (m).
    pub margin_m: f64,
}

impl Default for Board {
    /// 9 × 6 inner corners of 20 mm (OpenCV's sample pattern at 20 mm: 200 × 140 mm of
    /// squares), a 12 mm border.
    fn default() -> Self {
        Self {
            cols: 9,
            rows: 6,
            square_m: 0.020,
            margin_m: 0.012,
        }
    }
}

/// Why a board cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoardError {
    /// A field is out of its range.
    #[error("board {field}: {detail}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is wrong.
        detail: String,
    },
}

impl Board {
    /// Checks that the board can be found unambiguously: at least 3 × 3 corners, and
    /// `cols + rows` odd so the board turned half a turn does not look the same (its outer
    /// corner squares differ in colour).
    pub fn validate(&self) -> Result<(), BoardError> {
        let bad = |field, detail: String| Err(BoardError::Invalid { field, detail });
        if self.cols < 3 || self.rows < 3 || self.cols > 40 || self.rows > 40 {
            return bad(
                "cols/rows",
                format!("{} × {}: each must be 3..=40", self.cols, self.rows),
            );
        }
        if (self.cols + self.rows).is_multiple_of(2) {
            return bad(
                "cols/rows",
                format!(
                    "{} × {}: cols + rows must be odd, or the board turned half a turn looks the same",
                    self.cols, self.rows
                ),
            );
        }
        if !(self.square_m.is_finite() && (0.002..=0.2).contains(&self.square_m)) {
            return bad(
                "square_m",
                format!("{}: must be 0.002..=0.2 m", self.square_m),
            );
        }
        if !(self.margin_m.is_finite() && (0.0..=0.2).contains(&self.margin_m)) {
            return bad("margin_m", format!("{}: must be 0..=0.2 m", self.margin_m));
        }
        Ok(())
    }

    /// How many inner corners.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    /// Whether the board has no corners (never, once validated).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Inner corner `(i, j)` in the board frame.
    pub fn corner(&self, i: usize, j: usize) -> Point3<f64> {
        Point3::new(i as f64 * self.square_m, j as f64 * self.square_m, 0.0)
    }

    /// Every inner corner, row by row: index `j · cols + i`, the order [`crate::calib::detect`]
    /// returns them in.
    pub fn corners(&self) -> Vec<Point3<f64>> {
        (0..self.rows)
            .flat_map(|j| (0..self.cols).map(move |i| (i, j)))
            .map(|(i, j)| self.corner(i, j))
            .collect()
    }

    /// The plate's centre in the board frame.
    pub fn center(&self) -> Point3<f64> {
        Point3::new(
            (self.cols - 1) as f64 * self.square_m / 2.0,
            (self.rows - 1) as f64 * self.square_m / 2.0,
            0.0,
        )
    }

    /// The plate's corners (board frame, counter-clockwise from the origin side).
    pub fn outline(&self) -> [Point3<f64>; 4] {
        let e = self.square_m + self.margin_m;
        let (x0, y0) = (-e, -e);
        let (x1, y1) = (
            (self.cols - 1) as f64 * self.square_m + e,
            (self.rows - 1) as f64 * self.square_m + e,
        );
        [
            Point3::new(x0, y0, 0.0),
            Point3::new(x1, y0, 0.0),
            Point3::new(x1, y1, 0.0),
            Point3::new(x0, y1, 0.0),
        ]
    }

    /// What the printed face shows at board-frame point `(x, y)`: `Some(true)` black,
    /// `Some(false)` white (a square or the border), `None` off the plate. Square `(a, b)` spans
    /// corners `a..a+1`, `b..b+1` (`a` from −1); it is black when `a + b` is even, so the square
    /// outside the origin corner is black and the one outside the last corner white.
    pub fn is_black(&self, x: f64, y: f64) -> Option<bool> {
        let [o0, _, o2, _] = self.outline();
        if !(x >= o0.x && x <= o2.x && y >= o0.y && y <= o2.y) {
            return None;
        }
        let a = (x / self.square_m).floor();
        let b = (y / self.square_m).floor();
        let inside = a >= -1.0 && b >= -1.0 && a < self.cols as f64 && b < self.rows as f64;
        Some(inside && (a + b).rem_euclid(2.0) == 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_origin_square_is_black_and_the_far_one_white_so_half_a_turn_differs() {
        let b = Board::default();
        b.validate().unwrap();
        let s = b.square_m;
        assert_eq!(b.is_black(-0.5 * s, -0.5 * s), Some(true));
        let (fx, fy) = (b.cols as f64 - 0.5, b.rows as f64 - 0.5);
        assert_eq!(b.is_black((fx - 1.0) * s, (fy - 1.0) * s), Some(false));
        assert_eq!(b.is_black(0.5 * s, -0.5 * s), Some(false));
        assert_eq!(b.is_black(-1.2 * s, 0.0), Some(false), "the white border");
        assert_eq!(b.is_black(-2.0 * s, 0.0), None, "off the plate");
        assert_eq!(b.corners().len(), 54);
        assert_eq!(b.corners()[10], b.corner(1, 1));
    }

    #[test]
    fn an_ambiguous_or_degenerate_board_is_refused_by_field() {
        let e = |b: Board| b.validate().unwrap_err().to_string();
        assert!(e(Board {
            cols: 8,
            ..Board::default()
        })
        .contains("must be odd"));
        assert!(e(Board {
            rows: 2,
            ..Board::default()
        })
        .contains("3..=40"));
        assert!(e(Board {
            square_m: f64::NAN,
            ..Board::default()
        })
        .contains("square_m"));
        assert!(e(Board {
            margin_m: -0.01,
            ..Board::default()
        })
        .contains("margin_m"));
    }
}
