//! Scene files (`scenes/*.ron`): the world and the rules of one experiment.
//!
//! A scene names its destination and theme objects (looked up in an objects directory,
//! `assets/objects/` relative to the scene file by default), the physics settings, the
//! action space, the attempt rules and the agent presets. `scenes/paper.ron` is the default.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::limits;
use crate::objects::{ObjectDef, ObjectLibrary};

mod agent;

pub use agent::{
    DestinationSelection, MAX_OBJECTS, OBSERVATION_LAYOUT, ObservationSpec, RewardRule,
    StackChange, TowerSpec,
};

/// The scene used when none is given.
pub const DEFAULT_SCENE: &str = "scenes/paper.ron";

/// Physics world settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    /// Gravity along world Y, m/s^2 (negative is down).
    #[serde(default = "d_gravity")]
    pub gravity: f32,
    /// Physics step, seconds; one step per App update.
    #[serde(default = "d_dt")]
    pub dt: f32,
    /// Rapier solver iterations per step.
    #[serde(default = "d_solver_iterations")]
    pub solver_iterations: usize,
    /// Rapier length unit (typical object size), metres.
    #[serde(default = "d_length_unit")]
    pub length_unit: f32,
    /// Friction of the ground plane.
    #[serde(default = "d_ground_friction")]
    pub ground_friction: f32,
    /// Angular damping of theme objects (stands in for rolling resistance).
    #[serde(default)]
    pub angular_damping: f32,
    /// Linear damping of theme objects (air drag).
    #[serde(default)]
    pub linear_damping: f32,
}

fn d_gravity() -> f32 {
    -9.81
}
fn d_dt() -> f32 {
    0.02
}
fn d_solver_iterations() -> usize {
    4
}
fn d_length_unit() -> f32 {
    0.1
}
fn d_ground_friction() -> f32 {
    0.5
}

impl Default for Physics {
    fn default() -> Self {
        Self {
            gravity: d_gravity(),
            dt: d_dt(),
            solver_iterations: d_solver_iterations(),
            length_unit: d_length_unit(),
            ground_friction: d_ground_friction(),
            angular_damping: 0.0,
            linear_damping: 0.0,
        }
    }
}

/// The action space: actions (a_x, a_z) in [0, n]^2, centred on the optimum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpace {
    /// Upper bound n of each action component.
    #[serde(default = "d_n")]
    pub n: f32,
    /// The action that centres the theme on the destination (m_x, m_z); default n/2.
    #[serde(default)]
    pub optimum: Option<[f32; 2]>,
    /// Destination widths per action unit: 0.01 makes one unit 1% of the destination's width.
    #[serde(default = "d_unit")]
    pub width_per_unit: f32,
}

fn d_n() -> f32 {
    1000.0
}
fn d_unit() -> f32 {
    0.01
}

impl ActionSpace {
    /// The optimum action (m_x, m_z).
    pub fn optimum(&self) -> [f32; 2] {
        self.optimum.unwrap_or([self.n / 2.0, self.n / 2.0])
    }
}

/// The jitter impulse given at release, the simulated hand letting go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Jitter {
    /// Impulse magnitude, N s, for an object of the reference footprint.
    pub base: f32,
    /// Footprint area (m^2) at which the magnitude equals `base`.
    pub reference_footprint: f32,
    /// Scale the magnitude by the object's footprint relative to the reference.
    #[serde(default = "d_true")]
    pub scale_with_footprint: bool,
    /// The push of an object with one symmetry axis standing vertical (an upright cylinder),
    /// where "across the axis" names no direction.
    #[serde(default)]
    pub vertical_axis: VerticalAxisJitter,
}

/// How an object whose single symmetry axis is vertical is pushed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum VerticalAxisJitter {
    /// In a random horizontal direction, like an object without one axis.
    #[default]
    Random,
    /// Always along this world direction (VoxSim pushed upright cylinders along +z).
    Along([f32; 3]),
}

fn d_true() -> bool {
    true
}

/// When an attempt's physics ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settle {
    /// Hard limit, simulated seconds.
    pub limit_s: f32,
    /// The theme counts as at rest after this long below both thresholds, seconds.
    pub quiet_s: f32,
    /// Linear speed below which the theme is still, m/s.
    pub linear_threshold: f32,
    /// Angular speed below which the theme is still, rad/s.
    pub angular_threshold: f32,
    /// A theme that has touched the ground for this long has fallen, seconds (a stack never touches it).
    pub ground_s: f32,
}

/// How theme objects are oriented at the start of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StartRotation {
    /// Upright, identity rotation (the reference).
    Identity,
    /// A random rotation by multiples of 90 degrees about the world axes.
    RandomAxisAligned,
}

/// Where the observation's centre of gravity is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CogAt {
    /// Where the theme was released (the reference).
    Release,
    /// Where the theme came to rest.
    Settled,
}

/// An agent preset: how `stackplay train --preset NAME` trains and how the policy then acts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AgentPreset {
    /// What the preset is meant to produce.
    #[serde(default)]
    pub description: String,
    /// The object trained on; default: the destination's own kind.
    #[serde(default)]
    pub theme: Option<String>,
    /// Training timesteps (attempts); default 2000.
    #[serde(default = "d_preset_steps")]
    pub steps: u64,
    /// Gaussian noise (action units) added to every action the trained policy takes, a
    /// hand tremor that makes a policy imprecise; default 0.
    #[serde(default)]
    pub tremor: f32,
}

fn d_preset_steps() -> u64 {
    2000
}

/// The scene file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Scene", deny_unknown_fields)]
pub struct SceneFile {
    /// Short name of the scene.
    pub name: String,
    /// Objects directory, relative to the scene file.
    #[serde(default = "d_objects_dir")]
    pub objects_dir: String,
    /// Name of the destination object (it is fixed in place).
    pub destination: String,
    /// Names of the objects the agent may try to stack.
    pub themes: Vec<String>,
    #[serde(default)]
    pub physics: Physics,
    pub action: ActionSpace,
    /// Attempts per episode.
    pub attempts_per_episode: u32,
    pub jitter: Jitter,
    pub settle: Settle,
    #[serde(default = "d_start")]
    pub start_rotation: StartRotation,
    /// A fresh theme waits asleep, exactly as placed, until its first attempt picks it up,
    /// as a Unity rigid body at rest does (VoxSim's first attempts start at rotation
    /// exactly 0). Off (the default), it drops the place gap onto the ground and settles
    /// with a tilt of the solver's size (4e-4 to 1e-3 rad, a constant for each object).
    #[serde(default)]
    pub start_asleep: bool,
    #[serde(default = "d_cog")]
    pub cog_at: CogAt,
    /// Gap left between the theme's lowest point and the surface it is placed on, metres.
    #[serde(default = "d_gap")]
    pub place_gap: f32,
    #[serde(default)]
    pub presets: BTreeMap<String, AgentPreset>,
    /// Noise models (all off by default).
    #[serde(default)]
    pub noise: Noise,
    /// The reward of an attempt (BabyVW's formula; the default is the paper's scheme).
    #[serde(default)]
    pub reward: RewardRule,
    /// BabyVW's `useAllAttempts`: an episode goes on after a stack until its last attempt
    /// (off: it ends at the first stack).
    #[serde(default)]
    pub use_all_attempts: bool,
    /// What the agent observes (BabyVW's `useHeight`, `useCenterOfGravity`; both on).
    #[serde(default)]
    pub observation: ObservationSpec,
    /// How many objects the world holds and how each attempt's destination is chosen
    /// (BabyVW's `numInteractableObjs`, `destSelectionMethod`; default two, `Consistent`).
    #[serde(default)]
    pub tower: TowerSpec,
}

/// The scene's noise models; every draw comes from the seeded RNGs (same seed, same bytes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Gaussian noise (sd) added to each observation component a learned policy sees, in
    /// training and evaluation: VoxSim's `noisyVectors` (0.1). The records keep the true
    /// observation, as VoxSim's logs did.
    pub observation_sd: f32,
    /// Gaussian placement noise (sd, action units) between the action an agent chooses
    /// and where the theme is placed; the record keeps the chosen action.
    pub placement_sd: f32,
    /// Imitates an artefact of VoxSim's logs, not physics: with this probability an
    /// attempt is not dropped at all but set down on the ground beside the destination and
    /// scored missed (about 0.195 in the reference logs; 0 = off). See the README.
    pub voxsim_misfire: f32,
    /// Imitates what follows a misfire in VoxSim's logs: the next attempt's theme is
    /// released short of the chosen point, displaced toward where the missed theme lies
    /// by a distance drawn uniformly from this range, in destination widths (the
    /// reference logs: 0.2 to 0.55, on the side the theme stood in 214 of 220 cube
    /// cases). `(0, 0)` = off. The record keeps the chosen action; the observation, the
    /// point actually released at, as VoxSim's did.
    pub voxsim_drag: [f32; 2],
}

fn d_objects_dir() -> String {
    "../assets/objects".to_owned()
}
fn d_start() -> StartRotation {
    StartRotation::Identity
}
fn d_cog() -> CogAt {
    CogAt::Release
}
fn d_gap() -> f32 {
    0.0005
}

/// A loaded scene: the file, its objects resolved, and where it came from.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The scene file's path.
    pub path: PathBuf,
    pub file: SceneFile,
    /// Every object of the objects directory (themes are a subset).
    pub objects: ObjectLibrary,
    /// The destination object.
    pub destination: ObjectDef,
    /// FNV-1a hash of the scene file's bytes, to tie outputs to their scene.
    pub hash: String,
}

impl Scene {
    /// Reads, parses and validates a scene file and the objects it names.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let bytes = limits::read_bounded(path, limits::MAX_RON_BYTES, "scene file")?;
        Self::from_bytes(path, bytes)
    }

    /// Saves `file` as a scene file at `path` (written whole or not at all) and returns it
    /// loaded. `objects_dir` is where its objects are now; the saved file names that folder
    /// absolutely, so it finds the same objects wherever it is written. Nothing is written
    /// unless the text reads back as a valid scene.
    pub fn save(file: &SceneFile, objects_dir: &Path, path: &Path) -> Result<Self, ConfigError> {
        let objects =
            std::fs::canonicalize(objects_dir).map_err(|e| ConfigError::io(objects_dir, e))?;
        let file = SceneFile {
            objects_dir: objects.to_string_lossy().into_owned(),
            ..file.clone()
        };
        let text = ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default())
            .map_err(|e| ConfigError::invalid(path, "file", e.to_string()))?;
        let scene = Self::from_bytes(path, text.clone().into_bytes())?;
        crate::fsutil::write_file_atomic(path, text.as_bytes())
            .map_err(|e| ConfigError::io(path, e))?;
        Ok(scene)
    }

    /// A scene from the bytes of a scene file at `path` (its objects folder is taken
    /// relative to `path`'s folder).
    fn from_bytes(path: &Path, bytes: Vec<u8>) -> Result<Self, ConfigError> {
        let text = String::from_utf8(bytes.clone())
            .map_err(|_| ConfigError::invalid(path, "file", "is not UTF-8 text"))?;
        let file: SceneFile = ron::from_str(&text).map_err(|e| ConfigError::parse(path, &e))?;
        file.validate(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let objects = ObjectLibrary::load_dir(&base.join(&file.objects_dir))?;
        let destination = objects.get(&file.destination)?.clone();
        for theme in file
            .themes
            .iter()
            .chain(file.presets.values().filter_map(|p| p.theme.as_ref()))
        {
            objects.get(theme)?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
            objects,
            destination,
            hash: fnv1a_hex(&bytes),
        })
    }

    /// The preset called `name`, or an error listing the scene's presets.
    pub fn preset(&self, name: &str) -> Result<&AgentPreset, ConfigError> {
        self.file.presets.get(name).ok_or_else(|| {
            let known: Vec<&str> = self.file.presets.keys().map(String::as_str).collect();
            ConfigError::invalid(
                &self.path,
                "presets",
                format!("no preset `{name}` (presets: {})", known.join(", ")),
            )
        })
    }

    /// The theme object called `name`: it must be an object of the scene's directory.
    pub fn theme(&self, name: &str) -> Result<&ObjectDef, ConfigError> {
        self.objects.get(name)
    }

    /// The theme objects called `names`, in that order; all the scene's themes when
    /// `names` is empty.
    pub fn themes(&self, names: &[String]) -> Result<Vec<ObjectDef>, ConfigError> {
        let names = if names.is_empty() {
            &self.file.themes
        } else {
            names
        };
        names.iter().map(|n| self.theme(n).cloned()).collect()
    }
}

impl SceneFile {
    fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.validate_physics(path)?;
        // The action range first: the noise and the presets are bounded by it.
        self.validate_action(path)?;
        self.validate_noise(path)?;
        self.reward.validate(path)?;
        self.observation.validate(path)?;
        self.tower.validate(path)?;
        self.validate_protocol(path)
    }

    fn validate_physics(&self, path: &Path) -> Result<(), ConfigError> {
        let p = &self.physics;
        limits::GRAVITY.check(path, "physics.gravity", p.gravity)?;
        limits::DT_S.check(path, "physics.dt", p.dt)?;
        limits::LENGTH_UNIT_M.check(path, "physics.length_unit", p.length_unit)?;
        limits::SOLVER_ITERATIONS.check(path, "physics.solver_iterations", p.solver_iterations)?;
        limits::FRICTION.check(path, "physics.ground_friction", p.ground_friction)?;
        limits::DAMPING.check(path, "physics.angular_damping", p.angular_damping)?;
        limits::DAMPING.check(path, "physics.linear_damping", p.linear_damping)?;
        limits::PLACE_GAP_M.check(path, "place_gap", self.place_gap)?;
        self.validate_settle(path)
    }

    /// The settle times and thresholds, and the update budget they make with `physics.dt`.
    fn validate_settle(&self, path: &Path) -> Result<(), ConfigError> {
        let s = &self.settle;
        for (field, v) in [
            ("settle.limit_s", s.limit_s),
            ("settle.quiet_s", s.quiet_s),
            ("settle.ground_s", s.ground_s),
        ] {
            limits::SETTLE_S.check(path, field, v)?;
        }
        limits::SPEED_THRESHOLD.check(path, "settle.linear_threshold", s.linear_threshold)?;
        limits::SPEED_THRESHOLD.check(path, "settle.angular_threshold", s.angular_threshold)?;
        let updates = f64::from(s.limit_s) / f64::from(self.physics.dt);
        limits::check_range(
            path,
            "settle.limit_s / physics.dt",
            updates,
            1.0,
            limits::MAX_SETTLE_UPDATES,
            "physics updates one attempt may take",
        )?;
        Ok(())
    }

    fn validate_noise(&self, path: &Path) -> Result<(), ConfigError> {
        let n = &self.noise;
        limits::OBSERVATION_SD.check(path, "noise.observation_sd", n.observation_sd)?;
        limits::check_range(
            path,
            "noise.placement_sd",
            n.placement_sd,
            0.0,
            f64::from(self.action.n),
            "action units: at most the action range n",
        )?;
        let [lo, hi] = n.voxsim_drag;
        limits::DRAG_WIDTHS.check(path, "noise.voxsim_drag.0", lo)?;
        limits::DRAG_WIDTHS.check(path, "noise.voxsim_drag.1", hi)?;
        if lo > hi {
            return Err(ConfigError::invalid(
                path,
                "noise.voxsim_drag",
                format!("must be a range (lo, hi) of widths with 0 <= lo <= hi, got ({lo}, {hi})"),
            ));
        }
        limits::PROBABILITY.check(path, "noise.voxsim_misfire", n.voxsim_misfire)?;
        self.validate_jitter(path)
    }

    fn validate_jitter(&self, path: &Path) -> Result<(), ConfigError> {
        let j = &self.jitter;
        limits::FOOTPRINT_M2.check(path, "jitter.reference_footprint", j.reference_footprint)?;
        limits::JITTER_NS.check(path, "jitter.base", j.base)?;
        if let VerticalAxisJitter::Along(v) = j.vertical_axis {
            for (axis, c) in ["x", "y", "z"].iter().zip(v) {
                limits::DIRECTION.check(path, &format!("jitter.vertical_axis.{axis}"), c)?;
            }
        }
        Ok(())
    }

    fn validate_action(&self, path: &Path) -> Result<(), ConfigError> {
        limits::ACTION_N.check(path, "action.n", self.action.n)?;
        limits::WIDTH_PER_UNIT.check(path, "action.width_per_unit", self.action.width_per_unit)?;
        let [mx, mz] = self.action.optimum();
        if ![mx, mz]
            .iter()
            .all(|m| m.is_finite() && (0.0..=self.action.n).contains(m))
        {
            return Err(ConfigError::invalid(
                path,
                "action.optimum",
                "must lie in [0, n] on both axes",
            ));
        }
        limits::ATTEMPTS.check(path, "attempts_per_episode", self.attempts_per_episode)?;
        Ok(())
    }

    /// The training presets and the theme list.
    fn validate_protocol(&self, path: &Path) -> Result<(), ConfigError> {
        for (name, p) in &self.presets {
            limits::check_range(
                path,
                &format!("presets.{name}.tremor"),
                p.tremor,
                0.0,
                f64::from(self.action.n),
                "action units: at most the action range n",
            )?;
            limits::TRAIN_STEPS.check(path, &format!("presets.{name}.steps"), p.steps)?;
        }
        if self.themes.is_empty() {
            return Err(ConfigError::invalid(
                path,
                "themes",
                "name at least one theme object",
            ));
        }
        Ok(())
    }
}

/// FNV-1a 64-bit hash as 16 hex digits: a stable fingerprint of a file's bytes.
pub fn fnv1a_hex(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod save_tests {
    use super::*;

    #[test]
    fn a_saved_scene_loads_back_as_the_same_scene_from_another_folder() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let paper = Scene::load(&root.join("scenes/paper.ron")).expect("paper.ron");
        let mut edited = paper.file.clone();
        edited.physics.gravity = -7.5;
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("nested-elsewhere.ron");
        let saved = Scene::save(&edited, &paper.objects.dir, &path).expect("save");
        let loaded = Scene::load(&path).expect("load the saved file");
        assert_eq!(loaded.file.physics.gravity, -7.5);
        assert_eq!(loaded.objects.names(), paper.objects.names());
        assert_eq!(loaded.hash, saved.hash);
        let back = SceneFile {
            objects_dir: paper.file.objects_dir.clone(),
            ..loaded.file.clone()
        };
        assert_eq!(back, edited, "every value round-trips");
    }

    #[test]
    fn a_scene_that_would_not_load_is_not_written() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let paper = Scene::load(&root.join("scenes/paper.ron")).expect("paper.ron");
        let mut bad = paper.file.clone();
        bad.destination = "no-such-object".into();
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("bad.ron");
        let e = Scene::save(&bad, &paper.objects.dir, &path).expect_err("unknown destination");
        assert!(e.to_string().contains("no-such-object"), "{e}");
        assert!(
            !path.exists(),
            "a partial or invalid scene file was written"
        );
    }
}
