//! `stackplay sweep merge DIR`: every point's numbers from its units' outputs, then per
//! value of the factors the mean and 95% interval across training seeds, the findings'
//! share of seeds, into `DIR/summary.json`, `DIR/report.md` and `DIR/figures/`. Refuses a
//! plan with a unit missing or corrupt, naming it. `summary.json` holds no times or paths:
//! the same plan merges to the same bytes however its units ran.

use std::collections::BTreeMap;
use std::path::Path;

use super::SweepError;
use super::outputs::{
    EvalOutput, Manifest, NoveltyOutput, TrainOutput, Unverified, read_ron, sha256_hex, unit_dir,
    verify, write_json,
};
use super::plan::{Plan, Point, Stage};
use super::summary::{
    GroupCandidate, GroupExperiment, GroupResult, PointData, PointResult, Spread, SweepSummary,
    TableSpread,
};
use crate::analysis::stats::{mean, std_sample};
use crate::study::plan::PairTable;
use crate::study::summary::{
    ExperimentSummary, Findings, PolicySummary, average_tables, judge_findings,
};

/// Every unit but the merge verified: their manifests, or the error naming the missing and
/// the corrupt (or stale) ones.
pub(crate) fn check_complete(
    plan: &Plan,
    dir: &Path,
) -> Result<Vec<(Stage, Manifest)>, SweepError> {
    let mut missing = Vec::new();
    let mut corrupt = Vec::new();
    let mut manifests = Vec::new();
    for u in plan.units.iter().filter(|u| u.stage != Stage::Merge) {
        match verify(dir, u) {
            Ok(m) => manifests.push((u.stage, m)),
            Err(Unverified::NotRun) => missing.push(u.id.clone()),
            Err(e) => corrupt.push(format!("{}: {e}", u.id)),
        }
    }
    if missing.is_empty() && corrupt.is_empty() {
        Ok(manifests)
    } else {
        Err(SweepError::Incomplete { missing, corrupt })
    }
}

/// The merged summary of a plan whose units `check_complete` has verified.
fn summarize(plan: &Plan, dir: &Path) -> Result<SweepSummary, SweepError> {
    let points: Vec<PointResult> = plan
        .points
        .iter()
        .map(|p| point_result(plan, dir, p))
        .collect::<Result<_, _>>()?;
    let mut keys: Vec<BTreeMap<String, String>> = Vec::new();
    for p in &points {
        if !keys.contains(&p.factors) {
            keys.push(p.factors.clone());
        }
    }
    let groups = keys
        .into_iter()
        .map(|k| {
            let members: Vec<&PointResult> = points.iter().filter(|p| p.factors == k).collect();
            group_result(k, &members)
        })
        .collect();
    Ok(SweepSummary {
        sweep: plan
            .sweep
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        quick: plan.quick,
        sizes: plan.sizes,
        factors: plan.factors.clone(),
        seeds: plan.seeds.clone(),
        groups,
        points,
    })
}

fn point_result(plan: &Plan, dir: &Path, p: &Point) -> Result<PointResult, SweepError> {
    let mut policies = BTreeMap::new();
    for (name, id) in &p.policies {
        let t: TrainOutput = read_ron(&unit_dir(dir, id).join("policy.ron"))?;
        let scene = super::file::scene_label(Path::new(&t.summary.scene));
        policies.insert(name.clone(), PolicySummary { scene, ..t.summary });
    }
    let mut datasets = BTreeMap::new();
    for (name, d) in &p.datasets {
        let e: EvalOutput = read_ron(&unit_dir(dir, &d.eval).join("eval.ron"))?;
        let mut experiments = BTreeMap::new();
        let mut threshold_sweep = BTreeMap::new();
        for id in &d.experiments {
            let n: NoveltyOutput = read_ron(&unit_dir(dir, id).join("experiment.ron"))?;
            let name = experiment_name(plan, id);
            threshold_sweep.insert(name.clone(), n.threshold_sweep);
            experiments.insert(name, n.summary);
        }
        datasets.insert(
            name.clone(),
            PointData {
                episodes: e.episodes,
                cca: e.cca,
                experiments,
                threshold_sweep,
            },
        );
    }
    let tables: Vec<&PairTable> = datasets.values().map(|d| &d.cca).collect();
    let cca_average = average_tables(&tables);
    let (findings, findings_per_dataset) = findings(plan, &datasets);
    Ok(PointResult {
        seed: p.seed,
        factors: p.factors.clone(),
        policies,
        datasets,
        cca_average,
        findings,
        findings_per_dataset,
    })
}

/// The suite's name of the experiment a novelty unit runs.
fn experiment_name(plan: &Plan, id: &str) -> String {
    match plan.unit(id).map(|u| &u.work) {
        Some(super::plan::Work::Novelty { experiment, .. }) => experiment.clone(),
        _ => id.to_owned(),
    }
}

/// The findings judged as `stackplay paper` judges them.
fn findings(plan: &Plan, datasets: &BTreeMap<String, PointData>) -> Findings {
    let per_dataset: Vec<(String, Vec<ExperimentSummary>)> = datasets
        .iter()
        .map(|(n, d)| (n.clone(), d.experiments.values().cloned().collect()))
        .collect();
    judge_findings(&plan.findings, &plan.findings_on, &per_dataset)
}

fn group_result(factors: BTreeMap<String, String>, points: &[&PointResult]) -> GroupResult {
    let unit = (0.0, 1.0);
    let mut datasets: BTreeMap<String, BTreeMap<String, GroupExperiment>> = BTreeMap::new();
    if let Some(first) = points.first() {
        for (dname, d) in &first.datasets {
            let per = datasets.entry(dname.clone()).or_default();
            for (ename, e) in &d.experiments {
                let of = |get: &dyn Fn(&ExperimentSummary) -> Option<f64>| -> Vec<f64> {
                    points
                        .iter()
                        .filter_map(|p| p.datasets.get(dname)?.experiments.get(ename))
                        .filter_map(get)
                        .collect()
                };
                let candidates = e
                    .candidates
                    .iter()
                    .map(|(c, cs)| {
                        let accs = of(&|x| x.candidates.get(c).map(|v| v.accuracy));
                        let g = GroupCandidate {
                            truth: cs.truth,
                            accuracy: Spread::of(&accs, unit),
                        };
                        (c.clone(), g)
                    })
                    .collect();
                let means = of(&|x| Some(x.mean_accuracy));
                per.insert(
                    ename.clone(),
                    GroupExperiment {
                        mean_accuracy: Spread::of(&means, unit),
                        candidates,
                    },
                );
            }
        }
    }
    let findings = points.first().map_or_else(BTreeMap::new, |first| {
        first
            .findings
            .keys()
            .map(|k| {
                let held = points.iter().filter(|p| p.findings.get(k) == Some(&true));
                (k.clone(), held.count() as f64 / points.len() as f64)
            })
            .collect()
    });
    let action_error = points.first().map_or_else(BTreeMap::new, |first| {
        first
            .policies
            .keys()
            .map(|k| {
                let v: Vec<f64> = points
                    .iter()
                    .filter_map(|p| p.policies.get(k).map(|x| x.mean_abs_action_error))
                    .collect();
                (k.clone(), Spread::of(&v, (0.0, f64::INFINITY)))
            })
            .collect()
    });
    GroupResult {
        factors,
        seeds: points.iter().map(|p| p.seed).collect(),
        datasets,
        cca_average: table_spread(points),
        findings,
        action_error,
    }
}

fn table_spread(points: &[&PointResult]) -> TableSpread {
    let objects = points
        .first()
        .map(|p| p.cca_average.objects.clone())
        .unwrap_or_default();
    let cell = |a: &str, b: &str| -> Vec<f64> {
        points
            .iter()
            .filter_map(|p| p.cca_average.get(a, b))
            .collect()
    };
    let grid = |f: &dyn Fn(&[f64]) -> f64| -> Vec<Vec<f64>> {
        objects
            .iter()
            .map(|a| objects.iter().map(|b| f(&cell(a, b))).collect())
            .collect()
    };
    TableSpread {
        mean: grid(&|v| mean(v)),
        sd: grid(&|v| std_sample(v)),
        objects,
    }
}

/// Merges a complete plan: `summary.json`, `report.md` and `figures/` in `dir`, then the
/// merge's manifest. Each file is written whole.
pub fn merge(plan: &Plan, dir: &Path, started: std::time::Instant) -> Result<(), SweepError> {
    let manifests = check_complete(plan, dir)?;
    let summary = summarize(plan, dir)?;
    let figures = dir.join("figures");
    let mut figs = Vec::new();
    crate::fsutil::write_dir_atomic(&figures, |tmp| {
        figs = super::figures::draw(&summary, tmp)?;
        Ok::<(), SweepError>(())
    })?;
    let mut stage_seconds: BTreeMap<Stage, (usize, f64)> = BTreeMap::new();
    for (stage, m) in &manifests {
        let e = stage_seconds.entry(*stage).or_default();
        e.0 += 1;
        e.1 += m.seconds;
    }
    write_json(&dir.join("summary.json"), &summary)?;
    let md = super::report::markdown(&summary, &figs, &stage_seconds);
    crate::fsutil::write_file_atomic(&dir.join("report.md"), md.as_bytes())
        .map_err(|e| SweepError::io(&dir.join("report.md"), e))?;
    let mut files = BTreeMap::new();
    for f in ["summary.json", "report.md"]
        .into_iter()
        .map(str::to_owned)
        .chain(figs.iter().map(|f| f.file.clone()))
    {
        let bytes = std::fs::read(dir.join(&f)).map_err(|e| SweepError::io(&dir.join(&f), e))?;
        files.insert(f, sha256_hex(&bytes));
    }
    let m = Manifest {
        unit: "merge".to_owned(),
        files,
        seconds: started.elapsed().as_secs_f64(),
        inputs: manifests
            .iter()
            .map(|(_, m)| (m.unit.clone(), m.digest()))
            .collect(),
    };
    crate::fsutil::write_dir_atomic(&unit_dir(dir, "merge"), |tmp| {
        write_json(&tmp.join("manifest.json"), &m)
    })
}
