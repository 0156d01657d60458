//! CARMEN logs (`.clf`, optionally bzip2-compressed), the format of the
//! Radish 2D laser datasets: the front laser's `FLASER` messages (ranges,
//! the pose the logging robot attached, its odometry, the time stamp the
//! relation files refer to); and the relation files of Kuemmerle et al.
//! (2009): `t1 t2 x y z roll pitch yaw`, the true pose at t2 seen from t1.

use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use crate::error::{LocalizationError, Result};

/// One front-laser scan: beam `i` looks along `angle_min_rad + i * angle_increment_rad`.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserScan2d {
    pub ranges_m: Vec<f32>,
    pub angle_min_rad: f64,
    pub angle_increment_rad: f64,
    /// The odometry pose (x, y, theta) at the scan.
    pub odom: [f64; 3],
    /// The message's ipc time stamp (what relation files name).
    pub time_s: f64,
}

impl LaserScan2d {
    /// The returns as laser-frame points, beams at or beyond `max_range_m` dropped.
    pub fn points(&self, max_range_m: f32) -> Vec<[f32; 2]> {
        self.ranges_m
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r > 0.05 && **r < max_range_m)
            .map(|(i, r)| {
                let a = self.angle_min_rad + i as f64 * self.angle_increment_rad;
                [r * a.cos() as f32, r * a.sin() as f32]
            })
            .collect()
    }
}

/// A relation: the true pose at `t2` in the frame of the pose at `t1` (x, y, yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relation {
    pub t1: f64,
    pub t2: f64,
    pub pose: [f64; 3],
}

fn open(path: &Path) -> Result<Box<dyn BufRead>> {
    let file = std::fs::File::open(path).map_err(|source| LocalizationError::Io { path: path.to_path_buf(), source })?;
    let reader: Box<dyn Read> = if path.extension().is_some_and(|e| e == "bz2") { Box::new(bzip2::read::MultiBzDecoder::new(file)) } else { Box::new(file) };
    Ok(Box::new(BufReader::new(reader)))
}

fn bad(path: &Path, line: usize, reason: String) -> LocalizationError {
    LocalizationError::Input(format!("{}: line {line}: {reason}", path.display()))
}

/// The `FLASER` scans of a CARMEN log, in file order. A full 180-degree
/// field of view is assumed (the Radish logs' SICK LMS: 180 beams of 1
/// degree, or 361 of 0.5), as CARMEN's own readers do without a PARAM.
pub fn read_flaser(path: &Path) -> Result<Vec<LaserScan2d>> {
    let mut scans = Vec::new();
    for (k, line) in open(path)?.lines().enumerate() {
        let line = line.map_err(|source| LocalizationError::Io { path: path.to_path_buf(), source })?;
        let mut f = line.split_ascii_whitespace();
        if f.next() != Some("FLASER") {
            continue;
        }
        let fields: Vec<&str> = f.collect();
        scans.push(parse_flaser(&fields).map_err(|why| bad(path, k + 1, why))?);
    }
    if scans.is_empty() {
        return Err(LocalizationError::Input(format!("{}: no FLASER messages", path.display())));
    }
    Ok(scans)
}

fn parse_flaser(f: &[&str]) -> std::result::Result<LaserScan2d, String> {
    let num = |i: usize| -> std::result::Result<f64, String> {
        let s = f.get(i).ok_or_else(|| format!("FLASER truncated at field {}", i + 2))?;
        s.parse::<f64>().map_err(|_| format!("FLASER field {}: {s:?} is not a number", i + 2))
    };
    let n = num(0)?;
    if !(n >= 1.0 && n <= 10_000.0 && n.fract() == 0.0) {
        return Err(format!("FLASER: {n} readings"));
    }
    let n = n as usize;
    let ranges_m = (1..=n).map(|i| num(i).map(|v| v as f32)).collect::<std::result::Result<Vec<_>, _>>()?;
    // x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp
    let odom = [num(n + 4)?, num(n + 5)?, num(n + 6)?];
    let time_s = num(n + 7)?;
    let fov = std::f64::consts::PI;
    let angle_increment_rad = if n > 1 && n % 2 == 1 { fov / (n - 1) as f64 } else { fov / n as f64 };
    Ok(LaserScan2d { ranges_m, angle_min_rad: -std::f64::consts::FRAC_PI_2, angle_increment_rad, odom, time_s })
}

/// A relations file (`t1 t2 x y z roll pitch yaw` per line, `#` comments).
pub fn read_relations(path: &Path) -> Result<Vec<Relation>> {
    let mut out = Vec::new();
    for (k, line) in open(path)?.lines().enumerate() {
        let line = line.map_err(|source| LocalizationError::Io { path: path.to_path_buf(), source })?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line.split_ascii_whitespace().map(|s| s.parse::<f64>().map_err(|_| bad(path, k + 1, format!("{s:?} is not a number")))).collect::<Result<_>>()?;
        if v.len() < 8 || v.iter().any(|x| !x.is_finite()) {
            return Err(bad(path, k + 1, format!("expected 8 finite numbers t1 t2 x y z roll pitch yaw, got {}", v.len())));
        }
        out.push(Relation { t1: v[0], t2: v[1], pose: [v[2], v[3], v[7]] });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flaser_lines_parse_and_bad_ones_name_their_line() {
        let dir = std::env::temp_dir().join(format!("sheepdog-carmen-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("a.clf");
        std::fs::write(&log, "# comment\nODOM 0 0 0 0 0 0 1.0 nohost 0\nFLASER 4 1.0 2.0 3.0 4.0 0.1 0.2 0.3 5.0 6.0 0.7 12.5 nohost 0.1\n").unwrap();
        let scans = read_flaser(&log).unwrap();
        assert_eq!(scans.len(), 1);
        let s = &scans[0];
        assert_eq!(s.ranges_m, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.odom, [5.0, 6.0, 0.7]);
        assert_eq!(s.time_s, 12.5);
        let p = s.points(80.0);
        // Beam 0 looks to the right (-90 degrees).
        assert!((p[0][0]).abs() < 1e-6 && (p[0][1] + 1.0).abs() < 1e-6, "{p:?}");
        std::fs::write(&log, "FLASER 4 1.0 2.0 x 4.0\n").unwrap();
        let e = read_flaser(&log).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("\"x\""), "{e}");
        std::fs::write(&log, "FLASER 4 1.0 2.0 3.0 4.0 0.1\n").unwrap();
        assert!(read_flaser(&log).unwrap_err().to_string().contains("truncated"));
        let rel = dir.join("r.relations");
        std::fs::write(&rel, "1.0 2.0 0.5 -0.25 0 0 0 0.1\n\n").unwrap();
        assert_eq!(read_relations(&rel).unwrap(), vec![Relation { t1: 1.0, t2: 2.0, pose: [0.5, -0.25, 0.1] }]);
        std::fs::write(&rel, "1.0 2.0 0.5\n").unwrap();
        assert!(read_relations(&rel).unwrap_err().to_string().contains("line 1"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
