//! Scoring the robot's response to the simulator's faults, from the
//! simulator's truth and the safety layer's verdicts: when the fault was
//! named, when the body's command went to zero, when the body stood still,
//! when it walked again after the fault cleared.

use serde::{Deserialize, Serialize};
use sheepdog_robot_io::sim::{Fault, FaultKind, Truth};
use sheepdog_safety::{Reason, Verdict};

/// Below this the body counts as standing, m/s.
const STANDING_MPS: f64 = 0.05;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultOutcome {
    pub kind: String,
    pub start_s: f64,
    pub duration_s: f64,
    pub calls_for_stop: bool,
    /// Fault start -> the safety layer names it (its watchdog's timeout
    /// is most of this: the silence has to last that long to be a fault).
    pub detected_after_ms: Option<f64>,
    /// Detection -> the body executes a zero-translation command (the stop
    /// went through the link and the controller's latency). Zero when the
    /// body had already stopped (e.g. the controller's own timeout on a lost link).
    pub stopped_after_ms: Option<f64>,
    /// Detection -> the body stands (its acceleration limit decides this).
    pub halted_after_ms: Option<f64>,
    /// Fault end -> the body walks again.
    pub resumed_after_ms: Option<f64>,
    /// Closest approach to a pedestrian while the fault lasted, metres.
    pub min_clearance_m: Option<f64>,
}

pub struct FaultScorer {
    faults: Vec<Fault>,
    outcomes: Vec<FaultOutcome>,
    /// Detection time per fault.
    detected_at: Vec<Option<f64>>,
}

/// The reason a stop-worthy fault is named by.
fn reason_for(kind: &FaultKind) -> Option<Reason> {
    match kind {
        FaultKind::LidarDrop => Some(Reason::LidarTimeout),
        FaultKind::CameraDrop { .. } => Some(Reason::CameraTimeout),
        FaultKind::LinkLoss => Some(Reason::StateTimeout),
        FaultKind::PacketLoss { .. } | FaultKind::LidarNoise { .. } | FaultKind::Kidnap { .. } => None,
    }
}

fn translating(v: &sheepdog_robot_io::types::VelocityCommand) -> bool {
    v.forward.hypot(v.side) > 1e-6
}

impl FaultScorer {
    pub fn new(faults: &[Fault]) -> Self {
        let outcomes = faults
            .iter()
            .map(|f| FaultOutcome { kind: f.kind.name().into(), start_s: f.start_s, duration_s: f.duration_s, calls_for_stop: f.kind.calls_for_stop(), ..Default::default() })
            .collect();
        Self { faults: faults.to_vec(), outcomes, detected_at: vec![None; faults.len()] }
    }

    /// One step: the truth after it and the safety layer's verdict in it.
    pub fn observe(&mut self, truth: &Truth<'_>, verdict: &Verdict) {
        let t = truth.time_s;
        let speed = truth.velocity[0].hypot(truth.velocity[1]);
        for (i, f) in self.faults.iter().enumerate() {
            let o = &mut self.outcomes[i];
            if f.active(t) {
                for p in truth.pedestrians.iter().filter(|p| p.active) {
                    let gap = (p.pos[0] - truth.pose_world.x).hypot(p.pos[1] - truth.pose_world.y);
                    let best = o.min_clearance_m.get_or_insert(gap);
                    *best = best.min(gap);
                }
                if let (None, Some(reason)) = (self.detected_at[i], reason_for(&f.kind)) {
                    if verdict.reasons.contains(&reason) {
                        self.detected_at[i] = Some(t);
                        o.detected_after_ms = Some(1e3 * (t - f.start_s));
                    }
                }
                if let Some(td) = self.detected_at[i] {
                    if o.stopped_after_ms.is_none() && !translating(&truth.executing) {
                        o.stopped_after_ms = Some(1e3 * (t - td).max(0.0));
                    }
                    if o.halted_after_ms.is_none() && speed < STANDING_MPS {
                        o.halted_after_ms = Some(1e3 * (t - td).max(0.0));
                    }
                }
            } else if t >= f.start_s + f.duration_s && o.resumed_after_ms.is_none() && translating(&truth.executing) {
                o.resumed_after_ms = Some(1e3 * (t - f.start_s - f.duration_s));
            }
        }
    }

    pub fn outcomes(&self) -> &[FaultOutcome] {
        &self.outcomes
    }
}
