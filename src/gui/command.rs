//! What a button, a click, a key or a script line asks of the workbench: one flat enum,
//! shared by the panels and the `--script` files, applied in one place.

use std::path::{Path, PathBuf};

use bevy::prelude::Message;
use serde::Deserialize;

/// A request to the workbench. Paths in a script are relative to the script's folder.
#[derive(Message, Debug, Clone, PartialEq, Deserialize)]
pub enum UiCommand {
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
    /// Let a scripted policy (`centred`, `random`) or a trained policy directory play.
    PlayPolicy(String),
    /// Stop a playing policy; the person plays.
    StopPolicy,
    /// Start the episode again with a fresh theme.
    ResetEpisode,
    /// Put the camera back.
    ResetCamera,
    /// Draw shadows (a software renderer is far faster without).
    Shadows(bool),
    /// Draw the 3D view at this fraction of the window's resolution (0.25-1; a software
    /// renderer pays per pixel).
    RenderScale(f32),
    /// Save this session's attempts as a dataset directory (the format of `eval`).
    SaveAttempts(String),
    /// Use these scene values for the session (physics, jitter, settling, rules).
    EditScene(Box<crate::scene::SceneFile>),
    /// Save the session's physics, jitter and settle values as a scene file.
    SaveScene(String),
    /// Save a screenshot of the window (PNG); in a script, once every render pipeline has
    /// been compiled for a few frames.
    Screenshot(String),
    /// Do nothing for this many frames.
    WaitFrames(u32),
    /// Show a panel: `scene`, `training`, `evaluation` or `novelty`.
    OpenPanel(String),
    /// Train a policy for a preset of the window's scene (as the training panel's Start).
    Train(TrainCommand),
    /// Let a policy play with objects and write the dataset (the evaluation panel's Start).
    Evaluate(EvalCommand),
    /// Detect novelty in a dataset (the novelty panel's Start).
    Novelty(NoveltyCommand),
    /// Continue the stopped training in `out` (the training panel's Resume).
    ResumeTrain(TrainCommand),
    /// Wait until the running job has ended.
    WaitJob,
    /// Stop the running job (training leaves a checkpoint), and wait until it has stopped.
    StopJob,
    /// Pause or continue the running job.
    PauseJob(bool),
    /// Slow training to real time so each attempt can be followed in the 3D view.
    WatchTraining(bool),
    /// Import original VoxSim logs (folder, file prefix) into a dataset directory.
    ImportVoxsim(String, String, String),
    /// Record the session from now on to this .rrd file: the scene, and every job started
    /// while it records (`None`: stop and write it).
    Record(Option<String>),
    /// Close the workbench.
    Quit,
}

impl UiCommand {
    /// The command with its paths taken relative to `dir`.
    pub fn relative_to(self, dir: &Path) -> Self {
        let at = |p: String| {
            let path = PathBuf::from(&p);
            if path.is_absolute() {
                p
            } else {
                dir.join(path).to_string_lossy().into_owned()
            }
        };
        match self {
            Self::SaveAttempts(p) => Self::SaveAttempts(at(p)),
            Self::SaveScene(p) => Self::SaveScene(at(p)),
            Self::Screenshot(p) => Self::Screenshot(at(p)),
            Self::PlayPolicy(p) if !matches!(p.as_str(), "centred" | "random") => {
                Self::PlayPolicy(at(p))
            }
            Self::Train(t) => Self::Train(TrainCommand {
                out: at(t.out),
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
            Self::Novelty(n) => Self::Novelty(NoveltyCommand {
                dataset: at(n.dataset),
                out: n.out.map(at),
                ..n
            }),
            Self::Record(Some(p)) => Self::Record(Some(at(p))),
            Self::ImportVoxsim(dir, prefix, out) => Self::ImportVoxsim(at(dir), prefix, at(out)),
            other => other,
        }
    }
}

/// A training job: what `stackplay train` takes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TrainCommand {
    /// A preset of the window's scene.
    pub preset: String,
    /// `td3` or `ddpg` (default `td3`).
    #[serde(default = "td3")]
    pub algo: String,
    /// Training timesteps [the preset's].
    #[serde(default)]
    pub steps: Option<u64>,
    #[serde(default)]
    pub seed: u64,
    /// The policy directory written.
    pub out: String,
}

fn td3() -> String {
    "td3".to_owned()
}

/// An evaluation job: what `stackplay eval` takes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct EvalCommand {
    /// The policy directory.
    pub policy: String,
    /// Objects [all the scene's themes].
    #[serde(default)]
    pub objects: Vec<String>,
    /// Timesteps per object (default 1000).
    #[serde(default = "thousand")]
    pub steps: usize,
    #[serde(default)]
    pub seed: u64,
    /// The dataset directory written.
    pub out: String,
}

fn thousand() -> usize {
    1000
}

/// A novelty job: what `stackplay novelty` takes.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct NoveltyCommand {
    /// The dataset directory.
    pub dataset: String,
    /// Known classes (one experiment); empty with `suite`.
    #[serde(default)]
    pub known: Vec<String>,
    /// A suite (a name in assets/suites/ or a file) instead of one experiment.
    #[serde(default)]
    pub suite: Option<String>,
    /// `all` or `no-voxml` (default `all`).
    #[serde(default = "all")]
    pub features: String,
    /// Repetitions (default 10).
    #[serde(default = "ten")]
    pub reps: usize,
    /// Threshold T (default 25).
    #[serde(default = "twenty_five")]
    pub threshold: f64,
    /// `reference`, `paper` or `robust` [reference].
    #[serde(default = "reference")]
    pub protocol: String,
    #[serde(default)]
    pub seed: u64,
    /// Training epochs (default 500): the most each repetition trains.
    #[serde(default = "five_hundred")]
    pub epochs: usize,
    /// Ends each repetition's training once an epoch's mean loss is at or below this
    /// (default: every epoch).
    #[serde(default)]
    pub until_loss: Option<f32>,
    /// Where the results and embeddings are written (default: nowhere).
    #[serde(default)]
    pub out: Option<String>,
}

fn all() -> String {
    "all".to_owned()
}
fn ten() -> usize {
    10
}
fn twenty_five() -> f64 {
    crate::novelty::experiment::DEFAULT_THRESHOLD
}
fn reference() -> String {
    "reference".to_owned()
}
fn five_hundred() -> usize {
    500
}

/// Errors of reading a script.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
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
    let text = std::fs::read_to_string(path).map_err(|source| ScriptError::Read {
        path: path.to_path_buf(),
        source,
    })?;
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
    fn scripts_parse_and_paths_follow_the_script() {
        let dir = std::env::temp_dir().join(format!("stackplay-script-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let ok = dir.join("ok.ron");
        std::fs::write(
            &ok,
            r#"[SelectObject("cube"), Seed(3), ClickAction(500.0, 500.0), Screenshot("a.png"),
               PlayPolicy("centred"), WaitFrames(30), Quit]"#,
        )
        .expect("write");
        let c = read_script(&ok).expect("parse");
        assert_eq!(c[0], UiCommand::SelectObject("cube".into()));
        assert_eq!(c[2], UiCommand::ClickAction(500.0, 500.0));
        assert_eq!(
            c[3],
            UiCommand::Screenshot(dir.join("a.png").to_string_lossy().into_owned())
        );
        assert_eq!(c[4], UiCommand::PlayPolicy("centred".into()));
        let jobs = dir.join("jobs.ron");
        std::fs::write(
            &jobs,
            r#"[OpenPanel("training"), Train(preset: "accurate", algo: "td3", steps: 300, seed: 0, out: "policy"),
               Evaluate(policy: "policy", objects: ["cube", "sphere"], steps: 100, seed: 0, out: "eval"),
               Novelty(dataset: "eval", known: ["cube", "sphere"], features: "all", reps: 1, threshold: 25.0,
                       protocol: "reference", seed: 0, out: "novelty"), WaitJob, StopJob]"#,
        )
        .expect("write");
        let c = read_script(&jobs).expect("parse jobs");
        let under = |p: &str| dir.join(p).to_string_lossy().into_owned();
        let UiCommand::Train(t) = &c[1] else {
            panic!("not a Train: {:?}", c[1]);
        };
        assert_eq!((t.steps, t.out.clone()), (Some(300), under("policy")));
        let UiCommand::Evaluate(e) = &c[2] else {
            panic!("not an Evaluate: {:?}", c[2]);
        };
        assert_eq!((e.policy.clone(), e.steps), (under("policy"), 100));
        let UiCommand::Novelty(n) = &c[3] else {
            panic!("not a Novelty: {:?}", c[3]);
        };
        assert_eq!(
            (n.dataset.clone(), n.out.clone(), n.epochs),
            (under("eval"), Some(under("novelty")), 500)
        );
        assert_eq!(c[4..], [UiCommand::WaitJob, UiCommand::StopJob]);
        let bad = dir.join("bad.ron");
        std::fs::write(&bad, "[\n  SelectObject(\"cube\"),\n  Jump(3),\n]").expect("write");
        let e = read_script(&bad).expect_err("unknown command").to_string();
        assert!(e.contains("bad.ron:3:"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
