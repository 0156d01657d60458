//! The occupancy grid from the map and from the live 2D scans: built from
//! a map cloud with the 2D scan's height rule (a cell with points between
//! 0.3 m above the ground and the robot's height plus a margin is occupied;
//! one with only ground returns is free; the rest unknown), updated live
//! by log-odds from each [`Scan2d`] at a pose, and written as PNG and as
//! the ROS map_server pair (PGM + YAML) that Nav2 and every ROS tool read.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{LocalizationError, Result};
use crate::grid::{Cell, OccupancyGrid};
use crate::scan2d::{Scan2d, Scan2dConfig};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OccupancyConfig {
    pub resolution_m: f64,
    /// The height band of the 2D scan (heights above `ground_z_m`).
    pub band: Scan2dConfig,
    /// The ground's height in the map frame (the map is taken as level).
    pub ground_z_m: f32,
    /// Band points a cell needs to be occupied (1: any).
    pub min_hits: u32,
    /// Unknown margin around the map's extent.
    pub padding_m: f64,
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        Self { resolution_m: 0.1, band: Scan2dConfig::default(), ground_z_m: 0.0, min_hits: 2, padding_m: 1.0 }
    }
}

/// The grid of a map cloud (world frame) under the scan's height rule.
pub fn occupancy_from_map(points_world: &[[f32; 3]], config: &OccupancyConfig) -> Result<OccupancyGrid> {
    if !(config.resolution_m.is_finite() && config.resolution_m > 0.0) {
        return Err(LocalizationError::Input(format!("occupancy resolution {} m must be finite and > 0", config.resolution_m)));
    }
    let finite: Vec<&[f32; 3]> = points_world.iter().filter(|p| p.iter().all(|v| v.is_finite())).collect();
    if finite.is_empty() {
        return Ok(OccupancyGrid::new(config.resolution_m, [0.0, 0.0], 0, 0, Cell::Unknown));
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &finite {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a] as f64);
            hi[a] = hi[a].max(p[a] as f64);
        }
    }
    let res = config.resolution_m;
    let origin = [((lo[0] - config.padding_m) / res).floor() * res, ((lo[1] - config.padding_m) / res).floor() * res];
    let width = ((hi[0] + config.padding_m - origin[0]) / res).ceil() as usize + 1;
    let height = ((hi[1] + config.padding_m - origin[1]) / res).ceil() as usize + 1;
    if width.saturating_mul(height) > 400_000_000 {
        return Err(LocalizationError::Input(format!("occupancy grid of {width} x {height} cells at {res} m is too large")));
    }
    let mut hits = vec![0u32; width * height];
    let mut ground = vec![false; width * height];
    let mut grid = OccupancyGrid::new(res, origin, width, height, Cell::Unknown);
    for p in finite {
        let Some((c, r)) = grid.cell_of([p[0] as f64, p[1] as f64]) else { continue };
        let z = p[2] - config.ground_z_m;
        if config.band.in_band(z) {
            hits[r * width + c] += 1;
        } else if z <= config.band.min_height_m {
            ground[r * width + c] = true;
        }
    }
    for (i, cell) in grid.cells.iter_mut().enumerate() {
        *cell = if hits[i] >= config.min_hits.max(1) {
            Cell::Occupied
        } else if ground[i] {
            Cell::Free
        } else {
            Cell::Unknown
        };
    }
    Ok(grid)
}

/// map_server's grey levels: occupied black, free white, unknown grey.
fn grey(cell: Cell) -> u8 {
    match cell {
        Cell::Occupied => 0,
        Cell::Free => 254,
        Cell::Unknown => 205,
    }
}

/// map_server's trinary reading of a grey level (negate 0).
fn cell_of_grey(v: u8, occupied_thresh: f64, free_thresh: f64) -> Cell {
    let p = (255.0 - v as f64) / 255.0;
    if p > occupied_thresh {
        Cell::Occupied
    } else if p < free_thresh {
        Cell::Free
    } else {
        Cell::Unknown
    }
}

/// Image rows top (highest y) first, as image files and map_server want them.
fn image_bytes(grid: &OccupancyGrid) -> Vec<u8> {
    (0..grid.height).rev().flat_map(|r| (0..grid.width).map(move |c| grey(grid.get(c, r)))).collect()
}

fn grid_from_image(pixels: &[u8], width: usize, height: usize, resolution_m: f64, origin: [f64; 2], occ: f64, free: f64) -> OccupancyGrid {
    let mut grid = OccupancyGrid::new(resolution_m, origin, width, height, Cell::Unknown);
    for r in 0..height {
        for c in 0..width {
            grid.set(c, r, cell_of_grey(pixels[(height - 1 - r) * width + c], occ, free));
        }
    }
    grid
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> LocalizationError + '_ {
    move |source| LocalizationError::Io { path: path.to_path_buf(), source }
}

/// An 8-bit grey PNG, map_server's levels (resolution and origin are not in a PNG: see the YAML).
pub fn write_png(grid: &OccupancyGrid, path: &Path) -> Result<()> {
    let img = image::GrayImage::from_raw(grid.width as u32, grid.height as u32, image_bytes(grid))
        .ok_or_else(|| LocalizationError::Input(format!("grid of {} x {} cells has {} cells", grid.width, grid.height, grid.cells.len())))?;
    img.save(path).map_err(|e| LocalizationError::Image { path: path.to_path_buf(), reason: e.to_string() })
}

/// Reads a grey PNG written by [`write_png`] (any grey levels, map_server's thresholds).
pub fn read_png(path: &Path, resolution_m: f64, origin_world: [f64; 2]) -> Result<OccupancyGrid> {
    let img = image::open(path).map_err(|e| LocalizationError::Image { path: path.to_path_buf(), reason: e.to_string() })?.to_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(grid_from_image(img.as_raw(), w, h, resolution_m, origin_world, 0.65, 0.196))
}

/// Writes `stem.pgm` and `stem.yaml` (map_server's pair: binary P5 image,
/// resolution, origin of the lower-left pixel, thresholds). Returns the YAML's path.
pub fn write_map_server(grid: &OccupancyGrid, yaml_path: &Path) -> Result<PathBuf> {
    let pgm_path = yaml_path.with_extension("pgm");
    let mut pgm = format!("P5\n# sheepdog occupancy grid, {} m per cell\n{} {}\n255\n", grid.resolution_m, grid.width, grid.height).into_bytes();
    pgm.extend(image_bytes(grid));
    std::fs::write(&pgm_path, pgm).map_err(io_err(&pgm_path))?;
    let image_name = pgm_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let yaml = format!(
        "image: {image_name}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        grid.resolution_m, grid.origin_world[0], grid.origin_world[1]
    );
    std::fs::write(yaml_path, yaml).map_err(io_err(yaml_path))?;
    Ok(yaml_path.to_path_buf())
}

/// Reads a map_server YAML and its PGM (P5 or P2, maxval up to 255).
pub fn read_map_server(yaml_path: &Path) -> Result<OccupancyGrid> {
    let text = std::fs::read_to_string(yaml_path).map_err(io_err(yaml_path))?;
    let bad = |line: usize, reason: String| LocalizationError::MapCache { path: yaml_path.to_path_buf(), reason: format!("line {line}: {reason}") };
    let (mut image, mut resolution, mut origin) = (None, None, None);
    let (mut negate, mut occ, mut free) = (false, 0.65, 0.196);
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        let Some((key, value)) = line.split_once(':') else { continue };
        let value = value.trim();
        let num = |v: &str| v.trim().parse::<f64>().map_err(|_| bad(i + 1, format!("`{key}`: `{v}` is not a number")));
        match key.trim() {
            "image" => image = Some(value.trim_matches(|c| c == '"' || c == '\'').to_string()),
            "resolution" => resolution = Some(num(value)?),
            "origin" => {
                let parts: Vec<&str> = value.trim_start_matches('[').trim_end_matches(']').split(',').collect();
                if parts.len() < 2 {
                    return Err(bad(i + 1, format!("origin `{value}` needs [x, y, yaw]")));
                }
                origin = Some([num(parts[0])?, num(parts[1])?]);
            }
            "negate" => negate = num(value)? != 0.0,
            "occupied_thresh" => occ = num(value)?,
            "free_thresh" => free = num(value)?,
            _ => {}
        }
    }
    let missing = |what: &str| LocalizationError::MapCache { path: yaml_path.to_path_buf(), reason: format!("no `{what}`") };
    let image = image.ok_or_else(|| missing("image"))?;
    let resolution = resolution.ok_or_else(|| missing("resolution"))?;
    let origin = origin.ok_or_else(|| missing("origin"))?;
    let pgm_path = yaml_path.parent().unwrap_or(Path::new(".")).join(image);
    let bytes = std::fs::read(&pgm_path).map_err(io_err(&pgm_path))?;
    let (w, h, mut pixels) = parse_pgm(&bytes).map_err(|reason| LocalizationError::Image { path: pgm_path.clone(), reason })?;
    if negate {
        pixels.iter_mut().for_each(|v| *v = 255 - *v);
    }
    Ok(grid_from_image(&pixels, w, h, resolution, origin, occ, free))
}

/// (width, height, pixels scaled to 0..255) of a P5 or P2 PGM.
fn parse_pgm(bytes: &[u8]) -> std::result::Result<(usize, usize, Vec<u8>), String> {
    // Header tokens, skipping comments; the binary data follows one whitespace byte.
    let mut pos = 0;
    let mut tokens = Vec::new();
    while tokens.len() < 4 {
        while pos < bytes.len() && (bytes[pos].is_ascii_whitespace() || bytes[pos] == b'#') {
            if bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
            } else {
                pos += 1;
            }
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(format!("header ends after {} tokens at byte {pos}", tokens.len()));
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).into_owned());
    }
    let num = |s: &str| s.parse::<usize>().map_err(|_| format!("header value `{s}` is not a number"));
    let (w, h, maxval) = (num(&tokens[1])?, num(&tokens[2])?, num(&tokens[3])?);
    if maxval == 0 || maxval > 255 {
        return Err(format!("maxval {maxval}: only 8-bit PGM is read"));
    }
    let n = w.checked_mul(h).ok_or("size overflows")?;
    let scale = |v: usize| ((v.min(maxval) * 255 + maxval / 2) / maxval) as u8;
    match tokens[0].as_str() {
        "P5" => {
            let data = bytes.get(pos + 1..pos + 1 + n).ok_or(format!("truncated: {n} pixels from byte {}, the file has {}", pos + 1, bytes.len()))?;
            Ok((w, h, data.iter().map(|&v| scale(v as usize)).collect()))
        }
        "P2" => {
            let text = String::from_utf8_lossy(&bytes[pos..]);
            let px: Vec<u8> = text.split_whitespace().take(n).map(|t| num(t).map(scale)).collect::<std::result::Result<_, _>>()?;
            if px.len() < n {
                return Err(format!("truncated: {} of {n} pixels", px.len()));
            }
            Ok((w, h, px))
        }
        other => Err(format!("magic `{other}` is not P5 or P2")),
    }
}

/// Log-odds parameters of the live update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LogOddsConfig {
    /// Added at a beam's end cell.
    pub hit: f32,
    /// Added along a beam before its end (negative).
    pub miss: f32,
    /// Clamp, so a cell can change its mind.
    pub min: f32,
    pub max: f32,
    /// Above this a cell reads occupied, below minus this free.
    pub threshold: f32,
    /// Beams without a return clear free space up to this range.
    pub no_return_free_m: f32,
}

impl Default for LogOddsConfig {
    fn default() -> Self {
        Self { hit: 0.85, miss: -0.4, min: -4.0, max: 4.0, threshold: 0.5, no_return_free_m: 5.0 }
    }
}

/// An occupancy grid kept as log-odds, updated from 2D scans.
#[derive(Debug, Clone, PartialEq)]
pub struct LogOddsGrid {
    pub resolution_m: f64,
    pub origin_world: [f64; 2],
    pub width: usize,
    pub height: usize,
    pub log_odds: Vec<f32>,
    pub config: LogOddsConfig,
}

impl LogOddsGrid {
    /// Starts from a grid: occupied and free cells at the clamp, unknown at 0.
    pub fn from_grid(grid: &OccupancyGrid, config: LogOddsConfig) -> Self {
        let log_odds = grid
            .cells
            .iter()
            .map(|c| match c {
                Cell::Occupied => config.max,
                Cell::Free => config.min,
                Cell::Unknown => 0.0,
            })
            .collect();
        Self { resolution_m: grid.resolution_m, origin_world: grid.origin_world, width: grid.width, height: grid.height, log_odds, config }
    }

    fn cell(&self, x: f64, y: f64) -> Option<(i64, i64)> {
        let c = ((x - self.origin_world[0]) / self.resolution_m).floor();
        let r = ((y - self.origin_world[1]) / self.resolution_m).floor();
        c.is_finite().then_some((c as i64, r as i64))
    }

    fn add(&mut self, c: i64, r: i64, v: f32) {
        if c >= 0 && r >= 0 && (c as usize) < self.width && (r as usize) < self.height {
            let l = &mut self.log_odds[r as usize * self.width + c as usize];
            *l = (*l + v).clamp(self.config.min, self.config.max);
        }
    }

    /// Integrates a scan taken at `pose_world_from_robot` (x, y, yaw):
    /// every beam clears the cells it crosses and marks its end cell.
    pub fn update(&mut self, scan: &Scan2d, pose_world_from_robot: [f64; 3]) {
        let [px, py, yaw] = pose_world_from_robot;
        let Some(start) = self.cell(px, py) else { return };
        for (i, &range) in scan.ranges_m.iter().enumerate() {
            let hit = range.is_finite();
            let r = if hit { range } else { self.config.no_return_free_m.min(scan.range_max_m) } as f64;
            if r.is_nan() || r <= 0.0 {
                continue;
            }
            let a = yaw + scan.angle_of(i) as f64;
            let Some(end) = self.cell(px + r * a.cos(), py + r * a.sin()) else { continue };
            for (c, rr) in bresenham(start, end) {
                if (c, rr) != end {
                    self.add(c, rr, self.config.miss);
                }
            }
            self.add(end.0, end.1, if hit { self.config.hit } else { self.config.miss });
        }
    }

    pub fn to_grid(&self) -> OccupancyGrid {
        let t = self.config.threshold;
        let cells = self.log_odds.iter().map(|&l| if l > t { Cell::Occupied } else if l < -t { Cell::Free } else { Cell::Unknown }).collect();
        OccupancyGrid { resolution_m: self.resolution_m, origin_world: self.origin_world, width: self.width, height: self.height, cells }
    }
}

/// The cells of the line from `a` to `b`, both included.
fn bresenham(a: (i64, i64), b: (i64, i64)) -> Vec<(i64, i64)> {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = (if a.0 < b.0 { 1 } else { -1 }, if a.1 < b.1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (a.0, a.1, dx + dy);
    let mut out = Vec::with_capacity((dx - dy) as usize + 1);
    loop {
        out.push((x, y));
        if (x, y) == b {
            return out;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("sheepdog-occ-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Ground over x, y in [0, 4), a wall at x = 3 (cells x in [3.0, 3.1)),
    /// a 0.2 m kerb along x = 1, a branch at 1.5 m over x = 2.
    fn map_points() -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        for i in 0..80 {
            for j in 0..80 {
                let (x, y) = (i as f32 * 0.05 + 0.025, j as f32 * 0.05 + 0.025);
                pts.push([x, y, 0.01]);
                if (x - 3.05).abs() < 0.03 {
                    for k in 1..20 {
                        pts.push([x, y, k as f32 * 0.1]);
                    }
                }
                if (x - 1.05).abs() < 0.03 {
                    pts.push([x, y, 0.2]);
                    pts.push([x, y, 0.1]);
                }
                if (x - 2.05).abs() < 0.03 {
                    pts.push([x, y, 1.5]);
                    pts.push([x, y, 1.6]);
                }
            }
        }
        pts
    }

    #[test]
    fn the_map_grid_marks_walls_but_not_kerbs_or_overhangs() {
        let grid = occupancy_from_map(&map_points(), &OccupancyConfig::default()).unwrap();
        assert!((grid.resolution_m - 0.1).abs() < 1e-12);
        // Padding of 1 m: origin at floor((0.025 - 1) / 0.1) * 0.1 = -1.0.
        assert!((grid.origin_world[0] + 1.0).abs() < 1e-9 && (grid.origin_world[1] + 1.0).abs() < 1e-9, "{:?}", grid.origin_world);
        for y in [0.5, 2.0, 3.5] {
            assert_eq!(grid.at_world([3.05, y]), Cell::Occupied);
            assert_eq!(grid.at_world([1.05, y]), Cell::Free, "kerb");
            assert_eq!(grid.at_world([2.05, y]), Cell::Free, "overhang");
            assert_eq!(grid.at_world([0.55, y]), Cell::Free);
        }
        assert_eq!(grid.at_world([-0.5, 1.0]), Cell::Unknown);
        let occupied = grid.cells.iter().filter(|c| **c == Cell::Occupied).count();
        assert_eq!(occupied, 40, "one column of 40 cells");
    }

    #[test]
    fn map_server_and_png_round_trip() {
        let grid = occupancy_from_map(&map_points(), &OccupancyConfig::default()).unwrap();
        let dir = temp("rt");
        let yaml = dir.join("campus.yaml");
        write_map_server(&grid, &yaml).unwrap();
        let text = std::fs::read_to_string(&yaml).unwrap();
        assert!(text.contains("image: campus.pgm") && text.contains("resolution: 0.1") && text.contains("origin: [-1, -1, 0.0]"), "{text}");
        let back = read_map_server(&yaml).unwrap();
        assert_eq!(back.cells, grid.cells);
        assert_eq!((back.width, back.height), (grid.width, grid.height));
        assert!((back.origin_world[0] - grid.origin_world[0]).abs() < 1e-12);
        // Image row 0 is the top: the PGM's first pixel is cell (0, height - 1).
        let pgm = std::fs::read(dir.join("campus.pgm")).unwrap();
        let data = &pgm[pgm.len() - grid.width * grid.height..];
        assert_eq!(data[0], grey(grid.get(0, grid.height - 1)));
        let png = dir.join("campus.png");
        write_png(&grid, &png).unwrap();
        assert_eq!(read_png(&png, 0.1, grid.origin_world).unwrap().cells, grid.cells);
        // A truncated PGM is an error naming the byte.
        std::fs::write(dir.join("campus.pgm"), &pgm[..pgm.len() - 7]).unwrap();
        assert!(read_map_server(&yaml).unwrap_err().to_string().contains("truncated"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn an_ascii_pgm_with_negate_reads_too() {
        let dir = temp("p2");
        std::fs::write(dir.join("m.pgm"), "P2\n# c\n3 1\n100\n0 100 50\n").unwrap();
        std::fs::write(dir.join("m.yaml"), "image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 1\noccupied_thresh: 0.65\nfree_thresh: 0.196\n").unwrap();
        let g = read_map_server(&dir.join("m.yaml")).unwrap();
        // Negated: 0 -> 255 (free), 100 -> 0 (occupied), 50 -> 127 (unknown).
        assert_eq!(g.cells, vec![Cell::Free, Cell::Occupied, Cell::Unknown]);
        assert_eq!(g.origin_world, [1.0, 2.0]);
        std::fs::remove_dir_all(&dir).ok();
    }

    fn one_beam_scan() -> Scan2d {
        let mut scan = Scan2d { angle_min_rad: -std::f32::consts::PI, angle_increment_rad: std::f32::consts::TAU / 720.0, ranges_m: vec![f32::INFINITY; 720], range_max_m: 30.0 };
        let ahead = scan.beam_of(0.0);
        scan.ranges_m[ahead] = 3.0;
        scan
    }

    #[test]
    fn log_odds_clear_the_beam_and_mark_its_end() {
        let grid = OccupancyGrid::new(0.1, [-5.0, -5.0], 100, 100, Cell::Unknown);
        // Beams without a return clear nothing here, so only the one beam acts.
        let config = LogOddsConfig { no_return_free_m: 0.0, ..Default::default() };
        let mut lo = LogOddsGrid::from_grid(&grid, config);
        let scan = one_beam_scan();
        lo.update(&scan, [0.05, 0.05, 0.0]);
        let g = lo.to_grid();
        // From the robot (0.05, 0.05) along +x (beam centre 0.25 deg): the end cell at x = 3.05.
        assert_eq!(g.at_world([3.05, 0.05]), Cell::Occupied);
        assert_eq!(g.at_world([1.55, 0.05]), Cell::Unknown, "one miss (-0.4) is within the threshold");
        assert_eq!(g.cells.iter().filter(|c| **c != Cell::Unknown).count(), 1);
        lo.update(&scan, [0.05, 0.05, 0.0]);
        let g = lo.to_grid();
        assert_eq!(g.at_world([1.55, 0.05]), Cell::Free);
        let end = g.cell_of([3.05, 0.05]).map(|(c, r)| r * 100 + c).unwrap();
        assert!((lo.log_odds[end] - 1.7).abs() < 1e-6, "{}", lo.log_odds[end]);
        // 30 cells between the robot's and the end cell, all free now.
        assert_eq!(g.cells.iter().filter(|c| **c == Cell::Free).count(), 30);
        // Turned by 90 degrees, the same scan marks the cell 3 m to the left.
        lo.update(&scan, [0.05, 0.05, std::f64::consts::FRAC_PI_2]);
        assert_eq!(lo.to_grid().at_world([0.05, 3.05]), Cell::Occupied);
        // Clamped: many hits saturate at the maximum.
        for _ in 0..10 {
            lo.update(&scan, [0.05, 0.05, 0.0]);
        }
        assert_eq!(lo.log_odds[end], 4.0);
    }

    #[test]
    fn beams_without_a_return_clear_up_to_their_limit() {
        let grid = OccupancyGrid::new(0.1, [-8.0, -8.0], 160, 160, Cell::Unknown);
        let mut lo = LogOddsGrid::from_grid(&grid, LogOddsConfig::default());
        let scan = one_beam_scan();
        lo.update(&scan, [0.05, 0.05, 0.0]);
        lo.update(&scan, [0.05, 0.05, 0.0]);
        let g = lo.to_grid();
        // Behind the robot at 4 m: free; at 6 m: unknown (limit 5 m).
        assert_eq!(g.at_world([-3.95, 0.05]), Cell::Free);
        assert_eq!(g.at_world([-4.2, 4.2]), Cell::Unknown);
        assert_eq!(g.at_world([0.05, -3.05]), Cell::Free);
    }

    #[test]
    fn bresenham_covers_both_ends_without_gaps() {
        let line = bresenham((0, 0), (5, -2));
        assert_eq!(line.first(), Some(&(0, 0)));
        assert_eq!(line.last(), Some(&(5, -2)));
        assert_eq!(line.len(), 6);
        assert!(line.windows(2).all(|w| (w[1].0 - w[0].0).abs() <= 1 && (w[1].1 - w[0].1).abs() <= 1));
    }
}
