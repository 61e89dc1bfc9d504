//! Both VoxSim log layouts: the 2021 files of the paper and the later files BabyVW's
//! `StackingAgent.WriteOutSample` writes (a header; start, mid and end poses; rewards in
//! three columns the header does not name).

use std::path::Path;

use stackplay::dataset::Dataset;

use crate::common::{ok, s, stackplay, tmp_dir};

/// WriteOutSample's header for a two-object scene with height and centre of gravity.
fn later_header(observations: usize) -> String {
    let mut names = vec![
        "Episode #",
        "Theme",
        "Dest",
        "Theme Start Loc X",
        "Theme Start Loc Y",
        "Theme Start Loc Z",
        "Theme Start Rot X",
        "Theme Start Rot Y",
        "Theme Start Rot Z",
        "Theme Start Theta",
        "Action[0]",
        "Action[1]",
        "Theme Mid Loc X",
        "Theme Mid Loc Y",
        "Theme Mid Loc Z",
        "Theme Mid Rot X",
        "Theme Mid Rot Y",
        "Theme Mid Rot Z",
        "Theme Mid Theta",
        "Theme End Loc X",
        "Theme End Loc Y",
        "Theme End Loc Z",
        "Theme End Rot X",
        "Theme End Rot Y",
        "Theme End Rot Z",
        "Theme End Theta",
        "Jitter X",
        "Jitter Y",
        "Jitter Z",
        "Theme Center X",
        "Theme Center Loc Y",
        "Theme Center Loc Z",
        "Theme Size X",
        "Theme Size Y",
        "Theme Size Z",
    ]
    .into_iter()
    .map(str::to_owned)
    .collect::<Vec<_>>();
    names.extend((0..observations).map(|i| format!("Observation[{i}]")));
    names.join(",")
}

/// A row as WriteOutSample writes it: ids, then every other column `column + 0.25 + ep`,
/// and the three reward columns after the observations.
fn later_row(episode: u32, theme: u32, observations: usize) -> String {
    let mut v = vec![episode.to_string(), theme.to_string(), "0".to_owned()];
    v.extend(
        (3..35 + observations + 3).map(|c| format!("{}", c as f64 + 0.25 + f64::from(episode))),
    );
    v.join(",")
}

fn write_logs(dir: &Path, egg_text: &str) {
    std::fs::create_dir_all(dir).expect("dir");
    // The 2021 layout beside it: 28 numbers, no header.
    let cube: Vec<String> = (0..2)
        .map(|ep| {
            let mut v = vec![ep.to_string(), "0".into(), "0".into()];
            v.extend((3..28).map(|c| format!("{c}.5")));
            v.join(",")
        })
        .collect();
    std::fs::write(dir.join("P-2cubes.csv"), cube.join("\n")).expect("cube");
    std::fs::write(dir.join("P-cube_egg-stochastic10-noreset.csv"), egg_text).expect("egg");
}

#[test]
fn a_later_babyvw_log_imports_column_for_column_and_exports_back() {
    let d = tmp_dir("later-log");
    let logs = d.join("logs");
    let egg = [
        later_header(3),
        later_row(0, 5, 3),
        later_row(0, 5, 3),
        later_row(1, 5, 3),
    ];
    write_logs(&logs, &egg.join("\n"));
    let ds_dir = d.join("ds");
    ok(&[
        "import-voxsim",
        s(&logs),
        "--prefix",
        "P",
        "--out",
        s(&ds_dir),
    ]);
    let ds = Dataset::load(&ds_dir).expect("dataset");
    assert_eq!(ds.object_names(), ["cube", "egg"]);
    let cube = ds.object("cube").expect("cube");
    assert_eq!((cube.records.len(), cube.records[1].tilt_before), (2, 6.5));
    let rows = &ds.object("egg").expect("egg").records;
    assert_eq!(rows.len(), 3);
    let r = rows[2];
    // Episode 1's values are its column numbers + 1.25, read by the header's names.
    let at = |c: usize| c as f64 + 1.25;
    assert_eq!((r.episode, r.theme_type, r.dest_type), (1, 5, 0));
    assert_eq!(r.rot_before, [at(6), at(7), at(8)], "Theme Start Rot");
    assert_eq!(r.tilt_before, at(9), "Theme Start Theta");
    assert_eq!(r.action, [at(10), at(11)]);
    assert_eq!(r.rot_after, [at(22), at(23), at(24)], "Theme End Rot");
    assert_eq!(r.tilt_after, at(25), "Theme End Theta");
    assert_eq!(r.jitter, [at(26), at(27), at(28)]);
    assert_eq!(r.centre_after, [at(29), at(30), at(31)], "Theme Center");
    assert_eq!(r.bbox_size, [at(32), at(33), at(34)], "Theme Size");
    assert_eq!(r.observation, [at(35), at(36), at(37)]);
    assert_eq!(
        [r.reward, r.cum_reward, r.cum_mean_reward],
        [at(38), at(39), at(40)]
    );
    // Exported in the later layout and imported again: the same records.
    let back = d.join("back");
    ok(&[
        "export-voxsim",
        "--dataset",
        s(&ds_dir),
        "--prefix",
        "Q",
        "--out",
        s(&back),
        "--layout",
        "later",
    ]);
    let text = std::fs::read_to_string(back.join("Q-cube_egg.csv")).expect("exported");
    assert!(text.starts_with(&later_header(3)), "{}", &text[..80]);
    assert_eq!(text.lines().nth(1).map(|l| l.split(',').count()), Some(41));
    let again = d.join("again");
    ok(&[
        "import-voxsim",
        s(&back),
        "--prefix",
        "Q",
        "--out",
        s(&again),
    ]);
    assert_eq!(Dataset::load(&again).expect("again").objects, ds.objects);
}

#[test]
fn a_file_in_neither_layout_or_too_wide_an_observation_is_one_line() {
    let cases = [
        (
            "Episode,Theme,Dest\n0,5,0".to_owned(),
            "neither VoxSim layout",
        ),
        (
            [later_header(5), later_row(0, 5, 5)].join("\n"),
            "observe 5 components",
        ),
        (
            [later_header(3), later_row(0, 5, 2)].join("\n"),
            "expected 41",
        ),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let d = tmp_dir(&format!("bad-log-{i}"));
        write_logs(&d.join("logs"), text);
        let out = d.join("ds");
        let o = stackplay(&[
            "import-voxsim",
            s(&d.join("logs")),
            "--prefix",
            "P",
            "--out",
            s(&out),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(expect),
            "{expect}: {err}"
        );
        assert!(err.contains("P-cube_egg-stochastic10-noreset.csv"), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!out.exists(), "a failed import wrote {}", out.display());
    }
}
