//! `stackplay gui` (and `stackplay` alone): opens the workbench window.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

/// Arguments of `stackplay gui`.
#[derive(Debug, Args, Default)]
pub struct GuiArgs {
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Theme object to start with [default: the scene's first theme].
    #[arg(long)]
    object: Option<String>,
    /// Seed of the session's episodes.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run these commands in order (a RON list, e.g. `[SelectObject("cube"), ClickAction(500.0, 500.0), Quit]`).
    #[arg(long, value_name = "FILE.ron")]
    script: Option<PathBuf>,
    /// Write frame times and this session's attempts here at exit (JSON).
    #[arg(long, value_name = "FILE.json")]
    stats: Option<PathBuf>,
    /// Window size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x800")]
    size: String,
    /// Draw the 3D view at this fraction of the window's resolution, 0.25-1 [default: 1]: a
    /// software renderer (Mesa's lavapipe) pays per pixel, so 0.5 costs about a quarter.
    #[arg(long, value_name = "S")]
    render_scale: Option<f32>,
    #[command(flatten)]
    rerun: super::RerunArgs,
}

fn size(s: &str) -> Result<(u32, u32)> {
    if s.is_empty() {
        return Ok((1280, 800));
    }
    let parse = || {
        let (w, h) = s.split_once('x')?;
        Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
    };
    parse()
        .filter(|&(w, h): &(u32, u32)| w >= 320 && h >= 240)
        .ok_or_else(|| anyhow::anyhow!("--size {s}: expected WIDTHxHEIGHT, at least 320x240"))
}

#[cfg(feature = "gui")]
fn render_scale(s: Option<f32>) -> Result<stackplay::gui::resolution::RenderScale> {
    use stackplay::gui::resolution::RenderScale;
    s.map_or(Ok(RenderScale::default()), |s| {
        RenderScale::new(s).map_err(|_| {
            anyhow::anyhow!(
                "--render-scale {s}: expected a number from {} to 1",
                RenderScale::MIN
            )
        })
    })
}

/// Opens the workbench.
#[cfg(feature = "gui")]
pub fn gui(args: GuiArgs) -> Result<std::process::ExitCode> {
    let scene = stackplay::scene::Scene::load(&super::scene_path(args.scene.as_deref()))?;
    if let Some(o) = &args.object {
        scene.theme(o)?;
    }
    let script = match &args.script {
        Some(p) => stackplay::command::read_script(p)?,
        None => Vec::new(),
    };
    let recorder = args.rerun.open("stackplay gui")?;
    let hooks = stackplay::recording::hooks(recorder.as_ref(), stackplay::recording::Context::Run);
    let options = stackplay::gui::GuiOptions {
        scene,
        object: args.object,
        seed: args.seed,
        script,
        stats: args.stats,
        size: size(&args.size)?,
        render_scale: render_scale(args.render_scale)?,
        hooks,
    };
    match stackplay::gui::run(options) {
        Ok(()) => {
            super::finish_recording(recorder)?;
            Ok(std::process::ExitCode::SUCCESS)
        }
        Err(e @ stackplay::gui::GuiError::NoDisplay) => {
            eprintln!("error: {e}");
            Ok(std::process::ExitCode::from(2))
        }
        Err(e) => Err(e.into()),
    }
}

/// Built without the window.
#[cfg(not(feature = "gui"))]
pub fn gui(args: GuiArgs) -> Result<std::process::ExitCode> {
    size(&args.size)?;
    eprintln!(
        "error: this stackplay was built without the window (cargo feature `gui`); the headless commands are all here: see `stackplay --help`"
    );
    Ok(std::process::ExitCode::from(2))
}
