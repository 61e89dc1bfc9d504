//! `stackplay curriculum`: the classifier meets candidates one at a time and learns each
//! class it finds (the library's `novelty::curriculum`).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use stackplay::dataset::Dataset;
use stackplay::dataset::encode::FeatureSet;
use stackplay::novelty::curriculum::{
    CurriculumRequest, CurriculumResult, OrderResult, Strategy, run_curriculum, total_epochs,
    write_result,
};
use stackplay::novelty::experiment::{EncoderKind, Protocol, ThresholdChoice, Truth};

/// `curriculum --dataset D --start cube,sphere --order cylinder,capsule,small_cube|all`.
#[derive(Debug, Clone, Args)]
pub struct CurriculumArgs {
    /// Dataset directory.
    #[arg(long)]
    pub dataset: PathBuf,
    /// The classes known at the start (one is enough: it is learnt by a self-supervised
    /// pretext task until a second class is found).
    #[arg(long, value_delimiter = ',', required = true)]
    pub start: Vec<String>,
    /// The candidates in the order they come, or `all`: every order of the dataset's
    /// other objects.
    #[arg(long)]
    pub order: String,
    /// finetune (the network keeps its weights, its head grows by one for a new class) or
    /// retrain (a fresh network on every class).
    #[arg(long, default_value = "finetune")]
    pub strategy: Strategy,
    /// Threshold T on D (default 25), or auto / auto:ALPHA: calibrated at every stage on
    /// the classes known then.
    #[arg(long, value_name = "T|auto[:ALPHA]")]
    pub threshold: Option<ThresholdChoice>,
    /// Features the classifier sees.
    #[arg(long, default_value = "all")]
    pub features: FeatureSet,
    /// robust, reference or paper.
    #[arg(long, default_value = Protocol::default().name())]
    pub protocol: Protocol,
    /// The network that encodes the episodes: cnn or gru.
    #[arg(long, default_value = "cnn")]
    pub encoder: EncoderKind,
    /// Repetitions of every order.
    #[arg(long, default_value_t = 10, value_parser = super::count::<usize>(0, stackplay::limits::MAX_REPS_EPOCHS))]
    pub reps: usize,
    /// Seed of the repetitions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Training epochs of every stage, at most.
    #[arg(long, default_value_t = 500, value_parser = super::count::<usize>(0, stackplay::limits::MAX_REPS_EPOCHS))]
    pub epochs: usize,
    /// End each stage's training at the first epoch whose mean loss is at or below this.
    #[arg(long, value_name = "LOSS")]
    pub until_loss: Option<f32>,
    /// Threads (0 = all cores).
    #[arg(long, default_value_t = 0, value_parser = super::count::<usize>(0, stackplay::limits::MAX_THREADS))]
    pub threads: usize,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Directory to write `curriculum.json` to.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub rerun: super::RerunArgs,
}

impl CurriculumArgs {
    /// The request these arguments make (the same a window script makes).
    fn request(&self) -> CurriculumRequest {
        CurriculumRequest {
            dataset: self.dataset.clone(),
            start: self.start.clone(),
            order: self.order.clone(),
            strategy: self.strategy,
            threshold: self.threshold,
            features: self.features,
            protocol: self.protocol,
            encoder: self.encoder,
            reps: self.reps,
            seed: self.seed,
            epochs: self.epochs,
            until_loss: self.until_loss,
            threads: self.threads,
            out: self.out.clone(),
        }
    }
}

/// Runs the curriculum and prints (or writes) its results.
pub fn run(args: &CurriculumArgs) -> Result<()> {
    let request = args.request();
    if let Some(out) = &request.out {
        super::check_out(out, &[&request.dataset])?;
    }
    let ds = Dataset::load(&request.dataset)?;
    let spec = request.spec(&ds)?;
    let recorder = args.rerun.open("stackplay curriculum")?;
    let stop = stackplay::observe::StopSignal::ctrl_c()?;
    let bar = super::Bar::new(
        total_epochs(&spec),
        args.quiet,
        "curriculum",
        super::Count::Epochs,
    );
    let mut observers = stackplay::observe::Observers(vec![&bar, &stop]);
    if let Some(r) = &recorder {
        observers.0.push(r);
    }
    let result = run_curriculum(&ds, &spec, &observers)?;
    bar.bar.finish_and_clear();
    super::finish_recording(recorder)?;
    if let Some(dir) = &request.out {
        write_result(&result, dir)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print!("{}", format_curriculum(&result));
    }
    Ok(())
}

/// The curriculum's report: a line on its settings, then a block per order.
pub fn format_curriculum(r: &CurriculumResult) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "curriculum: start {} | strategy {} | T = {} | features {} | protocol {} | {} reps | seed {}",
        r.start.join(", "),
        r.strategy.name(),
        r.threshold,
        r.features.name(),
        r.protocol.name(),
        r.reps,
        r.seed
    );
    for o in &r.orders {
        write_order(&mut s, o);
    }
    s
}

fn write_order(s: &mut String, o: &OrderResult) {
    let right_reps = (o.all_right * o.reps.len() as f64).round();
    let end = o.start_dev_accuracy - o.forgetting;
    let _ = writeln!(
        s,
        "\norder {}: verdicts right {:.2} [{:.2}, {:.2}]; every verdict right in {right_reps} of {}; start classes' held-out accuracy {:.2} -> {end:.2} (forgetting {:.2})",
        o.order.join(" -> "),
        o.accuracy,
        o.ci95[0],
        o.ci95[1],
        o.reps.len(),
        o.start_dev_accuracy,
        o.forgetting
    );
    let w = o.order.iter().map(String::len).max().unwrap_or(9).max(9);
    let _ = writeln!(
        s,
        "  stage  {:w$}  truth  right  95% CI        judged novel  held-out (all classes)",
        "candidate"
    );
    for (k, st) in o.stages.iter().enumerate() {
        let truth = match st.truth {
            Truth::Novel => "novel",
            Truth::Known => "known",
        };
        let _ = writeln!(
            s,
            "  {:<5}  {:w$}  {truth}  {:>5.2}  [{:.2}, {:.2}]  {:>12.2}  {:>10.2}",
            k + 1,
            st.candidate,
            st.accuracy,
            st.ci95[0],
            st.ci95[1],
            st.novel_share,
            st.dev_accuracy
        );
    }
}
