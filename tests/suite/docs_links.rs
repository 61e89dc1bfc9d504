//! The documentation a newcomer reads holds together: every relative link and image in
//! README.md and docs/ names a file of the repository, and nothing the project ships
//! points outside the checkout (the VoxSim logs come from `STACKPLAY_VOXSIM` only).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The markdown files a reader follows: README.md and every page under docs/.
fn pages() -> Vec<PathBuf> {
    let mut v = vec![root().join("README.md")];
    for e in std::fs::read_dir(root().join("docs")).expect("docs/") {
        let p = e.expect("a docs/ entry").path();
        if p.extension().is_some_and(|x| x == "md") {
            v.push(p);
        }
    }
    v.sort();
    v
}

/// The targets of `[text](target)`, `![alt](target)` and `<img src="target">` in `text`.
fn targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, _) in text.match_indices("](") {
        let rest = &text[i + 2..];
        if let Some(end) = rest.find(')') {
            out.push(rest[..end].trim().to_owned());
        }
    }
    for (i, _) in text.match_indices("src=\"") {
        let rest = &text[i + 5..];
        if let Some(end) = rest.find('"') {
            out.push(rest[..end].to_owned());
        }
    }
    out
}

/// Whether `target` leaves the repository's files: a web address, a mail link, an anchor.
fn external(target: &str) -> bool {
    target.starts_with('#') || target.contains("://") || target.starts_with("mailto:")
}

/// The relative links of `page` that name no file, as "page: target".
fn broken(page: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(page).expect("a page");
    let dir = page.parent().expect("a folder");
    targets(&text)
        .into_iter()
        .filter(|t| !external(t))
        .filter(|t| {
            let file = t.split('#').next().unwrap_or(t);
            let file = file.split_whitespace().next().unwrap_or(file);
            !dir.join(file).exists()
        })
        .map(|t| format!("{}: {t}", page.display()))
        .collect()
}

#[test]
fn the_link_finder_finds_links_images_and_html_images() {
    let t = targets("see [a](docs/a.md#x), ![p](p.png) and <img src=\"q.svg\" width=3>");
    assert_eq!(t, ["docs/a.md#x", "p.png", "q.svg"]);
    assert!(external("https://rerun.io") && external("#tests") && !external("docs/a.md"));
}

#[test]
fn every_relative_link_and_image_in_the_readme_and_docs_resolves() {
    let pages = pages();
    assert!(pages.len() >= 9, "README.md and the docs/ pages: {pages:?}");
    let broken: Vec<String> = pages.iter().flat_map(|p| broken(p)).collect();
    assert!(
        broken.is_empty(),
        "links to nothing:\n{}",
        broken.join("\n")
    );
}

/// Every file under `dir`, recursively.
fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("a folder") {
        let p = e.expect("an entry").path();
        if p.is_dir() {
            files(&p, out);
        } else {
            out.push(p);
        }
    }
}

#[test]
fn nothing_the_project_ships_names_a_folder_beside_the_checkout() {
    // spelt in parts, so that this file does not name them itself
    let forbidden = [["..", "/shared"].concat(), ["DESIGN", ".md"].concat()];
    let mut all = vec![root().join("README.md")];
    for d in ["src", "tests", "docs", "scenes", "studies", "assets"] {
        files(&root().join(d), &mut all);
    }
    let text_files = all.iter().filter(|p| {
        p.extension()
            .is_some_and(|x| ["rs", "md", "ron", "wgsl", "toml"].iter().any(|e| x == *e))
    });
    let named: Vec<String> = text_files
        .filter_map(|p| {
            let text = std::fs::read_to_string(p).expect("a text file");
            let hit = forbidden.iter().find(|f| text.contains(f.as_str()))?;
            Some(format!("{}: {hit}", p.display()))
        })
        .collect();
    assert!(
        named.is_empty(),
        "outside paths named:\n{}",
        named.join("\n")
    );
}
