//! `sheepdog bench ndt [--out benches/results/bench-ndt.json]`: our NDT on
//! the CPU backend and the GPU adapter beside PCL's NDT (the peer in
//! `shared/peers/pcl_ndt`, built by its `build.sh`) on the same map, scans
//! and initial guesses: time, iterations, error, and the convergence basin.

use std::path::PathBuf;
use std::process::ExitCode;

use sheepdog_engine::{BackendKind, Device};
use sheepdog_localization::bench_ndt::{find_pcl, run_bench, NdtBenchConfig, NdtBenchReport};

#[derive(clap::Args)]
pub struct NdtArgs {
    /// Draws the held-out scan poses (the optimiser was tuned on other scenes).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Held-out scans aligned (each from its own initial guess).
    #[arg(long, default_value_t = 4)]
    scans: usize,
    /// Timed runs per scan (median).
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Trials per basin offset.
    #[arg(long, default_value_t = 8)]
    basin_trials: usize,
    /// Mapping sweeps every this many metres along the patrol.
    #[arg(long, default_value_t = 4.0)]
    map_spacing: f64,
    /// PCL's NDT resolution, metres.
    #[arg(long, default_value_t = 2.0)]
    pcl_res: f64,
    /// The PCL peer binary (default: $SHEEPDOG_PCL_NDT, else $CARGO_TARGET_DIR/pcl_ndt, else target/pcl_ndt).
    #[arg(long, value_name = "PATH")]
    pcl: Option<PathBuf>,
    /// Leave PCL out.
    #[arg(long)]
    no_pcl: bool,
    /// Leave the GPU adapter out (or: also run the basin on it with --gpu-basin).
    #[arg(long)]
    no_gpu: bool,
    /// Also measure the convergence basin on the GPU adapter (slow on a software adapter).
    #[arg(long)]
    gpu_basin: bool,
    /// Where the PCD files for PCL go (default: a temporary directory).
    #[arg(long, value_name = "DIR")]
    work_dir: Option<PathBuf>,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the report as JSON here (e.g. benches/results/bench-ndt.json).
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
}

pub fn run(args: NdtArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.scans >= 1 && args.runs >= 1, "--scans and --runs must be at least 1");
    anyhow::ensure!(args.map_spacing.is_finite() && args.map_spacing > 0.0, "--map-spacing must be positive");
    let config = NdtBenchConfig { seed: args.seed, scans: args.scans, runs: args.runs, basin_trials: args.basin_trials, map_spacing_m: args.map_spacing, pcl_resolution_m: args.pcl_res, gpu_basin: args.gpu_basin, ..Default::default() };
    let mut devices = vec![Device::Cpu];
    if !args.no_gpu {
        match Device::new(BackendKind::Gpu) {
            Ok(d) => devices.push(d),
            Err(e) => eprintln!("bench ndt: no GPU adapter ({e}); CPU backend only"),
        }
    }
    let pcl = if args.no_pcl {
        Err("left out (--no-pcl)".to_string())
    } else {
        find_pcl(args.pcl.as_deref()).map_err(|looked| {
            let list = looked.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
            format!("absent: no PCL peer binary at {list} (build it with `bash ../shared/peers/pcl_ndt/build.sh target/pcl_ndt`)")
        })
    };
    if let Err(why) = &pcl {
        eprintln!("bench ndt: PCL {why}");
    }
    let work = args.work_dir.clone().unwrap_or_else(|| std::env::temp_dir().join(format!("sheepdog-bench-ndt-{}", std::process::id())));
    let started = std::time::Instant::now();
    let report = run_bench(&config, &devices, pcl, &work, &mut |msg| eprintln!("bench ndt [{:>5.0} s] {msg}", started.elapsed().as_secs_f64()))?;
    if args.work_dir.is_none() {
        let _ = std::fs::remove_dir_all(&work);
    }
    if !super::emit_report(&report, args.out.as_deref(), args.json)? {
        print_table(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_table(r: &NdtBenchReport) {
    println!("NDT on the campus: map {} points ({:?} m ours, {} m PCL), {} held-out scans (seed {}, leaf {} m), start {} m / {} deg off; {}", r.map_points, r.map_resolutions_m, r.pcl_resolution_m, r.scans, r.seed, r.scan_leaf_m, r.timing_offset_m, r.timing_offset_deg, r.cpu);
    println!("{:<10} {:<44} {:>10} {:>8} {:>10} {:>10} {:>10}", "method", "adapter", "median ms", "iters", "error m", "error deg", "converged");
    for s in &r.summary {
        println!("{:<10} {:<44} {:>10.1} {:>8.1} {:>10.4} {:>10.3} {:>7}/{}", s.method, s.adapter, s.median_align_ms, s.median_iterations, s.median_error_m, s.median_error_deg, s.converged, s.runs);
    }
    if let Some(x) = r.speedup_cpu_vs_pcl {
        println!("PCL / ours (CPU): {x:.1}x");
    }
    println!("PCL: {}", r.pcl);
    println!("basin (success: within {} m and {} deg of the truth)", r.success_m, r.success_deg);
    for b in &r.basin {
        println!("  {:<10} {:>4} m {:>4} deg: {:>5.1} % of {}", b.method, b.offset_m, b.offset_deg, 100.0 * b.success, b.trials);
    }
}
