//! The classifier an experiment or a curriculum trains (`--encoder cnn|gru`): the paper's
//! 1D-CNN over the padded episode, or the GRU over its attempts of the episode's true
//! length. Both give 64-value embeddings and class logits, so the novelty test, the OOD
//! scores and the decision rules take either.

use serde::{Deserialize, Serialize};

use super::cnn::{Activation, Cnn, CnnError, CnnShape, Outputs, TrainConfig};
use super::gru::Gru;
use crate::dataset::encode::Encoded;

/// Which network encodes the episodes; written and read as `"cnn"` or `"gru"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "&'static str")]
pub enum EncoderKind {
    /// The paper's 1D-CNN.
    #[default]
    Cnn,
    /// The recurrent encoder of the paper's future work.
    Gru,
}

impl EncoderKind {
    /// Both, in report order.
    pub const ALL: [Self; 2] = [Self::Cnn, Self::Gru];

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Cnn => "cnn",
            Self::Gru => "gru",
        }
    }
}

impl From<EncoderKind> for &'static str {
    fn from(e: EncoderKind) -> Self {
        e.name()
    }
}

impl std::fmt::Display for EncoderKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EncoderKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown encoder {s:?} (cnn | gru)"))
    }
}

impl TryFrom<String> for EncoderKind {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

/// A trainable classifier of either kind.
pub enum Encoder {
    /// The 1D-CNN.
    Cnn(Cnn),
    /// The GRU.
    Gru(Gru),
}

impl Encoder {
    /// A fresh network of `kind` for episodes and classes as `shape` says (the CNN's
    /// activation `activation`); weights depend only on `seed`.
    pub fn new(
        kind: EncoderKind,
        shape: CnnShape,
        activation: Activation,
        seed: u64,
    ) -> Result<Self, CnnError> {
        Ok(match kind {
            EncoderKind::Cnn => Self::Cnn(Cnn::new(shape, activation, seed)?),
            EncoderKind::Gru => Self::Gru(Gru::new(shape.channels, shape.classes, seed)?),
        })
    }

    /// This network with the head's last `pretext` columns made pretext classes.
    pub fn with_pretext(self, pretext: usize) -> Result<Self, CnnError> {
        Ok(match self {
            Self::Cnn(n) => Self::Cnn(n.with_pretext(pretext)?),
            Self::Gru(n) => Self::Gru(n.with_pretext(pretext)?),
        })
    }

    /// The head's pretext classes.
    pub fn pretext(&self) -> usize {
        match self {
            Self::Cnn(n) => n.pretext(),
            Self::Gru(n) => n.pretext(),
        }
    }

    /// This network with one more class (pretext classes dropped), drawn from `seed`.
    pub fn with_one_more_class(&self, seed: u64) -> Result<Self, CnnError> {
        Ok(match self {
            Self::Cnn(n) => Self::Cnn(n.with_one_more_class(seed)?),
            Self::Gru(n) => Self::Gru(n.with_one_more_class(seed)?),
        })
    }

    /// Embeddings and the real classes' logits of every episode of `x`.
    pub fn outputs(&self, x: &Encoded) -> Result<Outputs, CnnError> {
        match self {
            Self::Cnn(n) => n.outputs(x),
            Self::Gru(n) => n.outputs(x),
        }
    }

    /// Predicted real class of each episode.
    pub fn predict(&self, x: &Encoded) -> Result<Vec<u32>, CnnError> {
        match self {
            Self::Cnn(n) => n.predict(x),
            Self::Gru(n) => n.predict(x),
        }
    }

    /// Trains on `x` and `labels`; each epoch's mean loss (see [`Cnn::train`]).
    pub fn train(
        &mut self,
        x: &Encoded,
        labels: &[u32],
        cfg: &TrainConfig,
        seed: u64,
        on_epoch: impl FnMut(usize, f32),
    ) -> Result<Vec<f32>, CnnError> {
        match self {
            Self::Cnn(n) => n.train(x, labels, cfg, seed, on_epoch),
            Self::Gru(n) => n.train(x, labels, cfg, seed, on_epoch),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_encoder_is_written_and_read_back_by_its_name_in_ron_and_json() {
        for kind in EncoderKind::ALL {
            let ron = ron::to_string(&kind).expect("ron");
            assert_eq!(ron, format!("\"{}\"", kind.name()));
            assert_eq!(ron::from_str::<EncoderKind>(&ron).expect("read"), kind);
            let json = serde_json::to_string(&kind).expect("json");
            assert_eq!(
                serde_json::from_str::<EncoderKind>(&json).expect("read"),
                kind
            );
        }
        assert!("lstm".parse::<EncoderKind>().is_err());
    }
}
