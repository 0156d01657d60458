//! ETH/UCY trajectory files as distributed with Social-GAN: one observation per
//! line, `frame ped_id x y` separated by whitespace, metres, 2.5 fps (frame ids
//! step by 10).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::{NavError, Vec2};

/// Frame ids advance by this much between consecutive annotated frames.
pub const FRAME_STEP: i64 = 10;
/// Seconds between consecutive annotated frames (2.5 fps).
pub const FRAME_DT_S: f64 = 0.4;

/// One annotated position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub frame: i64,
    pub ped: i64,
    pub position: Vec2,
}

/// All observations of one file, by frame (ascending), each frame's people by id.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub path: PathBuf,
    pub frames: BTreeMap<i64, BTreeMap<i64, Vec2>>,
}

fn integral(value: f64) -> Option<i64> {
    (value.is_finite() && value.fract() == 0.0 && value.abs() < 1e15).then_some(value as i64)
}

/// Parses one file's text; `path` names it in errors.
pub fn parse(text: &str, path: &Path) -> Result<Recording, NavError> {
    let mut rec = Recording { path: path.to_path_buf(), frames: BTreeMap::new() };
    for (index, raw) in text.lines().enumerate() {
        let line_no = index + 1;
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |message: String| NavError::BadLine { path: path.to_path_buf(), line: line_no, message };
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 4 {
            return Err(bad(format!("expected 4 columns `frame ped_id x y`, found {}", fields.len())));
        }
        let mut values = [0.0f64; 4];
        for (v, (name, field)) in values.iter_mut().zip(["frame", "ped_id", "x", "y"].iter().zip(&fields)) {
            *v = field
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("{name} `{field}` is not a finite number")))?;
        }
        let frame = integral(values[0]).ok_or_else(|| bad(format!("frame `{}` is not an integer", fields[0])))?;
        let ped = integral(values[1]).ok_or_else(|| bad(format!("ped_id `{}` is not an integer", fields[1])))?;
        let previous = rec.frames.entry(frame).or_default().insert(ped, Vec2::new(values[2], values[3]));
        if previous.is_some() {
            return Err(bad(format!("pedestrian {ped} appears twice in frame {frame}")));
        }
    }
    Ok(rec)
}

/// Reads and parses one file.
pub fn load(path: &Path) -> Result<Recording, NavError> {
    let text = std::fs::read_to_string(path).map_err(|source| NavError::Io { path: path.to_path_buf(), source })?;
    let rec = parse(&text, path)?;
    tracing::debug!(path = %path.display(), frames = rec.frames.len(), "loaded ETH/UCY recording");
    Ok(rec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_tabs_and_float_ids() {
        let rec = parse("0.0\t1.0\t8.46\t3.59\n10.0\t1.0\t9.57\t3.79\n\n10 2 1 -1\n", Path::new("t.txt")).unwrap();
        assert_eq!(rec.frames.len(), 2);
        assert_eq!(rec.frames[&10][&1], Vec2::new(9.57, 3.79));
        assert_eq!(rec.frames[&10][&2], Vec2::new(1.0, -1.0));
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let err = parse("0 1 2 3\n10 1 2\n", Path::new("scene.txt")).unwrap_err().to_string();
        assert!(err.starts_with("scene.txt:2:"), "{err}");
        let err = parse("0 1 2 3\n10 1.5 2 3\n", Path::new("s.txt")).unwrap_err().to_string();
        assert!(err.contains("s.txt:2") && err.contains("ped_id"), "{err}");
        let err = parse("0 1 nan 3\n", Path::new("s.txt")).unwrap_err().to_string();
        assert!(err.contains("s.txt:1") && err.contains("x `nan`"), "{err}");
        let err = parse("0 1 2 3\n0 1 2 3\n", Path::new("s.txt")).unwrap_err().to_string();
        assert!(err.contains("s.txt:2") && err.contains("twice"), "{err}");
    }

    #[test]
    fn missing_file_names_path() {
        let err = load(Path::new("/nonexistent/x.txt")).unwrap_err().to_string();
        assert!(err.contains("/nonexistent/x.txt"), "{err}");
    }
}
