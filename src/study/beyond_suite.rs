//! The report's section on the study's experiments beyond the paper (a one-class start,
//! size features): per dataset, how often each object was judged novel beside the paper's
//! experiment A, as a table and a figure.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::bars::{Bars, grouped_bars};
use super::outputs::Outputs;
use super::summary::{CandidateSummary, ExperimentSummary};
use super::svg::{Area, Drawn};
use crate::novelty::experiment::Truth;

/// The experiments of one dataset's rows: the suite's experiment they are shown beside
/// first, then the beyond suite's.
fn rows<'a>(o: &'a Outputs, name: &str) -> Vec<(&'a str, &'a ExperimentSummary)> {
    let base = o.beyond_beside.as_ref().and_then(|b| {
        o.summary
            .datasets
            .get(name)
            .and_then(|d| d.experiments.get_key_value(b))
    });
    let beyond = o.summary.beyond.get(name).into_iter().flatten();
    base.into_iter()
        .chain(beyond)
        .map(|(n, e)| (n.as_str(), e))
        .collect()
}

/// Share of repetitions that judged the object novel, with its 95% interval.
fn novel_share(c: &CandidateSummary) -> (f64, [f64; 2]) {
    match c.truth {
        Truth::Novel => (c.accuracy, c.ci95),
        Truth::Known => (1.0 - c.accuracy, [1.0 - c.ci95[1], 1.0 - c.ci95[0]]),
    }
}

/// The objects in the table's columns: every candidate of the experiments, in name order.
fn objects(rows: &[(&str, &ExperimentSummary)]) -> Vec<String> {
    let mut all: BTreeMap<&String, ()> = BTreeMap::new();
    for (_, e) in rows {
        all.extend(e.candidates.keys().map(|k| (k, ())));
    }
    all.into_keys().cloned().collect()
}

/// The section, for every dataset the study's beyond suite ran on.
pub(super) fn section(m: &mut String, o: &Outputs) {
    if o.summary.beyond.is_empty() {
        return;
    }
    let _ = writeln!(
        m,
        "## Beyond the paper: a one-class start and size features\n"
    );
    let _ = writeln!(
        m,
        "The paper's future work, as experiments beside its experiment {} (`assets/suites/beyond.ron`, at T = {}). With size features (`all+size`: the theme's bounding box after each attempt among the inputs) a small cube can differ from a cube. With one known class the classifier learns a self-supervised pretext task (telling the class's episodes from their transformations; docs/novelty.md) instead of a softmax over one class. Each cell is the share of repetitions that judged the object novel, with its 95% interval; a known class's own batch is judged too. `stackplay novelty --suite beyond` runs them on any dataset.\n",
        o.beyond_beside.as_deref().unwrap_or("-"),
        o.summary.threshold
    );
    for name in o.summary.beyond.keys() {
        table(m, name, &rows(o, name));
    }
}

fn table(m: &mut String, name: &str, rows: &[(&str, &ExperimentSummary)]) {
    let objs = objects(rows);
    let _ = writeln!(
        m,
        "`{name}`, share judged novel:\n\n| exp | known | features | {} |",
        objs.join(" | ")
    );
    let _ = writeln!(m, "|---|---|---|{}", "---|".repeat(objs.len()));
    for (exp, e) in rows {
        let cells: Vec<String> = objs
            .iter()
            .map(|ob| {
                e.candidates.get(ob).map_or_else(
                    || "-".to_owned(),
                    |c| {
                        let (v, ci) = novel_share(c);
                        let truth = if c.truth == Truth::Novel {
                            "novel"
                        } else {
                            "known"
                        };
                        format!("{v:.2} [{:.2}, {:.2}] ({truth})", ci[0], ci[1])
                    },
                )
            })
            .collect();
        let _ = writeln!(
            m,
            "| {exp} | {} | {} | {} |",
            e.known.join(", "),
            e.features.name(),
            cells.join(" | ")
        );
    }
    let _ = writeln!(m);
}

/// Share judged novel per object (groups), one bar per experiment.
pub(super) fn bars(a: &Area, o: &Outputs, name: &str) -> Drawn {
    let rows = rows(o, name);
    let objs = objects(&rows);
    let series = rows
        .iter()
        .map(|(exp, e)| {
            let label = format!("{exp} ({}; {})", e.known.join(", "), e.features.name());
            let values = objs
                .iter()
                .map(|ob| e.candidates.get(ob).map(novel_share))
                .collect();
            (label, values)
        })
        .collect();
    grouped_bars(
        a,
        &Bars {
            title: format!("beyond the paper, {name}"),
            groups: &objs,
            series,
            x_desc: "object",
            y_desc: "share judged novel",
            y_max: 1.45,
        },
    )
}
