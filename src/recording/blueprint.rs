//! The layout a recording opens with: the world in 3D, the attempt log, reward and loss
//! curves, and the embeddings.

use super::rerun;
use rerun::blueprint::{
    Blueprint, Horizontal, Spatial3DView, Tabs, TextLogView, TimeSeriesView, Vertical,
};

/// The default blueprint of a stackplay recording.
pub fn default_blueprint() -> Blueprint {
    let world = Spatial3DView::new("world").with_origin("/world");
    let attempts = TextLogView::new("attempts").with_origin("/attempts");
    let rewards = TimeSeriesView::new("rewards").with_contents([
        "/attempts/reward",
        "/episodes/**",
        "/eval/**",
    ]);
    let training = TimeSeriesView::new("training").with_origin("/training");
    let embeddings = Spatial3DView::new("embeddings").with_origin("/novelty");
    let verdicts = TextLogView::new("verdicts").with_origin("/novelty");
    Blueprint::new(Horizontal::new([
        Vertical::new([world.into(), attempts.into()]).into(),
        Vertical::new([
            Tabs::new([rewards.into(), training.into()]).into(),
            Tabs::new([embeddings.into(), verdicts.into()]).into(),
        ])
        .into(),
    ]))
}
