//! One classifier training as experiments and curricula run it: the protocol's
//! configuration with the run's epochs and loss target, every epoch reported.

use super::cnn::TrainConfig;
use super::encoder::Encoder;
use super::error::NoveltyError;
use super::protocol::Protocol;
use crate::dataset::encode::Encoded;
use crate::observe::{Observer, Report};

/// How a run trains its classifiers, and where it reports their epochs.
pub(crate) struct Training<'a> {
    pub(crate) protocol: Protocol,
    /// Epochs at most.
    pub(crate) epochs: usize,
    /// Ends a training at the first epoch whose mean loss is at or below this.
    pub(crate) until_loss: Option<f32>,
    /// The name the epochs are reported under (an experiment, a curriculum's order).
    pub(crate) label: &'a str,
    pub(crate) rep: usize,
    pub(crate) observer: &'a dyn Observer,
}

impl Training<'_> {
    /// Trains `cnn` on `x` and `labels` (shuffles seeded by `seed`); the epochs it trained.
    pub(crate) fn run(
        &self,
        cnn: &mut Encoder,
        x: &Encoded,
        labels: &[u32],
        seed: u64,
    ) -> Result<usize, NoveltyError> {
        if self.observer.should_stop() {
            return Err(NoveltyError::Stopped);
        }
        let cfg = TrainConfig {
            until_loss: self.until_loss,
            ..self.protocol.train_config(self.epochs)
        };
        let trace = cnn.train(x, labels, &cfg, seed, |epoch, loss| {
            self.observer.report(&Report::CnnEpoch {
                experiment: self.label,
                rep: self.rep,
                epoch,
                epochs: self.epochs,
                loss,
                // an early end accounts for the rest of the budget, so progress adds up
                units: if cfg.stops_at(loss) {
                    self.epochs - epoch
                } else {
                    1
                },
            });
        })?;
        Ok(trace.len())
    }
}
