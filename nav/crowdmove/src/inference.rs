//! The policy as the robot runs it: the trained weights loaded through the
//! engine's `VarBuilder` and run through its graph (CPU backend or a GPU
//! adapter), deterministic (the action means).

use std::collections::HashMap;
use std::path::Path;

use sheepdog_engine::models::crowdmove::CrowdMove;
use sheepdog_engine::weights::VarBuilder;
use sheepdog_engine::{CompiledGraph, Device};

use crate::controller::Controller;
use crate::error::{CrowdMoveError, Result};
use crate::policy::{AUX, BEAMS, STACK};
use crate::rollout::observation;
use crate::world::{Action, Status, World};

/// The engine-backed policy, one compiled graph per batch size.
pub struct EnginePolicy {
    model: CrowdMove,
    device: Device,
    compiled: HashMap<usize, CompiledGraph>,
}

impl EnginePolicy {
    pub fn load(path: &Path, device: Device) -> Result<Self> {
        let vb = VarBuilder::from_safetensors(path)?;
        Ok(Self { model: CrowdMove::load(&vb)?, device, compiled: HashMap::new() })
    }

    pub fn adapter_name(&self) -> String {
        self.device.adapter_name()
    }

    /// Action means (forward speed m/s, yaw rate rad/s) for a batch:
    /// `scans` B x 3 x 512 normalised, `aux` B x 4.
    pub fn infer(&mut self, scans: &[f32], aux: &[f32]) -> Result<Vec<[f32; 2]>> {
        let n = aux.len() / AUX;
        if n == 0 || scans.len() != n * STACK * BEAMS || aux.len() != n * AUX {
            return Err(CrowdMoveError::Config(format!("policy input of {} scan values and {} others is not a batch", scans.len(), aux.len())));
        }
        if !self.compiled.contains_key(&n) {
            let graph = self.model.build(n)?;
            self.compiled.insert(n, self.device.compile(&graph)?);
        }
        let Some(graph) = self.compiled.get_mut(&n) else { return Err(CrowdMoveError::Config("graph cache".into())) };
        let out = graph.run(&[bytemuck::cast_slice(scans), bytemuck::cast_slice(aux)])?;
        let a = out.into_iter().next().unwrap_or_default();
        Ok(a.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
    }
}

/// Every robot of a world driven by the policy through the engine, all
/// robots in one batch.
pub struct CrowdMoveController {
    pub policy: EnginePolicy,
}

impl Controller for CrowdMoveController {
    fn actions(&mut self, world: &World) -> Vec<Action> {
        policy_actions(world, |s, a| self.policy.infer(s, a))
    }
}

/// Every robot's observation in one batch through `infer` (action means),
/// the means as unicycle commands for the active robots; the robots stop
/// if inference fails.
fn policy_actions(world: &World, infer: impl FnOnce(&[f32], &[f32]) -> Result<Vec<[f32; 2]>>) -> Vec<Action> {
    let (mut scans, mut aux) = (Vec::new(), Vec::new());
    for i in 0..world.robots.len() {
        observation(world, i, &mut scans, &mut aux);
    }
    match infer(&scans, &aux) {
        Ok(a) => a
            .iter()
            .zip(&world.robots)
            .map(|(a, r)| if r.status == Status::Active { Action::Unicycle { v: a[0] as f64, w: a[1] as f64 } } else { Action::Unicycle { v: 0.0, w: 0.0 } })
            .collect(),
        Err(e) => {
            tracing::error!("crowdmove inference failed: {e}; robots stop");
            vec![Action::Unicycle { v: 0.0, w: 0.0 }; world.robots.len()]
        }
    }
}

/// Median wall time of one single-robot inference over `runs`, milliseconds.
pub fn time_one_inference(policy: &mut EnginePolicy, runs: usize) -> Result<f64> {
    let scans = vec![0.3f32; STACK * BEAMS];
    let aux = [3.0f32, 0.2, 0.5, 0.1];
    policy.infer(&scans, &aux)?;
    let mut t: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let s = std::time::Instant::now();
            let r = policy.infer(&scans, &aux);
            (s.elapsed().as_secs_f64() * 1e3, r.is_ok())
        })
        .filter(|(_, ok)| *ok)
        .map(|(t, _)| t)
        .collect();
    t.sort_by(f64::total_cmp);
    Ok(t.get(t.len() / 2).copied().unwrap_or(f64::NAN))
}

/// Every robot of a world driven by the training-side network (candle),
/// the action means: the same decisions as [`CrowdMoveController`] (a test
/// checks the two graphs agree), for evaluating a policy during training
/// without saving it.
pub struct CandleController<'a> {
    pub policy: &'a crate::policy::Policy,
}

impl Controller for CandleController<'_> {
    fn actions(&mut self, world: &World) -> Vec<Action> {
        policy_actions(world, |s, a| Ok(self.policy.forward_host(s, a)?.0))
    }
}
