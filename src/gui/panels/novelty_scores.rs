//! The novelty panel's tables of a finished experiment: the OOD scores' AUROC and FPR,
//! and every decision rule at its calibrated threshold.

use bevy_egui::egui;

use crate::analysis::stats::mean;
use crate::novelty::experiment::ExperimentResult;

fn fmt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"))
}

/// The OOD scores and the decision rules, side by side.
pub(super) fn scores_ui(ui: &mut egui::Ui, r: &ExperimentResult) {
    ui.columns(2, |c| {
        c[0].strong("OOD scores (mean over repetitions)");
        egui::Grid::new("ood").striped(true).show(&mut c[0], |ui| {
            for h in ["score", "AUROC", "FPR at 95% TPR"] {
                ui.strong(h);
            }
            ui.end_row();
            for (name, o) in &r.ood {
                ui.label(name);
                ui.label(fmt(o.auroc));
                ui.label(fmt(o.fpr95));
                ui.end_row();
            }
        });
        let alpha = r.rules.first().map_or(0.0, |x| x.calibration.alpha);
        c[1].strong(format!("decision rules, T calibrated (auto:{alpha})"))
            .on_hover_text("each rule's T is chosen from the known classes alone so that at most this share of their held-out batches is judged novel");
        egui::Grid::new("rules").striped(true).show(&mut c[1], |ui| {
            for h in ["rule", "mean T", "accuracy", "95% CI"] {
                ui.strong(h);
            }
            ui.end_row();
            for x in &r.rules {
                let t = mean(&x.calibration.threshold_per_rep);
                let name = if x.rule == r.rule {
                    format!("{} (this run's)", x.rule)
                } else {
                    x.rule.to_string()
                };
                ui.label(name);
                ui.label(if t.is_finite() { format!("{t:.3}") } else { "inf".to_owned() });
                ui.label(format!("{:.3}", x.mean_accuracy));
                ui.label(format!("[{:.2}, {:.2}]", x.ci95[0], x.ci95[1]));
                ui.end_row();
            }
        });
    });
}
