//! `sheepdog replay` through the command line: the sweeps of a recorded run,
//! damaged chunks reported by byte offset with exit status 1, a recording
//! cut as a SIGKILL cuts it, and memory that does not grow with the length
//! of the recording (peak RSS of the child process).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::mcap::{replay_lidar, ChunkLimits, McapFile, McapWriter, RAW_ENCODING, TOPIC_MSOP};
use sheepdog_robot_io::rs16::{MsopEncoder, CHANNELS};
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::Scenario;

fn sheepdog() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sheepdog"))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-replay-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn record(path: &Path, duration_s: f64) {
    let scn = Scenario { seed: 9, duration_s, crowd: CrowdConfig { count: 6, ..Default::default() }, ..Default::default() };
    let mut rec = RunRecorder::create(Some(path), None, 10).unwrap();
    sheepdog_robot_io::testing::record_walk(&scn, &mut rec, |_| {}).unwrap();
    rec.finish().unwrap();
}

fn replay(path: &Path, extra: &[&str]) -> (Output, String, String) {
    let out = sheepdog().arg("replay").arg(path).args(extra).output().expect("run sheepdog replay");
    let (o, e) = (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned());
    (out, o, e)
}

fn sweep_lines(stdout: &str) -> Vec<&str> {
    stdout.lines().filter(|l| l.starts_with("sweep ")).collect()
}

#[test]
fn replay_reports_damaged_chunks_by_offset_and_exits_1() {
    let dir = temp_dir("damage");
    let path = dir.join("run.mcap");
    record(&path, 3.5);
    let file = McapFile::read(&path).unwrap();
    let want = replay_lidar(&file);
    assert!(want.sweeps.len() >= 30);

    // clean: every sweep, exit 0
    let (out, stdout, stderr) = replay(&path, &[]);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let lines = sweep_lines(&stdout);
    assert_eq!(lines.len(), want.sweeps.len());
    for (l, s) in lines.iter().zip(&want.sweeps) {
        assert!(l.contains(&format!(": {} points,", s.points.len())), "{l}");
    }
    assert!(stderr.contains(&format!("{} messages on", file.messages.len())), "{stderr}");
    assert!(stderr.contains(", 0 damaged"), "{stderr}");
    // --json: one object per sweep
    let (out, stdout, _) = replay(&path, &["--json", "--first", "2"]);
    assert!(out.status.success());
    let objs: Vec<serde_json::Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(objs.len(), want.sweeps.len());
    assert_eq!(objs[3]["points"].as_u64(), Some(want.sweeps[3].points.len() as u64));
    assert_eq!(objs[3]["first"].as_array().map(|a| a.len()), Some(2));

    // 20 flipped bytes in the middle of the file: one chunk skipped, named by its offset
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 20] {
        *b ^= 0xa5;
    }
    let bad = dir.join("flipped.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let damaged = McapFile::read(&bad).unwrap();
    assert_eq!(damaged.damaged.len(), 1, "{:?}", damaged.damaged);
    let at = damaged.damaged[0].offset;
    assert!(at as usize <= mid && at as usize + damaged.damaged[0].bytes as usize >= mid + 20);
    assert_eq!(std::fs::read(&path).unwrap()[at as usize], 0x06, "damage is reported at a chunk record");
    assert!(damaged.messages.len() < file.messages.len() && damaged.messages.len() > file.messages.len() / 2);
    let (out, stdout, stderr) = replay(&bad, &[]);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("damaged: byte {at}: ")), "{stderr}");
    assert!(stderr.contains("CRC") || stderr.contains("zstd"), "{stderr}");
    assert!(sweep_lines(&stdout).len() < want.sweeps.len());
    assert!(sweep_lines(&stdout).len() > want.sweeps.len() / 2);

    // cut as a SIGKILL leaves it: the complete chunks replay, exit 1, no footer noted
    let whole = std::fs::read(&path).unwrap();
    let cut = dir.join("killed.mcap");
    std::fs::write(&cut, &whole[..whole.len() * 3 / 4]).unwrap();
    let (out, stdout, stderr) = replay(&cut, &[]);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("truncated") && stderr.contains("no footer"), "{stderr}");
    // cut exactly after a complete chunk (the kill came while the next was in memory): nothing damaged, still exit 1
    let clean_cut = dir.join("killed-between-chunks.mcap");
    let at = McapFile::read(&cut).unwrap().damaged[0].offset as usize;
    std::fs::write(&clean_cut, &whole[..at]).unwrap();
    let (out, _, stderr) = replay(&clean_cut, &[]);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(", 0 damaged") && stderr.contains("incomplete"), "{stderr}");
    let got = sweep_lines(&stdout);
    assert!(got.len() >= want.sweeps.len() / 2, "{} of {} sweeps", got.len(), want.sweeps.len());
    assert_eq!(got[..], lines[..got.len()], "the sweeps before the cut are the same");
    // --recover writes a finished copy of what was readable, which replays cleanly
    let fixed = dir.join("recovered.mcap");
    let (out, _, stderr) = replay(&cut, &["--recover", fixed.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let (cut_file, fixed_file) = (McapFile::read(&cut).unwrap(), McapFile::read(&fixed).unwrap());
    assert!(fixed_file.finished && fixed_file.damaged.is_empty());
    assert_eq!(fixed_file.messages.len(), cut_file.messages.len());
    assert!(fixed_file.messages.iter().zip(&cut_file.messages).all(|(a, b)| (a.log_time_ns, &a.data) == (b.log_time_ns, &b.data)));
    let (out, stdout, stderr) = replay(&fixed, &[]);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert_eq!(sweep_lines(&stdout), got);
    let (out, _, stderr) = replay(&fixed, &["--recover", fixed.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr.contains("must not overwrite"), "{stderr}");
    assert!(McapFile::read(&fixed).unwrap().finished, "source left intact");
    // not an MCAP file: an error naming it, exit 1
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"definitely not mcap").unwrap();
    let (out, _, stderr) = replay(&junk, &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr.contains("junk.mcap") && stderr.contains("magic"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `seconds` of synthetic RS-16 traffic (10 Hz sweeps, ranges varying per
/// firing and channel) written as a recording; returns the packet count.
fn synthetic_lidar(path: &Path, seconds: u64) -> u64 {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = McapWriter::with_limits(f, path, ChunkLimits::default()).unwrap();
    let ch = w.add_channel(0, TOPIC_MSOP, RAW_ENCODING).unwrap();
    let mut enc = MsopEncoder::default();
    let mut packets = 0;
    for i in 0..seconds * 18_000 {
        let t = i as f64 / 18_000.0;
        let mut ranges = [None; CHANNELS];
        for (c, r) in ranges.iter_mut().enumerate() {
            *r = Some((3.0 + ((i as usize * 7 + c * 13) % 400) as f64 * 0.05, (i % 200) as u8));
        }
        if let Some(p) = enc.push_firing(t, ((i % 1800) * 20) as u16, &ranges) {
            w.write_message(ch, (t * 1e9) as u64, &p).unwrap();
            packets += 1;
        }
    }
    w.finish().unwrap();
    packets
}

/// Runs `sheepdog replay` and samples its peak RSS (VmHWM, which only
/// grows) until it exits; returns (peak kB, sweeps printed).
fn replay_peak_kb(path: &Path) -> (u64, usize) {
    let mut child = sheepdog().arg("replay").arg(path).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let status = format!("/proc/{}/status", child.id());
    let mut stdout = child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut stdout, &mut s).unwrap();
        s.lines().filter(|l| l.starts_with("sweep ")).count()
    });
    let mut peak = 0;
    while child.try_wait().unwrap().is_none() {
        if let Ok(s) = std::fs::read_to_string(&status) {
            if let Some(kb) = s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|v| v.parse::<u64>().ok()) {
                peak = peak.max(kb);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    (peak, reader.join().unwrap())
}

#[test]
fn replay_memory_does_not_grow_with_the_recording() {
    let dir = temp_dir("memory");
    let (short, long) = (dir.join("short.mcap"), dir.join("long.mcap"));
    let (ps, pl) = (synthetic_lidar(&short, 10), synthetic_lidar(&long, 120));
    assert_eq!((ps, pl), (7_500, 90_000));
    let (kb_short, sweeps_short) = replay_peak_kb(&short);
    let (kb_long, sweeps_long) = replay_peak_kb(&long);
    eprintln!("replay peak RSS: {kb_short} kB for 10 s ({sweeps_short} sweeps), {kb_long} kB for 120 s ({sweeps_long} sweeps, {} MB of packets)", pl * 1248 / 1_000_000);
    assert!((99..=100).contains(&sweeps_short) && (1199..=1200).contains(&sweeps_long), "{sweeps_short} {sweeps_long}");
    assert!(kb_short > 0, "no VmHWM sample");
    // holding the packets (112 MB) or the sweeps (550 MB) would show here
    assert!(kb_long < kb_short + 16_000, "peak RSS grew from {kb_short} kB to {kb_long} kB");
    assert!(kb_long < 100_000, "peak RSS {kb_long} kB");
    std::fs::remove_dir_all(&dir).ok();
}
