//! The control loop's perception in a simulator run (`sheepdog sim`): at the
//! end the tracks (with their trails and IDs), the social graph's edges and
//! the crowds of the last cycle are drawn over the run's bird's-eye PNG.
//! Also the simulator's perception settings that `eval perception` shares.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::json;
use sheepdog_perception::draw::{disc, draw_birds_eye, draw_graph, line, BirdsEyeView};
use sheepdog_perception::perception::{CycleOutput, PerceptionConfig, StageTimings};
use sheepdog_perception::person_position::PositionConfig;
use sheepdog_perception::social_graph::SocialGraph;
use sheepdog_perception::Vec2;
/// Trail length drawn behind each track, cycles.
const TRAIL_CYCLES: usize = 30;

/// The cycle's settings for the simulator: its people are capsules of
/// `PED_RADIUS_M`, so that is the depth behind the seen surface.
pub fn sim_config(working_range_m: f64) -> PerceptionConfig {
    PerceptionConfig {
        position: PositionConfig { body_depth_offset_m: sheepdog_robot_io::sim::peds::PED_RADIUS_M, ..PositionConfig::default() },
        working_range_m,
        ..PerceptionConfig::default()
    }
}

/// What `sheepdog sim` keeps of the loop's perception cycles: trails, the
/// last cycle (for the picture), and counts for the report.
pub struct SimPerception {
    working_range_m: f64,
    trails: BTreeMap<u64, Vec<Vec2>>,
    last: Option<(CycleOutput, Vec2)>,
    timings: StageTimings,
    cycles: usize,
    most_people: usize,
    most_crowds: usize,
    crowd_ids: std::collections::BTreeSet<u64>,
}

impl SimPerception {
    pub fn new(working_range_m: f64) -> Self {
        Self {
            working_range_m,
            trails: BTreeMap::new(),
            last: None,
            timings: StageTimings::default(),
            cycles: 0,
            most_people: 0,
            most_crowds: 0,
            crowd_ids: Default::default(),
        }
    }

    /// Takes in one cycle of the loop; `live_tracks`: the tracker's track IDs now.
    pub fn absorb(&mut self, out: &CycleOutput, robot: Vec2, live_tracks: &std::collections::BTreeSet<u64>) {
        self.cycles += 1;
        self.timings.accumulate(&out.timings);
        self.most_people = self.most_people.max(out.graph.people.len());
        self.most_crowds = self.most_crowds.max(out.crowds.len());
        self.crowd_ids.extend(out.crowds.iter().map(|c| c.id));
        for p in &out.graph.people {
            let trail = self.trails.entry(p.id).or_default();
            trail.push(p.position_world);
            if trail.len() > TRAIL_CYCLES {
                trail.remove(0);
            }
        }
        // Forget the trails of people who left the graph long ago.
        self.trails.retain(|id, _| live_tracks.contains(id));
        self.last = Some((out.clone(), robot));
    }

    /// Summary for the report (means per cycle).
    pub fn summary(&self) -> anyhow::Result<serde_json::Value> {
        let last = self.last.as_ref().map(|(o, _)| o);
        Ok(json!({
            "cycles": self.cycles,
            "timings_ms_per_cycle": self.timings.scaled(1.0 / self.cycles.max(1) as f64),
            "most_people_in_graph": self.most_people,
            "most_crowds": self.most_crowds,
            "crowds_seen": self.crowd_ids.len(),
            "last_cycle": last.map(|o| json!({
                "people": o.graph.people.len(),
                "edges_warning_or_danger": o.graph.edges.iter().filter(|e| e.label != sheepdog_perception::social_graph::EdgeLabel::Safe).count(),
                "crowds": o.crowds.iter().map(|c| json!({"id": c.id, "members": c.members, "age_s": c.age_s})).collect::<Vec<_>>(),
            })),
        }))
    }

    /// Draws the last cycle over the run's picture: the working range around
    /// the robot, track trails and IDs, warning and danger edges, crowd
    /// boxes; and, in the top-right corner, the same at three times the
    /// scale (the map's 10 px per metre leave a person a few pixels wide).
    pub fn draw_over(&self, png: &Path) -> anyhow::Result<()> {
        let Some((out, robot)) = &self.last else { return Ok(()) };
        let mut img = image::open(png).map_err(|e| anyhow::anyhow!("{}: {e}", png.display()))?.to_rgb8();
        // The simulator's picture: the world origin at the centre, PX_PER_M.
        let map = BirdsEyeView {
            width_px: img.width(),
            height_px: img.height(),
            center_world: Vec2::zeros(),
            px_per_m: sheepdog_robot_io::sim::render::PX_PER_M,
            draw_safe_edges: false,
        };
        self.draw_view(&mut img, out, *robot, &map);
        let side = (img.width().min(img.height()) * 3 / 10).max(120);
        let range = self.working_range_m;
        let across_m = if range > 0.0 { 2.4 * range } else { 24.0 };
        let zoom = BirdsEyeView { width_px: side, height_px: side, center_world: *robot, px_per_m: side as f64 / across_m, draw_safe_edges: false };
        let mut inset = draw_birds_eye(&SocialGraph::default(), &[], &zoom);
        self.draw_view(&mut inset, out, *robot, &zoom);
        let x0 = img.width().saturating_sub(side + 12);
        for (x, y, p) in inset.enumerate_pixels() {
            if x0 + x < img.width() && 12 + y < img.height() {
                img.put_pixel(x0 + x, 12 + y, *p);
            }
        }
        for k in 0..=side + 1 {
            for (x, y) in [(x0 + k, 11), (x0 + k, 12 + side), (x0 - 1, 11 + k), (x0 + side, 11 + k)] {
                if x < img.width() && y < img.height() {
                    img.put_pixel(x, y, image::Rgb([40, 40, 40]));
                }
            }
        }
        let mut rgba = image::DynamicImage::ImageRgb8(img).to_rgba8();
        let labels = |rgba: &mut image::RgbaImage, view: &BirdsEyeView, dx: u32, dy: u32| {
            for p in &out.graph.people {
                let q = view.to_pixel(p.position_world);
                if q.x >= 0.0 && q.y >= 4.0 && q.x < view.width_px as f64 - 16.0 && q.y < view.height_px as f64 {
                    sheepdog_engine::draw::draw_text(rgba, dx + (q.x + 4.0) as u32, dy + (q.y - 4.0) as u32, &p.id.to_string(), 1, image::Rgba([20, 20, 20, 255]));
                }
            }
        };
        labels(&mut rgba, &map, 0, 0);
        labels(&mut rgba, &zoom, x0, 12);
        rgba.save(png).map_err(|e| anyhow::anyhow!("{}: {e}", png.display()))
    }

    /// The last cycle in one view: working-range circle, trails, graph, robot.
    fn draw_view(&self, img: &mut image::RgbImage, out: &CycleOutput, robot: Vec2, view: &BirdsEyeView) {
        let range = self.working_range_m;
        if range > 0.0 {
            let n = 180;
            for k in 0..n {
                let (a, b) = (k as f64 / n as f64 * std::f64::consts::TAU, (k + 1) as f64 / n as f64 * std::f64::consts::TAU);
                let p = |a: f64| view.to_pixel(robot + Vec2::new(a.cos(), a.sin()) * range);
                line(img, p(a), p(b), 1.0, image::Rgb([90, 90, 200]));
            }
        }
        for (id, trail) in &self.trails {
            if out.graph.people.iter().any(|p| p.id == *id) {
                for w in trail.windows(2) {
                    line(img, view.to_pixel(w[0]), view.to_pixel(w[1]), 1.0, image::Rgb([60, 90, 200]));
                }
            }
        }
        draw_graph(img, &out.graph, &out.crowds, view);
        disc(img, view.to_pixel(robot), (0.3 * view.px_per_m).clamp(4.0, 8.0), image::Rgb([220, 30, 30]));
    }
}
