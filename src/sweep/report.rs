//! The merged `report.md`: per combination of the factors' values, the share of training
//! seeds for which each finding holds, each experiment's accuracy with its 95% interval
//! across seeds, the CCA average's mean and spread, and the figures.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::plan::Stage;
use super::summary::{GroupResult, Spread, SweepSummary};
use crate::study::svg::Figure;

/// The report as Markdown, with links to `figures` and the units' summed wall times.
pub fn markdown(
    s: &SweepSummary,
    figures: &[Figure],
    stage_seconds: &BTreeMap<Stage, (usize, f64)>,
) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# stackplay sweep: {}\n", s.sweep);
    let factors: Vec<String> = s
        .factors
        .iter()
        .map(|(k, v)| format!("{k} ({})", v.join(", ")))
        .collect();
    let _ = writeln!(
        m,
        "{} training seeds ({}){}; {}sizes: {} evaluation attempts per object, {} classifier epochs at most. Every number is in `summary.json`; intervals are 95% intervals of the mean across training seeds (Student's t).\n",
        s.seeds.len(),
        s.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        if factors.is_empty() {
            String::new()
        } else {
            format!(" crossed with {}", factors.join(" and "))
        },
        if s.quick { "reduced (`quick`) " } else { "" },
        s.sizes.timesteps,
        s.sizes.epochs,
    );
    let costs: Vec<String> = stage_seconds
        .iter()
        .map(|(st, (n, sec))| format!("{} {n} units, {sec:.0} s", st.name()))
        .collect();
    let _ = writeln!(
        m,
        "Unit wall time summed per stage: {}.\n",
        costs.join("; ")
    );
    findings(&mut m, s);
    for g in &s.groups {
        group(&mut m, g);
    }
    for f in figures {
        let _ = writeln!(m, "![{}]({})\n\n*{}*\n", f.caption, f.file, f.caption);
    }
    m
}

fn label(g: &GroupResult) -> String {
    if g.factors.is_empty() {
        "all points".to_owned()
    } else {
        g.factors
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn findings(m: &mut String, s: &SweepSummary) {
    let _ = writeln!(
        m,
        "## Findings: share of training seeds for which each holds\n"
    );
    let keys: Vec<String> = s
        .groups
        .first()
        .map(|g| g.findings.keys().cloned().collect())
        .unwrap_or_default();
    let _ = writeln!(m, "| | {} |", keys.join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(keys.len()));
    for g in &s.groups {
        let cells: Vec<String> = keys
            .iter()
            .map(|k| {
                let f = g.findings.get(k).copied().unwrap_or(0.0);
                format!("{:.0} of {}", f * g.seeds.len() as f64, g.seeds.len())
            })
            .collect();
        let _ = writeln!(m, "| {} | {} |", label(g), cells.join(" | "));
    }
    let _ = writeln!(m);
}

fn spread(s: &Spread) -> String {
    format!("{:.2} [{:.2}, {:.2}]", s.mean, s.ci95[0], s.ci95[1])
}

fn group(m: &mut String, g: &GroupResult) {
    let _ = writeln!(m, "## {}\n", label(g));
    let errs: Vec<String> = g
        .action_error
        .iter()
        .map(|(k, v)| format!("{k} {}", spread(v)))
        .collect();
    let _ = writeln!(
        m,
        "Mean action error of each policy: {}.\n",
        errs.join(", ")
    );
    for (name, exps) in &g.datasets {
        let cands: Vec<String> = exps
            .values()
            .next()
            .map(|e| e.candidates.keys().cloned().collect())
            .unwrap_or_default();
        let _ = writeln!(
            m,
            "Novelty accuracy on `{name}` (candidates: accuracy of the verdict \"novel\" or \"known\" as the truth is)\n"
        );
        let _ = writeln!(m, "| experiment | mean | {} |", cands.join(" | "));
        let _ = writeln!(m, "|---|---|{}", "---|".repeat(cands.len()));
        for (e, x) in exps {
            let cells: Vec<String> = cands
                .iter()
                .map(|c| {
                    x.candidates.get(c).map_or("-".to_owned(), |v| {
                        format!("{} ({:?})", spread(&v.accuracy), v.truth).to_lowercase()
                    })
                })
                .collect();
            let _ = writeln!(
                m,
                "| {e} | {} | {} |",
                spread(&x.mean_accuracy),
                cells.join(" | ")
            );
        }
        let _ = writeln!(m);
    }
    let t = &g.cca_average;
    let _ = writeln!(
        m,
        "First canonical correlation, average of the datasets: mean ± sd across seeds\n"
    );
    let _ = writeln!(m, "| | {} |", t.objects.join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(t.objects.len()));
    for (i, a) in t.objects.iter().enumerate() {
        let cells: Vec<String> = (0..t.objects.len())
            .map(|j| format!("{:.2} ± {:.2}", t.mean[i][j], t.sd[i][j]))
            .collect();
        let _ = writeln!(m, "| {a} | {} |", cells.join(" | "));
    }
    let _ = writeln!(m);
}
