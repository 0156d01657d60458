//! The `sheepdog` command line. Each subcommand lives in `src/commands/<name>.rs`
//! and exposes `Args` (clap) and `run(args) -> anyhow::Result<ExitCode>`.
//! This file only parses and dispatches.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod commands;

#[derive(Parser)]
#[command(name = "sheepdog", version, about = "Autonomous social-distancing patrol robot")]
struct Cli {
    /// Log filter (tracing's env-filter syntax), e.g. `info` or `sheepdog_engine=debug`.
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of the largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Detect objects (people) in images with a YOLO network on the engine.
    Detect(commands::detect::Args),
    /// Re-id embeddings of person boxes in an image (OSNet on the engine).
    Embed(commands::embed::Args),
    /// Convert an ONNX model (with external data) to one safetensors file.
    ImportOnnx(commands::import_onnx::Args),
    /// Benchmarks: ours beside the machine's ceiling or a peer.
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
    // -- robot-io commands (lidar, sim, record, replay) are added below this line --
    /// Decode an RS-16 pcap or pcapng capture and print each sweep's points.
    Lidar(commands::lidar::Args),
    /// Run the control loop on the simulated robot (campus or a scene) and report.
    Sim(commands::sim::Args),
    /// Run the control loop on the real robot's interfaces (addresses from robot.toml).
    Run(commands::run::Args),
    /// The robot configuration (robot.toml): print the defaults or check a file.
    Config(commands::config::Args),
    /// Record the RS-16's traffic (UDP, or a pcap / pcapng capture) to MCAP.
    Record(commands::record::Args),
    /// Replay an MCAP recording through the drivers, or through the whole control loop (--out NEW.mcap).
    Replay(commands::replay::Args),
    // -- nav commands (eval, track) are added below this line --
    /// Evaluations against ground truth (trajectory prediction on ETH/UCY, ...).
    #[command(subcommand)]
    Eval(commands::eval::EvalCommand),
    /// Track people through a video (frames in a directory, or a video file or stream): YOLOv8n + OSNet + DensePeds.
    Track(commands::track::Args),
    /// NDT scan matching: align a scan against a map.
    #[command(subcommand)]
    Ndt(commands::ndt::NdtCommand),
    /// The occupancy grid of a map (PNG and the ROS map_server PGM/YAML).
    Occupancy(commands::ndt::OccupancyArgs),
    /// Build a map (PCD) from a recording: scan-to-map NDT, keyframes, loop closure.
    Map(commands::map::Args),
    /// Train a learned policy (CrowdMove) in the 2-D training world.
    #[command(subcommand)]
    Train(commands::train::TrainCommand),
}

/// A write to a closed pipe (`sheepdog detect --json | head`) ends the
/// process quietly, as it does for every Unix tool, instead of a panic.
fn quiet_broken_pipes() {
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal at start-up,
    // before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Mesa's Vulkan loader complains on stderr ("XDG_RUNTIME_DIR is invalid")
/// when the variable is unset or names no private folder, as in a service
/// or a container; give it a private one before any adapter is created.
fn private_runtime_dir() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    let valid = std::env::var_os("XDG_RUNTIME_DIR").map(std::path::PathBuf::from).and_then(|d| std::fs::metadata(d).ok()).is_some_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o077 == 0);
    if valid {
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-runtime-{uid}"));
    let made = std::fs::create_dir_all(&dir).and_then(|_| std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)));
    if made.is_ok() && std::fs::metadata(&dir).is_ok_and(|m| m.uid() == uid) {
        // Single-threaded here: nothing reads the environment concurrently.
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

fn main() -> ExitCode {
    quiet_broken_pipes();
    private_runtime_dir();
    let cli = Cli::parse();
    let filter = std::env::var("RUST_LOG").unwrap_or_else(|_| cli.log.clone());
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::new(filter))
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let result = match cli.command {
        Command::Detect(args) => commands::detect::run(args),
        Command::Embed(args) => commands::embed::run(args),
        Command::ImportOnnx(args) => commands::import_onnx::run(args),
        Command::Bench(cmd) => commands::bench::run(cmd),
        Command::Lidar(args) => commands::lidar::run(args),
        Command::Sim(args) => commands::sim::run(args),
        Command::Run(args) => commands::run::run(args),
        Command::Config(args) => commands::config::run(args),
        Command::Record(args) => commands::record::run(args),
        Command::Replay(args) => commands::replay::run(args),
        Command::Eval(cmd) => commands::eval::run(cmd),
        Command::Track(args) => commands::track::run(args),
        Command::Ndt(cmd) => commands::ndt::run(cmd),
        Command::Occupancy(args) => commands::ndt::occupancy(args),
        Command::Map(args) => commands::map::run(args),
        Command::Train(cmd) => commands::train::run(cmd),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

/// The command line's written-down conventions (README, "Command-line
/// conventions"), checked over every subcommand so that a new flag cannot
/// quietly break them.
#[cfg(test)]
mod cli_conventions {
    use clap::{ArgAction, CommandFactory};

    /// Every (sub)command with its full name, e.g. `sheepdog eval localize`.
    fn all_commands() -> Vec<(String, clap::Command)> {
        fn walk(prefix: &str, cmd: &clap::Command, out: &mut Vec<(String, clap::Command)>) {
            let name = format!("{prefix} {}", cmd.get_name()).trim().to_string();
            out.push((name.clone(), cmd.clone()));
            for sub in cmd.get_subcommands() {
                walk(&name, sub, out);
            }
        }
        let mut out = Vec::new();
        walk("", &super::Cli::command(), &mut out);
        out
    }

    fn user_args(cmd: &clap::Command) -> impl Iterator<Item = &clap::Arg> {
        cmd.get_arguments().filter(|a| !matches!(a.get_id().as_str(), "help" | "version"))
    }

    #[test]
    fn the_parser_is_well_formed() {
        super::Cli::command().debug_assert();
    }

    #[test]
    fn every_argument_has_help_text() {
        let missing: Vec<String> = all_commands()
            .iter()
            .flat_map(|(name, cmd)| user_args(cmd).filter(|a| a.get_help().is_none() && a.get_long_help().is_none()).map(move |a| format!("{name}: {}", a.get_id())))
            .collect();
        assert!(missing.is_empty(), "arguments without help text: {missing:#?}");
    }

    #[test]
    fn json_is_always_a_switch_for_json_on_stdout() {
        let taking_values: Vec<String> = all_commands()
            .iter()
            .flat_map(|(name, cmd)| user_args(cmd).filter(|a| a.get_long() == Some("json") && !matches!(a.get_action(), ArgAction::SetTrue)).map(move |_| name.clone()))
            .collect();
        assert!(taking_values.is_empty(), "--json takes a value in: {taking_values:?} (name the file with --out)");
    }

    #[test]
    fn an_output_file_is_named_by_out() {
        let odd: Vec<String> = all_commands()
            .iter()
            .flat_map(|(name, cmd)| {
                user_args(cmd)
                    .filter(|a| matches!(a.get_long(), Some("output" | "dump" | "summary")) || (a.get_short() == Some('o') && a.get_long() != Some("out")))
                    .map(move |a| format!("{name}: {}", a.get_id()))
            })
            .collect();
        assert!(odd.is_empty(), "output flags not called --out (-o): {odd:?}");
    }

    #[test]
    fn the_models_are_model_and_reid_everywhere() {
        // The re-id network is `--reid` in every command that takes one, the
        // detector (or the one network a command runs) `--model`; a switch
        // may be called `--detector` (the detector in the loop: it names no file).
        for (name, cmd) in all_commands() {
            for a in user_args(&cmd) {
                if let Some(long) = a.get_long() {
                    let switch = matches!(a.get_action(), clap::ArgAction::SetTrue);
                    let names_a_network = matches!(long, "reid-model" | "reid_model" | "osnet" | "weights") || (long == "detector" && !switch);
                    assert!(!names_a_network, "{name}: --{long} (use --model / --reid)");
                }
            }
        }
    }
}

/// Every `cargo run ... -- COMMAND ...` line of the README's shell blocks
/// parses with today's flags, so the README cannot drift from the command
/// line (placeholder lines with `[optional]` parts are left out).
#[cfg(test)]
mod readme_commands {
    use clap::Parser;

    /// The sheepdog arguments of each complete example line (continuations
    /// joined; comments, pipes, redirections and `&&` tails cut).
    fn examples(readme: &str) -> Vec<(usize, Vec<String>)> {
        let mut out = Vec::new();
        let mut in_sh = false;
        let mut pending: Option<(usize, String)> = None;
        for (i, line) in readme.lines().enumerate() {
            if line.starts_with("```") {
                in_sh = line.trim() == "```sh" || line.trim() == "```bash";
                continue;
            }
            if !in_sh {
                continue;
            }
            let text = match pending.take() {
                Some((start, mut acc)) => {
                    acc.push(' ');
                    acc.push_str(line.trim());
                    (start, acc)
                }
                None => (i + 1, line.trim().trim_start_matches("$ ").to_string()),
            };
            if text.1.ends_with('\\') {
                pending = Some((text.0, text.1.trim_end_matches('\\').to_string()));
                continue;
            }
            let (start, cmd) = text;
            // The sheepdog part: after `cargo run [--release] [-p ...] -- `, up to a comment, pipe, redirection or `&&`.
            for part in cmd.split("&&") {
                let Some(pos) = part.find("cargo run") else { continue };
                let Some(dash) = part[pos..].find(" -- ") else { continue };
                if part[pos..pos + dash].contains(" -p ") || part[pos..pos + dash].contains("--example") {
                    continue;
                }
                let tail = &part[pos + dash + 4..];
                let tail = tail.split(['#', '|', '>', '&']).next().unwrap_or("").trim();
                if tail.contains('[') || tail.contains("...") {
                    continue;
                }
                out.push((start, tail.split_whitespace().map(str::to_string).collect()));
            }
        }
        out
    }

    #[test]
    fn the_check_catches_a_stale_example() {
        let stale = "```sh\ncargo run --release -- sim --seed 7 \\\n    --json out/sim.json   # old form\ncargo run -- detect --json a.jpg | head\n```\n";
        let found = examples(stale);
        assert_eq!(found, vec![(2, ["sim", "--seed", "7", "--json", "out/sim.json"].map(String::from).to_vec()), (4, ["detect", "--json", "a.jpg"].map(String::from).to_vec())]);
        assert!(super::Cli::try_parse_from(std::iter::once("sheepdog".to_string()).chain(found[0].1.iter().cloned())).is_err());
        assert!(super::Cli::try_parse_from(std::iter::once("sheepdog".to_string()).chain(found[1].1.iter().cloned())).is_ok());
    }

    #[test]
    fn every_readme_example_parses() {
        let readme = include_str!("../README.md");
        let found = examples(readme);
        assert!(found.len() >= 30, "only {} examples found: is the extraction broken?", found.len());
        let failures: Vec<String> = found
            .iter()
            .filter_map(|(line, args)| {
                let argv = std::iter::once("sheepdog".to_string()).chain(args.iter().cloned());
                super::Cli::try_parse_from(argv).err().map(|e| format!("README.md:{line}: sheepdog {}\n{}", args.join(" "), e.render()))
            })
            .collect();
        assert!(failures.is_empty(), "README examples that do not parse:\n{}", failures.join("\n"));
    }
}
