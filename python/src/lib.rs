//! `stackplay._core`: the library's stacking world, datasets, CCA, novelty runs and
//! trained policies for Python. Each function calls the same library code as its CLI
//! command; every error becomes a `ValueError` carrying the CLI's one-line message. The
//! Python package (`python/pysrc/stackplay`) wraps these in gymnasium and pandas types.

use std::path::{Path, PathBuf};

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
use stackplay::sim::episodes::{EnvError, StackEnv, Step, episode_seed};
use stackplay::sim::vector::{AsyncStackEnv, Ready, VecStackEnv};

/// Any library error as a Python `ValueError` with the CLI's message.
fn err(e: impl std::error::Error + 'static) -> PyErr {
    PyValueError::new_err(stackplay::error::message(&e))
}

/// The scene at `path` and its object `object` (without one, the destination's own kind,
/// as an agent preset's theme defaults).
fn scene_and_theme(
    path: &Path,
    object: Option<&str>,
) -> PyResult<(Scene, stackplay::objects::ObjectDef)> {
    let scene = Scene::load(path).map_err(err)?;
    let name = object.unwrap_or(&scene.file.destination);
    let theme = scene.theme(name).map_err(err)?.clone();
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

/// Actions of gymnasium's box for many worlds, all checked before any world steps, so that
/// a bad one leaves every world as it was.
fn world_actions(actions: &[Vec<f64>], n: f32) -> PyResult<Vec<[f32; 2]>> {
    let world: Vec<[f32; 2]> = actions
        .iter()
        .map(|a| world_action(a, n))
        .collect::<PyResult<_>>()?;
    let inside = |v: f32| (0.0..=n).contains(&v);
    if let Some(&[x, z]) = world.iter().find(|[x, z]| !(inside(*x) && inside(*z))) {
        return Err(err(EnvError::ActionOutOfRange(x, z, n)));
    }
    Ok(world)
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

/// What one attempt gives gymnasium: obs, reward, terminated (every object in one tower and
/// the episode over),
/// truncated (over at the attempt limit), and the record row with the outcome.
type StepTuple<'py> = (Vec<f32>, f64, bool, bool, Bound<'py, PyDict>);

/// The vector env's worlds, let into `Python::detach`. Its `Send` bound keeps values that
/// need the GIL out of the closure, which runs on this same thread; the worlds hold no
/// Python values, and one of them, world 0, is tied to this thread (a bevy App) and stays
/// on it.
struct OnThisThread<'a>(&'a mut VecStackEnv);

// SAFETY: `Python::detach` runs its closure on the calling thread and returns once it has
// run, so the worlds never reach another thread; they hold no Python objects.
unsafe impl Send for OnThisThread<'_> {}

impl<'a> OnThisThread<'a> {
    /// The worlds (a method, so that a closure captures the wrapper, not its field).
    fn get(self) -> &'a mut VecStackEnv {
        self.0
    }
}

/// A vector step, column by column: every world's observation (one flat row after
/// another), rewards, terminated, truncated and infos.
type VecStepColumns<'py> = (
    Vec<f32>,
    Vec<f64>,
    Vec<bool>,
    Vec<bool>,
    Vec<Bound<'py, PyDict>>,
);

fn step_tuple<'py>(py: Python<'py>, s: &Step, spec: ObservationSpec) -> PyResult<StepTuple<'py>> {
    let info = PyDict::new(py);
    info.set_item("record", record_dict(py, &s.record)?)?;
    info.set_item("outcome", outcome_name(s.outcome))?;
    Ok((
        spec.keep(s.obs),
        f64::from(s.reward),
        s.terminated,
        s.done && !s.terminated,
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
    #[pyo3(signature = (scene, object=None))]
    fn new(scene: PathBuf, object: Option<&str>) -> PyResult<Self> {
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
        step_tuple(py, &s, self.scene.file.observation)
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

    /// Bounds of the observed components: the stack height in [0, N] (the scene's objects), the
    /// centre of gravity's x and z within the action area's width either side of the
    /// destination (an object that rolls farther is observed at the bound).
    #[getter]
    fn obs_bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let a = &self.scene.file.action;
        let w = a.n * a.width_per_unit;
        let spec = self.scene.file.observation;
        let top = self.scene.file.tower.objects as f32;
        (spec.keep([0.0, -w, -w]), spec.keep([top, w, w]))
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

/// `n` worlds of one object stepped together with the GIL released: world 0 on the calling
/// thread (so the env is used from the thread that made it), each other on its own.
/// World i's episode k is seeded `episode_seed(seed, k * n + i)`; the seeds are kept here
/// so that a step is one call with nothing computed per world in Python.
#[pyclass(unsendable, module = "stackplay._core")]
struct VecEnv {
    env: VecStackEnv,
    book: WorldBook,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (scene, object, num_envs))]
    fn new(scene: PathBuf, object: Option<&str>, num_envs: usize) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("a vector env needs at least 1 world"));
        }
        let (scene, theme) = scene_and_theme(&scene, object)?;
        Ok(Self {
            env: VecStackEnv::new(&scene, &theme, num_envs),
            book: WorldBook::new(&scene, num_envs),
        })
    }

    /// Starts episode 0 of every world, seeded from `seed` (without one, the last seed
    /// given, 0 at first); the observations one flat row after another.
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<Vec<f32>> {
        self.book.restart(seed);
        let seeds = self.book.seeds(0);
        let worlds = OnThisThread(&mut self.env);
        let obs = py.detach(move || worlds.get().reset(&seeds)).map_err(err)?;
        Ok(obs
            .into_iter()
            .flat_map(|o| self.book.spec.keep(o))
            .collect())
    }

    /// One attempt in every world: world i with `actions[i]` in [-1, 1]^2. A world whose
    /// episode ends starts its next one at once, in the same round trip: its row of the
    /// observations is the new episode's first, and its info holds the ended episode's
    /// last as `final_observation`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<Vec<f64>>,
    ) -> PyResult<VecStepColumns<'py>> {
        if actions.len() != self.book.worlds() {
            return Err(PyValueError::new_err(format!(
                "{} actions for {} worlds",
                actions.len(),
                self.book.worlds()
            )));
        }
        let world = world_actions(&actions, self.book.n)?;
        let next_seeds = self.book.seeds(1);
        let worlds = OnThisThread(&mut self.env);
        let steps = py.detach(move || worlds.get().step_autoreset(&world, &next_seeds));
        // every world's episode count follows its world before a failure is raised, so
        // that the seeds stay right for the worlds that stepped
        let mut failed = None;
        let mut cols: VecStepColumns<'py> = Default::default();
        for (i, r) in steps.into_iter().enumerate() {
            let (s, next) = match r {
                Ok(step) => step,
                Err(e) => {
                    failed.get_or_insert(e);
                    continue;
                }
            };
            self.book.push_step(py, &mut cols, i, (&s, next))?;
        }
        match failed {
            Some(e) => Err(err(e)),
            None => Ok(cols),
        }
    }
}

/// What a vector env keeps beside its worlds: the scene's action range and observation,
/// the seed, and the episode each world plays. World i's
/// episode k is seeded `episode_seed(seed, k * n + i)`.
struct WorldBook {
    n: f32,
    spec: ObservationSpec,
    seed: u64,
    episodes: Vec<u64>,
}

impl WorldBook {
    fn new(scene: &Scene, worlds: usize) -> Self {
        Self {
            n: scene.file.action.n,
            spec: scene.file.observation,
            seed: 0,
            episodes: vec![0; worlds],
        }
    }

    fn worlds(&self) -> usize {
        self.episodes.len()
    }

    /// Every world back at episode 0, seeded from `seed` (without one, the last given).
    fn restart(&mut self, seed: Option<u64>) {
        self.seed = seed.unwrap_or(self.seed);
        self.episodes.fill(0);
    }

    /// The seed of the episode `ahead` of the one world `world` plays.
    fn seed_of(&self, world: usize, ahead: u64) -> u64 {
        let n = self.episodes.len() as u64;
        episode_seed(self.seed, (self.episodes[world] + ahead) * n + world as u64)
    }

    /// Each world's seed for the episode `ahead` of the one it plays.
    fn seeds(&self, ahead: u64) -> Vec<u64> {
        (0..self.worlds()).map(|i| self.seed_of(i, ahead)).collect()
    }

    /// World `world`'s step as a row of the columns: its observation, or where the step
    /// ended the episode, the next one's first (`next`; the step's is then
    /// `final_observation` in `info`, and the world's episode count moves on).
    fn push_step<'py>(
        &mut self,
        py: Python<'py>,
        cols: &mut VecStepColumns<'py>,
        world: usize,
        (s, next): (&Step, Option<[f32; 3]>),
    ) -> PyResult<()> {
        let (obs, reward, term, trunc, info) = step_tuple(py, s, self.spec)?;
        match next {
            Some(first) => {
                info.set_item("final_observation", obs)?;
                cols.0.extend(self.spec.keep(first));
                self.episodes[world] += 1;
            }
            None => cols.0.extend(obs),
        }
        cols.1.push(reward);
        cols.2.push(term);
        cols.3.push(trunc);
        cols.4.push(info);
        Ok(())
    }
}

/// What `AsyncEnv.recv` hands back: the worlds' numbers, then the columns of a vector step.
type AsyncColumns<'py> = (Vec<usize>, VecStepColumns<'py>);

/// `n` worlds of one object, each on its own thread, each stepped as soon as its action is
/// sent and received, `batch` at a time, in the order they finish (envpool's asynchronous
/// mode). Seeds as in `VecEnv`: world i's episode k is seeded `episode_seed(seed, k * n + i)`.
#[pyclass(unsendable, module = "stackplay._core")]
struct AsyncEnv {
    env: AsyncStackEnv,
    /// Worlds received but not handed back yet: the rest of a batch in which one world
    /// failed (its error was raised; these come back first at the next `recv`).
    pending: Vec<(usize, Ready)>,
    batch: usize,
    book: WorldBook,
}

#[pymethods]
impl AsyncEnv {
    #[new]
    #[pyo3(signature = (scene, object, num_envs, batch_size))]
    fn new(
        scene: PathBuf,
        object: Option<&str>,
        num_envs: usize,
        batch_size: usize,
    ) -> PyResult<Self> {
        if num_envs == 0 || batch_size == 0 || batch_size > num_envs {
            return Err(PyValueError::new_err(format!(
                "an async env needs 1 <= batch_size <= num_envs, got {batch_size} of {num_envs}"
            )));
        }
        let (scene, theme) = scene_and_theme(&scene, object)?;
        Ok(Self {
            env: AsyncStackEnv::new(&scene, &theme, num_envs),
            pending: Vec::new(),
            batch: batch_size,
            book: WorldBook::new(&scene, num_envs),
        })
    }

    /// Starts episode 0 of every world, seeded from `seed` (without one, the last seed
    /// given), once the worlds still working have finished (their attempts are dropped);
    /// the worlds are ready, with reward 0, at the next `recv`s.
    #[pyo3(signature = (seed=None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        let (working, env) = (self.env.working(), &mut self.env);
        if working > 0 {
            py.detach(move || env.recv(working)).map_err(err)?;
        }
        self.pending.clear();
        self.book.restart(seed);
        for (i, s) in self.book.seeds(0).into_iter().enumerate() {
            self.env.send_reset(i, s).map_err(err)?;
        }
        Ok(())
    }

    /// Steps world `env_ids[i]` with `actions[i]` in [-1, 1]^2 (every action and world
    /// checked before any is sent).
    fn send(&mut self, actions: Vec<Vec<f64>>, env_ids: Vec<usize>) -> PyResult<()> {
        if actions.len() != env_ids.len() {
            return Err(PyValueError::new_err(format!(
                "{} actions for {} worlds",
                actions.len(),
                env_ids.len()
            )));
        }
        let world = world_actions(&actions, self.book.n)?;
        let steps: Vec<(usize, [f32; 2])> = env_ids.into_iter().zip(world).collect();
        let book = &self.book;
        self.env
            .send_steps(&steps, |i| book.seed_of(i, 1))
            .map_err(err)?;
        Ok(())
    }

    /// Waits for the next `batch_size` worlds to be ready: their numbers, observations,
    /// rewards, terminated, truncated and infos, as `VecEnv.step` gives them. A world that
    /// failed raises its error, naming it; the others of its batch come back first at the
    /// next `recv`.
    fn recv<'py>(&mut self, py: Python<'py>) -> PyResult<AsyncColumns<'py>> {
        let (need, env) = (self.batch.saturating_sub(self.pending.len()), &mut self.env);
        if need > 0 {
            let more = py.detach(move || env.recv(need)).map_err(err)?;
            self.pending.extend(more);
        }
        let mut ready: Vec<(usize, Ready)> = self.pending.drain(..self.batch).collect();
        if let Some(j) = ready
            .iter()
            .position(|(_, r)| matches!(r, Ready::Step(s) if s.is_err()))
        {
            let (world, failed) = ready.remove(j);
            self.pending.splice(0..0, ready);
            let why = match failed {
                Ready::Step(r) => (*r).err().map(|e| stackplay::error::message(&e)),
                Ready::Reset(_) => None,
            };
            return Err(PyValueError::new_err(format!(
                "world {world}: {}",
                why.unwrap_or_default()
            )));
        }
        let mut ids = Vec::with_capacity(ready.len());
        let mut cols: VecStepColumns<'py> = Default::default();
        for (i, r) in ready {
            ids.push(i);
            match r {
                Ready::Reset(obs) => {
                    cols.0.extend(self.book.spec.keep(obs));
                    cols.1.push(0.0);
                    cols.2.push(false);
                    cols.3.push(false);
                    cols.4.push(PyDict::new(py));
                }
                Ready::Step(r) => {
                    let (s, next) = (*r).map_err(err)?; // none fails: checked above
                    self.book.push_step(py, &mut cols, i, (&s, next))?;
                }
            }
        }
        Ok((ids, cols))
    }

    /// The number of worlds handed back by each `recv`.
    #[getter]
    fn batch_size(&self) -> usize {
        self.batch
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
    m.add_class::<AsyncEnv>()?;
    m.add_class::<Policy>()?;
    m.add_function(wrap_pyfunction!(load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(load_voxsim, m)?)?;
    m.add_function(wrap_pyfunction!(cca, m)?)?;
    m.add_function(wrap_pyfunction!(novelty, m)?)?;
    m.add_function(wrap_pyfunction!(py_episode_seed, m)?)?;
    m.add_function(wrap_pyfunction!(column_names, m)?)?;
    Ok(())
}
