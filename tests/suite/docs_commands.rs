//! Every `stackplay ...` command in a shell code block of README.md and docs/*.md parses
//! with the program's own argument parser: each is run with `--help` appended, which clap
//! answers only once every argument before it parsed (an unknown command or flag, or a
//! value out of its range, exits 2). A renamed flag or a removed command fails here.

use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every page of docs/.
fn pages() -> Vec<PathBuf> {
    let mut pages = vec![root().join("README.md")];
    let docs = std::fs::read_dir(root().join("docs")).expect("docs/");
    let mut found: Vec<PathBuf> = docs
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    found.sort();
    pages.extend(found);
    pages
}

/// The lines of the shell code blocks (```sh, ```bash or ``` with no language) of `text`,
/// with backslash continuations joined.
fn shell_lines(text: &str) -> Vec<String> {
    let mut lines = Vec::new();
    // (inside a fence, and the fence is a shell block)
    let (mut fenced, mut shell) = (false, false);
    let mut pending = String::new();
    for line in text.lines() {
        let t = line.trim_start();
        if let Some(lang) = t.strip_prefix("```") {
            fenced = !fenced;
            shell = fenced && matches!(lang.trim(), "" | "sh" | "bash" | "shell");
            continue;
        }
        if !shell {
            continue;
        }
        match line.strip_suffix('\\') {
            Some(head) => pending.push_str(head),
            None => {
                pending.push_str(line);
                lines.push(std::mem::take(&mut pending));
            }
        }
    }
    lines
}

/// The words of one shell command, quotes removed, stopping at a comment; a `$VAR` stands
/// for a path.
fn words(segment: &str) -> Vec<String> {
    let (mut out, mut word, mut quote) = (Vec::new(), String::new(), None::<char>);
    let mut started = false;
    for c in segment.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), c) => word.push(c),
            (None, '"' | '\'') => (quote, started) = (Some(c), true),
            (None, '#') if !started => break,
            (None, c) if c.is_whitespace() => {
                if started {
                    out.push(std::mem::take(&mut word));
                }
                started = false;
            }
            (None, c) => (word, started) = (word + &c.to_string(), true),
        }
    }
    if started {
        out.push(word);
    }
    out.into_iter()
        .map(|w| {
            if w.starts_with('$') {
                "/tmp/x".to_owned()
            } else {
                w
            }
        })
        .collect()
}

/// The arguments of the stackplay command in `segment`, if it runs one: `stackplay ...`,
/// `target/release/stackplay ...`, `cargo run --release -- ...`, after `xvfb-run` and
/// `sudo` options or `VAR=value` settings.
fn stackplay_args(segment: &str) -> Option<Vec<String>> {
    let w = words(segment);
    let mut i = 0;
    while i < w.len() {
        let word = w[i].as_str();
        if word == "stackplay" || word.ends_with("/stackplay") {
            return Some(w[i + 1..].to_vec());
        }
        if word == "cargo" {
            let rest = &w[i + 1..];
            if rest.first().is_some_and(|r| r == "run") {
                let after = rest.iter().position(|r| r == "--");
                return Some(after.map_or_else(Vec::new, |k| rest[k + 1..].to_vec()));
            }
            return None;
        }
        let prefix = word == "xvfb-run" || word == "sudo" || word == "time";
        let option = word.starts_with('-') && i > 0;
        let setting = word.contains('=') && !word.starts_with('-');
        let option_value = i > 0 && w[i - 1] == "-s";
        if !(prefix || option || setting || option_value) {
            return None;
        }
        i += 1;
    }
    None
}

/// Every stackplay command in the docs, with where it stands.
fn documented_commands() -> Vec<(String, Vec<String>)> {
    let mut found = Vec::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).expect("read");
        let name = page
            .strip_prefix(root())
            .unwrap_or(&page)
            .display()
            .to_string();
        for line in shell_lines(&text) {
            for segment in line.split([';', '|']).flat_map(|s| s.split("&&")) {
                if let Some(args) = stackplay_args(segment) {
                    found.push((format!("{name}: {}", line.trim()), args));
                }
            }
        }
    }
    found
}

#[test]
fn the_word_splitter_reads_quotes_comments_variables_and_only_shell_blocks() {
    let page = "```bibtex\n@x{stackplay is}\n```\n\ntext\n\n```sh\nstackplay run \\\n  --object cube\n```\n";
    assert_eq!(shell_lines(page), ["stackplay run   --object cube"]);
    assert_eq!(
        words(r#"stackplay paper --voxsim "$STACKPLAY_VOXSIM"   # the logs"#),
        ["stackplay", "paper", "--voxsim", "/tmp/x"]
    );
    assert_eq!(
        stackplay_args(r#"xvfb-run -a -s "-screen 0 1280x800x24" stackplay gui --seed 1"#),
        Some(vec!["gui".to_owned(), "--seed".to_owned(), "1".to_owned()])
    );
    assert_eq!(
        stackplay_args("cargo run --release -- bench sim"),
        Some(vec!["bench".to_owned(), "sim".to_owned()])
    );
    assert_eq!(stackplay_args("pip install stackplay"), None);
    assert_eq!(stackplay_args("cargo test --release"), None);
}

#[test]
fn every_stackplay_command_in_the_docs_parses() {
    let commands = documented_commands();
    assert!(
        commands.len() > 40,
        "only {} commands found",
        commands.len()
    );
    let bad: Vec<String> = commands
        .iter()
        .filter_map(|(place, args)| {
            let mut with_help: Vec<&str> = args.iter().map(String::as_str).collect();
            with_help.push("--help");
            let o = crate::common::stackplay(&with_help);
            let err = String::from_utf8_lossy(&o.stderr);
            let first = err.lines().next().unwrap_or("").to_owned();
            (!o.status.success()).then(|| format!("{place}\n    {first}"))
        })
        .collect();
    assert!(
        bad.is_empty(),
        "commands that do not parse:\n{}",
        bad.join("\n")
    );
}

#[test]
fn a_command_with_a_removed_flag_is_caught() {
    let o = crate::common::stackplay(&["train", "--no-such-flag", "--help"]);
    assert_eq!(o.status.code(), Some(2));
}
