//! `novelty` (one experiment or a suite, its report) and `bench cnn`.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

use stackplay::bench::classifier::{BenchReport, bench_classifier};
use stackplay::dataset::Dataset;
use stackplay::dataset::encode::FeatureSet;
use stackplay::novelty::experiment::{
    BatchPolicy, DecisionRule, EncoderKind, ExperimentResult, Protocol, ThresholdChoice,
    run_experiments, write_all_outputs,
};
use stackplay::novelty::request::NoveltyRequest;
use stackplay::novelty::suite::Suite;

/// `novelty --dataset <dir> --known a,b ...` or `novelty --dataset <dir> --suite paper`.
#[derive(Debug, Clone, Args)]
pub struct NoveltyArgs {
    /// Dataset directory.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Known classes (object names), comma-separated; `--start` says the same. One class
    /// is enough: it is learnt by a self-supervised pretext task (docs/novelty.md).
    #[arg(
        long,
        alias = "start",
        value_delimiter = ',',
        required_unless_present = "suite"
    )]
    pub known: Vec<String>,
    /// Run a suite instead of one experiment: a name in assets/suites/ (`paper`: the
    /// paper's experiments A-H) or a suite file.
    #[arg(long, conflicts_with = "known")]
    pub suite: Option<String>,
    /// Features: all (19), no-voxml (16) or all+size (22: all and the theme's bounding box).
    #[arg(long, default_value = "all")]
    pub features: FeatureSet,
    /// Repetitions.
    #[arg(long, default_value_t = 10, value_parser = super::count::<usize>(0, stackplay::limits::MAX_REPS_EPOCHS))]
    pub reps: usize,
    /// Threshold T: a number (default 25, the paper's, for `--rule paper`), or auto /
    /// auto:ALPHA to calibrate it on the known classes alone so that at most ALPHA (0.05)
    /// of their held-out batches are judged novel (the default for the other rules).
    #[arg(long, value_name = "T|auto[:ALPHA]")]
    pub threshold: Option<ThresholdChoice>,
    /// What decides a verdict: paper (D against T), or the batch's mean OOD score
    /// (mahalanobis, knn, energy, msp) against its own threshold.
    #[arg(long, default_value = "paper")]
    pub rule: DecisionRule,
    /// robust (the notebooks with a remedy for uniform known classes), reference (the
    /// notebooks exactly) or paper (the paper's text).
    #[arg(long, default_value = Protocol::default().name())]
    pub protocol: Protocol,
    /// The network that encodes the episodes: cnn (the paper's 1D-CNN) or gru (a GRU over
    /// the attempts, of the episode's true length).
    #[arg(long, default_value = "cnn")]
    pub encoder: EncoderKind,
    /// Candidate batches: all episodes, or held-out (episodes unused in training).
    #[arg(long, default_value = "all")]
    pub batch: BatchPolicy,
    /// Seed of the repetitions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Training epochs: the most each repetition trains.
    #[arg(long, default_value_t = 500, value_parser = super::count::<usize>(0, stackplay::limits::MAX_REPS_EPOCHS))]
    pub epochs: usize,
    /// End each repetition's training after the first epoch whose mean loss is at or below
    /// this (default: train all epochs, as the notebooks did).
    #[arg(long, value_name = "LOSS")]
    pub until_loss: Option<f32>,
    /// Threads (0 = all cores).
    #[arg(long, default_value_t = 0, value_parser = super::count::<usize>(0, stackplay::limits::MAX_THREADS))]
    pub threads: usize,
    /// Experiment name (single experiments).
    #[arg(long, default_value = "experiment")]
    pub name: String,
    /// Objects averaged into the mean accuracy (default: all).
    #[arg(long, value_delimiter = ',')]
    pub scored: Vec<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Directory for embeddings CSVs and result JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub rerun: super::RerunArgs,
}

impl NoveltyArgs {
    /// The request these arguments make (the library builds its experiments).
    pub fn request(&self) -> NoveltyRequest {
        NoveltyRequest {
            dataset: self.dataset.clone(),
            known: self.known.clone(),
            suite: self.suite.clone(),
            name: self.name.clone(),
            features: self.features,
            reps: self.reps,
            threshold: self.threshold,
            rule: self.rule,
            protocol: self.protocol,
            encoder: self.encoder,
            batch: self.batch,
            seed: self.seed,
            epochs: self.epochs,
            until_loss: self.until_loss,
            scored: self.scored.clone(),
            threads: self.threads,
            out: self.out.clone(),
            keep_embeddings: self.out.is_some(),
        }
    }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{x:.3}"))
}

fn fmt_d(v: f64) -> String {
    // tiny negative values come from 1 - cos rounding; show them as 0
    let v = if v < 0.0 && v > -1e-6 { 0.0 } else { v };
    if v.is_nan() {
        "undef".to_owned()
    } else if v.is_infinite() {
        "inf".to_owned()
    } else {
        format!("{v:.1}")
    }
}

/// Human-readable report of one experiment.
pub fn format_experiment(r: &ExperimentResult) -> String {
    let mut s = String::new();
    write_header(&mut s, r);
    let w = r
        .candidates
        .iter()
        .map(|c| c.object.len())
        .max()
        .unwrap_or(6)
        .max(6);
    write_candidates(&mut s, r, w);
    write_confusion(&mut s, r, w);
    write_ood(&mut s, r);
    write_rules(&mut s, r);
    s
}

/// Every decision rule at its calibrated threshold, on this experiment's classifiers.
fn write_rules(s: &mut String, r: &ExperimentResult) {
    let alpha = r.rules.first().map_or(0.0, |x| x.calibration.alpha);
    let _ = writeln!(
        s,
        "  decision rules, each at T calibrated on the known classes (auto:{alpha}):"
    );
    for x in &r.rules {
        let ts = &x.calibration.threshold_per_rep;
        let _ = writeln!(
            s,
            "    {:<12} mean accuracy {:.3} [{:.2}, {:.2}]  T mean {}",
            x.rule.name(),
            x.mean_accuracy,
            x.ci95[0],
            x.ci95[1],
            fmt_d(stackplay::analysis::stats::mean(ts))
        );
    }
}

/// What was run, and what the training and the known classes did out of the ordinary.
fn write_header(s: &mut String, r: &ExperimentResult) {
    let _ = writeln!(
        s,
        "experiment {}: known {} | features {} ({}) | {} reps | rule {} | T = {} | protocol {:?} | batch {:?} | seed {}",
        r.name,
        r.known.join(", "),
        r.features.name(),
        r.features.len(),
        r.reps,
        r.rule,
        fmt_threshold(r),
        r.protocol,
        r.batch,
        r.seed
    );
    if r.epochs_per_rep.iter().any(|&e| e != r.epochs) {
        let _ = writeln!(
            s,
            "  epochs trained per repetition (until the loss reached the target; at most {}): {:?}",
            r.epochs, r.epochs_per_rep
        );
    }
    if !r.degenerate.is_empty() {
        let remedy = if r.protocol == Protocol::Robust {
            "the robust remedy applied"
        } else {
            "their verdicts follow from a division by zero; try --protocol robust"
        };
        let _ = writeln!(
            s,
            "  degenerate known classes (no spread or no outliers): {}; {remedy}",
            r.degenerate.join(", ")
        );
    }
}

/// T as the result states it: the fixed number, or the calibration and its values.
fn fmt_threshold(r: &ExperimentResult) -> String {
    match &r.calibration {
        None => r.threshold.to_string(),
        Some(c) => {
            let ts: Vec<String> = c.threshold_per_rep.iter().map(|&t| fmt_d(t)).collect();
            format!(
                "auto:{} (calibrated on the known classes: {})",
                c.alpha,
                ts.join(" ")
            )
        }
    }
}

/// One row per candidate (names `w` wide): truth, accuracy, interval, verdicts and the
/// statistic the rule compared with T (D for the paper's rule).
fn write_candidates(s: &mut String, r: &ExperimentResult, w: usize) {
    let what = match r.rule {
        DecisionRule::Paper => "D".to_owned(),
        rule => format!("mean {rule} score"),
    };
    let _ = writeln!(
        s,
        "  {:w$}  truth  accuracy  95% CI          verdicts    {what} per repetition",
        "object"
    );
    for c in &r.candidates {
        let verdicts: String = c
            .verdicts
            .iter()
            .map(|&v| if v { 'N' } else { '.' })
            .collect();
        let stat = if r.rule == DecisionRule::Paper {
            &c.dissimilarity
        } else {
            &c.statistic
        };
        let ds: Vec<String> = stat.iter().map(|&d| fmt_d(d)).collect();
        let _ = writeln!(
            s,
            "  {:w$}  {:<5}  {:>8.2}  [{:.2}, {:.2}]    {:<10}  {}",
            c.object,
            match c.truth {
                stackplay::novelty::experiment::Truth::Novel => "novel",
                stackplay::novelty::experiment::Truth::Known => "known",
            },
            c.accuracy,
            c.ci95[0],
            c.ci95[1],
            verdicts,
            ds.join(" ")
        );
    }
    let _ = writeln!(
        s,
        "  mean accuracy over {}: {:.3}   (verdicts: N = novel, . = known)",
        r.scored.join(", "),
        r.mean_accuracy
    );
}

/// The dev-test accuracy and the summed confusion matrix.
fn write_confusion(s: &mut String, r: &ExperimentResult, w: usize) {
    let _ = writeln!(
        s,
        "  dev-test accuracy {:.3}; confusion summed over reps (rows true, columns predicted: {}):",
        r.dev_accuracy,
        r.confusion.classes.join(", ")
    );
    for (name, row) in r.confusion.classes.iter().zip(&r.confusion.counts) {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:>5}")).collect();
        let _ = writeln!(s, "    {name:w$} {}", cells.join(""));
    }
}

/// The OOD scores and what they count as positives and negatives.
fn write_ood(s: &mut String, r: &ExperimentResult) {
    let _ = writeln!(s, "  OOD scores (standardized inputs), mean over reps:");
    if r.mahalanobis_identity_reps > 0 {
        let _ = writeln!(
            s,
            "    note: in {} of {} repetitions the embeddings' covariance could not be inverted; mahalanobis is a Euclidean distance there",
            r.mahalanobis_identity_reps, r.reps
        );
    }
    let _ = writeln!(s, "    positives: {}", r.ood_positives);
    let _ = writeln!(s, "    negatives: {}", r.ood_negatives);
    for (name, o) in &r.ood {
        let _ = writeln!(
            s,
            "    {name:<12} AUROC {:>6}  FPR@95%TPR {:>6}",
            fmt_opt(o.auroc),
            fmt_opt(o.fpr95)
        );
    }
}

/// The suite's summary table (one row per experiment, one column per scored object).
pub fn format_suite(results: &[ExperimentResult], suite: &Suite) -> String {
    let mut s = String::new();
    let cols: Vec<String> = results
        .first()
        .map(|r| r.scored.clone())
        .unwrap_or_default();
    let _ = write!(s, "{:<4} {:<36} {:<9}", "exp", "known", "features");
    for c in &cols {
        let _ = write!(s, " {c:>10}");
    }
    let _ = write!(s, " {:>6} {:>9} {:>6}", "mean", "notebook", "dev");
    for rule in DecisionRule::ALL {
        let _ = write!(s, " {:>11}", rule.name());
    }
    let _ = writeln!(s);
    for r in results {
        let _ = write!(
            s,
            "{:<4} {:<36} {:<9}",
            r.name,
            r.known.join(", "),
            r.features.name()
        );
        for c in &cols {
            let acc = r
                .candidates
                .iter()
                .find(|x| &x.object == c)
                .map(|x| x.accuracy);
            let _ = write!(s, " {:>10}", acc.map_or("-".into(), |a| format!("{a:.1}")));
        }
        let nb = suite.entry(&r.name).and_then(|e| e.notebook_mean);
        let _ = write!(
            s,
            " {:>6.2} {:>9} {:>6.3}",
            r.mean_accuracy,
            nb.map_or("-".into(), |v| format!("{v:.2}")),
            r.dev_accuracy
        );
        for x in &r.rules {
            let _ = write!(s, " {:>11.2}", x.mean_accuracy);
        }
        let _ = writeln!(s);
    }
    let alpha = results
        .first()
        .and_then(|r| r.rules.first())
        .map_or(0.0, |x| x.calibration.alpha);
    let _ = writeln!(
        s,
        "(the last {} columns: mean accuracy of each decision rule at T calibrated on the known classes, auto:{alpha})",
        DecisionRule::ALL.len()
    );
    s
}

/// Runs one experiment or a suite and prints the report (table or JSON).
pub fn run_novelty(args: &NoveltyArgs) -> Result<()> {
    if let Some(out) = &args.out {
        super::check_out(out, &[&args.dataset])?;
    }
    let ds = Dataset::load(&args.dataset)?;
    let (specs, suite) = args.request().specs()?;
    let recorder = args.rerun.open("stackplay novelty")?;
    if let Some(r) = &recorder {
        r.log_dataset(&ds);
    }
    let stop = stackplay::observe::StopSignal::ctrl_c()?;
    let total: u64 = specs.iter().map(|s| (s.reps * s.epochs) as u64).sum();
    let bar = super::Bar::new(total, args.quiet, "novelty", super::Count::Epochs);
    let mut observers = stackplay::observe::Observers(vec![&bar, &stop]);
    if let Some(r) = &recorder {
        observers.0.push(r);
    }
    let results = run_experiments(&ds, &specs, &observers, |r| {
        if let Some(rec) = &recorder {
            rec.log_experiment(r);
        }
    })?;
    if let Some(dir) = &args.out {
        write_all_outputs(&results, dir)?;
    }
    bar.bar.finish_and_clear();
    super::finish_recording(recorder)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(&serde_json::json!({ "experiments": results }))?
        );
        return Ok(());
    }
    for r in &results {
        println!("{}", format_experiment(r));
    }
    if let Some(suite) = &suite {
        print!("{}", format_suite(&results, suite));
    }
    if let Some(dir) = &args.out {
        println!("embeddings and results written to {}", dir.display());
    }
    Ok(())
}

/// `bench cnn [--dataset <dir>] [--json]`: median seconds to train experiment A's
/// classifier (reference protocol, 500 epochs) on one thread and on all.
#[derive(Debug, Clone, Args)]
pub struct BenchCnnArgs {
    /// Dataset (experiment A's known classes are taken from it); without it, synthetic
    /// episodes of the same shape (2 x 90 episodes of 190 values).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Timed runs per thread setting.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Print JSON `{"median_s_1", "median_s_all"}`.
    #[arg(long)]
    pub json: bool,
    /// Train a TD3 learner in the same process first (the window runs both): shows that
    /// TD3 leaves the CNN's threading alone.
    #[arg(long)]
    pub after_td3: bool,
}

/// Runs the classifier benchmark and prints the medians.
pub fn run_bench_cnn(args: &BenchCnnArgs) -> Result<()> {
    if args.runs == 0 {
        bail!("--runs must be at least 1");
    }
    let ds = args.dataset.as_deref().map(Dataset::load).transpose()?;
    if args.after_td3 {
        stackplay::bench::td3::train_briefly()?;
    }
    let suite = super::load_suite("paper")?;
    let spec = suite
        .file
        .experiments
        .first()
        .context("the paper suite is empty")?;
    let r: BenchReport = bench_classifier(ds.as_ref(), spec, args.runs)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "train one classifier, experiment A, reference protocol, 500 epochs ({})",
            r.data
        );
        println!(
            "  1 thread : median {:.3} s  (runs {:?}, CPU/wall {})",
            r.median_s_1,
            r.runs_1
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>(),
            fmt_opt(r.cpu_per_wall_1)
        );
        println!(
            "  {} threads: median {:.3} s  (runs {:?}, CPU/wall {})",
            r.threads_all,
            r.median_s_all,
            r.runs_all
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>(),
            fmt_opt(r.cpu_per_wall_all)
        );
    }
    Ok(())
}
