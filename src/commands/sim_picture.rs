//! The bird's-eye picture of a `sheepdog sim` run, composed in one place:
//! the simulator's world (walkways, obstacles, pedestrian paths, the robot's
//! path), the robot's own occupancy grid when it plans on one (its occupied
//! cells tinted over the world), the planned route, the last perception
//! cycle (tracks with IDs, warning and danger edges with their distances,
//! crowd hulls), safety stops and voice cues; then a title with the sim
//! time, a legend, a metre scale bar and an inset around the robot.

use image::{Rgb, RgbImage};
use sheepdog_localization::{Cell, OccupancyGrid};
use sheepdog_perception::draw::{legend_entries, BirdsEyeView};
use sheepdog_perception::Vec2;
use sheepdog_robot_io::sim::render::{PEDESTRIAN, PX_PER_M, ROBOT, STOP, WAYPOINT};
use sheepdog_viz::palette::{mix, INK};
use sheepdog_viz::shapes::{cross, outlined_disc, polyline, rect_outline};
use sheepdog_viz::{legend, scale_bar, title, Corner, Label, LabelPlacer, LegendEntry, Mark, PxRect};

use super::sim_perception::{SimPerception, RANGE};

/// The robot's occupied cells, tinted over the world.
pub const OCCUPIED: Rgb<u8> = Rgb([40, 40, 140]);
/// The planned route.
pub const ROUTE: Rgb<u8> = Rgb([0, 150, 70]);
/// A voice cue, where the robot was when it spoke.
pub const CUE: Rgb<u8> = Rgb([0, 170, 190]);

/// Text sizes on the map (1000 px for the 100 m campus): labels, legend, title.
const LABEL_PX: f32 = 13.0;
const LEGEND_PX: f32 = 14.0;
const TITLE_PX: f32 = 18.0;

/// What is drawn over the simulator's world.
#[derive(Default)]
pub struct Overlay<'a> {
    /// Title lines (the first in bold): the run and its sim time.
    pub title: Vec<String>,
    /// The robot's own occupancy grid (None: it plans on no map).
    pub grid: Option<&'a OccupancyGrid>,
    /// The planned route, world.
    pub route: &'a [[f64; 2]],
    /// Where the robot was when each safety stop began (its estimate).
    pub stops: &'a [[f64; 2]],
    /// Each voice cue: sim time and where the robot was.
    pub cues: &'a [(f64, [f64; 2])],
    /// The perception's last cycle (None: perception off).
    pub perception: Option<&'a SimPerception>,
    /// The social distances, for the legend: danger and warning, metres.
    pub distances_m: (f64, f64),
}

/// Tints every pixel whose world point falls in an occupied cell.
fn tint_occupied(img: &mut RgbImage, view: &BirdsEyeView, grid: &OccupancyGrid) {
    if grid.resolution_m <= 0.0 {
        return;
    }
    let (w, h) = (img.width(), img.height());
    for y in 0..h {
        for x in 0..w {
            let wx = view.center_world.x + (x as f64 + 0.5 - 0.5 * w as f64) / view.px_per_m;
            let wy = view.center_world.y + (0.5 * h as f64 - y as f64 - 0.5) / view.px_per_m;
            let (c, r) = ((wx - grid.origin_world[0]) / grid.resolution_m, (wy - grid.origin_world[1]) / grid.resolution_m);
            if c >= 0.0 && r >= 0.0 && (c as usize) < grid.width && (r as usize) < grid.height && grid.get(c as usize, r as usize) == Cell::Occupied {
                let p = *img.get_pixel(x, y);
                img.put_pixel(x, y, mix(p, OCCUPIED, 0.65));
            }
        }
    }
}

/// The legend for what this overlay shows.
fn entries(o: &Overlay) -> Vec<LegendEntry> {
    let mut e = vec![
        LegendEntry::new(Mark::Line(ROBOT, 3.0), "robot path (true)"),
        LegendEntry::new(Mark::Disc(PEDESTRIAN), "pedestrian (true position)"),
        LegendEntry::new(Mark::Disc(WAYPOINT), "patrol waypoint"),
    ];
    if o.grid.is_some() {
        e.push(LegendEntry::new(Mark::Square(mix(Rgb([120, 120, 130]), OCCUPIED, 0.65)), "occupied in the robot's map"));
    }
    if !o.route.is_empty() {
        e.push(LegendEntry::new(Mark::Line(ROUTE, 3.0), "planned route"));
    }
    if o.perception.is_some_and(|p| p.last().is_some()) {
        e.push(LegendEntry::new(Mark::Disc(ROBOT), "robot at the last cycle"));
        e.push(LegendEntry::new(Mark::Line(RANGE, 1.5), "perception range"));
        e.extend(legend_entries(o.distances_m.0, o.distances_m.1, false));
    }
    e.push(LegendEntry::new(Mark::Cross(STOP), format!("safety stop ({})", o.stops.len())));
    e.push(LegendEntry::new(Mark::Disc(CUE), format!("voice cue ({})", o.cues.len())));
    e
}

/// The furniture (title, legend, scale bar, inset frame), drawn on `img`;
/// returns the rectangles it covers.
fn furniture(img: &mut RgbImage, o: &Overlay, inset: Option<&RgbImage>) -> Vec<PxRect> {
    let lines: Vec<&str> = o.title.iter().map(String::as_str).collect();
    let mut rects = vec![
        title(img, Corner::TopLeft, &lines, TITLE_PX),
        legend(img, Corner::BottomRight, &entries(o), LEGEND_PX),
        scale_bar(img, Corner::BottomLeft, PX_PER_M, LEGEND_PX),
    ];
    if let Some(ins) = inset {
        let (x0, y0) = (img.width().saturating_sub(ins.width() + 12), 12u32);
        for (x, y, p) in ins.enumerate_pixels() {
            if x0 + x < img.width() && y0 + y < img.height() {
                img.put_pixel(x0 + x, y0 + y, *p);
            }
        }
        rect_outline(img, x0 as i32 - 2, y0 as i32 - 2, ins.width() + 4, ins.height() + 4, 2, INK);
        rects.push(PxRect::new(x0 as i32 - 2, y0 as i32 - 2, ins.width() + 4, ins.height() + 4));
    }
    rects
}

/// Draws the overlay over the simulator's picture (world origin at the
/// centre, `PX_PER_M`).
pub fn compose(mut img: RgbImage, o: &Overlay) -> RgbImage {
    let view = BirdsEyeView { width_px: img.width(), height_px: img.height(), center_world: Vec2::zeros(), px_per_m: PX_PER_M, draw_safe_edges: false };
    let p = |w: [f64; 2]| {
        let q = view.to_pixel(Vec2::new(w[0], w[1]));
        (q.x as f32, q.y as f32)
    };
    let side = (img.width().min(img.height()) * 3 / 10).max(160);
    let inset = o.perception.and_then(|s| s.inset(side, LABEL_PX));
    // Where the furniture will go, so that no label is placed under it; it
    // is drawn for real last, over everything.
    let mut placer = LabelPlacer::new(img.width(), img.height());
    for r in furniture(&mut img.clone(), o, inset.as_ref()) {
        placer.reserve(r);
    }
    if let Some(grid) = o.grid {
        tint_occupied(&mut img, &view, grid);
    }
    if !o.route.is_empty() {
        let pts: Vec<(f32, f32)> = o.route.iter().map(|w| p(*w)).collect();
        polyline(&mut img, &pts, 5.0, Rgb([255, 255, 255]));
        polyline(&mut img, &pts, 3.0, ROUTE);
    }
    if let Some(seen) = o.perception {
        seen.draw_view(&mut img, &view, &mut placer, LABEL_PX);
    }
    for s in o.stops {
        cross(&mut img, p(*s), 7.0, 5.0, INK);
        cross(&mut img, p(*s), 7.0, 2.5, STOP);
    }
    for (t, at) in o.cues {
        let q = p(*at);
        outlined_disc(&mut img, q, 6.0, CUE, 1.5, INK);
        placer.label(&mut img, q, &Label::new(format!("cue {t:.0} s"), LABEL_PX, CUE), 8.0);
    }
    furniture(&mut img, o, inset.as_ref());
    img
}
