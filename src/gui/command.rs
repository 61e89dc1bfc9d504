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
    /// Save this session's attempts as a dataset directory (the format of `eval`).
    SaveAttempts(String),
    /// Use these scene values for the session (physics, jitter, settling, rules).
    EditScene(Box<crate::scene::SceneFile>),
    /// Save the session's physics, jitter and settle values as a scene file.
    SaveScene(String),
    /// Save a screenshot of the window (PNG).
    Screenshot(String),
    /// Do nothing for this many frames.
    WaitFrames(u32),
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
            other => other,
        }
    }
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
pub fn read_script(path: &Path) -> Result<Vec<UiCommand>, ScriptError> {
    let text = std::fs::read_to_string(path).map_err(|source| ScriptError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let commands: Vec<UiCommand> = ron::from_str(&text).map_err(|e| ScriptError::Parse {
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
        let bad = dir.join("bad.ron");
        std::fs::write(&bad, "[\n  SelectObject(\"cube\"),\n  Jump(3),\n]").expect("write");
        let e = read_script(&bad).expect_err("unknown command").to_string();
        assert!(e.contains("bad.ron:3:"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
