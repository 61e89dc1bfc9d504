//! The workbench in a real window under Xvfb with Mesa's software Vulkan, driven by a
//! script: no mouse, no screen coordinates, the same attempt cycle as headless.
#![cfg(feature = "gui")]

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common;
use common::{ok, s};

use crate::common::tmp_dir as tmp;

/// A copy of the paper's scene whose destination is a magenta cube (`marker`).
fn marker_scene(dir: &Path) -> PathBuf {
    marker_copy(dir, "scenes/paper.ron")
}

/// A copy of `scene` (a path in the checkout) whose destination is a magenta cube.
fn marker_copy(dir: &Path, scene: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let objects = dir.join("objects");
    std::fs::create_dir_all(&objects).expect("objects dir");
    for e in std::fs::read_dir(root.join("assets/objects")).expect("objects") {
        let p = e.expect("entry").path();
        std::fs::copy(&p, objects.join(p.file_name().expect("name"))).expect("copy");
    }
    let cube = std::fs::read_to_string(root.join("assets/objects/cube.ron")).expect("cube");
    let marker = cube
        .replace("pred: \"cube\"", "pred: \"marker\"")
        .replace("type_id: 0", "type_id: 99")
        .replace("colour: (0.85, 0.35, 0.25)", "colour: (1.0, 0.0, 1.0)");
    assert!(
        marker.contains("(1.0, 0.0, 1.0)"),
        "the cube's colour line moved"
    );
    std::fs::write(objects.join("marker.ron"), marker).expect("marker");
    let scene = std::fs::read_to_string(root.join(scene))
        .expect("scene")
        .replace(
            "objects_dir: \"../assets/objects\"",
            "objects_dir: \"objects\"",
        )
        .replace("destination: \"cube\"", "destination: \"marker\"");
    let path = dir.join("marker.ron");
    std::fs::write(&path, scene).expect("scene");
    path
}

fn gui(dir: &Path, script: &str, extra: &[&str]) -> (serde_json::Value, String) {
    gui_on(dir, &marker_scene(dir), script, extra)
}

/// The window on `scene`, run by `script`: its stats and its standard error.
fn gui_on(dir: &Path, scene: &Path, script: &str, extra: &[&str]) -> (serde_json::Value, String) {
    let script_path = dir.join("script.ron");
    std::fs::write(&script_path, script).expect("script");
    let stats = dir.join("stats.json");
    let o = Command::new("xvfb-run")
        // tall enough for a window made larger with --size
        .args(["-a", "-s", "-screen 0 1280x1100x24"])
        .arg(env!("CARGO_BIN_EXE_stackplay"))
        .args(["gui", "--scene"])
        .arg(scene)
        .arg("--script")
        .arg(&script_path)
        .arg("--stats")
        .arg(&stats)
        .args(extra)
        .output()
        .expect("xvfb-run (apt-get install xvfb mesa-vulkan-drivers libvulkan1)");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "the window failed: {err}");
    let text = std::fs::read_to_string(&stats).expect("stats file");
    (serde_json::from_str(&text).expect("stats JSON"), err)
}

/// Pixels of `png` that are `like`, and how many distinct colours it has.
fn pixels_like(png: &Path, like: impl Fn([u8; 3]) -> bool) -> (usize, usize) {
    let mut n = 0;
    let mut colours = std::collections::BTreeSet::new();
    for px in rgb_rows(png).into_iter().flatten() {
        if like(px) {
            n += 1;
        }
        colours.insert(px.map(|c| c / 16));
    }
    (n, colours.len())
}

/// Magenta under any light: red and blue alike and well above green.
fn magenta([r, g, b]: [u8; 3]) -> bool {
    r > 60 && b > 60 && r.abs_diff(b) < 50 && u16::from(g) * 3 < u16::from(r.min(b))
}

#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn a_person_clicks_stacks_misses_and_the_window_shows_the_scene() {
    let dir = tmp("play");
    let (stats, err) = gui(
        &dir,
        r#"[
            SelectObject("cube"),
            ClickAction(500.0, 500.0),
            ClickAction(800.0, 500.0),
            ClickScreen(1000.0, 2.0),
            ClickScreen(640.0, 400.0),
            Screenshot("shot.png"),
            FastForward(true),
            PlayPolicy("random"),
            WaitFrames(40),
            SelectObject("sphere"),
            WaitFrames(40),
            StopPolicy,
            WaitFrames(5),
            SaveAttempts("play"),
            SaveScene("mine.ron"),
            Quit,
        ]"#,
        &[],
    );
    let all = stats["attempts"].as_array().expect("attempts");
    let person: Vec<_> = all.iter().filter(|a| a["by"] == "person").collect();
    assert_eq!(
        person.len(),
        3,
        "three clicks on the scene, one on the sky: {stats}\n{err}"
    );
    let outcome = |i: usize| person[i]["outcome"].as_str().unwrap_or("");
    assert_eq!((outcome(0), outcome(1)), ("stacked", "missed"), "{stats}");
    assert!(person.iter().all(|a| a["object"] == "cube"));
    assert_eq!(person[0]["reward"], 1000.0);
    assert_eq!(person[0]["action"], serde_json::json!([500.0, 500.0]));
    // The click at the window's centre went through the ray cast: the camera looks at the
    // ground between the theme's home and the destination, so it aims short of the cube.
    let ray = person[2]["action"].as_array().expect("action");
    let x = ray[0].as_f64().unwrap_or(f64::NAN);
    assert!(
        (0.0..450.0).contains(&x),
        "the centre click aimed at {ray:?}"
    );
    assert_eq!(outcome(2), "missed", "{stats}");
    let scripted = all.iter().filter(|a| a["by"] == "scripted").count();
    assert!(
        scripted > 10,
        "the random policy played in fast-forward: {scripted}"
    );
    assert!(stats["frames"].as_u64().unwrap_or(0) > 10);
    assert!(stats["frame_ms_p95"].as_f64().unwrap_or(0.0) > 0.0);
    let (magenta, colours) = pixels_like(&dir.join("shot.png"), magenta);
    assert!(
        colours > 20,
        "the screenshot is nearly blank ({colours} colours)"
    );
    assert!(
        magenta > 300,
        "the destination's magenta is missing ({magenta} pixels)"
    );
    // The session's play is a dataset like the agent's: it loads and goes through `cca`.
    let ds = stackplay::dataset::Dataset::load(&dir.join("play")).expect("dataset");
    let names: Vec<&str> = ds.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["cube", "sphere"]);
    assert_eq!(
        ds.objects.iter().map(|o| o.records.len()).sum::<usize>(),
        all.len()
    );
    let cca = Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(["cca", "--json", "--dataset"])
        .arg(dir.join("play"))
        .output()
        .expect("cca");
    assert!(
        cca.status.success(),
        "{}",
        String::from_utf8_lossy(&cca.stderr)
    );
    let table: serde_json::Value = serde_json::from_slice(&cca.stdout).expect("cca JSON");
    assert_eq!(
        table["objects"],
        serde_json::json!(["cube", "sphere"]),
        "{table}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The pixels of `png` as rows of RGB.
fn rgb_rows(png: &Path) -> Vec<Vec<[u8; 3]>> {
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(png).expect("png"),
    ));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png data");
    let channels = info.color_type.samples();
    buf[..info.buffer_size()]
        .chunks_exact(info.width as usize * channels)
        .map(|row| {
            row.chunks_exact(channels)
                .map(|p| [p[0], p[1], p[2]])
                .collect()
        })
        .collect()
}

/// The box (first row, first and last column) of the pixels that are `like`.
fn box_of(rows: &[Vec<[u8; 3]>], like: impl Fn([u8; 3]) -> bool) -> Option<(usize, usize, usize)> {
    let hits = || {
        rows.iter().enumerate().flat_map(|(y, r)| {
            r.iter()
                .enumerate()
                .filter(|(_, p)| like(**p))
                .map(move |(x, _)| (y, x))
        })
    };
    let top = hits().map(|(y, _)| y).min()?;
    let left = hits().map(|(_, x)| x).min()?;
    let right = hits().map(|(_, x)| x).max()?;
    Some((top, left, right))
}

/// How many pixels that are `like` lie above row `top` between columns `left` and `right`.
fn count_above(
    rows: &[Vec<[u8; 3]>],
    like: impl Fn([u8; 3]) -> bool,
    (top, left, right): (usize, usize, usize),
) -> usize {
    rows[..top]
        .iter()
        .map(|r| r[left..=right].iter().filter(|p| like(**p)).count())
        .sum()
}

/// The cube's terracotta under any light: red well above green and blue.
fn terracotta([r, g, b]: [u8; 3]) -> bool {
    r > 80
        && u16::from(g) * 3 < u16::from(r) * 2
        && u16::from(b) * 2 < u16::from(r)
        && !magenta([r, g, b])
}

#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn a_tower_scene_draws_every_cube_and_clicks_build_on_the_top() {
    let dir = tmp("tower");
    let scene = marker_copy(&dir, "scenes/tower3.ron");
    let (stats, err) = gui_on(
        &dir,
        &scene,
        r#"[
            SelectObject("cube"),
            Screenshot("before.png"),
            ClickAction(500.0, 500.0),
            ClickAction(520.0, 500.0),
            Screenshot("tower.png"),
            Quit,
        ]"#,
        &[],
    );
    let all = stats["attempts"].as_array().expect("attempts");
    let person: Vec<_> = all.iter().filter(|a| a["by"] == "person").collect();
    assert_eq!(person.len(), 2, "{stats}\n{err}");
    for (a, reward) in person.iter().zip([1000.0, 1800.0]) {
        assert_eq!(a["outcome"], "stacked", "{stats}");
        assert_eq!(a["reward"], reward, "{stats}");
    }
    // Two cubes stand on the magenta destination: the cube's colour fills the column above
    // its top, where before the clicks (the cubes waiting on the ground beside it) none was.
    let (tower, before) = (
        rgb_rows(&dir.join("tower.png")),
        rgb_rows(&dir.join("before.png")),
    );
    let column = box_of(&tower, magenta).expect("the destination is drawn");
    let above = count_above(&tower, terracotta, column);
    let was = count_above(&before, terracotta, column);
    eprintln!("tower: {above} cube pixels above the destination, {was} before");
    assert!(
        above > 10_000 && was < 500,
        "{above} cube pixels above the destination's top, {was} before the tower"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn at_half_resolution_the_view_shows_the_scene_and_clicks_land_where_they_did() {
    // the clicks wait for the panels' layout to settle (egui's animations run on wall
    // time, so on a loaded machine the first frames' view rectangle can still move)
    let script = r#"[
        SelectObject("cube"),
        WaitFrames(30),
        ClickScreen(640.0, 400.0),
        ClickScreen(900.0, 430.0),
        ClickScreen(700.0, 300.0),
        Screenshot("view.png"),
        RenderScale(2.0),
        Quit,
    ]"#;
    let run = |scale: &str| {
        let dir = tmp(&format!("scale-{scale}"));
        let (stats, err) = gui(&dir, script, &["--render-scale", scale]);
        // a scale out of range is refused with a hint: the one given stays
        assert_eq!(stats["render_scale"].as_f64(), scale.parse().ok(), "{err}");
        let (magenta, colours) = pixels_like(&dir.join("view.png"), magenta);
        let _ = std::fs::remove_dir_all(&dir);
        let attempts: Vec<(String, f64, f64)> = stats["attempts"]
            .as_array()
            .expect("attempts")
            .iter()
            .map(|a| {
                let xy = |i: usize| a["action"][i].as_f64().unwrap_or(f64::NAN);
                (a["outcome"].to_string(), xy(0), xy(1))
            })
            .collect();
        (attempts, magenta, colours)
    };
    let (full, _, _) = run("1");
    let (half, magenta, colours) = run("0.5");
    assert!(full.len() >= 2, "the clicks hit the scene: {full:?}");
    // the same rays at either resolution, within the viewport's rounding to whole pixels
    // (about 7 action units a pixel here)
    assert_eq!(full.len(), half.len(), "{full:?} against {half:?}");
    for (f, h) in full.iter().zip(&half) {
        let close = (f.1 - h.1).abs() < 5.0 && (f.2 - h.2).abs() < 5.0;
        assert!(
            f.0 == h.0 && close,
            "{f:?} at full resolution, {h:?} at half"
        );
    }
    assert!(
        colours > 20,
        "the half-resolution view is nearly blank ({colours} colours)"
    );
    assert!(
        magenta > 300,
        "the destination's magenta is missing at half resolution ({magenta} pixels)"
    );
}

#[test]
fn a_render_scale_out_of_range_is_one_line_before_any_window() {
    let o = stackplay_without_display(&["gui", "--render-scale", "0.1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--render-scale 0.1") && err.lines().count() == 1,
        "{err}"
    );
}

fn stackplay_without_display(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run stackplay")
}

#[test]
fn without_a_display_the_workbench_says_so_in_one_line_and_exits_2() {
    for args in [&["gui"][..], &[][..]] {
        let o = stackplay_without_display(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(
            err.contains("xvfb-run") && err.contains("stackplay run"),
            "{err}"
        );
    }
}

#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn without_a_gpu_adapter_the_workbench_says_so_in_one_line_and_exits_2() {
    let dir = tmp("nogpu");
    let script = dir.join("quit.ron");
    std::fs::write(&script, "[Quit]").expect("script");
    let o = Command::new("xvfb-run")
        .arg("-a")
        .arg(env!("CARGO_BIN_EXE_stackplay"))
        .args(["gui", "--script", script.to_str().expect("utf8")])
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .output()
        .expect("xvfb-run");
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    let ours: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("error: cannot open"))
        .collect();
    assert_eq!(ours.len(), 1, "{err}");
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_malformed_script_is_one_line_naming_its_line_before_any_window() {
    let dir = tmp("badscript");
    let script = dir.join("bad.ron");
    std::fs::write(
        &script,
        "[\n  SelectObject(\"cube\"),\n  ClickAction(500.0),\n  Quit,\n]",
    )
    .expect("script");
    let o = stackplay_without_display(&["gui", "--script", script.to_str().expect("utf8")]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("bad.ron:3:"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Pixels of `png` within 24 of `rgb` in every channel: a plot's own line colour.
fn line_pixels(png: &Path, rgb: [u8; 3]) -> usize {
    pixels_like(png, |px| {
        px.iter().zip(rgb).all(|(a, b)| a.abs_diff(b) <= 24)
    })
    .0
}

/// Every file of directory `a` has the same bytes in `b`, and `b` has no others.
fn same_files(a: &Path, b: &Path) {
    let names = |d: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(d)
            .unwrap_or_else(|e| panic!("{}: {e}", d.display()))
            .map(|e| e.expect("entry").file_name())
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(a), names(b), "{} and {}", a.display(), b.display());
    for n in names(a) {
        let (x, y) = (a.join(&n), b.join(&n));
        assert!(
            std::fs::read(&x).expect("read") == std::fs::read(&y).expect("read"),
            "{} differs from {}",
            x.display(),
            y.display()
        );
    }
}

fn job_statuses(stats: &serde_json::Value) -> Vec<(String, String)> {
    stats["jobs"]
        .as_array()
        .expect("jobs in the stats")
        .iter()
        .map(|j| {
            assert!(j["seconds"].as_f64().is_some_and(|s| s > 0.0), "{j}");
            (
                j["kind"].as_str().unwrap_or("").to_owned(),
                j["status"].as_str().unwrap_or("").to_owned(),
            )
        })
        .collect()
}

fn pair(kind: &str, status: &str) -> (String, String) {
    (kind.to_owned(), status.to_owned())
}

#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn the_panels_train_and_evaluate_leaving_the_bytes_the_cli_leaves() {
    let dir = tmp("jobs");
    let (stats, err) = gui(
        &dir,
        r#"[
            OpenPanel("training"),
            Train(preset: "accurate", algo: "td3", steps: 300, seed: 0, out: "policy"),
            WaitJob,
            Screenshot("training.png"),
            Evaluate(policy: "policy", objects: ["cube", "sphere"], steps: 100, seed: 0, out: "eval"),
            WaitJob,
            Screenshot("evaluation.png"),
            Quit,
        ]"#,
        &[],
    );
    assert_eq!(
        job_statuses(&stats),
        [pair("train", "finished"), pair("evaluate", "finished")],
        "{stats}\n{err}"
    );
    let scene = dir.join("marker.ron");
    let cli_policy = dir.join("cli-policy");
    ok(&[
        "train",
        "--scene",
        s(&scene),
        "--preset",
        "accurate",
        "--steps",
        "300",
        "--seed",
        "0",
        "--quiet",
        "--out",
        s(&cli_policy),
    ]);
    let weights = |d: &Path| std::fs::read(d.join("weights.safetensors")).expect("weights");
    assert!(
        weights(&dir.join("policy")) == weights(&cli_policy),
        "the panel's training gave other weights than `stackplay train`"
    );
    let policy = dir.join("policy");
    let cli_eval = dir.join("cli-eval");
    ok(&[
        "eval",
        "--scene",
        s(&scene),
        "--policy",
        s(&policy),
        "--objects",
        "cube,sphere",
        "--steps",
        "100",
        "--quiet",
        "--out",
        s(&cli_eval),
    ]);
    same_files(&dir.join("eval"), &cli_eval);
    let ds = stackplay::dataset::Dataset::load(&dir.join("eval")).expect("dataset");
    assert_eq!(ds.object_names(), ["cube", "sphere"]);
    assert!(ds.objects.iter().all(|o| o.records.len() == 100));
    let train_line = line_pixels(&dir.join("training.png"), [255, 140, 0]);
    assert!(
        train_line > 200,
        "the training curve's orange line is missing ({train_line} pixels)"
    );
    let eval_line = line_pixels(&dir.join("evaluation.png"), [0, 200, 255]);
    assert!(
        eval_line > 200,
        "the evaluation curves' cyan line is missing ({eval_line} pixels)"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[cfg_attr(
    stackplay_window_tests,
    ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"
)]
#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs the VoxSim logs (STACKPLAY_VOXSIM) and a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1)"
)]
fn the_novelty_panel_detects_novelty_and_a_stopped_job_leaves_no_files() {
    let voxsim = common::voxsim_logs();
    let dir = tmp("novelty");
    let script = format!(
        r#"[
            ImportVoxsim(dir: {voxsim:?}, prefix: "122521", out: "voxsim"),
            Novelty(dataset: "voxsim", known: ["cube", "sphere"], features: "all", reps: 1,
                    threshold: 25.0, protocol: "reference", seed: 0, out: "novelty"),
            WaitJob,
            Screenshot("novelty.png"),
            Novelty(dataset: "voxsim", known: ["cube", "sphere"], reps: 5, out: "stopped"),
            Train(preset: "accurate", steps: 100, out: "refused"),
            WaitFrames(10),
            StopJob,
            Train(preset: "accurate", steps: 100000, seed: 0, out: "checkpoint"),
            WaitTrainSteps(50),
            StopJob,
            Quit,
        ]"#
    );
    let (stats, err) = gui(&dir, &script, &[]);
    assert_eq!(
        job_statuses(&stats),
        [
            pair("novelty", "finished"),
            pair("novelty", "stopped"),
            pair("train", "stopped")
        ],
        "a second job while one runs is refused, not queued: {stats}\n{err}"
    );
    assert!(
        !dir.join("stopped").exists(),
        "a stopped novelty run wrote files"
    );
    assert!(!dir.join("refused").exists(), "a refused training ran");
    let meta: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.join("checkpoint/policy.json"))
            .expect("a stopped training leaves a checkpoint"),
    )
    .expect("policy.json");
    let steps = meta["steps"].as_u64().expect("steps");
    assert!(
        steps > 0 && steps < 100_000,
        "the checkpoint is at step {steps}"
    );
    let json = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("experiment.json")).expect("experiment.json"))
            .expect("JSON")
    };
    let r = json(&dir.join("novelty"));
    for (object, truth) in [
        ("cylinder", "novel"),
        ("capsule", "novel"),
        ("small_cube", "known"),
    ] {
        assert_eq!(r["candidates"][object]["truth"], truth, "{object}: {r}");
    }
    let cli = dir.join("cli-novelty");
    let dataset = dir.join("voxsim");
    ok(&[
        "novelty",
        "--dataset",
        s(&dataset),
        "--known",
        "cube,sphere",
        "--reps",
        "1",
        "--protocol",
        "reference",
        "--quiet",
        "--out",
        s(&cli),
    ]);
    assert_eq!(
        r["candidates"],
        json(&cli)["candidates"],
        "the panel and `stackplay novelty` disagree"
    );
    let threshold = line_pixels(&dir.join("novelty.png"), [160, 32, 240]);
    assert!(
        threshold > 200,
        "the strip plot's threshold line is missing ({threshold} pixels)"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A dataset of the centred policy's episodes: two start classes and two candidates (the
/// small cube of a known kind), written where a script finds it.
fn curriculum_dataset(dir: &Path) -> PathBuf {
    use stackplay::dataset::{Dataset, Provenance};
    let sc = common::paper_scene();
    let objects = vec![
        common::centred_object(&sc, "cube", 60, 3),
        common::centred_object(&sc, "sphere", 60, 3),
        common::centred_object(&sc, "cylinder", 30, 5),
        common::centred_object(&sc, "small_cube", 30, 5),
    ];
    let path = dir.join("ds");
    Dataset::new(Provenance::default(), objects)
        .expect("dataset")
        .write(&path)
        .expect("write the dataset");
    path
}

#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn the_curriculum_tab_shows_every_stage_and_writes_what_the_cli_writes() {
    let dir = tmp("curriculum");
    let dataset = curriculum_dataset(&dir);
    let script = r#"[
        Curriculum(dataset: "ds", start: ["cube", "sphere"], order: "cylinder,small_cube",
                   reps: 2, epochs: 20, seed: 4, out: "panel"),
        WaitJob,
        Screenshot("curriculum.png"),
        Quit,
    ]"#;
    let (stats, err) = gui(&dir, script, &["--size", "1280x1100"]);
    assert_eq!(
        job_statuses(&stats),
        [pair("curriculum", "finished")],
        "{stats}\n{err}"
    );
    let cli = dir.join("cli");
    ok(&[
        "curriculum",
        "--dataset",
        s(&dataset),
        "--start",
        "cube,sphere",
        "--order",
        "cylinder,small_cube",
        "--reps",
        "2",
        "--epochs",
        "20",
        "--seed",
        "4",
        "--quiet",
        "--out",
        s(&cli),
    ]);
    let read = |d: &Path| std::fs::read(d.join("curriculum.json")).expect("curriculum.json");
    assert_eq!(
        read(&dir.join("panel")),
        read(&cli),
        "the curriculum tab and `stackplay curriculum` wrote different results"
    );
    let png = dir.join("curriculum.png");
    // the held-out accuracy over the stages, on every class and on the start classes
    for (what, rgb) in [
        ("every class", [230, 160, 0]),
        ("start classes", [0, 150, 130]),
    ] {
        let n = line_pixels(&png, rgb);
        assert!(
            n > 200,
            "the held-out line of {what} is missing ({n} pixels)"
        );
    }
    // the last stage's scatter: the sphere's filled points beside its legend entry (~30)
    let sphere = line_pixels(&png, [44, 160, 44]);
    assert!(
        sphere > 100,
        "the stage's embeddings are missing ({sphere} sphere pixels)"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
