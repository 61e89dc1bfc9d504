//! How a run of episodes went (the behaviour table of `run` and `policy-check`): episodes
//! and attempts, the fraction stacked and stacked at the first attempt, the mean episode
//! reward, from its records; in a tower scene, how often each tower height was reached.

use serde::Serialize;

use crate::dataset::record::EpisodeRecord;

/// How a run of episodes went: the figures `stackplay run --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunSummary {
    pub object: String,
    pub episodes: usize,
    pub attempts: usize,
    /// Episodes that ended in a stack (their last attempt left the theme stacked).
    pub stacked_fraction: f64,
    /// Episodes stacked on their first attempt.
    pub first_attempt_fraction: f64,
    pub mean_episode_reward: f64,
    /// In a tower scene (more than two objects), for each height from 2 up to its objects,
    /// the share of episodes that reached it at some attempt; empty otherwise (and then not
    /// in the JSON).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub towers: Vec<TowerShare>,
}

/// The share of episodes that reached a tower of `height` objects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TowerShare {
    pub height: u32,
    pub fraction: f64,
}

/// Per height from 2 up to the world's `objects`, the share of episodes in `records` that
/// reached a tower that high; empty for a world of two objects (`stacked_fraction` says it).
pub fn tower_shares(records: &[EpisodeRecord], objects: u32) -> Vec<TowerShare> {
    if objects <= 2 {
        return Vec::new();
    }
    let highest: Vec<u32> = episodes(records)
        .map(|e| {
            e.iter()
                .map(|r| r.observation[0].max(1.0) as u32)
                .max()
                .unwrap_or(1)
        })
        .collect();
    let n = highest.len().max(1) as f64;
    (2..=objects)
        .map(|height| TowerShare {
            height,
            fraction: highest.iter().filter(|m| **m >= height).count() as f64 / n,
        })
        .collect()
}

/// The tower shares as text: "towers reached: 2 objects 100.0%, 3 objects 95.0%", or ""
/// when there are none.
pub fn towers_text(towers: &[TowerShare]) -> String {
    if towers.is_empty() {
        return String::new();
    }
    let parts: Vec<String> = towers
        .iter()
        .map(|t| format!("{} objects {:.1}%", t.height, 100.0 * t.fraction))
        .collect();
    format!("; towers reached: {}", parts.join(", "))
}

/// The episodes of `records` (rows in episode order), each the rows of one episode.
fn episodes(records: &[EpisodeRecord]) -> impl Iterator<Item = &[EpisodeRecord]> {
    records.chunk_by(|a, b| a.episode == b.episode)
}

/// Whether a record left the theme stacked: its stack height says so, whatever the
/// scene's reward.
fn on_stack(r: &EpisodeRecord) -> bool {
    r.observation[0] >= 2.0
}

/// The reward of each episode: the cumulative reward of its last attempt.
pub fn episode_rewards(records: &[EpisodeRecord]) -> Vec<f64> {
    episodes(records)
        .filter_map(|e| e.last())
        .map(|r| r.cum_reward)
        .collect()
}

impl RunSummary {
    /// Summarises `records` (rows of whole episodes, in episode order) of `object`, in a
    /// world of `objects` objects (the scene's `tower.objects`). An episode counts as
    /// stacked when its last attempt left the theme stacked.
    pub fn of(object: &str, records: &[EpisodeRecord], objects: u32) -> Self {
        let by_episode: Vec<&[EpisodeRecord]> = episodes(records).collect();
        let n = by_episode.len().max(1) as f64;
        let stacked = |end: fn(&[EpisodeRecord]) -> Option<&EpisodeRecord>| {
            let ended_so = by_episode
                .iter()
                .filter_map(|e| end(e))
                .filter(|r| on_stack(r));
            ended_so.count() as f64 / n
        };
        Self {
            object: object.to_owned(),
            episodes: by_episode.len(),
            attempts: records.len(),
            stacked_fraction: stacked(<[EpisodeRecord]>::last),
            first_attempt_fraction: stacked(<[EpisodeRecord]>::first),
            mean_episode_reward: episode_rewards(records).iter().sum::<f64>() / n,
            towers: tower_shares(records, objects),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: u32, reward: f64, cum: f64) -> EpisodeRecord {
        let height = if reward >= 100.0 { 2.0 } else { 1.0 };
        EpisodeRecord {
            episode,
            reward,
            cum_reward: cum,
            observation: [height, 0.0, 0.0],
            ..Default::default()
        }
    }

    #[test]
    fn counts_stacks_first_attempts_and_episode_rewards() {
        let rows = [
            row(0, 1000.0, 1000.0),
            row(1, 9.0, 9.0),
            row(1, 900.0, 909.0),
            row(2, -1.0, -1.0),
            row(2, 9.0, 8.0),
        ];
        let s = RunSummary::of("x", &rows, 2);
        assert_eq!((s.episodes, s.attempts), (3, 5));
        assert!((s.stacked_fraction - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.first_attempt_fraction - 1.0 / 3.0).abs() < 1e-12);
        assert!((s.mean_episode_reward - (1000.0 + 909.0 + 8.0) / 3.0).abs() < 1e-9);
        // With every attempt used, a stack kept to the end counts once, one lost does not.
        let kept = [
            row(0, 1000.0, 1000.0),
            row(0, 900.0, 1900.0),
            row(1, 1000.0, 1000.0),
            row(1, 9.0, 1009.0),
        ];
        let s = RunSummary::of("x", &kept, 2);
        assert_eq!((s.stacked_fraction, s.first_attempt_fraction), (0.5, 1.0));
        assert!(s.towers.is_empty(), "no tower past two objects");
    }

    #[test]
    fn tower_shares_count_each_episodes_highest_tower() {
        let at = |episode, height| EpisodeRecord {
            episode,
            observation: [height, 0.0, 0.0],
            ..Default::default()
        };
        // Episode 0 reaches 3 then falls back to 2; episode 1 reaches 2; episode 2 none;
        // episode 3 builds 2 then 3 then 4.
        let rows = [
            at(0, 2.0),
            at(0, 3.0),
            at(0, 2.0),
            at(1, 2.0),
            at(2, 1.0),
            at(3, 2.0),
            at(3, 3.0),
            at(3, 4.0),
        ];
        let shares = tower_shares(&rows, 5);
        let got: Vec<(u32, f64)> = shares.iter().map(|t| (t.height, t.fraction)).collect();
        assert_eq!(got, [(2, 0.75), (3, 0.5), (4, 0.25), (5, 0.0)]);
        assert!(tower_shares(&rows, 2).is_empty(), "two objects: no towers");
        assert_eq!(
            towers_text(&shares),
            "; towers reached: 2 objects 75.0%, 3 objects 50.0%, 4 objects 25.0%, 5 objects 0.0%"
        );
    }
}
