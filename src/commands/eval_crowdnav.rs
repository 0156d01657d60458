//! `sheepdog eval crowdnav --episodes 500 --seed S [--policy FILE] --json`:
//! CrowdNav's circle crossing (and its unicycle and 20-human variants, and
//! the multi-robot circle) for CrowdMove and the ORCA robot in one run.
//! `sheepdog eval room --minutes 30 [--seed S] --json`: the paper's lab
//! test, a 4 m x 4 m room with six pedestrians, the robot following a
//! moving target.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use sheepdog_crowdmove::controller::OrcaController;
use sheepdog_crowdmove::eval::{benchmark, benchmark_units, room_run, CrowdNavReport};
use sheepdog_crowdmove::expert::PrivilegedExpert;
use sheepdog_crowdmove::inference::{CrowdMoveController, EnginePolicy};
use sheepdog_engine::{BackendKind, Device};

#[derive(clap::Args)]
pub struct CrowdNavArgs {
    /// Episodes per policy and scenario.
    #[arg(long, default_value_t = 500)]
    episodes: usize,
    /// Evaluation seed (its scenes are drawn from a stream training never uses).
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct RoomArgs {
    /// Simulated minutes in the room.
    #[arg(long, default_value_t = 30.0)]
    minutes: f64,
    /// Seed of the room's pedestrians and targets (a stream training never uses).
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Pedestrians walking in the room.
    #[arg(long, default_value_t = 6)]
    pedestrians: usize,
    #[command(flatten)]
    common: Common,
}

#[derive(clap::Args)]
pub struct Common {
    /// The policy weights.
    #[arg(long, value_name = "FILE.safetensors", default_value = "models/crowdmove.safetensors")]
    policy: PathBuf,
    /// Engine backend: auto, gpu or cpu (default: $SHEEPDOG_BACKEND, else auto).
    #[arg(long)]
    backend: Option<String>,
    /// Print the result as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the JSON result to this file (e.g. benches/results/crowdnav.json).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
}

fn controller(common: &Common) -> anyhow::Result<(CrowdMoveController, String, f64)> {
    let device = Device::new(BackendKind::resolve(common.backend.as_deref())?)?;
    let mut policy = EnginePolicy::load(&common.policy, device).with_context(|| format!("loading {}", common.policy.display()))?;
    let adapter = policy.adapter_name();
    let ms = sheepdog_crowdmove::inference::time_one_inference(&mut policy, 200)?;
    Ok((CrowdMoveController { policy }, adapter, ms))
}

fn emit(common: &Common, value: &serde_json::Value, table: impl FnOnce()) -> anyhow::Result<()> {
    if let Some(out) = &common.out {
        std::fs::write(out, serde_json::to_string_pretty(value)?).with_context(|| format!("writing {}", out.display()))?;
    }
    if common.json {
        println!("{}", serde_json::to_string_pretty(value)?);
    } else {
        table();
    }
    Ok(())
}

pub fn run_crowdnav(args: CrowdNavArgs) -> anyhow::Result<ExitCode> {
    let (mut cm, adapter, ms) = controller(&args.common)?;
    let bar = ProgressBar::new(benchmark_units(args.episodes));
    bar.set_style(ProgressStyle::with_template("crowdnav [{bar:30}] {pos}/{len} episodes {elapsed_precise}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let started = std::time::Instant::now();
    let report = benchmark(args.episodes, args.seed, &mut cm, &|| bar.inc(1));
    bar.finish_and_clear();
    let mut value = serde_json::to_value(&report)?;
    value["adapter"] = serde_json::json!(adapter);
    value["inference_ms"] = serde_json::json!(ms);
    value["wall_s"] = serde_json::json!(started.elapsed().as_secs_f64());
    value["policy_file"] = serde_json::json!(args.common.policy.display().to_string());
    emit(&args.common, &value, || {
        println!("CrowdNav circle crossing, {} episodes, seed {} ({adapter}, one inference {ms:.3} ms)", args.episodes, args.seed);
        let row = |name: &str, r: &CrowdNavReport| println!("  {name:<22} success {:.3} collision {:.3} timeout {:.3} time {:.2} s discomfort {:.3}", r.success, r.collision, r.timeout, r.time_s, r.discomfort);
        for (k, r) in &report.policies {
            row(k, r);
        }
        for (v, s) in &report.variants {
            for (k, r) in &s.policies {
                row(&format!("{v}/{k}"), r);
            }
        }
        for r in &report.multi_robot {
            println!(
                "  circle {:>2} robots: crowdmove success {:.3} extra {:.2} s | orca success {:.3} extra {:.2} s | privileged expert success {:.3} extra {:.2} s",
                r.robots, r.crowdmove.success, r.crowdmove.extra_time_s, r.orca.success, r.orca.extra_time_s, r.privileged_expert.success, r.privileged_expert.extra_time_s
            );
        }
        println!("  privileged_expert sees every agent's true state (a reference the policy imitates, not a competitor)");
        println!("  published: ORCA 0.43 success / 0.57 collision, SARL 1.00 success at 10.55 s (Chen et al. 2019)");
    })?;
    Ok(ExitCode::SUCCESS)
}

pub fn run_room(args: RoomArgs) -> anyhow::Result<ExitCode> {
    let (mut cm, adapter, ms) = controller(&args.common)?;
    let started = std::time::Instant::now();
    let ours = room_run(args.minutes, args.pedestrians, args.seed, &mut cm);
    let orca = room_run(args.minutes, args.pedestrians, args.seed, &mut OrcaController::baseline());
    let expert = room_run(args.minutes, args.pedestrians, args.seed, &mut PrivilegedExpert::default());
    let mut value = serde_json::to_value(&ours)?;
    value["orca"] = serde_json::to_value(&orca)?;
    value["privileged_expert"] = serde_json::to_value(&expert)?;
    value["seed"] = serde_json::json!(args.seed);
    value["pedestrians"] = serde_json::json!(args.pedestrians);
    value["adapter"] = serde_json::json!(adapter);
    value["inference_ms"] = serde_json::json!(ms);
    value["wall_s"] = serde_json::json!(started.elapsed().as_secs_f64());
    emit(&args.common, &value, || {
        println!("room 4 m x 4 m, {} pedestrians, {} simulated minutes, seed {} ({adapter})", args.pedestrians, args.minutes, args.seed);
        for (k, r) in [("crowdmove", &ours), ("orca", &orca), ("privileged expert", &expert)] {
            println!("  {k:<10} collisions {} min clearance {:.3} m targets reached {}", r.collisions, r.min_clearance_m, r.target_reached);
        }
    })?;
    Ok(ExitCode::SUCCESS)
}
