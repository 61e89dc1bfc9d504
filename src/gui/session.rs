//! The workbench session: who acts next (a person, a scripted policy, a trained policy),
//! the actions they queue, and every attempt made in the window. Actions go through the
//! same attempt cycle as the agent's: same rules, same jitter, same record row.

use std::path::{Path, PathBuf};

use bevy::prelude::*;

use crate::agents::scripted::{Scripted, ScriptedPolicy};
use crate::agents::stacking::ScenePolicy;
use crate::dataset::record::EpisodeRecord;
use crate::dataset::{Dataset, DatasetObject, Provenance};
use crate::scene::Scene;
use crate::seeds::episode_seed;
use crate::sim::episodes::{INITIAL_OBS, Policy};
use crate::sim::{AttemptCycle, AttemptFinished, Outcome, Phase, Released, SimSettings};

/// Who made an attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Actor {
    Person,
    Scripted,
    Policy,
}

/// What plays when no person clicks.
pub enum Player {
    /// Nobody: the person plays by clicking.
    Person,
    /// A scripted policy.
    Scripted(Scripted),
    /// A trained policy, with where it came from.
    Trained(Box<ScenePolicy>, PathBuf),
}

impl Player {
    fn actor(&self) -> Actor {
        match self {
            Self::Person => Actor::Person,
            Self::Scripted(_) => Actor::Scripted,
            Self::Trained(..) => Actor::Policy,
        }
    }

    /// A short name for panels.
    pub fn label(&self) -> String {
        match self {
            Self::Person => "you (click the scene)".into(),
            Self::Scripted(Scripted::Centred { sigma }) => format!("centred (sigma {sigma})"),
            Self::Scripted(Scripted::Random) => "random".into(),
            Self::Trained(_, dir) => format!("policy {}", dir.display()),
        }
    }
}

/// One attempt made in the window.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionAttempt {
    pub object: String,
    pub by: Actor,
    pub record: EpisodeRecord,
    pub outcome: Outcome,
}

/// An action waiting to be released: shown as its target first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aim {
    pub action: [f32; 2],
    pub by: Actor,
    /// Simulated seconds left before release.
    pub left_s: f32,
}

/// The session's state; panels read it, the command system changes it.
#[derive(Resource)]
pub struct Session {
    pub scene: Scene,
    pub seed: u64,
    pub player: Player,
    pub aim: Option<Aim>,
    /// Who made the attempt in flight.
    pub in_flight: Option<Actor>,
    pub attempts: Vec<SessionAttempt>,
    /// The last release (for the target marker and the jitter arrow).
    pub released: Option<Released>,
    /// The last judged attempt (for the banner).
    pub last: Option<SessionAttempt>,
    pub next_episode: u32,
    obs: [f32; 3],
    /// A short message for the person (a click that hit nothing, an error).
    pub hint: Option<String>,
}

/// Simulated seconds an aim is shown before release (none in fast-forward).
pub const AIM_S: f32 = 0.4;

impl Session {
    /// A fresh session on `scene` seeded `seed`.
    pub fn new(scene: Scene, seed: u64) -> Self {
        Self {
            scene,
            seed,
            player: Player::Person,
            aim: None,
            in_flight: None,
            attempts: Vec::new(),
            released: None,
            last: None,
            next_episode: 0,
            obs: INITIAL_OBS,
            hint: None,
        }
    }

    /// Queues a person's (or a policy's) action; refuses one outside the action space.
    pub fn aim(&mut self, cycle: &AttemptCycle, action: [f32; 2], by: Actor) {
        match cycle.check_action(action) {
            Ok(()) => {
                self.hint = None;
                self.aim = Some(Aim {
                    action,
                    by,
                    left_s: AIM_S,
                });
            }
            Err(e) => self.hint = Some(format!("not an action: {e}")),
        }
    }

    /// Starts the next episode of the session.
    pub fn start_episode(&mut self, cycle: &mut AttemptCycle) {
        let e = self.next_episode;
        cycle.request_episode(e, episode_seed(self.seed, u64::from(e)));
        self.next_episode += 1;
        self.obs = INITIAL_OBS;
        self.released = None;
        self.in_flight = None;
    }

    fn policy_action(&mut self, settings: &SimSettings) -> Option<Result<[f32; 2], String>> {
        let a = &settings.scene.action;
        let seed = episode_seed(self.seed, u64::from(self.next_episode))
            ^ (self.attempts.len() as u64).wrapping_mul(0x9E37_79B9);
        match &self.player {
            Player::Person => None,
            Player::Scripted(kind) => Some(
                ScriptedPolicy::new(*kind, a.optimum(), a.n, seed)
                    .act(self.obs)
                    .map_err(|e| e.to_string()),
            ),
            Player::Trained(p, _) => Some(p.actor(seed).act(self.obs).map_err(|e| e.to_string())),
        }
    }

    /// Takes the attempts judged since the last frame.
    pub fn take_finished(&mut self, object: &str, finished: &[AttemptFinished]) {
        for f in finished {
            let r = f.0;
            let a = SessionAttempt {
                object: object.to_owned(),
                by: self.in_flight.take().unwrap_or(Actor::Person),
                record: r.record,
                outcome: r.outcome,
            };
            self.obs = r.obs;
            self.last = Some(a.clone());
            self.attempts.push(a);
        }
    }

    /// Moves the cycle on: a new episode when one is needed, the aim's release when due
    /// (at once when `fast`), the policy's next action. `dt_s` is the simulated time since
    /// the last frame.
    pub fn advance(
        &mut self,
        cycle: &mut AttemptCycle,
        settings: &SimSettings,
        dt_s: f32,
        fast: bool,
    ) {
        if cycle.has_episode_request() {
            return;
        }
        let wants_to_act = self.aim.is_some() || !matches!(self.player, Player::Person);
        if wants_to_act && matches!(cycle.phase(), Phase::NoEpisode | Phase::EpisodeOver) {
            self.start_episode(cycle);
            return;
        }
        if cycle.phase() != Phase::Ready || cycle.has_pending() || self.in_flight.is_some() {
            return;
        }
        if self.aim.is_none() {
            match self.policy_action(settings) {
                Some(Ok(action)) => {
                    let by = self.player.actor();
                    self.aim(cycle, action, by);
                }
                Some(Err(e)) => {
                    self.hint = Some(format!("the policy failed: {e}"));
                    self.player = Player::Person;
                }
                None => {}
            }
        }
        let Some(aim) = &mut self.aim else {
            return;
        };
        aim.left_s -= dt_s;
        if aim.left_s > 0.0 && !fast {
            return;
        }
        let (action, by) = (aim.action, aim.by);
        self.aim = None;
        match cycle.submit_action(action) {
            Ok(()) => self.in_flight = Some(by),
            Err(e) => self.hint = Some(e.to_string()),
        }
    }

    /// Saves the session's attempts as a dataset (one CSV per object, like `eval`).
    pub fn save_attempts(&self, dir: &Path) -> Result<Dataset, crate::dataset::DatasetError> {
        let mut parts: Vec<DatasetObject> = Vec::new();
        for a in &self.attempts {
            let pos = match parts.iter().position(|p| p.name == a.object) {
                Some(p) => p,
                None => {
                    let def = self.scene.theme(&a.object).ok();
                    let mut part = DatasetObject::new(
                        a.object.clone(),
                        def.map_or(a.record.theme_type, |d| d.type_id),
                        Vec::new(),
                    );
                    part.kind = def.and_then(|d| d.kind.clone());
                    parts.push(part);
                    parts.len() - 1
                }
            };
            parts[pos].records.push(a.record);
        }
        let by: Vec<String> = [Actor::Person, Actor::Scripted, Actor::Policy]
            .iter()
            .map(|who| {
                let n = self.attempts.iter().filter(|a| a.by == *who).count();
                format!("{who:?}: {n}")
            })
            .collect();
        let provenance = Provenance {
            source: "stackplay gui".to_owned(),
            scene: Some(self.scene.path.display().to_string()),
            policy: None,
            seed: Some(self.seed),
            notes: Some(format!("attempts by {}", by.join(", "))),
        };
        Dataset::create(dir, provenance, parts)
    }
}
