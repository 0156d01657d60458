//! Many training worlds stepped together, every active robot of every
//! world sharing one policy (centralised learning, decentralised
//! execution): observations gathered into one batch, actions handed back.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::controller::goal_and_velocity;
use crate::eval::train_stream;
use crate::policy::{AUX, BEAMS, STACK};
use crate::scenes::{default_crossing_share, training_scene_mixed};
use crate::world::{Action, Status, StepOutcome, World, WorldConfig};

/// The published reward: progress toward the goal (x2.5), +15 on arrival,
/// -15 on collision, a penalty on yaw rates above 0.7 rad/s.
pub fn reward(o: &StepOutcome) -> f32 {
    if o.collided {
        -15.0
    } else if o.arrived {
        15.0
    } else {
        let w = o.yaw_rate.abs();
        (2.5 * o.progress_m - if w > 0.7 { 0.1 * w } else { 0.0 }) as f32
    }
}

/// One robot's observation in the policy's layout.
pub fn observation(world: &World, i: usize, scans: &mut Vec<f32>, aux: &mut Vec<f32>) {
    let r = &world.robots[i];
    for k in 0..STACK {
        // A robot that has not yet seen three scans repeats its oldest.
        let s = r.scans.get(k).or_else(|| r.scans.first());
        match s {
            Some(s) if s.len() == BEAMS => scans.extend_from_slice(s),
            _ => scans.extend(std::iter::repeat_n(0.5f32, BEAMS)),
        }
    }
    aux.extend_from_slice(&goal_and_velocity(world, i));
}

/// The training worlds of one run.
pub struct Envs {
    pub worlds: Vec<World>,
    /// Robot-episode ids per world and robot, for the trajectories.
    pub episode: Vec<Vec<usize>>,
    next_episode: usize,
    scenes_built: u64,
    seed: u64,
    pub stage: u8,
    /// Share of the scenes that are circle crossings.
    pub crossing_share: f64,
    pub time_limit_s: f64,
    config: WorldConfig,
    /// Finished robot-episodes since the last call to [`Envs::take_stats`]:
    /// (arrived, collided, timed out).
    stats: (usize, usize, usize),
}

/// A robot that needs an action this step.
#[derive(Clone, Copy, Debug)]
pub struct Slot {
    pub env: usize,
    pub robot: usize,
    pub episode: usize,
}

/// What a step did to one slot.
#[derive(Clone, Copy, Debug)]
pub struct Transition {
    pub reward: f32,
    /// Arrived or collided: the return ends here.
    pub terminal: bool,
    /// Ran out of time (or the world was reset): the return is cut here.
    pub truncated: bool,
}

impl Envs {
    /// `count` worlds of the stage's default scene mix.
    pub fn new(count: usize, stage: u8, seed: u64, time_limit_s: f64) -> Self {
        Self::with_mix(count, stage, default_crossing_share(stage), seed, time_limit_s)
    }

    /// `count` worlds of which `crossing_share` of the scenes are circle crossings.
    pub fn with_mix(count: usize, stage: u8, crossing_share: f64, seed: u64, time_limit_s: f64) -> Self {
        let mut e = Self { worlds: Vec::new(), episode: Vec::new(), next_episode: 0, scenes_built: 0, seed, stage, crossing_share, time_limit_s, config: WorldConfig::default(), stats: (0, 0, 0) };
        for _ in 0..count {
            let (w, ids) = e.new_world();
            e.worlds.push(w);
            e.episode.push(ids);
        }
        e
    }

    fn new_world(&mut self) -> (World, Vec<usize>) {
        let mut rng = crate::rng(train_stream(self.seed, self.scenes_built));
        self.scenes_built += 1;
        let w = training_scene_mixed(self.stage, self.crossing_share, &mut rng, &self.config);
        let ids = (0..w.robots.len()).map(|k| self.next_episode + k).collect();
        self.next_episode += w.robots.len();
        (w, ids)
    }

    /// Every active robot, in a fixed order.
    pub fn slots(&self) -> Vec<Slot> {
        let mut s = Vec::new();
        for (env, w) in self.worlds.iter().enumerate() {
            for (robot, r) in w.robots.iter().enumerate() {
                if r.status == Status::Active {
                    s.push(Slot { env, robot, episode: self.episode[env][robot] });
                }
            }
        }
        s
    }

    /// The observations of `slots`, flattened: scans `len x 1536`, aux `len x 4`.
    pub fn observe(&self, slots: &[Slot]) -> (Vec<f32>, Vec<f32>) {
        let mut scans = Vec::with_capacity(slots.len() * STACK * BEAMS);
        let mut aux = Vec::with_capacity(slots.len() * AUX);
        for s in slots {
            observation(&self.worlds[s.env], s.robot, &mut scans, &mut aux);
        }
        (scans, aux)
    }

    /// Steps every world with `actions[k]` for `slots[k]`; worlds that are
    /// done or out of time are replaced by new scenes.
    pub fn step(&mut self, slots: &[Slot], actions: &[Action]) -> Vec<Transition> {
        let mut per_world: Vec<Vec<Action>> = self.worlds.iter().map(|w| vec![Action::Unicycle { v: 0.0, w: 0.0 }; w.robots.len()]).collect();
        for (s, a) in slots.iter().zip(actions) {
            per_world[s.env][s.robot] = *a;
        }
        let outcomes: Vec<Vec<StepOutcome>> = self.worlds.par_iter_mut().zip(per_world.par_iter()).map(|(w, a)| w.step(a)).collect();
        let mut out: Vec<Transition> = slots
            .iter()
            .map(|s| {
                let o = &outcomes[s.env][s.robot];
                Transition { reward: reward(o), terminal: o.collided || o.arrived, truncated: false }
            })
            .collect();
        for s in slots {
            let o = &outcomes[s.env][s.robot];
            if o.collided {
                self.stats.1 += 1;
            } else if o.arrived {
                self.stats.0 += 1;
            }
        }
        for env in 0..self.worlds.len() {
            let w = &self.worlds[env];
            if w.all_done() || w.time_s >= self.time_limit_s {
                let timed_out = w.robots.iter().filter(|r| r.status == Status::Active).count();
                self.stats.2 += timed_out;
                for (k, s) in slots.iter().enumerate() {
                    if s.env == env && !out[k].terminal {
                        out[k].truncated = true;
                    }
                }
                let (nw, ids) = self.new_world();
                self.worlds[env] = nw;
                self.episode[env] = ids;
            }
        }
        out
    }

    /// (arrived, collided, timed out) robot-episodes since the last call.
    pub fn take_stats(&mut self) -> (usize, usize, usize) {
        std::mem::take(&mut self.stats)
    }
}

/// A standard normal draw (Box-Muller) from the run's generator.
pub fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}
