//! `stackplay._core`: the library's stacking world, datasets, CCA, novelty runs and
//! trained policies for Python. Each function calls the same library code as its CLI
//! command; every error becomes a `ValueError` carrying the CLI's one-line message. The
//! Python package (`python/pysrc/stackplay`) wraps these in gymnasium and pandas types.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyString};

use stackplay::agents::stacking::{ScenePolicy, scale_obs};
use stackplay::dataset::record::{COLUMN_NAMES, EpisodeRecord};
use stackplay::dataset::{Dataset, voxsim};
use stackplay::novelty::experiment::run_experiments;
use stackplay::novelty::request::NoveltyRequest;
use stackplay::observe::Silent;
use stackplay::scene::{ObservationSpec, Scene};
use stackplay::sim::Outcome;
use stackplay::sim::episodes::{StackEnv, Step, VecStackEnv, episode_seed};

/// Any library error as a Python `ValueError` with the CLI's message.
fn err(e: impl std::error::Error + 'static) -> PyErr {
    PyValueError::new_err(stackplay::error::message(&e))
}

/// The scene at `path` and its object `object`.
fn scene_and_theme(path: &Path, object: &str) -> PyResult<(Scene, stackplay::objects::ObjectDef)> {
    let scene = Scene::load(path).map_err(err)?;
    let theme = scene.theme(object).map_err(err)?.clone();
    Ok((scene, theme))
}

/// An action of gymnasium's box [-1, 1]^2 in the world's [0, n]^2, mapped in f64 so that an
/// action read back from a record maps to the record's own f32 value. Refuses a wrong
/// length or a value that is not a number; a value outside [-1, 1] maps outside [0, n] and
/// the world refuses it.
fn world_action(action: &[f64], n: f32) -> PyResult<[f32; 2]> {
    let [x, z] = action else {
        return Err(PyValueError::new_err(format!(
            "an action has 2 components (x, z), got {}",
            action.len()
        )));
    };
    if !(x.is_finite() && z.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "action ({x}, {z}): both components must be finite numbers in [-1, 1]"
        )));
    }
    let map = |v: f64| ((v + 1.0) * 0.5 * f64::from(n)) as f32;
    Ok([map(*x), map(*z)])
}

/// A record as a dict of its named columns (the names made Python strings once, here).
fn record_dict<'py>(py: Python<'py>, r: &EpisodeRecord) -> PyResult<Bound<'py, PyDict>> {
    static KEYS: PyOnceLock<Vec<Py<PyString>>> = PyOnceLock::new();
    let keys = KEYS.get_or_init(py, || {
        COLUMN_NAMES
            .iter()
            .map(|n| PyString::intern(py, n).unbind())
            .collect()
    });
    let d = PyDict::new(py);
    for (key, v) in keys.iter().zip(r.to_row()) {
        d.set_item(key.bind(py), v)?;
    }
    Ok(d)
}

/// An outcome's name in `info`.
fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Missed => "missed",
        Outcome::Fell => "fell",
        Outcome::Stacked => "stacked",
    }
}

/// What one attempt gives gymnasium: obs, reward, terminated (stacked and the episode over),
/// truncated (over at the attempt limit), and the record row with the outcome.
type StepTuple<'py> = (Vec<f32>, f64, bool, bool, Bound<'py, PyDict>);

/// A vector world's step: the step, and the next episode's first observation where the
/// step ended one.
type VecStepTuple<'py> = (
    Vec<f32>,
    f64,
    bool,
    bool,
    Bound<'py, PyDict>,
    Option<Vec<f32>>,
);

fn step_tuple<'py>(
    py: Python<'py>,
    s: &Step,
    (spec, use_all): (ObservationSpec, bool),
) -> PyResult<StepTuple<'py>> {
    // with use_all_attempts an episode runs to its limit, stacked or not: a truncation
    let terminated = s.done && s.outcome == Outcome::Stacked && !use_all;
    let info = PyDict::new(py);
    info.set_item("record", record_dict(py, &s.record)?)?;
    info.set_item("outcome", outcome_name(s.outcome))?;
    Ok((
        spec.keep(s.obs),
        f64::from(s.reward),
        terminated,
        s.done && !terminated,
        info,
    ))
}

/// One stacking world: one object stacked on the scene's destination, an attempt a step.
#[pyclass(unsendable, module = "stackplay._core")]
struct Env {
    scene: Scene,
    theme: stackplay::objects::ObjectDef,
    env: StackEnv,
    seed: u64,
    episode: u32,
}

#[pymethods]
impl Env {
    #[new]
    fn new(scene: PathBuf, object: &str) -> PyResult<Self> {
        let (scene, theme) = scene_and_theme(&scene, object)?;
        let env = StackEnv::new(&scene, &theme);
        Ok(Self {
            scene,
            theme,
            env,
            seed: 0,
            episode: 0,
        })
    }

    /// Starts an episode. With a seed, a fresh world whose episode 0 is `stackplay run
    /// --seed SEED`'s episode 0; without, the next episode of the same seed.
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        match seed {
            Some(s) => {
                self.env = StackEnv::new(&self.scene, &self.theme);
                self.seed = s;
                self.episode = 0;
            }
            None => self.episode += 1,
        }
        let obs = self.env.reset_episode(
            self.episode,
            episode_seed(self.seed, u64::from(self.episode)),
        );
        self.scene.file.observation.keep(obs)
    }

    /// One attempt with `action` in [-1, 1]^2.
    fn step<'py>(&mut self, py: Python<'py>, action: Vec<f64>) -> PyResult<StepTuple<'py>> {
        let a = world_action(&action, self.env.action_bound())?;
        let s = self.env.step(a).map_err(err)?;
        let f = &self.scene.file;
        step_tuple(py, &s, (f.observation, f.use_all_attempts))
    }

    /// The number of observed components.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.scene
            .file
            .observation
            .mask()
            .iter()
            .filter(|&&on| on)
            .count()
    }

    /// Bounds of the observed components: the stack height in [0, 2] (two objects), the
    /// centre of gravity's x and z within the action area's width either side of the
    /// destination (an object that rolls farther is observed at the bound).
    #[getter]
    fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let a = &self.scene.file.action;
        let w = a.n * a.width_per_unit;
        let spec = self.scene.file.observation;
        (spec.keep([0.0, -w, -w]), spec.keep([2.0, w, w]))
    }

    /// The scene's action range n: actions in [-1, 1] map to [0, n].
    #[getter]
    fn action_bound(&self) -> f32 {
        self.env.action_bound()
    }

    /// The scene's attempt limit per episode.
    #[getter]
    fn max_attempts(&self) -> u32 {
        self.scene.file.attempts_per_episode
    }
}

/// `n` worlds of one object, each on its own thread, stepped together with the GIL released.
#[pyclass(module = "stackplay._core")]
struct VecEnv {
    /// Behind a lock so that the GIL can be released while it steps (its channels are not
    /// shared between threads otherwise).
    env: Mutex<VecStackEnv>,
    n: f32,
    spec: ObservationSpec,
    use_all: bool,
}

#[pymethods]
impl VecEnv {
    #[new]
    fn new(scene: PathBuf, object: &str, num_envs: usize) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("a vector env needs at least 1 world"));
        }
        let (scene, theme) = scene_and_theme(&scene, object)?;
        Ok(Self {
            env: Mutex::new(VecStackEnv::new(&scene, &theme, num_envs)),
            n: scene.file.action.n,
            spec: scene.file.observation,
            use_all: scene.file.use_all_attempts,
        })
    }

    /// Starts the next episode of world i with episode seed `seeds[i]`.
    fn reset(&self, py: Python<'_>, seeds: Vec<u64>) -> PyResult<Vec<Vec<f32>>> {
        let obs = py.detach(|| self.worlds().reset(&seeds)).map_err(err)?;
        Ok(obs.into_iter().map(|o| self.spec.keep(o)).collect())
    }

    /// One attempt in every world: world i with `actions[i]` in [-1, 1]^2. A world whose
    /// episode ends starts its next one at once, seeded `next_seeds[i]`, in the same round
    /// trip; its first observation is the step's last element (`None` where it goes on).
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: Vec<Vec<f64>>,
        next_seeds: Vec<u64>,
    ) -> PyResult<Vec<VecStepTuple<'py>>> {
        let worlds = self.worlds().len();
        if actions.len() != worlds || next_seeds.len() != worlds {
            return Err(PyValueError::new_err(format!(
                "{} actions and {} seeds for {} worlds",
                actions.len(),
                next_seeds.len(),
                worlds
            )));
        }
        let world: Vec<[f32; 2]> = actions
            .iter()
            .map(|a| world_action(a, self.n))
            .collect::<PyResult<_>>()?;
        let steps = py.detach(|| self.worlds().step_autoreset(&world, &next_seeds));
        steps
            .into_iter()
            .map(|r| {
                let (s, next) = r.map_err(err)?;
                let (obs, reward, term, trunc, info) =
                    step_tuple(py, &s, (self.spec, self.use_all))?;
                let next = next.map(|o| self.spec.keep(o));
                Ok((obs, reward, term, trunc, info, next))
            })
            .collect()
    }
}

impl VecEnv {
    /// The worlds, locked (a panic while they were locked leaves them usable: each world's
    /// own thread reports its failures).
    fn worlds(&self) -> MutexGuard<'_, VecStackEnv> {
        self.env.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// A trained policy, acting on the observations a scene's world gives.
#[pyclass(module = "stackplay._core")]
struct Policy {
    policy: ScenePolicy,
}

#[pymethods]
impl Policy {
    /// Loads the policy in `dir` for the scene at `scene` (refused where it observes other
    /// components or was trained on another action space).
    #[new]
    fn new(dir: PathBuf, scene: PathBuf) -> PyResult<Self> {
        let scene = Scene::load(&scene).map_err(err)?;
        let policy = ScenePolicy::load(&dir, &scene).map_err(err)?;
        Ok(Self { policy })
    }

    /// The actor's action in [-1, 1]^2 for `obs` (the observed components), without the
    /// preset's tremor or the scene's observation noise.
    fn act(&self, obs: Vec<f32>) -> PyResult<Vec<f32>> {
        let mask = self.policy.spec.mask();
        let want = mask.iter().filter(|&&on| on).count();
        if obs.len() != want {
            return Err(PyValueError::new_err(format!(
                "an observation has {want} components here, got {}",
                obs.len()
            )));
        }
        let mut full = [0.0f32; 3];
        let mut given = obs.into_iter();
        for (slot, on) in full.iter_mut().zip(mask) {
            if on {
                *slot = given.next().unwrap_or(0.0);
            }
        }
        let a = self
            .policy
            .policy
            .act(&scale_obs(full, self.policy.spec))
            .map_err(err)?;
        Ok(a.into_iter().map(|v| v.clamp(-1.0, 1.0)).collect())
    }
}

/// A dataset's records as columns: `object`, then the 28 record columns, each a list.
fn columns<'py>(py: Python<'py>, ds: &Dataset) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let objects: Vec<&str> = ds
        .objects
        .iter()
        .flat_map(|o| std::iter::repeat_n(o.name.as_str(), o.records.len()))
        .collect();
    d.set_item("object", objects)?;
    for (i, name) in COLUMN_NAMES.iter().enumerate() {
        let col: Vec<f64> = ds
            .objects
            .iter()
            .flat_map(|o| o.records.iter().map(move |r| r.to_row()[i]))
            .collect();
        d.set_item(*name, col)?;
    }
    Ok(d)
}

/// The records of the dataset directory `path`, as columns.
#[pyfunction]
fn load_dataset<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let ds = Dataset::load(&path).map_err(err)?;
    columns(py, &ds)
}

/// The original VoxSim logs `dir/PREFIX-*.csv`, as columns (as `import-voxsim` reads them).
#[pyfunction]
fn load_voxsim<'py>(py: Python<'py>, dir: PathBuf, prefix: &str) -> PyResult<Bound<'py, PyDict>> {
    let ds = voxsim::import_voxsim(&dir, prefix).map_err(err)?;
    columns(py, &ds)
}

/// `stackplay cca --dataset PATH --rows ROWS --components C --json`, as its JSON text.
#[pyfunction]
#[pyo3(signature = (path, rows=1000, components=1))]
fn cca(py: Python<'_>, path: PathBuf, rows: usize, components: usize) -> PyResult<String> {
    let ds = Dataset::load(&path).map_err(err)?;
    let t = py
        .detach(|| stackplay::analysis::cca::cca_table(&ds, rows, components))
        .map_err(err)?;
    serde_json::to_string(&t).map_err(err)
}

/// `stackplay novelty ... --json` for the request `request` (a JSON object with the fields
/// of a window script's `Novelty(...)`), as its JSON text.
#[pyfunction]
fn novelty(py: Python<'_>, request: &str) -> PyResult<String> {
    let req: NoveltyRequest = serde_json::from_str(request)
        .map_err(|e| PyValueError::new_err(format!("novelty request: {e}")))?;
    let ds = Dataset::load(&req.dataset).map_err(err)?;
    let (specs, _) = req.specs().map_err(err)?;
    let results = py
        .detach(|| run_experiments(&ds, &specs, &Silent, |_| {}))
        .map_err(err)?;
    if let Some(dir) = &req.out {
        stackplay::novelty::experiment::write_all_outputs(&results, dir).map_err(err)?;
    }
    serde_json::to_string(&serde_json::json!({ "experiments": results })).map_err(err)
}

/// The seed of episode `index` of a run seeded `seed` (as `stackplay run` derives it).
#[pyfunction(name = "episode_seed")]
fn py_episode_seed(seed: u64, index: u64) -> u64 {
    episode_seed(seed, index)
}

/// The record columns' names, in order.
#[pyfunction]
fn column_names() -> Vec<&'static str> {
    COLUMN_NAMES.to_vec()
}

/// The module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(load_voxsim, m)?)?;
    m.add_function(wrap_pyfunction!(cca, m)?)?;
    m.add_function(wrap_pyfunction!(novelty, m)?)?;
    m.add_function(wrap_pyfunction!(py_episode_seed, m)?)?;
    m.add_function(wrap_pyfunction!(column_names, m)?)?;
    Ok(())
}
