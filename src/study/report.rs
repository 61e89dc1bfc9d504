//! `report.md`: every table of the study, the paper's numbers beside ours where the paper
//! gives them, a sentence on where they agree, and the figures.

use std::fmt::Write as _;
use std::path::Path;

use super::figures::Figure;
use super::outputs::Outputs;
use super::plan::PairTable;
use super::summary::DatasetSummary;
use crate::analysis::stats::mean;

/// Cells of ours and the paper's count as agreeing within this difference (the notebooks'
/// own accuracies move by about 0.2 from run to run).
pub const AGREE_WITHIN: f64 = 0.2;

/// What a report asks its readers to cite (CITATION.cff and the README hold the same).
pub const CITE: &str = "Cite the study as: Krishnaswamy, N. & Ghaffari, S. (2022). Exploiting Embodied Simulation to Detect Novel Object Classes Through Interaction. *Proceedings of the Annual Meeting of the Cognitive Science Society*, 44 (arXiv:2204.08107); and stackplay as its `CITATION.cff` says.";

/// The report as Markdown, with links to `figures`.
pub fn markdown(o: &Outputs, figures: &[Figure]) -> String {
    let s = &o.summary;
    let mut m = String::new();
    let _ = writeln!(
        m,
        "# stackplay paper: the study of Krishnaswamy & Ghaffari (2022) on our physics\n"
    );
    let _ = writeln!(m, "{CITE}\n");
    let _ = writeln!(
        m,
        "Seed {}, {} novelty repetitions, threshold T = {}, classifiers trained {}{}; {:.0} s in all. Every number is in `summary.json`.\n",
        s.seed,
        s.reps,
        s.threshold,
        match s.until_loss {
            Some(l) => format!(
                "until their mean loss reaches {l} (at most {} epochs; imported VoxSim logs train every epoch, as the notebooks did)",
                s.epochs
            ),
            None => format!("{} epochs", s.epochs),
        },
        if s.quick {
            ", reduced sizes (`--quick`)"
        } else {
            ""
        },
        s.seconds
    );
    let stages: Vec<String> = s
        .stage_seconds
        .iter()
        .map(|(n, t)| format!("{n} {t:.0} s"))
        .collect();
    let _ = writeln!(m, "Stages: {}.\n", stages.join(", "));
    policies(&mut m, o);
    figure(&mut m, figures, "training.svg");
    let _ = writeln!(m, "## Evaluation\n");
    for (name, d) in &s.datasets {
        let eps: Vec<String> = d.episodes.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(
            m,
            "`{name}` ({}): episodes per object: {}.\n",
            d.source,
            eps.join(", ")
        );
        figure(&mut m, figures, &format!("evaluation-{name}.svg"));
    }
    cca(&mut m, o, figures);
    let _ = writeln!(m, "## Novelty detection, experiments A-H\n");
    for (name, d) in &s.datasets {
        novelty(&mut m, name, d, &o.suite.file.scored);
        for f in ["novelty", "confusion", "embeddings", "threshold"] {
            figure(&mut m, figures, &format!("{f}-{name}.svg"));
        }
    }
    findings(&mut m, o);
    super::beyond::section(&mut m, o);
    for name in s.datasets.keys() {
        figure(&mut m, figures, &format!("rules-{name}.svg"));
    }
    super::beyond::curriculum_section(&mut m, o);
    super::beyond_suite::section(&mut m, o);
    for name in o.summary.beyond.keys() {
        figure(&mut m, figures, &format!("beyond-{name}.svg"));
    }
    super::beyond_encoders::section(&mut m, o);
    for name in o
        .summary
        .datasets
        .keys()
        .filter(|_| !o.summary.encoders.is_empty())
    {
        figure(&mut m, figures, &format!("encoders-{name}.svg"));
    }
    fingerprints(&mut m, o);
    m
}

fn figure(m: &mut String, figures: &[Figure], file: &str) {
    if let Some(f) = figures.iter().find(|f| f.file.ends_with(file)) {
        let _ = writeln!(m, "![{}]({})\n\n*{}*\n", f.caption, f.file, f.caption);
    }
}

fn policies(m: &mut String, o: &Outputs) {
    let _ = writeln!(m, "## Policies\n");
    let _ = writeln!(
        m,
        "| policy | scene | preset | steps | mean reward, last 20 training episodes | mean abs action error | stacked (check) |\n|---|---|---|---|---|---|---|"
    );
    for (n, p) in &o.summary.policies {
        let scene = Path::new(&p.scene)
            .file_name()
            .map_or_else(|| p.scene.clone(), |f| f.to_string_lossy().into_owned());
        let _ = writeln!(
            m,
            "| {n} | {scene} | {} | {} | {:.1} | {:.1} | {:.2} |",
            p.preset, p.steps, p.final_mean_reward, p.mean_abs_action_error, p.stacked_fraction
        );
    }
    m.push('\n');
}

fn table(m: &mut String, t: &PairTable, beside: Option<&PairTable>) {
    let _ = writeln!(m, "| | {} |", t.objects.join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(t.objects.len()));
    for (a, row) in t.objects.iter().zip(&t.first) {
        let cells: Vec<String> = t
            .objects
            .iter()
            .zip(row)
            .map(|(b, v)| match beside.and_then(|p| p.get(a, b)) {
                Some(p) => format!("{v:.3} ({p:.3})"),
                None => format!("{v:.3}"),
            })
            .collect();
        let _ = writeln!(m, "| {a} | {} |", cells.join(" | "));
    }
    m.push('\n');
}

/// The other object most correlated with `a` in `t`.
fn closest(t: &PairTable, a: &str) -> Option<String> {
    t.objects
        .iter()
        .filter(|b| b.as_str() != a)
        .filter_map(|b| t.get(a, b).map(|v| (b, v)))
        .max_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(b, _)| b.clone())
}

fn cca(m: &mut String, o: &Outputs, figures: &[Figure]) {
    let s = &o.summary;
    let _ = writeln!(m, "## Canonical correlation between objects (Table 1)\n");
    let _ = writeln!(
        m,
        "Our average over the datasets of our policies, with the paper's Table 1 in brackets:\n"
    );
    table(m, &s.cca_average, Some(&s.cca_paper));
    let mut agree = Vec::new();
    let mut differ = Vec::new();
    for a in &s.cca_average.objects {
        if let (Some(ours), Some(theirs)) = (closest(&s.cca_average, a), closest(&s.cca_paper, a)) {
            if ours == theirs {
                agree.push(format!("{a} (closest to {ours})"));
            } else {
                differ.push(format!(
                    "{a} (ours closest to {ours}, the paper's to {theirs})"
                ));
            }
        }
    }
    let _ = writeln!(
        m,
        "Each object's most correlated partner agrees with the paper's for {} of {}: {}.{}\n",
        agree.len(),
        agree.len() + differ.len(),
        if agree.is_empty() {
            "none".to_owned()
        } else {
            agree.join(", ")
        },
        if differ.is_empty() {
            String::new()
        } else {
            format!(" It differs for {}.", differ.join(", "))
        }
    );
    for (name, d) in &s.datasets {
        let _ = writeln!(m, "`{name}`:\n");
        table(m, &d.cca, None);
        figure(m, figures, &format!("cca-{name}.svg"));
    }
    figure(m, figures, "cca-average.svg");
    figure(m, figures, "cca-paper.svg");
}

fn novelty(m: &mut String, name: &str, d: &DatasetSummary, scored: &[String]) {
    let protocol = format!("{:?}", d.protocol).to_lowercase();
    let _ = writeln!(
        m,
        "### `{name}` ({}, protocol {protocol})\n\nAccuracy per candidate (the notebooks' on VoxSim 122521 in brackets; `known:` where the object is a known class, judged against itself):\n",
        d.source
    );
    let objects = scored.to_vec();
    let _ = writeln!(
        m,
        "| exp | known | features | {} | mean (notebook) | 95% CI | dev-test | epochs | degenerate |",
        objects.join(" | ")
    );
    let _ = writeln!(
        m,
        "|---|---|---|{}---|---|---|---|---|",
        "---|".repeat(objects.len())
    );
    let (mut within, mut cells, mut off) = (0, 0, Vec::new());
    for (exp, e) in &d.experiments {
        let row: Vec<String> = objects
            .iter()
            .map(|o| match e.candidates.get(o) {
                Some(c) if e.known.contains(o) => format!("known: {:.1}", c.accuracy),
                Some(c) => match c.notebook {
                    Some(nb) => {
                        cells += 1;
                        if (c.accuracy - nb).abs() <= AGREE_WITHIN {
                            within += 1;
                        } else {
                            off.push(format!("{exp} {o} ({:.1} against {nb:.1})", c.accuracy));
                        }
                        format!("{:.1} ({nb:.1})", c.accuracy)
                    }
                    None => format!("{:.1}", c.accuracy),
                },
                None => "-".to_owned(),
            })
            .collect();
        let nb = e
            .notebook_mean
            .map_or("-".to_owned(), |v| format!("{v:.2}"));
        let _ = writeln!(
            m,
            "| {exp} | {} | {} | {} | {:.2} ({nb}) | [{:.2}, {:.2}] | {:.3} | {:.0} | {} |",
            e.known.join(", "),
            e.features.name(),
            row.join(" | "),
            e.mean_accuracy,
            e.ci95[0],
            e.ci95[1],
            e.dev_accuracy,
            mean(
                &e.epochs_per_rep
                    .iter()
                    .map(|&n| n as f64)
                    .collect::<Vec<_>>()
            ),
            e.degenerate.join(", ")
        );
    }
    let _ = writeln!(
        m,
        "\n{within} of {cells} candidate cells are within {AGREE_WITHIN} of the notebooks' result on the VoxSim logs{}.\n",
        if off.is_empty() {
            String::new()
        } else {
            format!("; they differ at {}", off.join(", "))
        }
    );
    ood(m, d);
}

fn ood(m: &mut String, d: &DatasetSummary) {
    let scores: Vec<String> = d
        .experiments
        .values()
        .next()
        .map(|e| e.ood.keys().cloned().collect())
        .unwrap_or_default();
    let _ = writeln!(m, "Standard OOD scores, AUROC / FPR at 95% TPR:\n");
    let _ = writeln!(m, "| exp | {} |", scores.join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(scores.len()));
    let f = |v: Option<f64>| v.map_or("-".to_owned(), |x| format!("{x:.2}"));
    for (exp, e) in &d.experiments {
        let row: Vec<String> = scores
            .iter()
            .map(|k| {
                e.ood
                    .get(k)
                    .map_or("-".to_owned(), |v| format!("{} / {}", f(v[0]), f(v[1])))
            })
            .collect();
        let _ = writeln!(m, "| {exp} | {} |", row.join(" | "));
    }
    m.push('\n');
}

fn findings(m: &mut String, o: &Outputs) {
    let s = &o.summary;
    let _ = writeln!(m, "## The paper's findings on our physics\n");
    let _ = writeln!(
        m,
        "Each finding holds when it holds on every dataset of the study's `findings_on`; the last column shows it on each dataset.\n"
    );
    let _ = writeln!(m, "| finding | holds | per dataset |\n|---|---|---|");
    for (k, v) in &s.findings {
        let per: Vec<String> = s.findings_per_dataset.get(k).map_or_else(Vec::new, |p| {
            p.iter().map(|(d, b)| format!("{d}: {b}")).collect()
        });
        let _ = writeln!(m, "| {k} | {v} | {} |", per.join(", "));
    }
    m.push('\n');
    let _ = writeln!(m, "## How much hangs on T\n");
    for (name, per) in &s.threshold_sweep {
        let means = super::summary::sweep_means(per);
        let best = super::summary::sweep_best(per);
        let good: Vec<f64> = best.map_or_else(Vec::new, |(_, b)| {
            means
                .iter()
                .filter(|x| x.1 >= b - 0.05)
                .map(|x| x.0)
                .collect()
        });
        if let (Some((bt, bv)), Some(lo), Some(hi)) = (best, good.first(), good.last()) {
            let _ = writeln!(
                m,
                "`{name}`: the mean accuracy over the experiments is highest ({bv:.2}) at T = {bt}, and within 0.05 of that for T from {lo} to {hi}.\n"
            );
        }
    }
}

fn fingerprints(m: &mut String, o: &Outputs) {
    let s = &o.summary;
    if s.fingerprints.is_empty() {
        return;
    }
    let _ = writeln!(m, "## Behavioural fingerprint against the VoxSim logs\n");
    for (name, fp) in &s.fingerprints {
        let _ = writeln!(
            m,
            "`{name}` against `{}` (first attempt stacked / fell / missed; VoxSim's in brackets):\n",
            o.voxsim.as_deref().unwrap_or("voxsim")
        );
        let _ = writeln!(
            m,
            "| object | episodes per 1000 | first attempt | success | KS max / mean |\n|---|---|---|---|---|"
        );
        for (obj, f) in &fp.objects {
            let r = fp
                .matched
                .as_ref()
                .and_then(|mm| mm.get(obj))
                .and_then(|rn| fp.reference.as_ref().and_then(|r| r.get(rn)));
            let d = fp.distance.as_ref().and_then(|d| d.get(obj));
            let fa = |x: &crate::analysis::fingerprint::ObjectFingerprint| {
                format!(
                    "{:.2} / {:.2} / {:.2}",
                    x.first_attempt.stacked, x.first_attempt.fell, x.first_attempt.missed
                )
            };
            let _ = writeln!(
                m,
                "| {obj} | {:.0} ({}) | {} ({}) | {:.2} ({}) | {} |",
                f.episodes_per_1000,
                r.map_or("-".to_owned(), |r| format!("{:.0}", r.episodes_per_1000)),
                fa(f),
                r.map_or("-".to_owned(), fa),
                f.episode_success,
                r.map_or("-".to_owned(), |r| format!("{:.2}", r.episode_success)),
                d.map_or("-".to_owned(), |d| format!(
                    "{:.2} / {:.2}",
                    d.ks_max, d.ks_mean
                ))
            );
        }
        m.push('\n');
    }
}
