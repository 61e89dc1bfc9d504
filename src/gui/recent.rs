//! The policy and dataset directories a person may want next in a form: those under the
//! working directory (three levels down), the most recently written first.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use bevy_egui::egui;

/// How deep below the starting directory directories are looked at.
const DEPTH: usize = 3;
/// How many are offered.
const SHOWN: usize = 10;
/// The most directory entries one scan looks at (a menu must not wait on a large tree).
const BUDGET: usize = 2000;
/// How long a scan is kept while the menu stays open (directories written meanwhile show up).
const FRESH: Duration = Duration::from_secs(3);

/// Directories holding `marker` below `root` (three levels down, nearer levels first),
/// newest `marker` first, at most `limit`. Hidden directories, `target` (cargo's build
/// folder) and symbolic links are not entered, and a scan stops after 2000 entries.
pub fn find(root: &Path, marker: &str, limit: usize) -> Vec<PathBuf> {
    let mut found: Vec<(SystemTime, PathBuf)> = Vec::new();
    let mut queue = VecDeque::from([(root.to_path_buf(), DEPTH)]);
    let mut budget = BUDGET;
    while let Some((dir, depth)) = queue.pop_front() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            if budget == 0 {
                queue.clear();
                break;
            }
            budget -= 1;
            let name = entry.file_name();
            let name = name.to_string_lossy();
            let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
            if name.starts_with('.') || name == "target" || !is_dir {
                continue;
            }
            let path = entry.path();
            match std::fs::metadata(path.join(marker)).and_then(|m| m.modified()) {
                Ok(written) => found.push((written, path)),
                Err(_) if depth > 1 => queue.push_back((path, depth - 1)),
                Err(_) => {}
            }
        }
    }
    found.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    found.into_iter().take(limit).map(|(_, p)| p).collect()
}

/// The recent directories of one kind, looked for again when a form asks after a while.
#[derive(Debug, Clone)]
pub struct Recent {
    marker: &'static str,
    found: Vec<String>,
    scanned: Option<Instant>,
}

impl Recent {
    /// Directories holding `marker` (a policy's `policy.json`, a dataset's manifest).
    pub fn new(marker: &'static str) -> Self {
        Self {
            marker,
            found: Vec::new(),
            scanned: None,
        }
    }

    /// Those under the working directory, as paths relative to it, newest first.
    pub fn paths(&mut self) -> &[String] {
        if self.scanned.is_none_or(|t| t.elapsed() > FRESH) {
            let root = Path::new(".");
            self.found = find(root, self.marker, SHOWN)
                .into_iter()
                .map(|p| p.strip_prefix(root).unwrap_or(&p).display().to_string())
                .collect();
            self.scanned = Some(Instant::now());
        }
        &self.found
    }
}

/// A "recent" menu beside a path field: choosing one puts it in `path`. The directories
/// are looked for only while the menu is open.
pub fn combo(ui: &mut egui::Ui, id: &str, recent: &mut Recent, path: &mut String) {
    egui::ComboBox::from_id_salt(id)
        .selected_text("recent")
        .show_ui(ui, |ui| {
            let paths = recent.paths();
            if paths.is_empty() {
                ui.label("none under the working directory");
            }
            for p in paths {
                ui.selectable_value(path, p.clone(), p);
            }
        })
        .response
        .on_hover_text("directories under the working directory, the last written first");
}

#[cfg(test)]
mod tests {
    use super::*;

    fn marked(dir: &Path, age_s: u64) {
        std::fs::create_dir_all(dir).expect("dir");
        let f = std::fs::File::create(dir.join("policy.json")).expect("marker");
        f.set_modified(SystemTime::now() - Duration::from_secs(age_s))
            .expect("mtime");
    }

    #[test]
    fn finds_marked_directories_newest_first_and_skips_build_and_hidden_folders() {
        let root = std::env::temp_dir().join(format!("stackplay-recent-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        marked(&root.join("policies/old"), 300);
        marked(&root.join("policies/new"), 10);
        marked(&root.join("recordings/runs/mid"), 100);
        marked(&root.join("a/b/c/too-deep"), 1);
        marked(&root.join("target/release/p"), 1);
        marked(&root.join(".hidden/p"), 1);
        std::fs::create_dir_all(root.join("policies/empty")).expect("dir");
        let found = find(&root, "policy.json", 10);
        let rel: Vec<String> = found
            .iter()
            .map(|p| {
                p.strip_prefix(&root)
                    .expect("below root")
                    .display()
                    .to_string()
            })
            .collect();
        assert_eq!(rel, ["policies/new", "recordings/runs/mid", "policies/old"]);
        assert_eq!(find(&root, "policy.json", 2).len(), 2);
        // Unmarked directories beside them (60, within a scan's budget) change nothing.
        for i in 0..30 {
            std::fs::create_dir_all(root.join(format!("aaa/{i}/{i}"))).expect("dir");
        }
        assert_eq!(find(&root, "policy.json", 10).len(), 3);
        assert!(find(&root, "manifest.json", 10).is_empty());
        let _ = std::fs::remove_dir_all(&root);
    }
}
