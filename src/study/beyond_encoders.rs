//! The report's section on the recurrent encoder (the study's `encoders`): per dataset,
//! each experiment's mean accuracy with the paper's CNN beside each other encoder, and the
//! wall time each took; with its figure.

use std::fmt::Write as _;

use super::bars::{Bars, grouped_bars};
use super::outputs::Outputs;
use super::summary::DatasetSummary;
use super::svg::{Area, Drawn};
use crate::analysis::stats::mean;

/// The encoders of one dataset's columns: the CNN's suite run first, then each other's.
fn columns<'a>(o: &'a Outputs, name: &str) -> Vec<(&'a str, &'a DatasetSummary)> {
    let cnn = o.summary.datasets.get(name).map(|d| ("cnn", d));
    let others = o
        .summary
        .encoders
        .iter()
        .filter_map(|(e, per)| per.get(name).map(|d| (e.as_str(), d)));
    cnn.into_iter().chain(others).collect()
}

/// The datasets the other encoders ran on (all of them, or with `--quick` those the study
/// names in `quick.encoders_on`).
pub(super) fn datasets(o: &Outputs) -> Vec<&str> {
    o.summary
        .datasets
        .keys()
        .filter(|n| o.summary.encoders.values().any(|per| per.contains_key(*n)))
        .map(String::as_str)
        .collect()
}

/// Wall seconds of the stage that ran the suite on `name` with `encoder`.
fn seconds(o: &Outputs, name: &str, encoder: &str) -> Option<f64> {
    let stage = match encoder {
        "cnn" => format!("novelty {name}"),
        e => format!("novelty {name} ({e})"),
    };
    o.summary
        .stage_seconds
        .iter()
        .find(|(s, _)| *s == stage)
        .map(|(_, t)| *t)
}

/// The section, for every dataset of the study.
pub(super) fn section(m: &mut String, o: &Outputs) {
    if o.summary.encoders.is_empty() {
        return;
    }
    let _ = writeln!(m, "## Beyond the paper: a recurrent encoder\n");
    let _ = writeln!(
        m,
        "The paper's future work: \"a recurrent approach that could consume variable-sized inputs\". The suite again with a GRU over each episode's attempts, of its true length (no padding), its last state the embedding, trained with the CNN's objective (`--encoder gru`; docs/novelty.md). Mean accuracy over {} with 95% intervals, at T = {}; the seconds are the wall time of the dataset's whole suite with that encoder:\n",
        o.suite.file.scored.join(", "),
        o.summary.threshold
    );
    let on = datasets(o);
    let left: Vec<&str> = o
        .summary
        .datasets
        .keys()
        .map(String::as_str)
        .filter(|n| !on.contains(n))
        .collect();
    if !left.is_empty() {
        let _ = writeln!(
            m,
            "With `--quick` it runs on {} alone; `stackplay paper` without `--quick` adds {}.\n",
            on.join(", "),
            left.join(", ")
        );
    }
    for name in on {
        table(m, o, name);
    }
}

fn table(m: &mut String, o: &Outputs, name: &str) {
    let cols = columns(o, name);
    let heads: Vec<&str> = cols.iter().map(|c| c.0).collect();
    let _ = writeln!(m, "`{name}`:\n\n| exp | {} |", heads.join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(cols.len()));
    for exp in cols[0].1.experiments.keys() {
        let cells: Vec<String> = cols
            .iter()
            .map(|(_, d)| {
                d.experiments.get(exp).map_or_else(
                    || "-".to_owned(),
                    |e| {
                        let ci = e.ci95;
                        format!("{:.2} [{:.2}, {:.2}]", e.mean_accuracy, ci[0], ci[1])
                    },
                )
            })
            .collect();
        let _ = writeln!(m, "| {exp} | {} |", cells.join(" | "));
    }
    let means: Vec<String> = cols
        .iter()
        .map(|(_, d)| {
            let v: Vec<f64> = d.experiments.values().map(|e| e.mean_accuracy).collect();
            format!("{:.2}", mean(&v))
        })
        .collect();
    let _ = writeln!(m, "| mean | {} |", means.join(" | "));
    let secs: Vec<String> = cols
        .iter()
        .map(|(e, _)| seconds(o, name, e).map_or_else(|| "-".to_owned(), |s| format!("{s:.0} s")))
        .collect();
    let _ = writeln!(m, "| wall time | {} |\n", secs.join(" | "));
}

/// Mean accuracy of every experiment with each encoder, grouped by experiment.
pub(super) fn bars(a: &Area, o: &Outputs, name: &str) -> Drawn {
    let cols = columns(o, name);
    let exps: Vec<String> = cols
        .first()
        .map(|c| c.1.experiments.keys().cloned().collect())
        .unwrap_or_default();
    let series = cols
        .iter()
        .map(|(encoder, d)| {
            let values = exps
                .iter()
                .map(|x| d.experiments.get(x).map(|e| (e.mean_accuracy, e.ci95)))
                .collect();
            ((*encoder).to_owned(), values)
        })
        .collect();
    grouped_bars(
        a,
        &Bars {
            title: format!("encoders, {name}"),
            groups: &exps,
            series,
            x_desc: "experiment",
            y_desc: "mean accuracy",
            y_max: 1.3,
        },
    )
}
