//! The official MCAP reader (Python `mcap` package) on our recordings: a
//! finished one reads whole with CRCs validated, and one cut as a SIGKILL
//! cuts it reads up to its last complete chunk with the stream reader.
//! Runs only where `python3 -c "import mcap"` works (say so otherwise);
//! where it runs it asserts.

use std::path::Path;
use std::process::Command;

use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::mcap::{recover, McapFile};
use sheepdog_robot_io::sim::peds::CrowdConfig;
use sheepdog_robot_io::sim::{Scenario, Sim};
use sheepdog_robot_io::types::{RobotMode, VelocityCommand};

const SCRIPT: &str = r#"
import sys
from mcap.reader import make_reader, NonSeekingReader
path, mode = sys.argv[1], sys.argv[2]
n = 0
with open(path, "rb") as f:
    if mode == "seeking":
        r = make_reader(f, validate_crcs=True)
        s = r.get_summary()
        for _ in r.iter_messages():
            n += 1
        print(n, s.statistics.message_count, len(s.chunk_indexes))
    else:
        try:
            for _ in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
                n += 1
        except Exception as e:
            print("stopped:", type(e).__name__, file=sys.stderr)
        print(n)
"#;

/// Whether the official reader is there; in CI (which installs it through
/// `scripts/install-deps.sh`) its absence is a failure, not a skip.
fn python_mcap() -> bool {
    let there = Command::new("python3").args(["-c", "import mcap, zstandard"]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(there || std::env::var_os("CI").is_none(), "CI: python3 with mcap and zstandard must be installed (scripts/install-deps.sh)");
    there
}

fn py(path: &Path, mode: &str) -> Vec<u64> {
    let out = Command::new("python3").args(["-c", SCRIPT]).arg(path).arg(mode).output().unwrap();
    assert!(out.status.success(), "python mcap reader failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).split_whitespace().map(|w| w.parse().unwrap()).collect()
}

fn record(path: &Path, duration_s: f64) {
    let scn = Scenario { seed: 5, duration_s, crowd: CrowdConfig { count: 8, ..Default::default() }, ..Default::default() };
    let mut rec = RunRecorder::create(Some(path), None, 10).unwrap();
    sheepdog_robot_io::testing::record_walk(&scn, &mut rec, |_| {}).unwrap();
    rec.finish().unwrap();
}

#[test]
fn the_official_python_reader_reads_finished_and_killed_recordings() {
    if !python_mcap() {
        eprintln!("SKIPPED: python3 with the `mcap` and `zstandard` packages is not installed (pip install mcap zstandard)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    record(&path, 4.5);
    let ours = McapFile::read(&path).unwrap();
    assert!(ours.finished && ours.damaged.is_empty());
    let total = ours.messages.len() as u64;
    let got = py(&path, "seeking");
    assert_eq!(got[0], total, "messages read by the official reader");
    assert_eq!(got[1], total, "statistics message count");
    assert!(got[2] >= 4, "4.5 s in 1 s chunks: {} chunks", got[2]);
    // cut in the middle of the file, as a SIGKILL leaves it
    let bytes = std::fs::read(&path).unwrap();
    for frac in [0.37, 0.61, 0.93] {
        let cut = dir.join(format!("cut-{frac}.mcap"));
        std::fs::write(&cut, &bytes[..(bytes.len() as f64 * frac) as usize]).unwrap();
        let ours = McapFile::read(&cut).unwrap();
        assert!(!ours.messages.is_empty());
        assert_eq!(py(&cut, "stream"), vec![ours.messages.len() as u64], "cut at {frac}");
        // the official seeking reader needs the summary: a recovered copy has it
        let fixed = dir.join(format!("recovered-{frac}.mcap"));
        let rec = recover(&cut, &fixed).unwrap();
        assert_eq!(rec.messages, ours.messages.len() as u64);
        let n = ours.messages.len() as u64;
        assert_eq!(py(&fixed, "seeking")[..2], [n, n], "recovered copy of the cut at {frac}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

const WRITER: &str = r#"
import sys
from mcap.writer import Writer, CompressionType
comp = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD, "none": CompressionType.NONE}[sys.argv[2]]
with open(sys.argv[1], "wb") as f:
    w = Writer(f, chunk_size=4096, compression=comp)
    w.start(profile="", library="python-test")
    s = w.register_schema(name="foxglove.Log", encoding="jsonschema", data=b"{}")
    c = w.register_channel(topic="/log", message_encoding="json", schema_id=s)
    for i in range(2000):
        w.add_message(channel_id=c, log_time=i * 1000, publish_time=i * 1000, sequence=i, data=('{"i":%d}' % i).encode())
    w.finish()
"#;

#[test]
fn files_of_the_official_python_writer_read_whole() {
    if !python_mcap() {
        eprintln!("SKIPPED: python3 with the `mcap` and `zstandard` packages is not installed (pip install mcap zstandard lz4)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("sheepdog-mcap-pyw-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for comp in ["lz4", "zstd", "none"] {
        let path = dir.join(format!("{comp}.mcap"));
        let out = Command::new("python3").args(["-c", WRITER]).arg(&path).arg(comp).output().unwrap();
        assert!(out.status.success(), "python mcap writer ({comp}): {}", String::from_utf8_lossy(&out.stderr));
        let f = McapFile::read(&path).unwrap();
        assert!(f.finished && f.damaged.is_empty(), "{comp}: {:?}", f.damaged);
        let logs: Vec<_> = f.topic("/log").collect();
        assert_eq!(logs.len(), 2000, "{comp}");
        assert_eq!(logs[1234].data, br#"{"i":1234}"#.to_vec());
        assert_eq!((logs[1234].sequence, logs[1234].log_time_ns), (1234, 1_234_000));
        assert_eq!(f.schemas.values().next().map(|s| s.name.as_str()), Some("foxglove.Log"));
    }
    std::fs::remove_dir_all(&dir).ok();
}
