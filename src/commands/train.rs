//! `sheepdog train crowdmove [--stage 1|2] [--steps N] [--seed S] [--init FILE] -o policy.safetensors`:
//! trains the CrowdMove policy in the 2-D world (imitation of the ORCA
//! expert, then PPO), with a progress bar, a learning-curve PNG and a JSON
//! report beside the weights.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use sheepdog_crowdmove::policy::Policy;
use sheepdog_crowdmove::train::{train_from, TrainConfig};

#[derive(clap::Subcommand)]
pub enum TrainCommand {
    /// The CrowdMove collision-avoidance policy (candle on the CPU).
    Crowdmove(CrowdMoveArgs),
}

#[derive(clap::Args)]
pub struct CrowdMoveArgs {
    /// 1: few agents in open circles; 2: more robots and pedestrians, obstacles, corridors.
    #[arg(long, default_value_t = 1)]
    stage: u8,
    /// PPO samples (robot steps).
    #[arg(long, default_value_t = 100_000)]
    steps: usize,
    /// Seed: training is deterministic per seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Imitation samples per DAgger round (0: no imitation; ignored with --init).
    #[arg(long)]
    imitation: Option<usize>,
    /// DAgger rounds.
    #[arg(long)]
    rounds: Option<usize>,
    /// Parallel training worlds.
    #[arg(long)]
    envs: Option<usize>,
    /// PPO learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Imitation epochs over the aggregated data set per DAgger round.
    #[arg(long)]
    epochs: Option<usize>,
    /// Extra imitation-loss weight of the samples where the expert avoids
    /// someone (its command differs from its free-space one).
    #[arg(long)]
    avoid_weight: Option<f32>,
    /// Imitation learning rate of the first DAgger round (and of every
    /// round unless --imitation-lr-end is given).
    #[arg(long)]
    imitation_lr: Option<f64>,
    /// Imitation learning rate of the last DAgger round; the rounds between
    /// go geometrically from --imitation-lr to this.
    #[arg(long)]
    imitation_lr_end: Option<f64>,
    /// Samples per gradient step (imitation and PPO).
    #[arg(long)]
    minibatch: Option<usize>,
    /// The imitation loss: l1 (fits the median of the expert's commands) or
    /// mse (their mean).
    #[arg(long)]
    imitation_loss: Option<String>,
    /// Share of the training scenes that are circle crossings, 0..1
    /// (default: half of stage 1, 40 % of stage 2).
    #[arg(long)]
    crossing_share: Option<f64>,
    /// CPU threads for candle and rayon (1: the machine is shared).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Continue from these weights (a stage-1 policy for stage 2); skips imitation.
    #[arg(long, value_name = "FILE.safetensors")]
    init: Option<PathBuf>,
    /// Where the weights go.
    #[arg(short, long, value_name = "FILE.safetensors")]
    out: PathBuf,
    /// The learning curve (default: beside the weights, .png).
    #[arg(long, value_name = "FILE.png")]
    curve: Option<PathBuf>,
}

pub fn run(cmd: TrainCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        TrainCommand::Crowdmove(args) => run_crowdmove(args),
    }
}

fn run_crowdmove(args: CrowdMoveArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(matches!(args.stage, 1 | 2), "--stage must be 1 or 2, not {}", args.stage);
    anyhow::ensure!(args.threads >= 1, "--threads must be at least 1");
    // candle's CPU kernels size their pool from RAYON_NUM_THREADS, and so
    // does rayon's global pool (the worlds step on it) when it is first
    // used, which is after this: both get `--threads`.
    std::env::set_var("RAYON_NUM_THREADS", args.threads.to_string());
    let mut config = TrainConfig { stage: args.stage, steps: args.steps, seed: args.seed, ..Default::default() };
    if let Some(n) = args.imitation {
        config.imitation_samples = n;
    }
    if let Some(r) = args.rounds {
        config.imitation_rounds = r;
    }
    if let Some(e) = args.envs {
        config.envs = e.max(1);
    }
    if let Some(e) = args.epochs {
        config.imitation_epochs = e.max(1);
    }
    if let Some(w) = args.avoid_weight {
        anyhow::ensure!(w.is_finite() && w >= 0.0, "--avoid-weight must be a finite number >= 0, not {w}");
        config.avoid_weight = w;
    }
    if let Some(lr) = args.imitation_lr {
        config.imitation_lr = lr;
        config.imitation_lr_end = lr;
    }
    if let Some(lr) = args.imitation_lr_end {
        config.imitation_lr_end = lr;
    }
    anyhow::ensure!(config.imitation_lr > 0.0 && config.imitation_lr_end > 0.0, "imitation learning rates must be positive");
    if let Some(m) = args.minibatch {
        config.minibatch = m.max(1);
    }
    if let Some(l) = &args.imitation_loss {
        config.imitation_loss = match l.as_str() {
            "l1" => sheepdog_crowdmove::train::ImitationLoss::L1,
            "mse" => sheepdog_crowdmove::train::ImitationLoss::Mse,
            _ => anyhow::bail!("--imitation-loss must be l1 or mse, not {l}"),
        };
    }
    if let Some(c) = args.crossing_share {
        anyhow::ensure!((0.0..=1.0).contains(&c), "--crossing-share must be within 0..1, not {c}");
        config.crossing_share = Some(c);
    }
    if let Some(lr) = args.lr {
        config.lr = lr;
    }
    // Every round's weights land here, so a run cut short leaves its latest policy.
    config.checkpoint = Some(args.out.with_extension("partial.safetensors"));
    let init = match &args.init {
        Some(p) => {
            config.imitation_samples = 0;
            Some(Policy::load(p).with_context(|| format!("loading {}", p.display()))?)
        }
        None => None,
    };
    let total = (config.imitation_samples * config.imitation_rounds + config.steps) as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} samples {elapsed_precise} eta {eta}").unwrap_or_else(|_| ProgressStyle::default_bar()));
    let (policy, report) = train_from(init, &config, &mut |done, _, p| {
        bar.set_position(done as u64);
        bar.set_message(format!("{} success {:.2} collision {:.2} loss {:.3}", p.phase, p.success, p.collision, p.loss));
    })?;
    bar.finish();
    policy.save(&args.out)?;
    let curve = args.curve.unwrap_or_else(|| args.out.with_extension("png"));
    sheepdog_crowdmove::curve::draw_curve(&report, &curve)?;
    let json = args.out.with_extension("json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)?).with_context(|| format!("writing {}", json.display()))?;
    let last = report.curve.iter().rev().take(5).collect::<Vec<_>>();
    let (succ, coll) = (last.iter().map(|p| p.success).sum::<f64>() / last.len().max(1) as f64, last.iter().map(|p| p.collision).sum::<f64>() / last.len().max(1) as f64);
    println!("crowdmove stage {} seed {}", config.stage, config.seed);
    println!(
        "  imitation: {} samples in {:.1} s (collection {:.1} s, {:.0} samples/s; fitting {:.1} s, {:.0} samples/s over {} passes)",
        report.imitation_samples, report.imitation_wall_s, report.imitation_collect_s, report.imitation_collect_per_s, report.imitation_fit_s, report.imitation_fit_per_s, report.imitation_fit_passes
    );
    println!("  ppo:       {} samples in {:.1} s ({:.0} samples/s)", report.ppo_samples, report.ppo_wall_s, report.ppo_samples_per_s);
    println!("  total:     {:.1} s (CPU, {} thread(s))", report.wall_s, args.threads);
    println!("  last rounds: success {succ:.3} collision {coll:.3} (training scenes)");
    println!("  weights {}  curve {}  report {}", args.out.display(), curve.display(), json.display());
    Ok(ExitCode::SUCCESS)
}
