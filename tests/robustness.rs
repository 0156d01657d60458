//! Bad input through the CLI as an attacker or a careless user gives it:
//! ONNX files whose external data points at /etc/passwd, out of the model's
//! directory or past 2^64, a device as the model, a 10^10-element constant,
//! images whose header announces 121 megapixels, truncated JPEGs, and the
//! recorder's bind address. Each is a clear error naming what and where
//! with exit code 1 (2 for a usage error), never a panic, a hang or an
//! unbounded allocation.

use sheepdog_engine::onnx::proto::wire::{bytes_field, int_field};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use sheepdog_engine::paths::shared_file;

fn sheepdog() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    cmd.env("SHEEPDOG_BACKEND", "cpu");
    cmd
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sheepdog-robust-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join(name)
}

/// Runs with a deadline: a hang is a failure, not a stuck test.
fn run(cmd: &mut Command, limit: Duration) -> Output {
    run_measured(cmd, limit).0
}

/// Runs with a deadline and returns the child's peak resident memory in
/// bytes (its `VmHWM`, polled from /proc while it runs: the high-water
/// mark only grows, so the last reading is the peak up to that moment).
fn run_measured(cmd: &mut Command, limit: Duration) -> (Output, u64) {
    use std::io::Read;
    let start = Instant::now();
    let mut child = cmd.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().expect("spawn");
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = r.read_to_end(&mut v);
            v
        })
    };
    let out_t = drain(Box::new(child.stdout.take().expect("stdout")));
    let err_t = drain(Box::new(child.stderr.take().expect("stderr")));
    let status_path = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0u64;
    let status = loop {
        if let Ok(text) = std::fs::read_to_string(&status_path) {
            if let Some(kb) = text.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok()) {
                peak_kb = peak_kb.max(kb);
            }
        }
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let out = Output { status, stdout: out_t.join().expect("stdout"), stderr: err_t.join().expect("stderr") };
    (out, peak_kb * 1024)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_clean_failure(o: &Output, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "exit code 1 for bad input: {e}");
    assert!(!e.contains("panicked"), "{e}");
    for n in needles {
        assert!(e.contains(n), "stderr does not mention `{n}`: {e}");
    }
}

// ---- a minimal protobuf writer for onnx.proto ----


fn value_info(name: &str) -> Vec<u8> {
    let mut dim = Vec::new();
    int_field(1, 4, &mut dim);
    let mut shape = Vec::new();
    bytes_field(1, &dim, &mut shape);
    bytes_field(1, &dim, &mut shape);
    let mut tt = Vec::new();
    int_field(1, 1, &mut tt);
    bytes_field(2, &shape, &mut tt);
    let mut ty = Vec::new();
    bytes_field(1, &tt, &mut ty);
    let mut v = Vec::new();
    bytes_field(1, name.as_bytes(), &mut v);
    bytes_field(2, &ty, &mut v);
    v
}

/// x [4, 4] -> Relu -> y, plus `extra` nodes and initializers.
fn model(extra_nodes: &[Vec<u8>], inits: &[Vec<u8>]) -> Vec<u8> {
    let mut relu = Vec::new();
    bytes_field(1, b"x", &mut relu);
    bytes_field(2, b"y", &mut relu);
    bytes_field(3, b"act", &mut relu);
    bytes_field(4, b"Relu", &mut relu);
    let mut g = Vec::new();
    for n in extra_nodes {
        bytes_field(1, n, &mut g);
    }
    bytes_field(1, &relu, &mut g);
    for t in inits {
        bytes_field(5, t, &mut g);
    }
    bytes_field(11, &value_info("x"), &mut g);
    bytes_field(12, &value_info("y"), &mut g);
    let mut opset = Vec::new();
    int_field(2, 13, &mut opset);
    let mut m = Vec::new();
    int_field(1, 8, &mut m);
    bytes_field(7, &g, &mut m);
    bytes_field(8, &opset, &mut m);
    m
}

/// A float tensor `w` of `n` values stored as external data.
fn external_tensor(n: u64, entries: &[(&str, &str)]) -> Vec<u8> {
    let mut t = Vec::new();
    int_field(1, n as i64, &mut t);
    int_field(2, 1, &mut t);
    bytes_field(8, b"w", &mut t);
    for (k, v) in entries {
        let mut e = Vec::new();
        bytes_field(1, k.as_bytes(), &mut e);
        bytes_field(2, v.as_bytes(), &mut e);
        bytes_field(13, &e, &mut t);
    }
    int_field(14, 1, &mut t);
    t
}

fn import_onnx(model_bytes: &[u8], name: &str) -> (Output, PathBuf, PathBuf) {
    let p = tmp(name);
    std::fs::write(&p, model_bytes).expect("write");
    let out = tmp(&format!("{name}.safetensors"));
    let _ = std::fs::remove_file(&out);
    let o = run(sheepdog().arg("import-onnx").arg(&p).arg("-o").arg(&out), Duration::from_secs(30));
    (o, p, out)
}

#[test]
fn onnx_external_data_cannot_read_outside_the_model_directory() {
    type Case = (&'static str, Vec<(&'static str, &'static str)>, Vec<&'static str>);
    let cases: Vec<Case> = vec![
        ("passwd.onnx", vec![("location", "/etc/passwd")], vec!["initializer `w`", "`/etc/passwd`", "absolute"]),
        ("zero.onnx", vec![("location", "/dev/zero")], vec!["initializer `w`", "absolute"]),
        ("escape.onnx", vec![("location", "../../../../../../etc/passwd")], vec!["initializer `w`", "`..`"]),
        ("offset.onnx", vec![("location", "passwd.onnx"), ("offset", "18446744073709551615")], vec!["initializer `w`", "overflows"]),
    ];
    for (name, entries, needles) in cases {
        let (o, p, out) = import_onnx(&model(&[], &[external_tensor(4, &entries)]), name);
        let mut needles = needles;
        let shown = p.display().to_string();
        needles.push(&shown);
        assert_clean_failure(&o, &needles);
        assert!(!out.exists(), "nothing written for {name}");
        // The passwd file's bytes must not leak into stdout either.
        assert!(!String::from_utf8_lossy(&o.stdout).contains("root:"), "{name}");
    }
}

#[test]
fn a_device_as_the_model_file_is_refused_at_once() {
    let (o, peak) = run_measured(sheepdog().args(["import-onnx", "/dev/zero", "-o"]).arg(tmp("dev.safetensors")), Duration::from_secs(20));
    assert!(peak < 256 << 20, "peak resident memory {peak} bytes");
    assert_clean_failure(&o, &["/dev/zero", "not a regular file"]);
}

#[test]
fn a_huge_folded_constant_is_an_error_naming_node_and_size() {
    // shape = [100000, 100000] -> ConstantOfShape: 10^10 elements (40 GB as f32).
    let mut shape = Vec::new();
    int_field(1, 2, &mut shape);
    int_field(2, 7, &mut shape);
    bytes_field(8, b"shape", &mut shape);
    let raw: Vec<u8> = [100_000i64, 100_000].iter().flat_map(|v| v.to_le_bytes()).collect();
    bytes_field(9, &raw, &mut shape);
    let mut cos = Vec::new();
    bytes_field(1, b"shape", &mut cos);
    bytes_field(2, b"big", &mut cos);
    bytes_field(3, b"fill", &mut cos);
    bytes_field(4, b"ConstantOfShape", &mut cos);
    let p = tmp("cos.onnx");
    std::fs::write(&p, model(&[cos], &[shape])).expect("write");
    let out = tmp("cos.onnx.safetensors");
    let (o, peak) = run_measured(sheepdog().arg("import-onnx").arg(&p).arg("-o").arg(&out), Duration::from_secs(30));
    // (A run this quick may end before the first reading; one that allocated gigabytes could not.)
    assert!(peak < 256 << 20, "peak resident memory {peak} bytes");
    assert_clean_failure(&o, &["node `fill` (ConstantOfShape)", "10000000000 elements"]);
    assert!(!out.exists());
}

/// A small PNG file whose IHDR announces `w` x `h` pixels (a few bytes of
/// IDAT, so the header reads; decoding it would need w x h x 4 bytes).
fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]); // 8-bit RGBA
    let mut png = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    for (len, chunk) in [(13u32, ihdr), (4, b"IDAT\x78\x9c\x03\x00".to_vec()), (0, b"IEND".to_vec())] {
        png.extend(len.to_be_bytes());
        png.extend(&chunk);
        png.extend(crc32(&chunk).to_be_bytes());
    }
    png
}

#[test]
fn detect_refuses_images_over_the_pixel_limit_before_decoding() {
    let paths: Vec<PathBuf> = (0..6).map(|i| tmp(&format!("huge{i}.png"))).collect();
    for p in &paths {
        std::fs::write(p, png_header_only(11_000, 11_000)).expect("write");
    }
    let bus = shared_file("images/bus.jpg");
    let (o, peak) = run_measured(sheepdog().args(["detect", "--json"]).args(&paths).arg(&bus), Duration::from_secs(120));
    let e = stderr(&o);
    // Six 11,000^2 images would be 2.9 GB decoded; refused, the run stays small.
    assert!(peak > 0 && peak < 1 << 30, "peak resident memory {peak} bytes");
    assert_eq!(o.status.code(), Some(1), "{e}");
    for p in &paths {
        assert!(e.contains(&format!("{}: 11000x11000 = 121000000 pixels, more than the limit of 50000000", p.display())), "{e}");
    }
    // The good image after them is still processed.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.lines().any(|l| l.contains(&bus.display().to_string()) && l.contains("detections")), "{out}");
}

#[test]
fn a_truncated_jpeg_is_a_warning_or_under_strict_an_error() {
    let bytes = std::fs::read(shared_file("images/bus.jpg")).expect("read");
    let cut = tmp("bus-cut.jpg");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("write");
    let whole = shared_file("images/zidane.jpg");
    let o = run(sheepdog().args(["detect", "--json"]).arg(&cut).arg(&whole), Duration::from_secs(120));
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(e.contains(&format!("warning: {}: truncated JPEG", cut.display())), "{e}");
    assert!(!e.contains(&format!("{}: truncated", whole.display())), "a whole JPEG is not reported: {e}");
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 2, "both processed");
    let o = run(sheepdog().args(["detect", "--json", "--strict"]).arg(&cut).arg(&whole), Duration::from_secs(120));
    assert_clean_failure(&o, &[&format!("{}: truncated JPEG", cut.display())]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().filter(|l| l.contains("detections")).count(), 1, "the whole image still processed");
}

#[test]
fn detect_refuses_a_device_as_an_image() {
    let o = run(sheepdog().args(["detect", "/dev/zero"]), Duration::from_secs(60));
    assert_clean_failure(&o, &["/dev/zero: not a regular file"]);
}

#[test]
fn record_listens_on_loopback_unless_told_otherwise() {
    let out = tmp("rec.mcap");
    let o = run(sheepdog().args(["record", "--duration", "0.2", "--msop-port", "0", "--difop-port", "0", "-o"]).arg(&out), Duration::from_secs(20));
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("recording UDP 127.0.0.1:0 (MSOP)") && e.contains("any sender"), "{e}");
    let o = run(sheepdog().args(["record", "--duration", "0.2", "--msop-port", "0", "--difop-port", "0", "--lidar-addr", "192.168.1.200", "-o"]).arg(&out), Duration::from_secs(20));
    assert!(stderr(&o).contains("sensor 192.168.1.200 only"), "{}", stderr(&o));
    let o = run(sheepdog().args(["record", "--lidar-addr", "not-an-ip", "-o"]).arg(&out), Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(2), "a usage error: {}", stderr(&o));
    let _ = std::fs::remove_file(Path::new(&out));
}

#[test]
fn detect_refuses_sizes_and_batches_that_would_exhaust_memory() {
    let bus = shared_file("images/bus.jpg");
    let o = run(sheepdog().args(["detect", "--size", "65536"]).arg(&bus), Duration::from_secs(20));
    assert_clean_failure(&o, &["--size 65536 is more than 4096"]);
    let o = run(sheepdog().args(["detect", "--batch", "100000"]).arg(&bus), Duration::from_secs(20));
    assert_clean_failure(&o, &["--batch 100000 is more than 64"]);
}

#[test]
fn detect_on_six_large_images_stays_within_memory() {
    // Six 36-megapixel PNGs (0.86 GB as RGBA all together): decoded a batch
    // at a time under the pixel budget, the peak stays far below that sum.
    let first = tmp("large0.png");
    image::RgbImage::from_fn(6000, 6000, |x, y| image::Rgb([(x % 251) as u8, (y % 241) as u8, 128])).save(&first).expect("png");
    let mut paths = vec![first.clone()];
    for i in 1..6 {
        let p = tmp(&format!("large{i}.png"));
        std::fs::copy(&first, &p).expect("copy");
        paths.push(p);
    }
    let (o, peak) = run_measured(sheepdog().args(["detect", "--json", "--batch", "6"]).args(&paths), Duration::from_secs(300));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 6);
    // About 600 MB measured (CPU backend): one 36 MP image per batch under the 64 MP budget.
    assert!(peak < 1 << 30, "peak resident memory {} MB", peak >> 20);
    eprintln!("detect on six 6000x6000 PNGs: peak resident memory {} MB", peak >> 20);
    for p in paths {
        let _ = std::fs::remove_file(p);
    }
}
