//! A perception cycle as the social-distancing result the recording, the
//! live view and the command line share: every person the cycle saw or
//! still tracks (position, velocity, box, camera, score), every edge of the
//! social graph with its distance and level, every crowd with its members,
//! centroid and hull.

use sheepdog_robot_io::mcap::{CrowdRecord, DistanceLevel, EdgeRecord, PersonRecord, SocialFrame};
use sheepdog_viz::shapes::convex_hull_xy;

use crate::perception::CycleOutput;
use crate::social_graph::EdgeLabel;
use crate::tracking::Track;
use crate::Vec2;

fn level(l: EdgeLabel) -> DistanceLevel {
    match l {
        EdgeLabel::Safe => DistanceLevel::Safe,
        EdgeLabel::Warning => DistanceLevel::Warning,
        EdgeLabel::Danger => DistanceLevel::Danger,
    }
}

/// The cycle's result at `t_s`, rounded to what the measurements support.
/// `tracks`: the tracker's tracks after the cycle (for velocities and
/// states); `camera_names`: the rig's names in the perception's camera
/// order; `robot_xy_yaw`: the pose estimate the cycle used. People come in
/// input order (camera by camera, as the boxes came), then the graph's
/// people that no box saw this cycle, by id.
pub fn social_frame(
    t_s: f64,
    robot_xy_yaw: [f64; 3],
    cycle: &CycleOutput,
    tracks: &[Track],
    camera_names: &[String],
) -> SocialFrame {
    let track = |id: u64| tracks.iter().find(|t| t.id == id);
    let mut people: Vec<PersonRecord> = Vec::new();
    for o in &cycle.observations {
        let Some(id) = o.track_id else { continue };
        if people.iter().any(|p| p.id == id) {
            continue;
        }
        let tr = track(id);
        let in_graph = cycle
            .graph
            .people
            .iter()
            .find(|g| g.id == id)
            .map(|g| g.position_world);
        let pos = tr
            .and_then(Track::position_world)
            .or(o.position.as_ref().map(|p| p.position_world))
            .or(in_graph);
        let Some(pos) = pos else { continue };
        let v = tr.map(|t| t.velocity_measured).unwrap_or_else(Vec2::zeros);
        people.push(PersonRecord {
            id,
            world_xy: [pos.x, pos.y],
            velocity_xy: [v.x, v.y],
            box_xyxy: Some([o.box_px.x0, o.box_px.y0, o.box_px.x1, o.box_px.y1]),
            camera: Some(
                camera_names
                    .get(o.camera)
                    .cloned()
                    .unwrap_or_else(|| o.camera.to_string()),
            ),
            score: Some(o.score as f64),
            confirmed: tr.is_some_and(Track::is_confirmed),
        });
    }
    let mut coasting: Vec<PersonRecord> = cycle
        .graph
        .people
        .iter()
        .filter(|g| !people.iter().any(|p| p.id == g.id))
        .map(|g| {
            let v = track(g.id)
                .map(|t| t.velocity_measured)
                .unwrap_or_else(Vec2::zeros);
            PersonRecord {
                id: g.id,
                world_xy: [g.position_world.x, g.position_world.y],
                velocity_xy: [v.x, v.y],
                box_xyxy: None,
                camera: None,
                score: None,
                confirmed: true,
            }
        })
        .collect();
    coasting.sort_by_key(|p| p.id);
    people.extend(coasting);
    // graph positions are the ones the distances were measured between
    for g in &cycle.graph.people {
        if let Some(p) = people.iter_mut().find(|p| p.id == g.id) {
            p.world_xy = [g.position_world.x, g.position_world.y];
        }
    }
    let edges = cycle
        .graph
        .edges
        .iter()
        .map(|e| EdgeRecord {
            a: e.a,
            b: e.b,
            distance_m: e.distance_m,
            level: level(e.label),
        })
        .collect();
    let crowds = cycle
        .crowds
        .iter()
        .map(|c| {
            let pts: Vec<[f64; 2]> = c
                .members
                .iter()
                .filter_map(|m| cycle.graph.people.iter().find(|g| g.id == *m))
                .map(|g| [g.position_world.x, g.position_world.y])
                .collect();
            CrowdRecord {
                id: c.id,
                members: c.members.clone(),
                centroid_xy: [c.centroid_world.x, c.centroid_world.y],
                size: c.members.len(),
                hull_xy: convex_hull_xy(&pts),
            }
        })
        .collect();
    SocialFrame {
        t_s,
        robot_xy_yaw,
        people,
        edges,
        crowds,
    }
    .rounded()
}

/// A camera-only cycle (a video, no LiDAR): the tracks with a box in this
/// frame, positions and velocities from the monocular ground estimate
/// (`px_per_m`: image pixels per metre at the people's depth; the graph's
/// positions in metres), the graph's edges and the crowds. `scores`: the
/// detector score of the box each track was matched to this frame.
pub fn camera_only_frame(
    t_s: f64,
    tracks: &[crate::box_tracker::BoxTrack],
    scores: &[(u64, f64)],
    graph: &crate::social_graph::SocialGraph,
    crowds: &[crate::social_graph::Crowd],
    camera: &str,
    px_per_m: Option<f64>,
) -> SocialFrame {
    let people = tracks
        .iter()
        .filter_map(|t| {
            let b = t.current_box();
            let g = graph.people.iter().find(|g| g.id == t.id);
            let monocular = px_per_m.map_or([0.0; 2], |k| [(b.x0 + b.x1) / 2.0 / k, b.y1 / k]);
            let world_xy = g.map_or(monocular, |g| [g.position_world.x, g.position_world.y]);
            let velocity_xy = px_per_m.map_or([0.0; 2], |k| {
                let v = t.foot_velocity_px();
                [v.x / k, v.y / k]
            });
            let score = scores.iter().find(|(id, _)| *id == t.id).map(|(_, s)| *s);
            Some(PersonRecord {
                id: t.id,
                world_xy,
                velocity_xy,
                box_xyxy: Some([b.x0, b.y0, b.x1, b.y1]),
                camera: Some(camera.to_string()),
                score,
                confirmed: t.is_confirmed(),
            })
        })
        .collect();
    let cycle = CycleOutput {
        observations: Vec::new(),
        graph: graph.clone(),
        crowds: crowds.to_vec(),
        timings: Default::default(),
    };
    let from_graph = social_frame(t_s, [0.0; 3], &cycle, &[], &[]);
    SocialFrame {
        t_s,
        robot_xy_yaw: [0.0; 3],
        people,
        edges: from_graph.edges,
        crowds: from_graph.crowds,
    }
    .rounded()
}

/// MOTChallenge result lines of a frame (1-based `frame`): one line per
/// confirmed person with a box matched this frame,
/// `frame,id,left,top,width,height,score,-1,-1,-1`.
pub fn mot_lines(frame: usize, f: &SocialFrame) -> Vec<String> {
    f.people
        .iter()
        .filter(|p| p.confirmed)
        .filter_map(|p| {
            let [x0, y0, x1, y1] = p.box_xyxy?;
            let score = p.score?;
            Some(format!(
                "{frame},{},{:.2},{:.2},{:.2},{:.2},{:.3},-1,-1,-1",
                p.id,
                x0,
                y0,
                x1 - x0,
                y1 - y0,
                score
            ))
        })
        .collect()
}
