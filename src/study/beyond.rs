//! The report's "Beyond the paper" section: every experiment's classifiers judged by each
//! decision rule at a threshold calibrated on the known classes alone, beside the paper's
//! fixed T, and the calibrated T of D against the threshold sweep's best; with its figure.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::bars::{Bars, grouped_bars};
use super::outputs::Outputs;
use super::summary::{DatasetSummary, ExperimentSummary};
use super::svg::{Area, Drawn};
use crate::analysis::stats::mean;
use crate::novelty::rule::DecisionRule;

/// A column: its heading, and what it reads from an experiment's summary (mean accuracy
/// and interval).
type Column = (
    String,
    Box<dyn Fn(&ExperimentSummary) -> Option<(f64, [f64; 2])>>,
);

/// The columns of the section's table and figure: D at the study's fixed T, then every
/// rule at its calibrated T.
fn columns(fixed_t: f64) -> Vec<Column> {
    let mut cols: Vec<Column> = vec![(
        format!("D, T = {fixed_t}"),
        Box::new(|e: &ExperimentSummary| Some((e.mean_accuracy, e.ci95))),
    )];
    for rule in DecisionRule::ALL {
        let label = match rule {
            DecisionRule::Paper => "D, calibrated".to_owned(),
            r => format!("{r}, calibrated"),
        };
        cols.push((
            label,
            Box::new(move |e: &ExperimentSummary| {
                e.rules.get(rule.name()).map(|r| (r.mean_accuracy, r.ci95))
            }),
        ));
    }
    cols
}

/// The section, for every dataset of the study.
pub(super) fn section(m: &mut String, o: &Outputs) {
    let s = &o.summary;
    let alpha = s
        .datasets
        .values()
        .flat_map(|d| d.experiments.values())
        .flat_map(|e| e.rules.values())
        .map(|r| r.alpha)
        .next();
    let Some(alpha) = alpha else {
        return;
    };
    let _ = writeln!(
        m,
        "## Beyond the paper: decision rules and a calibrated threshold\n"
    );
    let _ = writeln!(
        m,
        "Each experiment's classifiers also judge every candidate by four standard OOD statistics of its batch (mean Mahalanobis distance, kNN distance, energy, minus the maximum softmax probability), and by D, each against a threshold calibrated on the known classes alone: the smallest T that at most {alpha} of the pseudo-batches drawn from the known classes exceed (D: a random half of a known class's batch against the other half; the scores: a known class's dev-test episodes drawn with replacement). No candidate enters a calibration. `stackplay novelty --rule R --threshold auto:{alpha}` runs any of them. Mean accuracy over {} with 95% intervals:\n",
        o.suite.file.scored.join(", ")
    );
    for (name, d) in &s.datasets {
        table(m, name, d, s.threshold);
        calibrated_t(m, name, d, s.threshold, s.threshold_sweep.get(name));
    }
}

fn table(m: &mut String, name: &str, d: &DatasetSummary, fixed_t: f64) {
    let cols = columns(fixed_t);
    let heads: Vec<&str> = cols.iter().map(|c| c.0.as_str()).collect();
    let _ = writeln!(m, "`{name}`:\n\n| exp | {} |", heads.join(" | "));
    let _ = writeln!(m, "|---|{}", "---|".repeat(cols.len()));
    for (exp, e) in &d.experiments {
        let cells: Vec<String> = cols
            .iter()
            .map(|(_, get)| {
                get(e).map_or_else(
                    || "-".to_owned(),
                    |(a, ci)| format!("{a:.2} [{:.2}, {:.2}]", ci[0], ci[1]),
                )
            })
            .collect();
        let _ = writeln!(m, "| {exp} | {} |", cells.join(" | "));
    }
    let means: Vec<String> = cols
        .iter()
        .map(|(_, get)| {
            let v: Vec<f64> = d
                .experiments
                .values()
                .filter_map(|e| get(e).map(|x| x.0))
                .collect();
            format!("{:.2}", mean(&v))
        })
        .collect();
    let _ = writeln!(m, "| mean | {} |\n", means.join(" | "));
}

/// The calibrated T of D over the experiments, beside the fixed T and the sweep's best.
fn calibrated_t(
    m: &mut String,
    name: &str,
    d: &DatasetSummary,
    fixed_t: f64,
    sweep: Option<&BTreeMap<String, Vec<[f64; 2]>>>,
) {
    let ts: Vec<Option<f64>> = d
        .experiments
        .values()
        .filter_map(|e| e.rules.get(DecisionRule::Paper.name()).map(|r| r.threshold))
        .collect();
    let finite: Vec<f64> = ts.iter().flatten().copied().collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let best = sweep.and_then(super::summary::sweep_best);
    let mut line = format!("`{name}`: the calibrated T of D (mean over repetitions) ");
    if finite.is_empty() {
        line.push_str("was infinite in every experiment");
    } else {
        let _ = write!(line, "ranges from {lo:.1} to {hi:.1} over the experiments");
        if finite.len() < ts.len() {
            let _ = write!(line, " ({} infinite)", ts.len() - finite.len());
        }
    }
    let _ = write!(line, "; the paper's T is {fixed_t}");
    if let Some((bt, bv)) = best {
        let _ = write!(
            line,
            ", and the sweep's best T {bt} (mean accuracy {bv:.2})"
        );
    }
    let _ = writeln!(m, "{line}.\n");
}

/// Mean accuracy of every experiment under each column, grouped by experiment.
pub(super) fn rule_bars(a: &Area, d: &DatasetSummary, fixed_t: f64, name: &str) -> Drawn {
    let exps: Vec<String> = d.experiments.keys().cloned().collect();
    let series = columns(fixed_t)
        .into_iter()
        .map(|(label, get)| (label, d.experiments.values().map(&get).collect()))
        .collect();
    grouped_bars(
        a,
        &Bars {
            title: format!("decision rules, {name}"),
            groups: &exps,
            series,
            x_desc: "experiment",
            y_desc: "mean accuracy",
            y_max: 1.45,
        },
    )
}

/// The curriculum's section: per dataset and strategy, each order's verdicts and the
/// forgetting, and each candidate's accuracy by its place in the order.
pub(super) fn curriculum_section(m: &mut String, o: &Outputs) {
    let s = &o.summary;
    let Some(c) = o
        .study_curriculum
        .as_ref()
        .filter(|_| !s.curricula.is_empty())
    else {
        return;
    };
    let _ = writeln!(m, "## Beyond the paper: a curriculum\n");
    let _ = writeln!(
        m,
        "Starting from {} as known classes, the classifier meets {} in {}. A batch judged novel becomes a class (`finetune`: the head grows by one and training goes on; `retrain`: a fresh network on every class), one judged known joins the class it voted for; then the network trains on the classes as they stand. {} repetitions per order, T = {}; forgetting is the start classes' held-out accuracy lost from the first stage to the last. `stackplay curriculum --start {} --order all` runs it.\n",
        c.start.join(", "),
        c.candidates.join(", "),
        orders_met(s.quick, c),
        s.curricula
            .values()
            .flat_map(|per| per.values())
            .find_map(|orders| orders.first())
            .map_or(0, |o| o.reps),
        s.threshold,
        c.start.join(",")
    );
    for (name, per) in &s.curricula {
        for (strategy, orders) in per {
            orders_table(m, name, strategy, orders);
            by_position(m, &c.candidates, orders);
        }
    }
}

/// Which orders the curriculum met, in words.
fn orders_met(quick: bool, c: &super::plan::CurriculumStudy) -> String {
    match (quick, c.quick_orders) {
        (true, super::plan::QuickOrders::Rotations) => format!(
            "the {} rotations of that list (`--quick`: each met once first and once last; without `--quick`, every order)",
            c.candidates.len()
        ),
        _ => "every order".to_owned(),
    }
}

fn orders_table(
    m: &mut String,
    name: &str,
    strategy: &str,
    orders: &[super::summary::OrderSummary],
) {
    let _ = writeln!(
        m,
        "`{name}`, {strategy}:\n\n| order | verdicts right [95% CI] | every verdict right | per stage, share right | forgetting |\n|---|---|---|---|---|"
    );
    for o in orders {
        let stages: Vec<String> = o
            .stages
            .iter()
            .map(|st| format!("{} {:.1}", st.candidate, st.accuracy))
            .collect();
        let _ = writeln!(
            m,
            "| {} | {:.2} [{:.2}, {:.2}] | {:.1} | {} | {:.2} |",
            o.order.join(" → "),
            o.accuracy,
            o.ci95[0],
            o.ci95[1],
            o.all_right,
            stages.join(", "),
            o.forgetting
        );
    }
    m.push('\n');
}

/// Each candidate's verdict accuracy by its place in the order (mean over the orders that
/// put it there): where order matters, the rows differ across their columns.
fn by_position(m: &mut String, candidates: &[String], orders: &[super::summary::OrderSummary]) {
    let places: Vec<String> = (1..=candidates.len())
        .map(|k| format!("place {k}"))
        .collect();
    let _ = writeln!(
        m,
        "| candidate | {} |\n|---|{}",
        places.join(" | "),
        "---|".repeat(places.len())
    );
    for cand in candidates {
        let cells: Vec<String> = (0..candidates.len())
            .map(|k| {
                let at: Vec<f64> = orders
                    .iter()
                    .filter_map(|o| o.stages.get(k))
                    .filter(|st| &st.candidate == cand)
                    .map(|st| st.accuracy)
                    .collect();
                if at.is_empty() {
                    "-".to_owned()
                } else {
                    format!("{:.2}", mean(&at))
                }
            })
            .collect();
        let _ = writeln!(m, "| {cand} | {} |", cells.join(" | "));
    }
    m.push('\n');
}
