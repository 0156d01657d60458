//! The control loop's perception in a simulator run (`sheepdog sim`): at the
//! end the tracks (with their trails and IDs), the social graph's edges and
//! the crowds of the last cycle are drawn into the run's bird's-eye picture
//! (`sim_picture`), over the map and in an inset around the robot.
//! Also the simulator's perception settings that `eval perception` shares.

use std::collections::BTreeMap;
use image::{Rgb, RgbImage};
use serde_json::json;
use sheepdog_perception::draw::{draw_graph, draw_metre_grid, BirdsEyeView};
use sheepdog_perception::perception::{CycleOutput, PerceptionConfig, StageTimings};
use sheepdog_perception::person_position::PositionConfig;
use sheepdog_perception::Vec2;
use sheepdog_robot_io::sim::render::ROBOT;
use sheepdog_viz::palette::mix;
use sheepdog_viz::shapes::{outlined_disc, polyline, ring};
use sheepdog_viz::{id_colour, scale_bar, title, Corner, LabelPlacer, PxRect};

/// The working range's circle.
pub const RANGE: Rgb<u8> = Rgb([90, 90, 200]);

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

    /// The last cycle and where the robot was then.
    pub fn last(&self) -> Option<&(CycleOutput, Vec2)> {
        self.last.as_ref()
    }

    /// Draws the last cycle in a view of the run's picture: the working
    /// range around the robot, track trails, the graph (IDs, warning and
    /// danger edges with their distances, crowd hulls) and the robot; labels
    /// go where `placer` has room.
    pub fn draw_view(&self, img: &mut RgbImage, view: &BirdsEyeView, placer: &mut LabelPlacer, text_px: f32) {
        let Some((out, robot)) = &self.last else { return };
        let p = |w: Vec2| {
            let q = view.to_pixel(w);
            (q.x as f32, q.y as f32)
        };
        let range = self.working_range_m;
        if range > 0.0 {
            ring(img, p(*robot), (range * view.px_per_m) as f32, 1.5, RANGE);
        }
        for (id, trail) in &self.trails {
            if out.graph.people.iter().any(|q| q.id == *id) {
                let pts: Vec<(f32, f32)> = trail.iter().map(|w| p(*w)).collect();
                polyline(img, &pts, 1.5, mix(id_colour(*id), Rgb([255, 255, 255]), 0.3));
            }
        }
        // The robot before the graph, so that no label is placed over it.
        let r = (0.3 * view.px_per_m as f32).clamp(5.0, 9.0);
        outlined_disc(img, p(*robot), r, ROBOT, 1.5, Rgb([25, 25, 25]));
        placer.reserve(PxRect::around(p(*robot), r + 1.0));
        draw_graph(img, &out.graph, &out.crowds, view, placer, text_px);
    }

    /// The last cycle around the robot at `side` pixels square, the working
    /// range filling most of it (the map's 10 px per metre leave a person a
    /// few pixels wide): a metre grid, the graph with its labels, a scale bar.
    pub fn inset(&self, side: u32, text_px: f32) -> Option<RgbImage> {
        let (_, robot) = self.last.as_ref()?;
        let across_m = if self.working_range_m > 0.0 { 2.4 * self.working_range_m } else { 24.0 };
        let view = BirdsEyeView { width_px: side, height_px: side, center_world: *robot, px_per_m: side as f64 / across_m, draw_safe_edges: false };
        let mut img = RgbImage::from_pixel(side, side, Rgb([255, 255, 255]));
        draw_metre_grid(&mut img, &view);
        let mut placer = LabelPlacer::new(side, side);
        placer.reserve(title(&mut img, Corner::TopLeft, &["around the robot"], text_px));
        placer.reserve(scale_bar(&mut img, Corner::BottomLeft, view.px_per_m, text_px));
        self.draw_view(&mut img, &view, &mut placer, text_px);
        Some(img)
    }
}
