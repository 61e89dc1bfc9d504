//! Many stacking worlds stepped from one caller, each world on a thread of its own:
//! [`VecStackEnv`] steps them together (gymnasium's and SB3's vector environments), and
//! [`AsyncStackEnv`] steps each as soon as its action comes and hands back whichever are
//! done (envpool's asynchronous mode), so that no world waits for a slower one.

use std::sync::mpsc;
use std::time::Duration;

use crate::objects::ObjectDef;
use crate::scene::Scene;
use crate::sim::episodes::{EnvError, EnvHooks, StackEnv, Step};

/// A vector step with autoreset: the step, and the next episode's first observation where
/// the step ended one.
pub type Autoreset = (Step, Option<[f32; 3]>);

enum Command {
    Reset(u64),
    Step([f32; 2]),
    /// A step, and where it ends the episode, the next episode seeded so.
    StepReset([f32; 2], u64),
}

enum Reply {
    Reset([f32; 3]),
    Step(Box<Result<Step, EnvError>>),
    StepReset(Box<Result<Autoreset, EnvError>>),
    /// The worker panicked (its message); it has stopped.
    Panicked(String),
}

/// The message of a caught panic.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".to_owned())
}

/// What a worker's reply means when it is not the one expected.
fn unexpected(reply: Result<Reply, mpsc::RecvError>) -> EnvError {
    match reply {
        Ok(Reply::Panicked(msg)) => EnvError::WorkerPanicked(msg),
        _ => EnvError::WorkerGone,
    }
}

/// What an environment does on a command.
fn serve(env: &mut StackEnv, cmd: Command) -> Reply {
    match cmd {
        Command::Reset(seed) => Reply::Reset(env.reset(seed)),
        Command::Step(a) => Reply::Step(Box::new(env.step(a))),
        Command::StepReset(a, seed) => Reply::StepReset(Box::new(env.step(a).map(|s| {
            let next = s.done.then(|| env.reset(seed));
            (s, next)
        }))),
    }
}

/// `serve`, with a panic turned into its reply (the environment is not used again).
fn serve_caught(env: &mut StackEnv, cmd: Command) -> Reply {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| serve(env, cmd)))
        .unwrap_or_else(|payload| Reply::Panicked(panic_message(payload.as_ref())))
}

/// How long a vector env's thread polls for its next message before it sleeps, when there
/// are no more threads than cores: a step's reply, and the next command after the caller's
/// few microseconds of work, come sooner than a sleeping thread is woken on a virtual
/// machine.
const POLL: Duration = Duration::from_micros(100);

/// Receives from `rx`, polling for up to `poll` first.
fn recv_polling<T>(rx: &mpsc::Receiver<T>, poll: Duration) -> Result<T, mpsc::RecvError> {
    let start = std::time::Instant::now();
    loop {
        match rx.try_recv() {
            Ok(v) => return Ok(v),
            Err(mpsc::TryRecvError::Disconnected) => return Err(mpsc::RecvError),
            Err(mpsc::TryRecvError::Empty) if start.elapsed() < poll => std::hint::spin_loop(),
            Err(mpsc::TryRecvError::Empty) => return rx.recv(),
        }
    }
}

/// Environment `i` on its own thread, serving the commands of `rx_cmd` until the sender
/// goes or it panics; it polls for each command for `poll` before it sleeps. Each reply
/// goes to `reply`, which says whether anyone still listens.
fn spawn_worker(
    (scene, theme, hooks): (Scene, ObjectDef, EnvHooks),
    (i, poll): (u64, Duration),
    rx_cmd: mpsc::Receiver<Command>,
    reply: impl Fn(Reply) -> bool + Send + 'static,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let made = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            StackEnv::with_hooks(&scene, &theme, &hooks, i)
        }));
        let mut env = match made {
            Ok(env) => env,
            Err(payload) => {
                reply(Reply::Panicked(panic_message(payload.as_ref())));
                return;
            }
        };
        while let Ok(cmd) = recv_polling(&rx_cmd, poll) {
            let answer = serve_caught(&mut env, cmd);
            let stop = matches!(answer, Reply::Panicked(_));
            if !reply(answer) || stop {
                break;
            }
        }
    })
}

/// How long threads poll before they sleep, for `k` of them: [`POLL`] where there are no
/// more than cores, else none (a polling thread would take a core from a working one).
fn poll_for(k: usize) -> Duration {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    if k <= cores { POLL } else { Duration::ZERO }
}

/// k environments stepped together (for RL and batch evaluation): environment 0 on the
/// caller's thread, each other one on its own, so that k worlds keep k threads busy and
/// one of every step's round trips between threads is saved.
pub struct VecStackEnv {
    /// Environment 0 (`None` once it has panicked).
    local: Option<StackEnv>,
    /// Environments 1..k.
    workers: Vec<(mpsc::Sender<Command>, mpsc::Receiver<Reply>)>,
    handles: Vec<std::thread::JoinHandle<()>>,
    /// How long each thread polls for its next message before it sleeps.
    poll: Duration,
}

impl VecStackEnv {
    /// Starts `k` environments of `theme` (at least 1), `k - 1` of them on threads of their
    /// own.
    pub fn new(scene: &Scene, theme: &ObjectDef, k: usize) -> Self {
        Self::with_hooks(scene, theme, k, &EnvHooks::none())
    }

    /// As [`VecStackEnv::new`], with `hooks` joining each App (environment i is number i).
    pub fn with_hooks(scene: &Scene, theme: &ObjectDef, k: usize, hooks: &EnvHooks) -> Self {
        let mut workers = Vec::new();
        let mut handles = Vec::new();
        let poll = poll_for(k);
        for i in 1..k.max(1) {
            let (tx_cmd, rx_cmd) = mpsc::channel::<Command>();
            let (tx_reply, rx_reply) = mpsc::channel::<Reply>();
            let setup = (scene.clone(), theme.clone(), hooks.clone());
            let reply = move |r| tx_reply.send(r).is_ok();
            handles.push(spawn_worker(setup, (i as u64, poll), rx_cmd, reply));
            workers.push((tx_cmd, rx_reply));
        }
        let local = Some(StackEnv::with_hooks(scene, theme, hooks, 0));
        Self {
            local,
            workers,
            handles,
            poll,
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.workers.len() + 1
    }

    /// Always false: there is at least one environment.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Resets environment i with `seeds[i]` (one seed for each environment).
    pub fn reset(&mut self, seeds: &[u64]) -> Result<Vec<[f32; 3]>, EnvError> {
        self.round_trip(
            seeds.iter().map(|s| Command::Reset(*s)),
            |reply| match reply {
                Reply::Reset(obs) => Some(Ok(obs)),
                _ => None,
            },
        )
        .into_iter()
        .collect()
    }

    /// Steps environment i with `actions[i]`, all at once.
    pub fn step(&mut self, actions: &[[f32; 2]]) -> Vec<Result<Step, EnvError>> {
        self.round_trip(
            actions.iter().map(|a| Command::Step(*a)),
            |reply| match reply {
                Reply::Step(r) => Some(*r),
                _ => None,
            },
        )
    }

    /// As [`VecStackEnv::step`], and an environment whose episode the step ends starts its
    /// next one at once, seeded `next_seeds[i]`, in the same round trip: its first
    /// observation comes back beside the step (a vector environment's autoreset).
    pub fn step_autoreset(
        &mut self,
        actions: &[[f32; 2]],
        next_seeds: &[u64],
    ) -> Vec<Result<Autoreset, EnvError>> {
        let commands = actions
            .iter()
            .zip(next_seeds)
            .map(|(a, s)| Command::StepReset(*a, *s));
        self.round_trip(commands, |reply| match reply {
            Reply::StepReset(r) => Some(*r),
            _ => None,
        })
    }

    /// Gives environment i the i-th command: the others' first, then environment 0's on
    /// this thread while they work; takes each one's reply with `take` (`None`: not the
    /// reply expected). Environments without a command are left alone.
    fn round_trip<T>(
        &mut self,
        mut commands: impl Iterator<Item = Command>,
        take: impl Fn(Reply) -> Option<Result<T, EnvError>>,
    ) -> Vec<Result<T, EnvError>> {
        let first = commands.next();
        let sent: Vec<bool> = self
            .workers
            .iter()
            .zip(commands)
            .map(|((tx, _), c)| tx.send(c).is_ok())
            .collect();
        let mut replies = Vec::with_capacity(sent.len() + 1);
        if let Some(cmd) = first {
            let reply = match self.local.as_mut() {
                Some(env) => serve_caught(env, cmd),
                None => Reply::Panicked("environment 0 panicked before".to_owned()),
            };
            if matches!(reply, Reply::Panicked(_)) {
                self.local = None;
            }
            replies.push(Ok(reply));
        }
        let others = self.workers.iter().zip(sent);
        let poll = self.poll;
        replies.extend(others.map(|((_, rx), ok)| match ok {
            true => recv_polling(rx, poll),
            false => Err(mpsc::RecvError),
        }));
        replies
            .into_iter()
            .map(|reply| match reply {
                Ok(reply) if !matches!(reply, Reply::Panicked(_)) => {
                    take(reply).unwrap_or(Err(EnvError::WorkerGone))
                }
                other => Err(unexpected(other)),
            })
            .collect()
    }
}

impl Drop for VecStackEnv {
    fn drop(&mut self) {
        self.workers.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// What a world of an [`AsyncStackEnv`] hands back: the observation of a new episode, or an
/// attempt (with autoreset, as [`VecStackEnv::step_autoreset`]).
#[derive(Debug)]
pub enum Ready {
    Reset([f32; 3]),
    Step(Box<Result<Autoreset, EnvError>>),
}

/// k environments, each on its own thread, each stepped as soon as its action is sent and
/// handed back as soon as it is done, in the order they finish (envpool's asynchronous
/// mode): with more worlds than are received at once, the caller acts on the ready ones
/// while the others work, and no world waits for a slower one. A world's episodes depend
/// only on its own seeds and actions, so an agent that acts on each world's observations
/// alone gets the same records whatever the order.
pub struct AsyncStackEnv {
    commands: Vec<mpsc::Sender<Command>>,
    replies: mpsc::Receiver<(usize, Reply)>,
    /// Whether world i has been sent a command it has not answered.
    busy: Vec<bool>,
    /// Whether world i has panicked (its thread has stopped; it takes no more commands).
    dead: Vec<bool>,
    poll: Duration,
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl AsyncStackEnv {
    /// Starts `k` environments of `theme` (at least 1), each on a thread of its own.
    pub fn new(scene: &Scene, theme: &ObjectDef, k: usize) -> Self {
        let k = k.max(1);
        let (tx_reply, replies) = mpsc::channel();
        let poll = poll_for(k + 1);
        let mut commands = Vec::new();
        let mut handles = Vec::new();
        for i in 0..k {
            let (tx_cmd, rx_cmd) = mpsc::channel::<Command>();
            let setup = (scene.clone(), theme.clone(), EnvHooks::none());
            let tx = tx_reply.clone();
            let reply = move |r| tx.send((i, r)).is_ok();
            handles.push(spawn_worker(setup, (i as u64, poll), rx_cmd, reply));
            commands.push(tx_cmd);
        }
        Self {
            commands,
            replies,
            busy: vec![false; k],
            dead: vec![false; k],
            poll,
            handles,
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.commands.len()
    }

    /// Always false: there is at least one environment.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Starts world `world`'s next episode with `seed`; it is ready when reset.
    pub fn send_reset(&mut self, world: usize, seed: u64) -> Result<(), EnvError> {
        self.send(world, Command::Reset(seed))
    }

    /// Steps world `world` with `action`; where the attempt ends the episode, the next one
    /// starts at once with `next_seed`.
    pub fn send_step(
        &mut self,
        world: usize,
        action: [f32; 2],
        next_seed: u64,
    ) -> Result<(), EnvError> {
        self.send(world, Command::StepReset(action, next_seed))
    }

    /// Steps each world of `steps` (world, action) as [`AsyncStackEnv::send_step`] does,
    /// its next episode seeded `next_seed(world)`, after checking them all: none is sent
    /// where one is not there, is busy or dead, or is named twice.
    pub fn send_steps(
        &mut self,
        steps: &[(usize, [f32; 2])],
        next_seed: impl Fn(usize) -> u64,
    ) -> Result<(), EnvError> {
        for (k, &(world, _)) in steps.iter().enumerate() {
            self.check_free(world)?;
            if steps[..k].iter().any(|&(w, _)| w == world) {
                return Err(EnvError::WorldTwice(world));
            }
        }
        for &(world, action) in steps {
            self.send_step(world, action, next_seed(world))?;
        }
        Ok(())
    }

    /// Waits until `m` worlds (at least 1, at most those working) are ready and hands them
    /// back with their numbers, in the order they finished.
    pub fn recv(&mut self, m: usize) -> Result<Vec<(usize, Ready)>, EnvError> {
        let working = self.working();
        if m == 0 || m > working {
            return Err(EnvError::NothingToReceive(m, working));
        }
        (0..m).map(|_| self.recv_one()).collect()
    }

    /// The number of worlds working: sent a command they have not handed back.
    pub fn working(&self) -> usize {
        self.busy.iter().filter(|&&b| b).count()
    }

    /// The next world to finish. A world that panics is dead from then on; its panic is
    /// its answer where it was working, and otherwise (it panicked while being built)
    /// waits for its next command.
    fn recv_one(&mut self) -> Result<(usize, Ready), EnvError> {
        loop {
            let (world, reply) =
                recv_polling(&self.replies, self.poll).map_err(|_| EnvError::WorkerGone)?;
            if matches!(reply, Reply::Panicked(_)) {
                self.dead[world] = true;
            }
            if !std::mem::replace(&mut self.busy[world], false) {
                continue;
            }
            let ready = match reply {
                Reply::Reset(obs) => Ready::Reset(obs),
                Reply::StepReset(r) => Ready::Step(r),
                other => Ready::Step(Box::new(Err(unexpected(Ok(other))))),
            };
            return Ok((world, ready));
        }
    }

    /// Whether world `world` can take a command: it exists, is not busy and has not died.
    fn check_free(&self, world: usize) -> Result<(), EnvError> {
        match self.busy.get(world) {
            None => Err(EnvError::NoSuchWorld(world, self.len())),
            Some(true) => Err(EnvError::WorldBusy(world)),
            Some(false) if self.dead[world] => Err(EnvError::WorkerGone),
            Some(false) => Ok(()),
        }
    }

    fn send(&mut self, world: usize, cmd: Command) -> Result<(), EnvError> {
        self.check_free(world)?;
        self.commands[world]
            .send(cmd)
            .map_err(|_| EnvError::WorkerGone)?;
        self.busy[world] = true;
        Ok(())
    }
}

impl Drop for AsyncStackEnv {
    fn drop(&mut self) {
        self.commands.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
