//! The one-class start (the paper's future work: "a model that has knowledge of only one
//! class"). A softmax over a single class is degenerate: its loss is 0 from the first step
//! and nothing is learnt, so the embeddings stay those of a random network.
//!
//! With one known class the classifier instead learns a self-supervised pretext task, the
//! transformation prediction of Golan & El-Yaniv (NeurIPS 2018): the class's standardized
//! training episodes as they are (label 0) and three transformations of each (labels 1 to
//! 3: every value negated; the features rotated by one place within every attempt; both).
//! Telling them apart needs what is typical of the class's own episodes (which feature
//! takes which values, how they move together), so the embedding learns the class. The
//! pretext columns of the head are hidden from the votes, the OOD scores and the dev-test
//! accuracy ([`crate::novelty::cnn::Cnn::with_pretext`]), and a curriculum drops them
//! when it finds a second class.

use crate::dataset::encode::Encoded;

/// The pretext classes' transformations, in label order (after the class itself, 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transform {
    /// Every value negated (standardized values mirrored about the class's mean).
    Negate,
    /// Within every attempt's row of features, each feature moved one place on (the last
    /// to the first).
    RotateFeatures,
    /// Both.
    NegateRotate,
}

/// The pretext transformations, label 1 first.
pub const TRANSFORMS: [Transform; 3] = [
    Transform::Negate,
    Transform::RotateFeatures,
    Transform::NegateRotate,
];

/// Pretext classes a one-class start adds to the head.
pub const PRETEXT_CLASSES: usize = TRANSFORMS.len();

/// The pretext classes a head needs beside `known` real classes: [`PRETEXT_CLASSES`] for
/// one (a softmax of one class is degenerate), none for more.
pub fn pretext_classes_for(known: usize) -> usize {
    if known == 1 { PRETEXT_CLASSES } else { 0 }
}

impl Transform {
    /// `row` (one episode of rows of `channels` features) transformed, appended to `out`.
    fn apply(self, row: &[f32], channels: usize, out: &mut Vec<f32>) {
        let negate = matches!(self, Self::Negate | Self::NegateRotate);
        let rotate = matches!(self, Self::RotateFeatures | Self::NegateRotate);
        let sign = if negate { -1.0 } else { 1.0 };
        for attempt in row.chunks(channels.max(1)) {
            let c = attempt.len();
            for j in 0..c {
                let from = if rotate { (j + c - 1) % c } else { j };
                out.push(sign * attempt[from]);
            }
        }
    }
}

/// The pretext training set of one class's episodes `x` (rows of `channels` features):
/// each episode followed by its transformations, labelled 0 then 1 to
/// [`PRETEXT_CLASSES`], so every batch in order holds all classes alike.
pub fn pretext_set(x: &Encoded, channels: usize) -> (Encoded, Vec<u32>) {
    let copies = PRETEXT_CLASSES + 1;
    let mut data = Vec::with_capacity(x.data.len() * copies);
    let mut labels = Vec::with_capacity(x.len() * copies);
    let mut episodes = Vec::with_capacity(x.len() * copies);
    for i in 0..x.len() {
        let row = x.row(i);
        data.extend_from_slice(row);
        for t in TRANSFORMS {
            t.apply(row, channels, &mut data);
        }
        labels.extend(0..copies as u32);
        episodes.extend(std::iter::repeat_n(x.episodes[i], copies));
    }
    let set = Encoded {
        width: x.width,
        data,
        episodes,
    };
    (set, labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_episode_is_followed_by_its_three_transformations() {
        // two episodes of two attempts of three features
        let x = Encoded {
            width: 6,
            data: vec![1., 2., 3., 4., 5., 6., 7., 8., 9., 10., 11., 12.],
            episodes: vec![5, 9],
        };
        let (set, labels) = pretext_set(&x, 3);
        assert_eq!(labels, [0, 1, 2, 3, 0, 1, 2, 3]);
        assert_eq!(set.episodes, [5, 5, 5, 5, 9, 9, 9, 9]);
        assert_eq!(set.row(0), [1., 2., 3., 4., 5., 6.]);
        assert_eq!(set.row(1), [-1., -2., -3., -4., -5., -6.]);
        assert_eq!(set.row(2), [3., 1., 2., 6., 4., 5.]);
        assert_eq!(set.row(3), [-3., -1., -2., -6., -4., -5.]);
        assert_eq!(set.row(6), [9., 7., 8., 12., 10., 11.]);
    }
}
