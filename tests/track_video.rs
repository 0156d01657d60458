//! `sheepdog track --video`: the first 30 campus frames made into an H.264
//! mp4 with ffmpeg (in a temp dir, never committed) track as the JPEG folder
//! does, and `detect --video` finds the JPEGs' people in its frames; a
//! missing decoder, a missing file and a file that is no video are
//! clear errors naming what is wrong.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use sheepdog_engine::paths::{shared_dir, shared_file};

fn sheepdog() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sheepdog"));
    c.env("SHEEPDOG_BACKEND", "cpu");
    c
}

/// MOT rows by frame: (id, [left, top, width, height]).
fn mot(path: &Path) -> BTreeMap<u64, Vec<(u64, [f64; 4])>> {
    let mut by_frame: BTreeMap<u64, Vec<(u64, [f64; 4])>> = BTreeMap::new();
    for l in std::fs::read_to_string(path).unwrap().lines() {
        let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
        by_frame.entry(v[0] as u64).or_default().push((v[1] as u64, [v[2], v[3], v[4], v[5]]));
    }
    by_frame
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let (ix, iy) = ((a[0] + a[2]).min(b[0] + b[2]) - a[0].max(b[0]), (a[1] + a[3]).min(b[1] + b[3]) - a[1].max(b[1]));
    let inter = ix.max(0.0) * iy.max(0.0);
    inter / (a[2] * a[3] + b[2] * b[3] - inter)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn an_mp4_of_the_campus_frames_tracks_as_the_jpeg_folder() {
    shared_file("data/vtest/0000.jpg");
    let dir = std::env::temp_dir().join(format!("sheepdog-track-video-{}", std::process::id()));
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for i in 0..30 {
        let name = format!("{i:04}.jpg");
        std::fs::copy(shared_dir().join("data/vtest").join(&name), frames.join(&name)).unwrap();
    }
    // H.264 at high quality, 4:2:0 as the JPEGs are: what a camera's mp4 is.
    let mp4 = dir.join("campus.mp4");
    let made = Command::new("ffmpeg")
        .args(["-nostdin", "-loglevel", "error", "-y", "-framerate", "10", "-i"])
        .arg(frames.join("%04d.jpg"))
        .args(["-c:v", "libx264", "-crf", "12", "-pix_fmt", "yuv420p"])
        .arg(&mp4)
        .output()
        .expect("ffmpeg (scripts/install-deps.sh installs it)");
    assert!(made.status.success(), "ffmpeg: {}", stderr(&made));

    let (from_dir, from_video) = (dir.join("dir.txt"), dir.join("video.txt"));
    let out = sheepdog().args(["track", "--mot"]).arg(&from_dir).arg("--dir").arg(&frames).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let out = sheepdog().args(["track", "--json", "--mot"]).arg(&from_video).arg("--video").arg(&mp4).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 30, "one line per video frame");
    assert_eq!(lines[0]["frame"], "frame_000000");
    assert!((lines[29]["t_s"].as_f64().unwrap() - 2.9).abs() < 1e-9, "the video's own 10 fps: {}", lines[29]["t_s"]);

    // Box by box: every confirmed track of the JPEG run has one in the video
    // run, same frame, IoU >= 0.8, and one video ID per JPEG ID. Tolerance:
    // H.264 re-encodes the already JPEG-compressed frames, so the detector
    // sees slightly different pixels (boxes move by a pixel or two, a score
    // near the threshold may cross it, which can delay a confirmation by a
    // frame); the tracks themselves must be the same.
    let (a, b) = (mot(&from_dir), mot(&from_video));
    let (mut rows, mut matched) = (0usize, 0usize);
    let mut id_map: BTreeMap<u64, BTreeMap<u64, usize>> = BTreeMap::new();
    for (frame, want) in &a {
        let got = b.get(frame).cloned().unwrap_or_default();
        for (id, bx) in want {
            rows += 1;
            if let Some((vid, _)) = got.iter().map(|(vid, vb)| (*vid, iou(*bx, *vb))).filter(|(_, o)| *o >= 0.8).max_by(|x, y| x.1.total_cmp(&y.1)) {
                matched += 1;
                *id_map.entry(*id).or_default().entry(vid).or_default() += 1;
            }
        }
    }
    let total_b: usize = b.values().map(Vec::len).sum();
    eprintln!("track --video vs --dir: {matched} of {rows} folder boxes matched (IoU >= 0.8), {} folder IDs, video run {total_b} rows", id_map.len());
    assert!(rows >= 60, "only {rows} confirmed rows in the JPEG run");
    assert!(matched * 100 >= rows * 95, "{matched} of {rows} JPEG-run boxes found in the video run");
    for (id, to) in &id_map {
        assert_eq!(to.len(), 1, "JPEG track {id} became video tracks {to:?}");
    }
    assert!(total_b.abs_diff(rows) * 100 <= rows * 5, "video run {total_b} rows, JPEG run {rows}");
    // `detect --video`: the same people, frame by frame, as detect on the JPEGs.
    let detections = |out: Output| -> Vec<Vec<[f64; 4]>> {
        assert!(out.status.success(), "{}", stderr(&out));
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                let people = v["detections"].as_array().unwrap().iter().filter(|d| d["class"] == "person");
                people.map(|d| std::array::from_fn(|k| d["box_xyxy"][k].as_f64().unwrap())).collect()
            })
            .collect()
    };
    let jpegs: Vec<_> = (0..30).map(|i| frames.join(format!("{i:04}.jpg"))).collect();
    let from_jpegs = detections(sheepdog().args(["detect", "--json"]).args(&jpegs).output().unwrap());
    let from_mp4 = detections(sheepdog().args(["detect", "--json", "--video"]).arg(&mp4).output().unwrap());
    assert_eq!(from_mp4.len(), 30, "one line per video frame");
    let xywh = |b: [f64; 4]| [b[0], b[1], b[2] - b[0], b[3] - b[1]];
    let (mut found, mut total) = (0, 0);
    for (a, b) in from_jpegs.iter().zip(&from_mp4) {
        total += a.len();
        found += a.iter().filter(|&&p| b.iter().any(|&q| iou(xywh(p), xywh(q)) >= 0.8)).count();
    }
    eprintln!("detect --video vs JPEGs: {found} of {total} people boxes matched (IoU >= 0.8)");
    // Same tolerance as the tracks above: H.264 at crf 12 moves a few weak boxes.
    assert!(total > 100 && found * 100 >= total * 95, "{found} of {total} JPEG boxes found in the video's frames");

    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn video_input_errors_name_what_is_wrong() {
    let dir = std::env::temp_dir().join(format!("sheepdog-track-video-err-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // a missing file
    let out = sheepdog().args(["track", "--video"]).arg(dir.join("missing.mp4")).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr(&out).contains("missing.mp4") && stderr(&out).contains("no such video file"), "{}", stderr(&out));
    // a file that is no video
    let text = dir.join("notes.mp4");
    std::fs::write(&text, "this is not a video\n").unwrap();
    let out = sheepdog().args(["track", "--video"]).arg(&text).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr(&out).contains("notes.mp4") && stderr(&out).contains("ffprobe cannot read it"), "{}", stderr(&out));
    // a stream but no frame that decodes: an mp4 cut after its header
    let whole = dir.join("whole.mp4");
    let made = Command::new("ffmpeg").args(["-nostdin", "-loglevel", "error", "-y", "-f", "lavfi", "-i", "testsrc=size=160x120:rate=10", "-t", "3", "-c:v", "libx264", "-movflags", "+faststart"]).arg(&whole).output().unwrap();
    assert!(made.status.success(), "{}", stderr(&made));
    let cut = dir.join("cut.mp4");
    std::fs::write(&cut, &std::fs::read(&whole).unwrap()[..1500]).unwrap();
    let out = sheepdog().args(["track", "--video"]).arg(&cut).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr(&out).contains("cut.mp4") && stderr(&out).contains("no video frames decoded"), "{}", stderr(&out));
    // no ffmpeg on the PATH
    let out = sheepdog().env("PATH", dir.join("no-bin")).args(["track", "--video"]).arg(&text).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr(&out).contains("ffprobe") && stderr(&out).contains("apt-get install ffmpeg"), "{}", stderr(&out));
    // detect says the same of a missing video, and refuses images beside one
    let out = sheepdog().args(["detect", "--video"]).arg(dir.join("missing.mp4")).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr(&out).contains("missing.mp4") && stderr(&out).contains("no such video file"), "{}", stderr(&out));
    let out = sheepdog().args(["detect", "--video"]).arg(&text).arg(&text).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    // --dir and --video together is a usage error
    let out = sheepdog().args(["track", "--dir"]).arg(&dir).arg("--video").arg(&text).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).ok();
}
