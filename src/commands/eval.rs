//! `sheepdog eval`: evaluations against ground truth, ours beside a baseline.
//!
//! `sheepdog eval predict --data ../shared/data/eth-ucy [--json] [--out FILE]`:
//! the standard ETH/UCY protocol (observe 8 frames = 3.2 s, predict 12 = 4.8 s),
//! ADE/FDE per scene and averaged, for F-RVO and constant velocity in one run.
//!
//! `sheepdog eval localize --seed S --duration D [--map MAP.pcd] --json`: the
//! NDT localiser against the simulator's true pose, on a map built from
//! another seed's patrol when none is given.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sheepdog_perception::eval_predict::{self, PredictConfig, Report};

#[derive(clap::Subcommand)]
pub enum EvalCommand {
    /// Trajectory prediction on ETH/UCY: F-RVO against constant velocity (ADE/FDE).
    Predict(PredictArgs),
    /// The LiDAR + camera perception chain in the simulator against ground truth.
    Perception(super::eval_perception::PerceptionArgs),
    /// The NDT localiser on a map the robot built itself, against the simulator's true pose.
    Localize(super::eval_localize::LocalizeArgs),
    /// CrowdNav's circle crossing (and variants, the multi-robot circle): CrowdMove beside ORCA.
    Crowdnav(super::eval_crowdnav::CrowdNavArgs),
    /// The 4 m x 4 m room with walking pedestrians: collisions over simulated minutes.
    Room(super::eval_crowdnav::RoomArgs),
}

#[derive(clap::Args)]
pub struct PredictArgs {
    /// ETH/UCY directory (default: $SHEEPDOG_SHARED/data/eth-ucy, else ../shared/data/eth-ucy).
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// F-RVO settings (TOML, every key optional; see `PredictConfig`).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Print the result as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the JSON result to this file (e.g. benches/results/eval-predict.json).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
}

pub fn run(cmd: EvalCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        EvalCommand::Predict(args) => run_predict(args),
        EvalCommand::Perception(args) => super::eval_perception::run(args),
        EvalCommand::Localize(args) => super::eval_localize::run(args),
        EvalCommand::Crowdnav(args) => super::eval_crowdnav::run_crowdnav(args),
        EvalCommand::Room(args) => super::eval_crowdnav::run_room(args),
    }
}

/// The target: F-RVO ADE at most 0.9 x constant velocity on the five-scene average.
const TARGET_RATIO: f64 = 0.9;

fn run_predict(args: PredictArgs) -> anyhow::Result<ExitCode> {
    let dir = args.data.unwrap_or_else(|| sheepdog_perception::shared::shared_path("data/eth-ucy"));
    let cfg = match &args.config {
        Some(path) => PredictConfig::from_toml_file(path)?,
        None => PredictConfig::default(),
    };
    let started = std::time::Instant::now();
    let report = eval_predict::evaluate(&dir, &cfg).with_context(|| format!("evaluating on {}", dir.display()))?;
    let json = serde_json::to_string_pretty(&report)?;
    if let Some(out) = &args.out {
        if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        std::fs::write(out, format!("{json}\n")).with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        println!("{json}");
    } else {
        print_table(&report, started.elapsed().as_secs_f64());
        if let Some(out) = &args.out {
            println!("wrote {}", out.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(r: &Report, seconds: f64) {
    println!("ETH/UCY trajectory prediction: observe 8 frames (3.2 s), predict 12 (4.8 s); ADE / FDE in metres");
    println!("{:<8} {:>8} {:>10} {:>10} {:>8} {:>8} {:>10}", "scene", "samples", "F-RVO ADE", "F-RVO FDE", "CV ADE", "CV FDE", "ADE ratio");
    for (name, s) in &r.scenes {
        println!(
            "{:<8} {:>8} {:>10.3} {:>10.3} {:>8.3} {:>8.3} {:>10.3}",
            name,
            s.samples,
            s.frvo.ade,
            s.frvo.fde,
            s.cv.ade,
            s.cv.fde,
            s.frvo.ade / s.cv.ade
        );
    }
    let a = &r.average;
    let ratio = a.frvo.ade / a.cv.ade;
    println!(
        "{:<8} {:>8} {:>10.3} {:>10.3} {:>8.3} {:>8.3} {:>10.3}",
        "average", "", a.frvo.ade, a.frvo.fde, a.cv.ade, a.cv.fde, ratio
    );
    println!(
        "target F-RVO ADE <= {TARGET_RATIO} x CV on the average: {ratio:.3} ({}); {seconds:.1} s",
        if ratio <= TARGET_RATIO { "met" } else { "not met" }
    );
    if let Some(loo) = &r.leave_one_out {
        println!("leave-one-scene-out ({} chosen on the other four scenes from {:?}):", loo.setting, loo.grid);
        for (name, s) in &loo.scenes {
            println!(
                "{:<8} {:>8} {:>10.3} {:>10.3} {:>8.3} {:>8.3} {:>10.3}  (chosen {})",
                name,
                "",
                s.frvo.ade,
                s.frvo.fde,
                s.cv.ade,
                s.cv.fde,
                s.frvo.ade / s.cv.ade,
                s.chosen
            );
        }
        let a = &loo.average;
        println!(
            "{:<8} {:>8} {:>10.3} {:>10.3} {:>8.3} {:>8.3} {:>10.3}",
            "average", "", a.frvo.ade, a.frvo.fde, a.cv.ade, a.cv.fde, loo.ade_ratio
        );
    }
}
