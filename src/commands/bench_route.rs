//! `sheepdog bench route`: crowd routing for 2..14 crowds (exact and
//! anytime branch and bound, exhaustive search up to 10) and the lattice
//! planner for 10, 40 and 75 m paths and a re-plan, on the campus grid of
//! the robot's own map (`--planning-map`, built by a mapping walk when
//! missing, as `sheepdog sim --planner lattice` does).

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;
use sheepdog_planning::bench::{bench_lattice, bench_routing};
use sheepdog_planning::{CostMap, LatticeConfig};

#[derive(clap::Args)]
pub struct RouteArgs {
    /// The robot's own map (PCD or map_server YAML); a missing YAML is built by a mapping walk.
    #[arg(long, value_name = "MAP.pcd", default_value = "out/planning-map.yaml")]
    planning_map: PathBuf,
    /// Random routing instances per crowd count.
    #[arg(long, default_value_t = 5)]
    instances: usize,
    /// Timed runs per lattice case (the median is reported).
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Seed of the random routing instances.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the JSON here (e.g. benches/results/bench-route.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// auto | gpu | cpu, for the mapping walk when the map is missing.
    #[arg(long)]
    backend: Option<String>,
}

/// The lattice cases on the campus: start poses and goals on its paths, about 10, 40 and 75 m along them.
fn lattice_cases() -> Vec<(String, [f64; 3], [f64; 2])> {
    vec![
        ("10 m".into(), [0.0, -2.0, 0.0], [8.0, 2.0]),
        ("40 m".into(), [-20.0, 0.0, 0.0], [0.0, 20.0]),
        ("75 m".into(), [0.0, 35.0, -1.5708], [35.0, 5.0]),
    ]
}

pub fn run(args: RouteArgs) -> anyhow::Result<ExitCode> {
    let scn = sheepdog_robot_io::sim::Scenario::default();
    let cfg = super::sim::robot_config_for(&scn, None)?;
    let grid = super::sim_mission::planning_grid(&args.planning_map, &scn, &cfg, args.backend.as_deref())?;
    let settings = sheepdog_mission::planners::LatticePlannerConfig::default();
    let costmap = CostMap::from_grid(&grid, &settings.map.costmap);
    let counts: Vec<usize> = (2..=14).collect();
    let routing = bench_routing(&costmap, &counts, args.instances, args.seed)?;
    // Planning time without a budget cut: the first solution and every improvement until epsilon 1 or the budget.
    let lattice_cfg = LatticeConfig { time_budget_s: settings.lattice.time_budget_s, ..settings.lattice };
    // The cases' points move to the nearest free cell of the robot's own map (within 3 m).
    let snap = |p: [f64; 2]| match costmap.cell_of(p) {
        Some((c, r)) if costmap.is_lethal(c, r) => costmap.nearest_free_cell(p, 3.0).map_or(p, |(c, r)| costmap.center_of(c, r)),
        _ => p,
    };
    let cases: Vec<(String, [f64; 3], [f64; 2])> = lattice_cases()
        .into_iter()
        .map(|(n, s, g)| {
            let q = snap([s[0], s[1]]);
            (n, [q[0], q[1], s[2]], snap(g))
        })
        .collect();
    let lattice = bench_lattice(&costmap, &cases, &lattice_cfg, args.runs)?;
    eprintln!("bench route: grid {} x {} cells of {} m from {} (a CPU shared with other builds: times inflated)", grid.width, grid.height, grid.resolution_m, args.planning_map.display());
    eprintln!("{:>6} {:>10} {:>10} {:>10} {:>8} {:>11} {:>8} {:>12} {:>6}", "crowds", "lengths ms", "exact ms", "exact max", "proven", "anytime ms", "gap", "exhaust. ms", "match");
    for r in &routing {
        let opt = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
        eprintln!(
            "{:>6} {:>10.2} {:>10.3} {:>10.3} {:>8} {:>11.3} {:>8.3} {:>12} {:>6}",
            r.crowds, r.lengths_ms_median, r.exact_ms_median, r.exact_ms_max, r.exact_all_proven, r.anytime_ms_median, r.anytime_worst_gap, opt(r.exhaustive_ms_median), r.matches_exhaustive.map_or("-".into(), |m| m.to_string())
        );
    }
    eprintln!("{:>12} {:>9} {:>9} {:>9} {:>8} {:>11}", "lattice", "length m", "median ms", "max ms", "epsilon", "expansions");
    for r in &lattice {
        eprintln!("{:>12} {:>9.1} {:>9.1} {:>9.1} {:>8.2} {:>11}", r.case, r.length_m, r.ms_median, r.ms_max, r.epsilon, r.expansions);
    }
    let cpu = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()));
    let value = json!({
        "grid": {"map": args.planning_map.display().to_string(), "width": grid.width, "height": grid.height, "resolution_m": grid.resolution_m},
        "cpu": cpu,
        "note": "one core of a CPU shared by several builds: times are inflated",
        "routing": routing,
        "lattice": lattice,
        "lattice_config": lattice_cfg,
    });
    if let Some(out) = &args.out {
        std::fs::write(out, serde_json::to_string_pretty(&value)?).map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
        eprintln!("  report {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}
