//! The method's variants: where the paper's text and its reference notebooks differ, and
//! the notebooks' method with a remedy for degenerate known classes.

use serde::Serialize;

use super::cnn::{Activation, AdamConfig, TrainConfig};
use super::detect::NoveltyParams;

/// Which variant of the method to run (docs/novelty.md, "Protocols": where the paper's
/// text and its reference notebooks differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum Protocol {
    /// The notebooks: tanh, batches of 100 in order (last partial dropped), embeddings of
    /// the raw inputs (votes from standardized ones), undefined z-scores drop outliers,
    /// `D = OR x cos / base x sum rho_S`.
    Reference,
    /// The paper's text: ReLU, shuffled batches of 10 episodes, standardized inputs for
    /// votes and embeddings, outliers kept when z is undefined, `D = OR x cos / (base x sum rho_S)`.
    Paper,
    /// The notebooks' method, their training included, with a remedy for degenerate known
    /// classes: a class whose embeddings have no spread takes the known classes' mean
    /// within-class spread, and one without outliers the smallest outlier mass it could
    /// have shown; each case is reported as `degenerate`.
    Robust,
}

impl Protocol {
    /// Every protocol, in the order the window offers them.
    pub const ALL: [Protocol; 3] = [Protocol::Reference, Protocol::Paper, Protocol::Robust];

    /// Its name in files, on the command line and in window scripts.
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Reference => "reference",
            Protocol::Paper => "paper",
            Protocol::Robust => "robust",
        }
    }

    /// Hidden activation.
    pub fn activation(self) -> Activation {
        match self {
            Protocol::Reference | Protocol::Robust => Activation::Tanh,
            Protocol::Paper => Activation::Relu,
        }
    }

    /// Training configuration for `epochs` epochs.
    pub fn train_config(self, epochs: usize) -> TrainConfig {
        match self {
            // The robust protocol keeps the notebooks' fixed order, in which the last known
            // classes are partly trained (the last partial batch is dropped): with every
            // class fully trained (batches shuffled every epoch) the embedding moved the
            // cylinder onto the cube (novel in A of the VoxSim logs in 1 of 10 repetitions
            // instead of 9, in C of the judged scene's accurate evaluation in 6 instead of
            // 10; README, "Fidelity to VoxSim").
            Protocol::Reference | Protocol::Robust => TrainConfig {
                epochs,
                ..TrainConfig::default()
            },
            Protocol::Paper => TrainConfig {
                epochs,
                batch_size: 10,
                shuffle: true,
                adam: AdamConfig::default(),
                until_loss: None,
            },
        }
    }

    /// Whether the novelty test's embeddings come from the raw (unstandardized) inputs.
    pub fn embeddings_from_raw(self) -> bool {
        matches!(self, Protocol::Reference | Protocol::Robust)
    }

    /// The novelty test's parameters with threshold `t`.
    pub fn params(self, t: f64) -> NoveltyParams {
        match self {
            Protocol::Reference => NoveltyParams::reference(t),
            Protocol::Paper => NoveltyParams::paper(t),
            Protocol::Robust => NoveltyParams::robust(t),
        }
    }
}

/// What a run uses unless told: `robust`. On our physics a greedy policy's cube episodes
/// can be so alike that the known cube has no outliers, and the notebooks' method then
/// calls any differing batch novel, the small cube included; with the remedy the paper's
/// three findings hold for most training seeds (docs/sweeps.md). Where no known class is
/// degenerate it gives the notebooks' verdicts; `reference` reproduces them exactly.
impl Default for Protocol {
    fn default() -> Self {
        Protocol::Robust
    }
}

impl TryFrom<String> for Protocol {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown protocol {s:?} (reference | paper | robust)"))
    }
}
