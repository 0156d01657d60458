//! The perception cycle as the social-distancing result: people in input
//! order, edges whose distances are their people's, crowds with their hulls,
//! and MOTChallenge lines.

use sheepdog_perception::geometry::BoxXyxy;
use sheepdog_perception::perception::{CycleOutput, Observation};
use sheepdog_perception::social_frame::{mot_lines, social_frame};
use sheepdog_perception::social_graph::{CrowdTracker, Person, SocialGraph, SocialGraphConfig};
use sheepdog_perception::Vec2;
use sheepdog_robot_io::mcap::{DistanceLevel, PersonRecord, SocialFrame};

fn person(id: u64, x: f64, y: f64) -> Person {
    Person {
        id,
        position_world: Vec2::new(x, y),
    }
}

#[test]
fn a_cycle_becomes_people_edges_and_crowds_with_measured_distances() {
    let cfg = SocialGraphConfig::default();
    let people = [
        person(1, 0.0, 0.0),
        person(2, 1.0, 0.0),
        person(3, 0.5, 0.8),
        person(4, 20.0, 0.0),
    ];
    let graph = SocialGraph::build(&people, &cfg);
    let mut crowds = CrowdTracker::new(cfg.clone());
    let crowds = crowds.update(&graph, 0.0).to_vec();
    let obs = Observation {
        camera: 1,
        box_px: BoxXyxy::new(10.0, 20.0, 40.0, 100.0),
        score: 0.8765,
        embedding: None,
        position: None,
        track_id: Some(4),
    };
    let cycle = CycleOutput {
        observations: vec![obs],
        graph: graph.clone(),
        crowds,
        timings: Default::default(),
    };
    let f = social_frame(
        3.0,
        [1.0, 2.0, 0.5],
        &cycle,
        &[],
        &["front".into(), "left".into()],
    );
    // observed people first (input order), then the graph's others by id
    let ids: Vec<u64> = f.people.iter().map(|p| p.id).collect();
    assert_eq!(ids, vec![4, 1, 2, 3]);
    assert_eq!(f.people[0].camera.as_deref(), Some("left"));
    assert_eq!(f.people[0].score, Some(0.877));
    assert_eq!(f.people[0].world_xy, [20.0, 0.0]);
    // every edge's distance is the Euclidean distance of its people
    assert_eq!(f.edges.len(), graph.edges.len());
    for e in &f.edges {
        let (a, b) = (
            f.person(e.a).unwrap().world_xy,
            f.person(e.b).unwrap().world_xy,
        );
        assert!(
            (e.distance_m - (a[0] - b[0]).hypot(a[1] - b[1])).abs() < 0.006,
            "{e:?}"
        );
    }
    assert!(f
        .edges
        .iter()
        .any(|e| (e.a, e.b) == (1, 2) && e.level != DistanceLevel::Safe));
    // the three close people form one crowd; its hull is their triangle
    assert_eq!(f.crowds.len(), 1, "{:?}", f.crowds);
    let c = &f.crowds[0];
    assert_eq!((c.size, c.members.clone()), (3, vec![1, 2, 3]));
    assert_eq!(c.hull_xy.len(), 3);
    assert!(
        (c.centroid_xy[0] - 0.5).abs() < 0.01 && (c.centroid_xy[1] - 0.27).abs() < 0.01,
        "{:?}",
        c.centroid_xy
    );
}

#[test]
fn mot_lines_are_one_based_left_top_width_height() {
    let p = PersonRecord {
        id: 7,
        world_xy: [0.0; 2],
        velocity_xy: [0.0; 2],
        box_xyxy: Some([10.0, 20.0, 40.5, 120.0]),
        camera: None,
        score: Some(0.9),
        confirmed: true,
    };
    let tentative = PersonRecord {
        id: 8,
        confirmed: false,
        ..p.clone()
    };
    let f = SocialFrame {
        people: vec![p, tentative],
        ..Default::default()
    };
    assert_eq!(
        mot_lines(1, &f),
        vec!["1,7,10.00,20.00,30.50,100.00,0.900,-1,-1,-1".to_string()]
    );
}
