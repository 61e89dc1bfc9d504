//! A fixed-capacity replay buffer of transitions with uniform sampling from a seeded RNG.

use rand::Rng;

use super::error::AgentError;

/// A ring buffer of `(obs, action, reward, next_obs, terminated)`, stored flat.
///
/// Only `terminated` is kept as the bootstrap mask: a time-limit truncation is stored as
/// not-done, so the critic still bootstraps from `next_obs` (as SB3's
/// `handle_timeout_termination`). Memory grows with use up to `capacity`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    /// Next slot to write.
    pos: usize,
    len: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
}

/// A sampled minibatch, row-major: `obs` is `len x obs_dim`, `done` is 1.0 on terminal steps.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Batch {
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub reward: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub done: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer; `capacity` is clamped to at least 1.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Self {
            obs_dim,
            act_dim,
            capacity: capacity.max(1),
            pos: 0,
            len: 0,
            obs: Vec::new(),
            act: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            terminated: Vec::new(),
        }
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number of transitions kept; older ones are overwritten first.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The slot the next transition goes to.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Observation and action sizes.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// Stores one transition; errors (storing nothing) when a slice has the wrong size.
    pub fn push(
        &mut self,
        obs: &[f32],
        act: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<(), AgentError> {
        let sizes = [
            ("observation", obs.len(), self.obs_dim),
            ("action", act.len(), self.act_dim),
            ("next observation", next_obs.len(), self.obs_dim),
        ];
        for (what, found, expected) in sizes {
            if found != expected {
                return Err(AgentError::Size {
                    what,
                    expected,
                    found,
                });
            }
        }
        let (od, ad, i) = (self.obs_dim, self.act_dim, self.pos);
        let t = if terminated { 1.0 } else { 0.0 };
        if self.len < self.capacity && i == self.len {
            self.obs.extend_from_slice(obs);
            self.act.extend_from_slice(act);
            self.reward.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.terminated.push(t);
        } else {
            self.obs[i * od..(i + 1) * od].copy_from_slice(obs);
            self.act[i * ad..(i + 1) * ad].copy_from_slice(act);
            self.reward[i] = reward;
            self.next_obs[i * od..(i + 1) * od].copy_from_slice(next_obs);
            self.terminated[i] = t;
        }
        self.pos = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// `n` transitions drawn uniformly with replacement (as SB3), into `out` (reused).
    /// An empty buffer gives an empty batch.
    pub fn sample_into(&self, n: usize, rng: &mut impl Rng, out: &mut Batch) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        out.obs.clear();
        out.act.clear();
        out.reward.clear();
        out.next_obs.clear();
        out.done.clear();
        if self.len == 0 {
            return;
        }
        for _ in 0..n {
            let i = rng.random_range(0..self.len);
            out.obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            out.act.extend_from_slice(&self.act[i * ad..(i + 1) * ad]);
            out.reward.push(self.reward[i]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * od..(i + 1) * od]);
            out.done.push(self.terminated[i]);
        }
    }

    /// The stored columns in slot order: obs, act, reward, next_obs, terminated (1.0/0.0).
    pub fn columns(&self) -> [&[f32]; 5] {
        [
            &self.obs,
            &self.act,
            &self.reward,
            &self.next_obs,
            &self.terminated,
        ]
    }

    /// Rebuilds a buffer from [`Self::columns`] output; `None` when the sizes do not agree.
    pub fn from_columns(
        obs_dim: usize,
        act_dim: usize,
        capacity: usize,
        pos: usize,
        cols: [Vec<f32>; 5],
    ) -> Option<Self> {
        let [obs, act, reward, next_obs, terminated] = cols;
        let len = reward.len();
        let ok = capacity >= 1
            && len <= capacity
            && obs.len() == len * obs_dim
            && next_obs.len() == len * obs_dim
            && act.len() == len * act_dim
            && terminated.len() == len
            && (if len < capacity {
                pos == len
            } else {
                pos < capacity
            });
        ok.then_some(Self {
            obs_dim,
            act_dim,
            capacity,
            pos,
            len,
            obs,
            act,
            reward,
            next_obs,
            terminated,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn wraps_at_capacity_overwriting_the_oldest() {
        let mut b = ReplayBuffer::new(1, 1, 3);
        for k in 0..5 {
            let x = k as f32;
            b.push(&[x], &[x], x, &[x], k == 4).unwrap();
        }
        assert_eq!(b.len(), 3);
        assert_eq!(b.position(), 2);
        // Slots: 0 <- 3, 1 <- 4, 2 <- 2.
        assert_eq!(b.columns()[2], &[3.0, 4.0, 2.0]);
        assert_eq!(b.columns()[4], &[0.0, 1.0, 0.0]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut batch = Batch::default();
        b.sample_into(200, &mut rng, &mut batch);
        assert!(batch.reward.iter().all(|r| [2.0, 3.0, 4.0].contains(r)));
        for r in [2.0, 3.0, 4.0] {
            assert!(
                batch.reward.contains(&r),
                "slot with reward {r} never sampled"
            );
        }
        // Rows stay aligned across columns.
        for (o, r) in batch.obs.iter().zip(&batch.reward) {
            assert_eq!(o, r);
        }
    }

    #[test]
    fn same_seed_same_samples() {
        let mut b = ReplayBuffer::new(2, 1, 100);
        for k in 0..50 {
            let x = k as f32;
            b.push(&[x, -x], &[x], x, &[x, x], false).unwrap();
        }
        let (mut x, mut y) = (Batch::default(), Batch::default());
        b.sample_into(32, &mut ChaCha8Rng::seed_from_u64(9), &mut x);
        b.sample_into(32, &mut ChaCha8Rng::seed_from_u64(9), &mut y);
        assert_eq!(x, y);
        assert_eq!(x.obs.len(), 64);
    }

    #[test]
    fn columns_round_trip() {
        let mut b = ReplayBuffer::new(1, 2, 4);
        for k in 0..6 {
            let x = k as f32;
            b.push(&[x], &[x, x], x, &[x], false).unwrap();
        }
        let cols = b.columns().map(<[f32]>::to_vec);
        let c = ReplayBuffer::from_columns(1, 2, 4, b.position(), cols).unwrap();
        let mut d = c.clone();
        assert!(
            d.push(&[1.0, 2.0], &[0.0, 0.0], 0.0, &[0.0], false)
                .is_err()
        );
        assert_eq!(d, c);
        assert_eq!(b, c);
        assert!(
            ReplayBuffer::from_columns(
                1,
                2,
                4,
                0,
                [vec![0.0], vec![], vec![0.0], vec![0.0], vec![0.0]]
            )
            .is_none()
        );
    }
}
