//! `sheepdog sim --no-robot`: the crowd alone, the same seed and the same
//! pedestrians as the robot's run, for the crowd truth's comparison.

use std::process::ExitCode;
use std::time::Instant;

use sheepdog_robot_io::sim::{CrowdOnly, Scenario, SimReport};

use super::sim::Args;

pub fn run(args: &Args, scn: &Scenario) -> anyhow::Result<ExitCode> {
    let mut world = CrowdOnly::new(scn)?;
    let steps = (scn.duration_s / scn.step_s).round() as u64;
    let bar = indicatif::ProgressBar::new(steps);
    let wall0 = Instant::now();
    world.run(|t| bar.set_position((t / scn.step_s).round() as u64))?;
    bar.finish_and_clear();
    let report = world.report(wall0.elapsed().as_secs_f64());
    print_summary(&report);
    super::emit_report(&report, args.out.as_deref(), args.json)?;
    if let Some(j) = &args.out {
        eprintln!("  report            {}", j.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The crowd truth on one screen (the full run prints the same lines).
pub fn print_summary(report: &SimReport) {
    let c = &report.crowds;
    eprintln!("sheepdog sim --no-robot: seed {}, {:.0} s simulated in {:.1} s ({:.0}x real time)", report.seed, report.sim_seconds, report.wall_seconds, report.realtime_factor);
    eprintln!("  pedestrians       {:>10}", report.pedestrians);
    print_crowds(c);
}

pub fn print_crowds(c: &sheepdog_robot_io::sim::CrowdTruthReport) {
    eprintln!("  crowds (truth)    {:>10} formed, {} standing >= 60 s, {} dispersed after a cue", c.crowds_formed, c.crowds_standing_60s, c.crowds_dispersed_after_cue);
    eprintln!("  violations        {:>10.1} person-seconds standing < 1 m apart ({:.1} with passers-by)", c.violation_person_seconds, c.close_person_seconds);
}
