//! Teleoperation in the one control loop on the simulated campus: a
//! teleop command replaces the planner's, and the safety layer filters it
//! as it filters the planner's (speed limits, the start-up stop while no
//! sensor has been heard); without a command the planner drives.

use sheepdog_mission::control::LoopParts;
use sheepdog_mission::stages::WaypointPatrol;
use sheepdog_mission::{drive, ControlLoop, RobotConfig};
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::robot::Robot;
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};
use sheepdog_safety::Action;

fn run(teleop: Option<VelocityCommand>, seconds: f64) -> (Vec<(VelocityCommand, VelocityCommand, Action)>, u64) {
    let scn = Scenario { seed: 4, duration_s: seconds, crowd: CrowdConfig { count: 0, ..Default::default() }, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    let cfg = RobotConfig { start_pose: scn.start, patrol: scn.world.patrol.clone(), patrol_speed_mps: scn.patrol_speed_mps, ..Default::default() };
    let rig = sim.cameras().to_vec();
    let mut parts = LoopParts::standard(&cfg, &rig, Box::new(WaypointPatrol::new(cfg.patrol.clone(), cfg.patrol_speed_mps)), None);
    if let Some(cmd) = teleop {
        parts.teleop = Some(Box::new(move |now| Some(VelocityCommand { stamp: now, ..cmd })));
    }
    let mut control = ControlLoop::new(parts);
    let steps = (seconds / scn.step_s).round() as u64;
    let (mut k, mut seen) = (0u64, Vec::new());
    drive(&mut sim, &mut control, |_, _, _, out| {
        k += 1;
        seen.push((out.planned, out.command, out.verdict.action.clone()));
        k < steps
    })
    .unwrap();
    (seen, control.report().teleop_steps)
}

#[test]
fn a_teleop_command_replaces_the_planners_and_meets_the_same_guard() {
    // faster than the safety layer allows, and a turn
    let teleop = VelocityCommand { forward: 3.0, side: 0.0, yaw_rate: 0.4, mode: RobotMode::Walk, ..Default::default() };
    let (steps, teleop_steps) = run(Some(teleop), 3.0);
    assert_eq!(teleop_steps, steps.len() as u64);
    let limit = sheepdog_safety::SafetyConfig::default().max_forward_mps;
    // every planned command is the teleop one; none sent exceeds the limit
    assert!(steps.iter().all(|(planned, _, _)| planned.forward == 3.0 && planned.yaw_rate == 0.4));
    assert!(steps.iter().all(|(_, sent, _)| sent.forward <= limit + 1e-9), "a command above {limit} m/s went out");
    // the first step has heard no sensor yet: stopped like any command
    assert!(matches!(steps[0].2, Action::Stop), "{:?}", steps[0].2);
    assert_eq!(steps[0].1.forward, 0.0);
    // once the sensors are up the robot follows it, capped at the limit
    let following = steps.iter().filter(|(_, sent, _)| (sent.forward - limit).abs() < 1e-9 && (sent.yaw_rate - 0.4).abs() < 1e-9).count();
    assert!(following > steps.len() / 2, "followed the teleop command in {following} of {} steps", steps.len());
}

#[test]
fn without_teleop_the_planner_drives() {
    let (steps, teleop_steps) = run(None, 3.0);
    assert_eq!(teleop_steps, 0);
    // the patrol's own commands: walking, never above the patrol speed
    let patrol = Scenario::default().patrol_speed_mps;
    assert!(steps.iter().any(|(planned, _, _)| planned.forward > 0.5 * patrol));
    assert!(steps.iter().all(|(planned, _, _)| planned.forward <= patrol + 1e-9));
}
