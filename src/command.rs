//! What a button, a click, a key or a script line asks of the workbench, typed by what it
//! acts on: the session's world, the window, a job, or the script itself. Scripts spell
//! every command flat (`OpenPanel("novelty")`, `Train(preset: "accurate", out: "p")`); a
//! script is parsed once, here, into these types, its paths taken relative to its folder.

use std::path::{Path, PathBuf};

use bevy::prelude::Message;
use serde::Deserialize;

use crate::agents::td3::Algorithm;
use crate::novelty::curriculum::CurriculumRequest;
use crate::novelty::request::NoveltyRequest;

/// A request to the workbench, applied in one place (`apply`).
#[derive(Message, Debug, Clone, PartialEq, Deserialize)]
#[serde(from = "ScriptLine")]
pub enum UiCommand {
    /// The session's world: its object, seed, attempts, physics and scene.
    World(WorldCommand),
    /// What the window shows.
    Window(WindowCommand),
    /// A job of the panels (training, evaluation, novelty, import) or the recording.
    Job(JobCommand),
    /// A script's own steps.
    Script(ScriptCommand),
}

/// The session's world.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldCommand {
    /// Stack this object of the scene next (a fresh episode).
    SelectObject(String),
    /// Seed the session's episodes (a fresh episode).
    Seed(u64),
    /// A person's click at this action in [0, n]^2.
    ClickAction(f32, f32),
    /// A click at these window coordinates (logical pixels), through the scene's ray cast.
    ClickScreen(f32, f32),
    /// One physics step.
    Step,
    /// Pause or resume the physics.
    Pause(bool),
    /// Run at this fraction of real time (0.1 to 1).
    SetSpeed(f32),
    /// As many steps a frame as fit the frame budget.
    FastForward(bool),
    /// Let a scripted or a trained policy play.
    PlayPolicy(Play),
    /// Stop a playing policy; the person plays.
    StopPolicy,
    /// Start the episode again with a fresh theme.
    ResetEpisode,
    /// Use these scene values for the session (physics, jitter, settling, rules).
    EditScene(Box<crate::scene::SceneFile>),
    /// Save this session's attempts as a dataset directory (the format of `eval`).
    SaveAttempts(PathBuf),
    /// Save the session's scene values as a scene file (`Scene::save`).
    SaveScene(PathBuf),
}

/// What the window shows.
#[derive(Debug, Clone, PartialEq)]
pub enum WindowCommand {
    /// Show a panel.
    OpenPanel(Panel),
    /// Put the camera back.
    ResetCamera,
    /// Draw shadows (a software renderer is far faster without).
    Shadows(bool),
    /// Draw the 3D view at this fraction of the window's resolution (0.25-1).
    RenderScale(f32),
    /// Save a screenshot of the window (PNG); in a script, once every render pipeline has
    /// been compiled for a few frames.
    Screenshot(PathBuf),
}

/// Jobs, run off the window's thread, one at a time.
#[derive(Debug, Clone, PartialEq)]
pub enum JobCommand {
    /// Train a policy for a preset of the window's scene (the training panel's Start).
    Train(TrainCommand),
    /// Continue the stopped training in `out` (the training panel's Resume).
    ResumeTrain(TrainCommand),
    /// Let a policy play with objects and write the dataset (the evaluation panel's Start).
    Evaluate(EvalCommand),
    /// Detect novelty in a dataset (the novelty panel's Start).
    Novelty(NoveltyRequest),
    /// Run a curriculum on a dataset (the novelty panel's curriculum tab).
    Curriculum(CurriculumRequest),
    /// Import original VoxSim logs into a dataset directory.
    ImportVoxsim(ImportCommand),
    /// Stop the running job (training leaves a checkpoint).
    Stop,
    /// Pause or continue the running job.
    Pause(bool),
    /// Slow training to real time so each attempt can be followed in the 3D view.
    WatchTraining(bool),
    /// Record the session from now on to this .rrd file: the scene, and every job started
    /// while it records (`None`: stop and write it).
    Record(Option<PathBuf>),
}

/// A script's own steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScriptCommand {
    /// Do nothing for this many frames.
    WaitFrames(u32),
    /// Wait until the running job has ended.
    WaitJob,
    /// Wait until the running training has taken this many steps (or no training runs).
    WaitTrainSteps(u64),
    /// Close the workbench.
    Quit,
}

/// The panels of the left side, named in scripts `scene`, `training`, `evaluation` and
/// `novelty`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(try_from = "String")]
pub enum Panel {
    /// The scene: physics, play it yourself, attempts.
    #[default]
    Scene,
    /// Training a policy.
    Training,
    /// Evaluating a policy into a dataset.
    Evaluation,
    /// Novelty detection.
    Novelty,
}

impl Panel {
    /// Every panel, in the order of the tabs.
    pub const ALL: [Panel; 4] = [
        Panel::Scene,
        Panel::Training,
        Panel::Evaluation,
        Panel::Novelty,
    ];

    /// Its name in scripts.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scene => "scene",
            Self::Training => "training",
            Self::Evaluation => "evaluation",
            Self::Novelty => "novelty",
        }
    }
}

impl TryFrom<String> for Panel {
    type Error = String;
    fn try_from(name: String) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| format!("no panel {name:?} (scene, training, evaluation, novelty)"))
    }
}

/// Who plays: `centred` and `random` are the scripted policies, anything else a trained
/// policy's directory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(from = "String")]
pub enum Play {
    /// Aims at the centre with a spread of 5 (sigma).
    Centred,
    /// Uniformly random actions.
    Random,
    /// A trained policy directory.
    Trained(PathBuf),
}

impl From<String> for Play {
    fn from(s: String) -> Self {
        match s.as_str() {
            "centred" => Self::Centred,
            "random" => Self::Random,
            _ => Self::Trained(PathBuf::from(s)),
        }
    }
}

/// A training job: what `stackplay train` takes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainCommand {
    /// A preset of the window's scene.
    pub preset: String,
    /// `td3` or `ddpg` (default `td3`).
    #[serde(default = "td3", deserialize_with = "algorithm")]
    pub algo: Algorithm,
    /// Training timesteps [the preset's].
    #[serde(default)]
    pub steps: Option<u64>,
    #[serde(default)]
    pub seed: u64,
    /// The policy directory written.
    pub out: PathBuf,
    /// Start from this policy's networks (fine-tuning), as `train --init-from`.
    #[serde(default)]
    pub init_from: Option<PathBuf>,
}

fn td3() -> Algorithm {
    Algorithm::Td3
}

/// An algorithm by its name in scripts (`"td3"`, `"ddpg"`), as on the command line.
fn algorithm<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Algorithm, D::Error> {
    let name = String::deserialize(d)?;
    <Algorithm as clap::ValueEnum>::from_str(&name, false)
        .map_err(|_| serde::de::Error::custom(format!("unknown algorithm {name:?} (td3, ddpg)")))
}

/// An evaluation job: what `stackplay eval` takes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalCommand {
    /// The policy directory.
    pub policy: PathBuf,
    /// Objects [all the scene's themes].
    #[serde(default)]
    pub objects: Vec<String>,
    /// Timesteps per object (default 1000).
    #[serde(default = "thousand")]
    pub steps: usize,
    #[serde(default)]
    pub seed: u64,
    /// The dataset directory written.
    pub out: PathBuf,
}

fn thousand() -> usize {
    1000
}

/// An import of original VoxSim logs: what `stackplay import-voxsim` takes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportCommand {
    /// The folder of the original CSV files.
    pub dir: PathBuf,
    /// Their file prefix (the dataset's name, e.g. `122521`).
    pub prefix: String,
    /// The dataset directory written.
    pub out: PathBuf,
}

/// A script line as scripts spell it: every command flat, by name.
#[derive(Deserialize)]
enum ScriptLine {
    SelectObject(String),
    Seed(u64),
    ClickAction(f32, f32),
    ClickScreen(f32, f32),
    Step,
    Pause(bool),
    SetSpeed(f32),
    FastForward(bool),
    PlayPolicy(Play),
    StopPolicy,
    ResetEpisode,
    EditScene(Box<crate::scene::SceneFile>),
    SaveAttempts(PathBuf),
    SaveScene(PathBuf),
    OpenPanel(Panel),
    ResetCamera,
    Shadows(bool),
    RenderScale(f32),
    Screenshot(PathBuf),
    Train(TrainCommand),
    ResumeTrain(TrainCommand),
    Evaluate(EvalCommand),
    Novelty(NoveltyRequest),
    Curriculum(CurriculumRequest),
    ImportVoxsim(ImportCommand),
    StopJob,
    PauseJob(bool),
    WatchTraining(bool),
    Record(Option<PathBuf>),
    WaitFrames(u32),
    WaitJob,
    WaitTrainSteps(u64),
    Quit,
}

impl From<ScriptLine> for UiCommand {
    fn from(line: ScriptLine) -> Self {
        use ScriptLine as L;
        use UiCommand::{Job, Script, Window, World};
        match line {
            L::SelectObject(o) => World(WorldCommand::SelectObject(o)),
            L::Seed(s) => World(WorldCommand::Seed(s)),
            L::ClickAction(x, z) => World(WorldCommand::ClickAction(x, z)),
            L::ClickScreen(x, y) => World(WorldCommand::ClickScreen(x, y)),
            L::Step => World(WorldCommand::Step),
            L::Pause(p) => World(WorldCommand::Pause(p)),
            L::SetSpeed(s) => World(WorldCommand::SetSpeed(s)),
            L::FastForward(f) => World(WorldCommand::FastForward(f)),
            L::PlayPolicy(p) => World(WorldCommand::PlayPolicy(p)),
            L::StopPolicy => World(WorldCommand::StopPolicy),
            L::ResetEpisode => World(WorldCommand::ResetEpisode),
            L::EditScene(f) => World(WorldCommand::EditScene(f)),
            L::SaveAttempts(p) => World(WorldCommand::SaveAttempts(p)),
            L::SaveScene(p) => World(WorldCommand::SaveScene(p)),
            L::OpenPanel(p) => Window(WindowCommand::OpenPanel(p)),
            L::ResetCamera => Window(WindowCommand::ResetCamera),
            L::Shadows(on) => Window(WindowCommand::Shadows(on)),
            L::RenderScale(s) => Window(WindowCommand::RenderScale(s)),
            L::Screenshot(p) => Window(WindowCommand::Screenshot(p)),
            L::Train(t) => Job(JobCommand::Train(t)),
            L::ResumeTrain(t) => Job(JobCommand::ResumeTrain(t)),
            L::Evaluate(e) => Job(JobCommand::Evaluate(e)),
            L::Novelty(n) => Job(JobCommand::Novelty(n)),
            L::Curriculum(c) => Job(JobCommand::Curriculum(c)),
            L::ImportVoxsim(i) => Job(JobCommand::ImportVoxsim(i)),
            L::StopJob => Job(JobCommand::Stop),
            L::PauseJob(p) => Job(JobCommand::Pause(p)),
            L::WatchTraining(w) => Job(JobCommand::WatchTraining(w)),
            L::Record(p) => Job(JobCommand::Record(p)),
            L::WaitFrames(n) => Script(ScriptCommand::WaitFrames(n)),
            L::WaitJob => Script(ScriptCommand::WaitJob),
            L::WaitTrainSteps(n) => Script(ScriptCommand::WaitTrainSteps(n)),
            L::Quit => Script(ScriptCommand::Quit),
        }
    }
}

impl UiCommand {
    /// The command with its relative paths taken relative to `dir` (a script's folder).
    pub fn relative_to(self, dir: &Path) -> Self {
        let at = |p: PathBuf| if p.is_absolute() { p } else { dir.join(p) };
        match self {
            Self::World(w) => Self::World(match w {
                WorldCommand::SaveAttempts(p) => WorldCommand::SaveAttempts(at(p)),
                WorldCommand::SaveScene(p) => WorldCommand::SaveScene(at(p)),
                WorldCommand::PlayPolicy(Play::Trained(p)) => {
                    WorldCommand::PlayPolicy(Play::Trained(at(p)))
                }
                other => other,
            }),
            Self::Window(WindowCommand::Screenshot(p)) => {
                Self::Window(WindowCommand::Screenshot(at(p)))
            }
            Self::Job(j) => Self::Job(j.relative_to(&at)),
            other => other,
        }
    }
}

impl JobCommand {
    fn relative_to(self, at: &impl Fn(PathBuf) -> PathBuf) -> Self {
        match self {
            Self::Train(t) => Self::Train(TrainCommand {
                out: at(t.out),
                init_from: t.init_from.map(&at),
                ..t
            }),
            Self::ResumeTrain(t) => Self::ResumeTrain(TrainCommand {
                out: at(t.out),
                ..t
            }),
            Self::Evaluate(e) => Self::Evaluate(EvalCommand {
                policy: at(e.policy),
                out: at(e.out),
                ..e
            }),
            Self::Novelty(n) => Self::Novelty(NoveltyRequest {
                dataset: at(n.dataset),
                out: n.out.map(at),
                ..n
            }),
            Self::Curriculum(c) => Self::Curriculum(CurriculumRequest {
                dataset: at(c.dataset),
                out: c.out.map(at),
                ..c
            }),
            Self::ImportVoxsim(i) => Self::ImportVoxsim(ImportCommand {
                dir: at(i.dir),
                out: at(i.out),
                ..i
            }),
            Self::Record(p) => Self::Record(p.map(at)),
            other => other,
        }
    }
}

/// Errors of reading a script.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The file could not be read, is not UTF-8 or is larger than a script can be.
    #[error(transparent)]
    Read(#[from] crate::limits::LimitError),
    #[error("{}:{line}:{column}: {message}", path.display())]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
}

/// Reads a script: a RON list of commands, e.g. `[SelectObject("cube"), ClickAction(500.0, 500.0), Quit]`.
/// Optional values are written bare (`steps: 300`, `Record("session.rrd")`).
pub fn read_script(path: &Path) -> Result<Vec<UiCommand>, ScriptError> {
    let text = crate::limits::read_to_string_bounded(path, crate::limits::MAX_RON_BYTES, "script")?;
    // `steps: 300` for an optional value; `Train(preset: ..)` for a command of fields
    let commands: Vec<UiCommand> = ron::Options::default()
        .with_default_extension(
            ron::extensions::Extensions::IMPLICIT_SOME
                | ron::extensions::Extensions::UNWRAP_VARIANT_NEWTYPES,
        )
        .from_str(&text)
        .map_err(|e| ScriptError::Parse {
            path: path.to_path_buf(),
            line: e.position.line,
            column: e.position.col,
            message: e.code.to_string(),
        })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    Ok(commands.into_iter().map(|c| c.relative_to(dir)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_parse_into_typed_commands_and_paths_follow_the_script() {
        let dir = tempfile::tempdir().expect("dir");
        let dir = dir.path();
        let ok = dir.join("ok.ron");
        std::fs::write(
            &ok,
            r#"[SelectObject("cube"), Seed(3), ClickAction(500.0, 500.0), Screenshot("a.png"),
               PlayPolicy("centred"), PlayPolicy("pol"), OpenPanel("novelty"), WaitFrames(30), Quit]"#,
        )
        .expect("write");
        let c = read_script(&ok).expect("parse");
        use UiCommand::{Job, Script, Window, World};
        assert_eq!(c[0], World(WorldCommand::SelectObject("cube".into())));
        assert_eq!(c[2], World(WorldCommand::ClickAction(500.0, 500.0)));
        assert_eq!(c[3], Window(WindowCommand::Screenshot(dir.join("a.png"))));
        assert_eq!(c[4], World(WorldCommand::PlayPolicy(Play::Centred)));
        assert_eq!(
            c[5],
            World(WorldCommand::PlayPolicy(Play::Trained(dir.join("pol"))))
        );
        assert_eq!(c[6], Window(WindowCommand::OpenPanel(Panel::Novelty)));
        assert_eq!(
            c[7..],
            [
                Script(ScriptCommand::WaitFrames(30)),
                Script(ScriptCommand::Quit)
            ]
        );
        let jobs = dir.join("jobs.ron");
        std::fs::write(
            &jobs,
            r#"[Train(preset: "accurate", algo: "ddpg", steps: 300, seed: 0, out: "policy"),
               Evaluate(policy: "policy", objects: ["cube", "sphere"], steps: 100, seed: 0, out: "eval"),
               Novelty(dataset: "eval", known: ["cube", "sphere"], features: "no-voxml", reps: 1,
                       threshold: 25.0, protocol: "robust", seed: 0, out: "novelty"),
               ImportVoxsim(dir: "logs", prefix: "122521", out: "voxsim"), WaitJob, StopJob]"#,
        )
        .expect("write");
        let c = read_script(&jobs).expect("parse jobs");
        let Job(JobCommand::Train(t)) = &c[0] else {
            panic!("not a Train: {:?}", c[0]);
        };
        assert_eq!(
            (t.algo, t.steps, &t.out),
            (Algorithm::Ddpg, Some(300), &dir.join("policy"))
        );
        let Job(JobCommand::Evaluate(e)) = &c[1] else {
            panic!("not an Evaluate: {:?}", c[1]);
        };
        assert_eq!((&e.policy, e.steps), (&dir.join("policy"), 100));
        let Job(JobCommand::Novelty(n)) = &c[2] else {
            panic!("not a Novelty: {:?}", c[2]);
        };
        assert_eq!(
            (&n.dataset, &n.out, n.epochs, n.features, n.protocol),
            (
                &dir.join("eval"),
                &Some(dir.join("novelty")),
                500,
                crate::dataset::encode::FeatureSet::NoVoxml,
                crate::novelty::experiment::Protocol::Robust
            )
        );
        let Job(JobCommand::ImportVoxsim(i)) = &c[3] else {
            panic!("not an ImportVoxsim: {:?}", c[3]);
        };
        assert_eq!((&i.dir, i.prefix.as_str()), (&dir.join("logs"), "122521"));
        assert_eq!(
            c[4..],
            [Script(ScriptCommand::WaitJob), Job(JobCommand::Stop)]
        );
    }

    #[test]
    fn a_script_too_large_or_not_a_file_is_one_error_and_is_not_read() {
        let dir = tempfile::tempdir().expect("dir");
        let big = dir.path().join("big.ron");
        let f = std::fs::File::create(&big).expect("create");
        // sparse: refused from its size, before a byte is read
        f.set_len(crate::limits::MAX_RON_BYTES + 1).expect("size");
        let e = read_script(&big).expect_err("too large").to_string();
        assert_eq!(
            e,
            format!(
                "{}: the file is larger than 16 MiB, the most a script may be",
                big.display()
            )
        );
        let e = read_script(dir.path()).expect_err("a folder").to_string();
        assert!(e.ends_with("not a regular file"), "{e}");
    }

    #[test]
    fn a_bad_script_line_is_one_error_naming_the_file_and_line() {
        let dir = tempfile::tempdir().expect("dir");
        let bad = dir.path().join("bad.ron");
        std::fs::write(&bad, "[\n  SelectObject(\"cube\"),\n  Jump(3),\n]").expect("write");
        let e = read_script(&bad).expect_err("unknown command").to_string();
        assert!(e.contains("bad.ron:3:"), "{e}");
        let panel = dir.path().join("panel.ron");
        std::fs::write(&panel, "[OpenPanel(\"plots\")]").expect("write");
        let e = read_script(&panel).expect_err("unknown panel").to_string();
        assert!(e.contains("no panel \"plots\""), "{e}");
        let algo = dir.path().join("algo.ron");
        std::fs::write(
            &algo,
            "[Train(preset: \"accurate\", algo: \"sac\", out: \"p\")]",
        )
        .expect("write");
        assert!(
            read_script(&algo).is_err(),
            "an unknown algorithm is refused"
        );
    }
}
