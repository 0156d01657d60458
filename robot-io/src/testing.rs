//! Test rigs shared by the crate's tests and the CLI's (feature `testing`).

use crate::capture::RunRecorder;
use crate::error::Result;
use crate::robot::Observations;
use crate::sim::{Scenario, Sim, SimReport};
use crate::types::{RobotMode, VelocityCommand};

/// Walks the simulated robot forward at 0.2 m/s, open loop, for the
/// scenario's duration, recording every step (with the true pose and
/// pedestrians) and handing each step's observations to `each`.
pub fn record_walk(scn: &Scenario, rec: &mut RunRecorder, mut each: impl FnMut(&Observations)) -> Result<SimReport> {
    let mut sim = Sim::new(scn)?;
    sim.keep_packets(rec.wants_packets());
    for _ in 0..(scn.duration_s / scn.step_s).round() as u64 {
        let cmd = VelocityCommand { stamp: sim.truth().time_s, forward: 0.2, mode: RobotMode::Walk, ..Default::default() };
        let obs = sim.step(scn.step_s, &cmd)?;
        let peds: Vec<[f64; 2]> = sim.truth().pedestrians.iter().filter(|p| p.active).map(|p| p.pos).collect();
        rec.observe(&obs, Some((sim.truth().pose_world, &peds)));
        each(&obs);
    }
    Ok(sim.report(1.0))
}
