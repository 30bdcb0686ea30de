//! Guarded contact: a descent toward the table watched by the wrist's force sensor.
//!
//! A descent plans to the table where the cell's calibration puts it. If the table is higher,
//! the pads (or the part they carry) meet it before the descent ends and the table pushes back:
//! the wrist's vertical force rises over what it read when the descent began (the part's weight,
//! the sensor's offset). Past [`Guard::force_n`] the descent stops where the arm is measured,
//! and the primitive re-plans the phase — and every later one — to the table where it was met:
//! the phase's goal moves up by how much higher the table is, so it ends its clearance above the
//! table, not in it.

use super::motion::{Descent, Limits, Line};
use super::profile::ProfileError;
use super::sequence::Path;
use agile_shared::config::PrimitivesConfig;
use nalgebra::Isometry3;

/// A contact this far above the planned table is not the table (the fingers on the part, an
/// obstacle): the primitive stops instead of re-planning to it (m).
pub const MAX_TABLE_OFFSET_M: f64 = 0.02;

/// How a phase is guarded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guard {
    /// Rise of the vertical wrist force that counts as contact (N).
    pub force_n: f64,
    /// How far above the table the lowest point of pads or part is at the phase's goal (m).
    pub clearance_m: f64,
}

/// A guarded descent met the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// The phase.
    pub phase: &'static str,
    /// The rise of the vertical wrist force that tripped the guard (N).
    pub force_n: f64,
    /// How much higher the table is than planned (m).
    pub table_offset_m: f64,
}

/// The watch over one phase: the force it began with, and whether it has tripped (once per
/// phase: the back-off that follows is not watched, the table is known by then).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Watch {
    tare_z_n: f64,
    tripped: bool,
}

impl Watch {
    /// Starts watching with the wrist force `force_n` (N, base frame).
    pub(crate) fn new(force_n: &[f64; 3]) -> Self {
        Self {
            tare_z_n: force_n[2],
            tripped: false,
        }
    }

    /// Whether it still watches (it has not tripped).
    pub(crate) fn watching(&self) -> bool {
        !self.tripped
    }

    /// The rise of the vertical force when it first passes `guard`'s threshold, else `None`.
    pub(crate) fn trips(&mut self, guard: &Guard, force_n: &[f64; 3]) -> Option<f64> {
        let rise = force_n[2] - self.tare_z_n;
        // A NaN reading (a sensor fault) must not trip a guard, nor hide a contact forever:
        // the next finite reading decides.
        if self.tripped || rise.is_nan() || rise <= guard.force_n {
            return None;
        }
        self.tripped = true;
        Some(rise)
    }
}

/// The path of a descent from `from` to `to` at the contact speed: guarded, its last
/// `contact_band_m` searches for the table at the search speed; unguarded, one line.
pub fn descent(
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    cfg: &PrimitivesConfig,
) -> Result<Path, ProfileError> {
    let slow = Limits {
        speed: cfg.contact_speed_m_s,
        accel: cfg.accel_m_s2,
    };
    if !cfg.guard_contact {
        return Ok(Path::Line(Line::new(from, to, slow)?));
    }
    let search = Limits {
        speed: cfg.search_speed_m_s,
        accel: cfg.accel_m_s2,
    };
    Ok(Path::Descent(Descent::new(
        from,
        to,
        slow,
        search,
        cfg.contact_band_m,
    )?))
}

/// How much higher the table is than planned, when the phase ending at `goal` with its lowest
/// point `clearance_m` above the planned table meets the table with the TCP at `at`: the lowest
/// point moves with the TCP, so it touches the table `at.z − goal.z` above where it would have
/// been at the goal (m).
pub fn table_offset(at: &Isometry3<f64>, goal: &Isometry3<f64>, clearance_m: f64) -> f64 {
    at.translation.z - goal.translation.z + clearance_m
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    const GUARD: Guard = Guard {
        force_n: 10.0,
        clearance_m: 0.003,
    };

    #[test]
    fn a_guard_trips_once_on_the_rise_over_its_tare_not_on_the_weight() {
        // Carrying a 0.5 kg part: the sensor reads −4.9 N before the table is met.
        let mut w = Watch::new(&[0.0, 0.0, -4.9]);
        assert_eq!(w.trips(&GUARD, &[0.0, 0.0, -4.9]), None);
        assert_eq!(w.trips(&GUARD, &[0.0, 0.0, 4.0]), None, "a rise of 8.9 N");
        assert_eq!(w.trips(&GUARD, &[0.0, 0.0, f64::NAN]), None);
        let rise = w.trips(&GUARD, &[3.0, 0.0, 6.1]).expect("a rise of 11 N");
        assert!((rise - 11.0).abs() < 1e-9);
        assert_eq!(w.trips(&GUARD, &[0.0, 0.0, 30.0]), None, "once per phase");
    }

    #[test]
    fn a_guarded_descent_searches_its_last_band_slowly_and_an_unguarded_one_does_not() {
        let cfg = PrimitivesConfig::default();
        let from = Isometry3::from(Translation3::new(0.4, 0.0, 0.25));
        let to = Isometry3::from(Translation3::new(0.4, 0.0, 0.17));
        let guarded = descent(from, to, &cfg).unwrap();
        assert!(matches!(guarded, Path::Descent(_)));
        let t = guarded.duration_s();
        // The last 8 mm at 15 mm/s take over half a second; the 4 mm before the end are
        // covered at the search speed.
        let dz = guarded.at(t - 0.1).translation.z - guarded.at(t - 0.2).translation.z;
        assert!((dz.abs() - 0.0015).abs() < 1e-4, "{dz}");
        assert!((guarded.at(t).translation.z - 0.17).abs() < 1e-12);
        let open = descent(
            from,
            to,
            &PrimitivesConfig {
                guard_contact: false,
                ..cfg
            },
        )
        .unwrap();
        assert!(matches!(open, Path::Line(_)));
        // 8 mm at 15 instead of 50 mm/s, and a stop between the legs.
        assert!(open.duration_s() < t - 0.35, "{} vs {t}", open.duration_s());
    }

    #[test]
    fn the_table_offset_is_how_far_above_its_goal_the_tcp_met_the_table_plus_the_clearance() {
        let goal = Isometry3::from(Translation3::new(0.4, 0.0, 0.17));
        let at = Isometry3::from(Translation3::new(0.4, 0.0, 0.172));
        // Tips planned 3 mm above the table met it 2 mm before the goal: the table is 5 mm up.
        assert!((table_offset(&at, &goal, 0.003) - 0.005).abs() < 1e-12);
    }
}
