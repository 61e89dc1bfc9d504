//! A sweep expanded into work units (`DIR/plan.json`): per point, a unit trains each
//! policy, a unit evaluates each evaluated policy, a unit runs each experiment's
//! repetitions on each dataset; one unit merges them all. The plan is a pure function of
//! the sweep file: the same file gives the same bytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::SweepError;
use super::file::{Sweep, scene_label};
use crate::novelty::experiment::Protocol;
use crate::study::plan::{FindingSpec, Sizes};

/// The stages of a plan, in the order they run; a unit uses only units of earlier stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Train one policy and check it.
    Train,
    /// Let one policy play with every object of its scene, giving a dataset.
    Eval,
    /// Run one experiment's repetitions on one dataset.
    Novelty,
    /// Merge every point into the report.
    Merge,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 4] = [Stage::Train, Stage::Eval, Stage::Novelty, Stage::Merge];

    /// Its name in ids, scripts and logs.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Train => "train",
            Stage::Eval => "eval",
            Stage::Novelty => "novelty",
            Stage::Merge => "merge",
        }
    }
}

impl std::str::FromStr for Stage {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Stage::ALL
            .into_iter()
            .find(|st| st.name() == s)
            .ok_or_else(|| format!("unknown stage {s:?} (train | eval | novelty | merge)"))
    }
}

/// What a unit does, with everything it needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Work {
    /// Train policy `policy` of the study on `scene` and check it.
    Train { policy: String, scene: PathBuf },
    /// Evaluate the policy of unit `train` on `scene`.
    Eval {
        policy: String,
        scene: PathBuf,
        train: String,
    },
    /// Run experiment `experiment` of the study's suite on the dataset of unit `eval`.
    Novelty {
        experiment: String,
        eval: String,
        threshold: f64,
        protocol: Protocol,
        reps: usize,
    },
    /// Merge every point.
    Merge,
}

/// One unit of work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Unit {
    /// Its id, also its output folder's name.
    pub id: String,
    /// Its stage.
    pub stage: Stage,
    /// The units whose outputs it reads.
    pub inputs: Vec<String>,
    /// What it writes, relative to the plan folder.
    pub outputs: Vec<String>,
    /// The seed of its random choices.
    pub seed: u64,
    /// The command that runs it.
    pub command: String,
    /// Estimated cost in CPU-seconds on one core of a laptop (from measured rates).
    pub cost_s: f64,
    /// What it does.
    pub work: Work,
}

/// A point's dataset: the unit that evaluates it and those that run its experiments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointDataset {
    /// The evaluation unit.
    pub eval: String,
    /// The experiment units, in suite order.
    pub experiments: Vec<String>,
}

/// One combination of the factors' values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// The training seed.
    pub seed: u64,
    /// The values of the other factors the sweep varies, by factor name.
    pub factors: BTreeMap<String, String>,
    /// Per policy, the unit that trains it.
    pub policies: BTreeMap<String, String>,
    /// Per evaluated policy, its dataset's units.
    pub datasets: BTreeMap<String, PointDataset>,
}

/// A sweep as units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The sweep file.
    pub sweep: PathBuf,
    /// The study file.
    pub study: PathBuf,
    /// Whether the study's reduced sizes are used.
    pub quick: bool,
    /// The sizes every point uses (repetitions may vary by point).
    pub sizes: Sizes,
    /// The factors the sweep varies besides the seed, with their values' labels.
    pub factors: BTreeMap<String, Vec<String>>,
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The findings judged on every point, and the datasets they are judged on.
    pub findings: Vec<FindingSpec>,
    /// The datasets the findings are judged on.
    pub findings_on: Vec<String>,
    /// The points, in the order of the factors' values.
    pub points: Vec<Point>,
    /// The units, stage by stage.
    pub units: Vec<Unit>,
}

/// Measured CPU-seconds per unit of work on one core here (`docs/sweeps.md`): per
/// training timestep, per evaluation attempt, per classifier epoch of one repetition.
const COST_PER_TRAIN_STEP: f64 = 0.0045;
const COST_PER_ATTEMPT: f64 = 0.0005;
const COST_PER_EPOCH: f64 = 0.012;

/// The values a point takes besides the seed: the scene (`None`: the study's), T,
/// protocol and repetitions, each with the label it has in the plan's `factors`.
#[derive(Debug, Clone)]
struct Values {
    scene: Option<PathBuf>,
    threshold: f64,
    protocol: Protocol,
    reps: usize,
    labels: BTreeMap<String, String>,
}

/// Expands `sweep` into its plan, whose commands run units from `dir`.
pub fn plan(sweep: &Sweep, dir: &Path) -> Result<Plan, SweepError> {
    let study = &sweep.study;
    let sizes = study.sizes(sweep.file.quick, None);
    let suite = crate::novelty::suite::Suite::load(&study.resolve(&study.file.suite))?;
    let mut units: BTreeMap<String, Unit> = BTreeMap::new();
    let mut points = Vec::new();
    let seeds = if sweep.file.factors.seeds.is_empty() {
        vec![0]
    } else {
        sweep.file.factors.seeds.clone()
    };
    let exe = "stackplay";
    let command = |id: &str| format!("{exe} sweep run {} --unit {id}", dir.display());
    for values in combinations(sweep) {
        for &seed in &seeds {
            let mut s = study.clone();
            if let Some(scene) = &values.scene {
                s = s.on_scene(scene)?;
            }
            let mut point = Point {
                seed,
                factors: values.labels.clone(),
                policies: BTreeMap::new(),
                datasets: BTreeMap::new(),
            };
            for p in &s.file.policies {
                let scene = s.resolve(&p.scene);
                let tag = format!("{}.{}.s{seed}", scene_label(&scene), p.name);
                let train = format!("train.{tag}");
                let scene_file = crate::scene::Scene::load(&scene)?;
                let steps = crate::agents::stacking::TrainPlan::new(
                    &scene_file,
                    &p.preset,
                    crate::agents::td3::Algorithm::Td3,
                    sizes.train_steps,
                )
                .map_err(crate::study::StudyError::from)?
                .steps as f64;
                units.entry(train.clone()).or_insert_with(|| Unit {
                    id: train.clone(),
                    stage: Stage::Train,
                    inputs: Vec::new(),
                    outputs: vec![format!("units/{train}")],
                    seed,
                    command: command(&train),
                    cost_s: steps * COST_PER_TRAIN_STEP,
                    work: Work::Train {
                        policy: p.name.clone(),
                        scene: scene.clone(),
                    },
                });
                point.policies.insert(p.name.clone(), train.clone());
                if !p.evaluate {
                    continue;
                }
                let eval = format!("eval.{tag}");
                let themes = scene_file.file.themes.len();
                units.entry(eval.clone()).or_insert_with(|| Unit {
                    id: eval.clone(),
                    stage: Stage::Eval,
                    inputs: vec![train.clone()],
                    outputs: vec![format!("units/{eval}")],
                    seed,
                    command: command(&eval),
                    cost_s: (sizes.timesteps * themes) as f64 * COST_PER_ATTEMPT,
                    work: Work::Eval {
                        policy: p.name.clone(),
                        scene: scene.clone(),
                        train: train.clone(),
                    },
                });
                let mut experiments = Vec::new();
                for e in &suite.file.experiments {
                    let id = format!(
                        "novelty.{tag}.T{}.{}.r{}.{}",
                        values.threshold,
                        values.protocol.name(),
                        values.reps,
                        e.name
                    );
                    units.entry(id.clone()).or_insert_with(|| Unit {
                        id: id.clone(),
                        stage: Stage::Novelty,
                        inputs: vec![eval.clone()],
                        outputs: vec![format!("units/{id}")],
                        seed,
                        command: command(&id),
                        cost_s: (values.reps * sizes.epochs) as f64 * COST_PER_EPOCH,
                        work: Work::Novelty {
                            experiment: e.name.clone(),
                            eval: eval.clone(),
                            threshold: values.threshold,
                            protocol: values.protocol,
                            reps: values.reps,
                        },
                    });
                    experiments.push(id);
                }
                point
                    .datasets
                    .insert(p.name.clone(), PointDataset { eval, experiments });
            }
            points.push(point);
        }
    }
    let mut units: Vec<Unit> = units.into_values().collect();
    units.sort_by(|a, b| a.stage.cmp(&b.stage).then_with(|| a.id.cmp(&b.id)));
    let inputs: Vec<String> = units.iter().map(|u| u.id.clone()).collect();
    units.push(Unit {
        id: "merge".to_owned(),
        stage: Stage::Merge,
        inputs,
        outputs: vec![
            "summary.json".to_owned(),
            "report.md".to_owned(),
            "figures".to_owned(),
        ],
        seed: 0,
        command: command("merge"),
        cost_s: 1.0,
        work: Work::Merge,
    });
    Ok(Plan {
        sweep: sweep.path.clone(),
        study: study.path.clone(),
        quick: sweep.file.quick,
        sizes,
        factors: factor_labels(sweep),
        seeds,
        findings: study.file.findings.clone(),
        findings_on: study.file.findings_on.clone(),
        points,
        units,
    })
}

/// The factors the sweep varies besides the seed, with their values' labels.
fn factor_labels(sweep: &Sweep) -> BTreeMap<String, Vec<String>> {
    let f = &sweep.file.factors;
    let mut out = BTreeMap::new();
    let mut put = |name: &str, v: Vec<String>| {
        if !v.is_empty() {
            out.insert(name.to_owned(), v);
        }
    };
    put("scene", f.scenes.iter().map(|s| scene_label(s)).collect());
    put(
        "threshold",
        f.thresholds.iter().map(f64::to_string).collect(),
    );
    put(
        "protocol",
        f.protocols.iter().map(|p| p.name().to_owned()).collect(),
    );
    put("reps", f.reps.iter().map(usize::to_string).collect());
    out
}

/// Every combination of the factors' values besides the seed, scenes outermost.
fn combinations(sweep: &Sweep) -> Vec<Values> {
    let f = &sweep.file.factors;
    let study = &sweep.study.file;
    let or_own = |v: Vec<Option<PathBuf>>| if v.is_empty() { vec![None] } else { v };
    let scenes = or_own(f.scenes.iter().map(|s| Some(sweep.resolve(s))).collect());
    let pick = |v: &[f64], own: f64| if v.is_empty() { vec![own] } else { v.to_vec() };
    let thresholds = pick(&f.thresholds, study.threshold);
    let protocols = if f.protocols.is_empty() {
        vec![study.protocol]
    } else {
        f.protocols.clone()
    };
    let reps = if f.reps.is_empty() {
        vec![sweep.study.sizes(sweep.file.quick, None).reps]
    } else {
        f.reps.clone()
    };
    let mut out = Vec::new();
    for scene in &scenes {
        for &threshold in &thresholds {
            for &protocol in &protocols {
                for &r in &reps {
                    let mut labels = BTreeMap::new();
                    if let Some(s) = scene {
                        labels.insert("scene".to_owned(), scene_label(s));
                    }
                    if !f.thresholds.is_empty() {
                        labels.insert("threshold".to_owned(), threshold.to_string());
                    }
                    if !f.protocols.is_empty() {
                        labels.insert("protocol".to_owned(), protocol.name().to_owned());
                    }
                    if !f.reps.is_empty() {
                        labels.insert("reps".to_owned(), r.to_string());
                    }
                    out.push(Values {
                        scene: scene.clone(),
                        threshold,
                        protocol,
                        reps: r,
                        labels,
                    });
                }
            }
        }
    }
    out
}

/// The file beside `plan.json` that holds its SHA-256 (as `sha256sum` writes it).
pub const HASH_FILE: &str = "plan.sha256";

impl Plan {
    /// The plan in `dir` (`DIR/plan.json`), refused where its bytes do not match
    /// `DIR/plan.sha256` or a unit is not what `sweep plan` writes.
    pub fn load(dir: &Path) -> Result<Self, SweepError> {
        let path = dir.join("plan.json");
        let bytes = super::outputs::read_json_bytes(&path)?;
        check_hash(dir, &path, &bytes)?;
        let plan: Plan = serde_json::from_slice(&bytes).map_err(|e| SweepError::Json {
            path: path.clone(),
            msg: e.to_string(),
        })?;
        plan.check()
            .map_err(|msg| SweepError::InvalidPlan { path, msg })?;
        Ok(plan)
    }

    /// Its bytes in `plan.json`.
    pub fn to_bytes(&self) -> Result<Vec<u8>, SweepError> {
        let mut bytes = serde_json::to_vec_pretty(self).map_err(|e| SweepError::Json {
            path: PathBuf::from("plan.json"),
            msg: e.to_string(),
        })?;
        bytes.push(b'\n');
        Ok(bytes)
    }

    /// Writes the plan to `dir/plan.json`, whole, and its hash to `dir/plan.sha256`.
    pub fn write(&self, dir: &Path) -> Result<(), SweepError> {
        let path = dir.join("plan.json");
        let bytes = self.to_bytes()?;
        crate::fsutil::write_file_atomic(&path, &bytes).map_err(|e| SweepError::io(&path, e))?;
        let hash = dir.join(HASH_FILE);
        let line = format!("{}  plan.json\n", super::outputs::sha256_hex(&bytes));
        crate::fsutil::write_file_atomic(&hash, line.as_bytes())
            .map_err(|e| SweepError::io(&hash, e))
    }

    /// Whether the plan file at `path` (whatever its hash) plans the same sweep of the same
    /// study as `other`.
    pub(crate) fn same_sweep(path: &Path, other: &Plan) -> bool {
        let old = std::fs::read(path)
            .ok()
            .and_then(|b| serde_json::from_slice::<Plan>(&b).ok());
        old.is_some_and(|o| o.sweep == other.sweep && o.study == other.study)
    }

    /// The first way the plan is not one `sweep plan` writes: a unit id that is not a
    /// plain file name or not unique, an input or output that is not a unit's or not a
    /// plain relative path.
    fn check(&self) -> Result<(), String> {
        let mut stages: BTreeMap<&str, Stage> = BTreeMap::new();
        for u in &self.units {
            crate::fsutil::plain_name("unit id", &u.id).map_err(|e| e.to_string())?;
            if stages.insert(&u.id, u.stage).is_some() {
                return Err(format!("unit id {:?} is given twice", u.id));
            }
        }
        for u in &self.units {
            for i in &u.inputs {
                match stages.get(i.as_str()) {
                    Some(s) if *s < u.stage => {}
                    Some(_) => return Err(format!("unit {} reads {i}, of no earlier stage", u.id)),
                    None => {
                        return Err(format!("unit {} reads {i}, which is not in the plan", u.id));
                    }
                }
            }
            for o in &u.outputs {
                let plain = !o.is_empty()
                    && Path::new(o)
                        .components()
                        .all(|c| matches!(c, std::path::Component::Normal(_)));
                if !plain {
                    return Err(format!(
                        "unit {} writes {o:?}, outside the plan folder",
                        u.id
                    ));
                }
            }
            self.check_work(u)?;
        }
        self.check_points(&stages)
    }

    /// Whether the units a unit's work reads are among its inputs.
    fn check_work(&self, u: &Unit) -> Result<(), String> {
        let read = match &u.work {
            Work::Eval { train, .. } => Some(train),
            Work::Novelty { eval, .. } => Some(eval),
            Work::Train { .. } | Work::Merge => None,
        };
        match read {
            Some(r) if !u.inputs.contains(r) => Err(format!(
                "unit {} reads {r}, which is not among its inputs",
                u.id
            )),
            _ => Ok(()),
        }
    }

    /// Whether every unit a point names is in the plan.
    fn check_points(&self, stages: &BTreeMap<&str, Stage>) -> Result<(), String> {
        for p in &self.points {
            let named = p.policies.values().chain(
                p.datasets
                    .values()
                    .flat_map(|d| std::iter::once(&d.eval).chain(&d.experiments)),
            );
            for id in named {
                if !stages.contains_key(id.as_str()) {
                    return Err(format!(
                        "a point of seed {} names unit {id}, which is not in the plan",
                        p.seed
                    ));
                }
            }
        }
        Ok(())
    }

    /// The unit called `id`.
    pub fn unit(&self, id: &str) -> Option<&Unit> {
        self.units.iter().find(|u| u.id == id)
    }

    /// The units of `stage`, in plan order (the order of a job array's indices).
    pub fn stage_units(&self, stage: Stage) -> Vec<&Unit> {
        self.units.iter().filter(|u| u.stage == stage).collect()
    }

    /// The unit named by `key`: an id, or an index (within `stage` where given, else in
    /// the whole plan), as a Slurm array task gives it.
    pub fn find(&self, key: &str, stage: Option<Stage>) -> Result<&Unit, SweepError> {
        let pool: Vec<&Unit> = match stage {
            Some(s) => self.stage_units(s),
            None => self.units.iter().collect(),
        };
        if let Some(u) = pool.iter().find(|u| u.id == key) {
            return Ok(u);
        }
        key.parse::<usize>()
            .ok()
            .and_then(|k| pool.get(k).copied())
            .ok_or_else(|| SweepError::NoUnit {
                key: key.to_owned(),
                count: pool.len(),
            })
    }

    /// Per stage: its units and their estimated CPU-seconds.
    pub fn counts(&self) -> Vec<(Stage, usize, f64)> {
        Stage::ALL
            .iter()
            .map(|&s| {
                let us = self.stage_units(s);
                (s, us.len(), us.iter().map(|u| u.cost_s).sum())
            })
            .collect()
    }
}

/// Whether `bytes`, read from `path`, match the hash `sweep plan` wrote beside them.
fn check_hash(dir: &Path, path: &Path, bytes: &[u8]) -> Result<(), SweepError> {
    let hash = dir.join(HASH_FILE);
    let Ok(recorded) = std::fs::read_to_string(&hash) else {
        return Err(SweepError::InvalidPlan {
            path: hash,
            msg: "missing: the plan was not written by `sweep plan`".to_owned(),
        });
    };
    let want = super::outputs::sha256_hex(bytes);
    if recorded.split_whitespace().next() == Some(want.as_str()) {
        Ok(())
    } else {
        Err(SweepError::EditedPlan {
            plan: path.to_path_buf(),
            hash,
        })
    }
}
