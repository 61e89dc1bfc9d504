//! The record: one row per stacking attempt, in the column order of the VoxSim CSV layout.

use serde::{Deserialize, Serialize};

/// Number of columns of a record (and of a VoxSim CSV row).
pub const RECORD_COLUMNS: usize = 28;

/// Column names, in record order; the header row of every dataset CSV.
pub const COLUMN_NAMES: [&str; RECORD_COLUMNS] = [
    "episode",
    "theme_type",
    "dest_type",
    "rot_before_x",
    "rot_before_y",
    "rot_before_z",
    "tilt_before",
    "action_x",
    "action_z",
    "rot_after_x",
    "rot_after_y",
    "rot_after_z",
    "tilt_after",
    "jitter_x",
    "jitter_y",
    "jitter_z",
    "centre_after_x",
    "centre_after_y",
    "centre_after_z",
    "bbox_x",
    "bbox_y",
    "bbox_z",
    "obs_height",
    "obs_cog_x",
    "obs_cog_z",
    "reward",
    "cum_reward",
    "cum_mean_reward",
];

/// One attempt: what the theme looked like before, what the agent did, what happened.
///
/// Rotations are Euler angles (x, y, z) in radians; tilt is the angle between world up
/// and the theme's up axis; positions and sizes are in metres, in world space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct EpisodeRecord {
    pub episode: u32,
    pub theme_type: u32,
    pub dest_type: u32,
    pub rot_before: [f64; 3],
    pub tilt_before: f64,
    pub action: [f64; 2],
    pub rot_after: [f64; 3],
    pub tilt_after: f64,
    pub jitter: [f64; 3],
    pub centre_after: [f64; 3],
    pub bbox_size: [f64; 3],
    /// Stack height after the attempt (1 to the scene's objects), centre of gravity x and z
    /// relative to the attempt's destination.
    pub observation: [f64; 3],
    pub reward: f64,
    pub cum_reward: f64,
    pub cum_mean_reward: f64,
}

impl EpisodeRecord {
    /// The record as its 28 numbers, in column order.
    pub fn to_row(&self) -> [f64; RECORD_COLUMNS] {
        let mut r = [0.0; RECORD_COLUMNS];
        r[0] = f64::from(self.episode);
        r[1] = f64::from(self.theme_type);
        r[2] = f64::from(self.dest_type);
        r[3..6].copy_from_slice(&self.rot_before);
        r[6] = self.tilt_before;
        r[7..9].copy_from_slice(&self.action);
        r[9..12].copy_from_slice(&self.rot_after);
        r[12] = self.tilt_after;
        r[13..16].copy_from_slice(&self.jitter);
        r[16..19].copy_from_slice(&self.centre_after);
        r[19..22].copy_from_slice(&self.bbox_size);
        r[22..25].copy_from_slice(&self.observation);
        r[25] = self.reward;
        r[26] = self.cum_reward;
        r[27] = self.cum_mean_reward;
        r
    }

    /// Builds a record from 28 numbers in column order; ids must be whole, non-negative numbers.
    pub fn from_row(r: &[f64; RECORD_COLUMNS]) -> Option<Self> {
        let id = |v: f64| -> Option<u32> {
            (v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX))
                .then_some(v as u32)
        };
        let a3 = |i: usize| [r[i], r[i + 1], r[i + 2]];
        Some(Self {
            episode: id(r[0])?,
            theme_type: id(r[1])?,
            dest_type: id(r[2])?,
            rot_before: a3(3),
            tilt_before: r[6],
            action: [r[7], r[8]],
            rot_after: a3(9),
            tilt_after: r[12],
            jitter: a3(13),
            centre_after: a3(16),
            bbox_size: a3(19),
            observation: a3(22),
            reward: r[25],
            cum_reward: r[26],
            cum_mean_reward: r[27],
        })
    }
}

/// A number in its shortest round-trip form: as an `f32` when it is exactly one (the
/// simulator's values), else as an `f64`.
pub fn format_number(v: f64) -> String {
    let single = v as f32;
    if f64::from(single) == v {
        format!("{single}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_round_trip_keeps_every_field_in_order() {
        let mut row = [0.0; RECORD_COLUMNS];
        for (i, v) in row.iter_mut().enumerate() {
            *v = i as f64;
        }
        let rec = EpisodeRecord::from_row(&row).expect("whole ids");
        assert_eq!(rec.theme_type, 1);
        assert_eq!(rec.action, [7.0, 8.0]);
        assert_eq!(rec.observation, [22.0, 23.0, 24.0]);
        assert_eq!(rec.cum_mean_reward, 27.0);
        assert_eq!(rec.to_row(), row);
    }

    #[test]
    fn fractional_or_negative_ids_are_rejected() {
        let mut row = [0.0; RECORD_COLUMNS];
        row[1] = 1.5;
        assert!(EpisodeRecord::from_row(&row).is_none());
        row[1] = -1.0;
        assert!(EpisodeRecord::from_row(&row).is_none());
    }
}
