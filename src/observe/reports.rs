//! The data long work reports through [`super::Report`]: plain values, defined here below
//! the work that produces them (the agents' trainer, the novelty experiments) so that every
//! observer (progress bars, the window's plots, the recorder) reads them without depending
//! on that work. Their producers re-export them where they are used.

use serde::Serialize;

/// Losses of one gradient step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Sum over critics of the mean squared TD error.
    pub critic_loss: f32,
    /// `-mean Q1(s, actor(s))`, when the actor was updated this step.
    pub actor_loss: Option<f32>,
}

/// What one training timestep did (the TD3 trainer's `step`).
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// Timesteps done, this one included.
    pub step: u64,
    /// The action taken (normalised).
    pub action: Vec<f32>,
    /// The reward received.
    pub reward: f32,
    /// The return of the episode this step finished, if it finished one.
    pub episode_return: Option<f32>,
    /// Running mean reward over the curve window.
    pub running_mean_reward: f32,
    /// Losses of the last gradient step taken in this timestep, if any.
    pub update: Option<UpdateStats>,
}

/// Ground truth of a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Truth {
    /// Its kind is not among the known classes.
    Novel,
    /// Its kind is a known class (a small cube is a cube).
    Known,
}

/// One embedding row for the `--out` CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct EmbeddingRow {
    /// Repetition index.
    pub repetition: usize,
    /// Object index in the dataset.
    pub object: usize,
    /// Episode number.
    pub episode: u32,
    /// The 64 values.
    pub values: Vec<f32>,
}

/// One repetition's verdict on one object.
#[derive(Debug, Clone, PartialEq)]
pub struct RepVerdict {
    /// Object name.
    pub object: String,
    /// The known class its batch was most like.
    pub most_similar: String,
    /// Whether it was judged novel.
    pub novel: bool,
    /// Whether it truly is novel (its kind is not a known class).
    pub truth: Truth,
    /// D (NaN where undefined).
    pub dissimilarity: f64,
}

/// What a finished repetition reports as it finishes: verdicts, dev-test results and the
/// embeddings the novelty test used.
#[derive(Debug, Clone)]
pub struct RepReport<'a> {
    /// Experiment name.
    pub experiment: &'a str,
    /// Repetition index.
    pub rep: usize,
    /// Repetitions in all.
    pub reps: usize,
    /// Object names in dataset order (the embedding rows index them).
    pub objects: Vec<String>,
    /// Known classes (the confusion matrix's order).
    pub classes: Vec<String>,
    /// Per object, in dataset order.
    pub verdicts: Vec<RepVerdict>,
    /// Dev-test accuracy of this repetition.
    pub dev_accuracy: f64,
    /// Dev-test confusion (rows: true class, columns: predicted).
    pub confusion: &'a [Vec<usize>],
    /// Embeddings of every object's test batch.
    pub embeddings: &'a [EmbeddingRow],
}

/// One stage of a curriculum's repetition, for recorders: what was judged, and the
/// embeddings the network gives every object met so far after the stage's training.
#[derive(Debug, Clone, PartialEq)]
pub struct StageReport<'a> {
    /// The order, its candidates joined by `-`.
    pub order: &'a str,
    /// Repetition index.
    pub rep: usize,
    /// 0 for the start classes, then 1, 2, .. per candidate.
    pub stage: usize,
    /// Object names in dataset order (the embedding rows index them).
    pub objects: &'a [String],
    /// The start classes' objects.
    pub start: &'a [String],
    /// The verdict in words (`None` at stage 0).
    pub verdict: Option<String>,
    /// The test embeddings of every object met so far.
    pub embeddings: Vec<EmbeddingRow>,
}
