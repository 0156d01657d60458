//! The simulator's crowds: groups that gather at hot spots and stand,
//! bodies of varied size seen by the sensors, the answer to the voice cue,
//! the crowd truth (violation person-seconds, episodes) and the robot-less
//! run that it is compared with.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::rs16::Rs16Decoder;
use sheepdog_robot_io::sim::camera::{render, SimCameraConfig};
use sheepdog_robot_io::sim::compliance::ComplianceConfig;
use sheepdog_robot_io::sim::crowd_truth::CrowdTruth;
use sheepdog_robot_io::sim::hotspots::HotSpot;
use sheepdog_robot_io::sim::lidar::{SimLidar, SimLidarConfig};
use sheepdog_robot_io::sim::peds::{Crowd, CrowdConfig, Group, GroupPhase, Pedestrian, INTERACTION_RANGE_M};
use sheepdog_robot_io::sim::population::PED_STEP_S;
use sheepdog_robot_io::sim::world::{World, WorldSpec};
use sheepdog_robot_io::sim::{CrowdOnly, Scenario, Sim};
use sheepdog_robot_io::robot::{Robot, VoiceCue};
use sheepdog_robot_io::types::{default_camera_rig, Pose2, VelocityCommand};

fn open_world(half_extent_m: f64) -> World {
    World::new(WorldSpec { half_extent_m, obstacles: Vec::new(), path_points: vec![[0.0, 0.0], [20.0, 0.0], [-20.0, 0.0], [0.0, 20.0], [0.0, -20.0]], patrol: vec![[0.0, 0.0]] })
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The crowd alone on the built-in campus for `duration_s`.
fn crowd_run(seed: u64, duration_s: f64, crowd: CrowdConfig) -> CrowdOnly {
    let scn = Scenario { seed, duration_s, step_s: 0.04, crowd, ..Default::default() };
    let mut c = CrowdOnly::new(&scn).unwrap();
    c.run(|_| {}).unwrap();
    c
}

#[test]
fn groups_gather_at_active_hot_spots_and_stand_as_long_as_configured() {
    let spots = vec![HotSpot { center: [-3.0, 4.0], radius_m: 2.0 }, HotSpot { center: [-6.0, 28.0], radius_m: 3.0 }, HotSpot { center: [28.0, -9.5], radius_m: 2.5 }];
    let cfg = CrowdConfig {
        count: 12,
        group_fraction: 1.0,
        group_size: [3, 3],
        walk_s: [5.0, 10.0],
        stand_s: [70.0, 90.0],
        hot_spots: Some(spots.clone()),
        active_hot_spots: 1,
        hot_spot_switch_s: [60.0, 80.0],
        initial_standing_fraction: 0.0,
        ..Default::default()
    };
    let world = World::new(WorldSpec::default());
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut crowd = Crowd::new(cfg, &world, &mut rng).unwrap();
    let mut truth = CrowdTruth::default();
    let mut sets = std::collections::BTreeSet::new();
    let mut meets_checked = 0;
    let mut last_meet: Vec<Option<[f64; 2]>> = vec![None; crowd.groups.len()];
    let steps = (600.0 / PED_STEP_S) as usize;
    for k in 1..=steps {
        let t = k as f64 * PED_STEP_S;
        crowd.step(t, PED_STEP_S, &world, None, &mut rng);
        truth.observe(t, PED_STEP_S, &crowd);
        sets.insert(crowd.hot_spots.active.clone());
        for (gi, g) in crowd.groups.iter().enumerate() {
            let meet = g.meeting_point();
            if let (GroupPhase::Gathering { .. }, Some(m)) = (g.phase, meet) {
                if last_meet[gi] != Some(m) {
                    // A new meeting: inside the one active hot spot.
                    let active = &spots[crowd.hot_spots.active[0]];
                    assert!(dist(m, active.center) <= active.radius_m + 1e-9, "meeting point {m:?} outside the active spot {active:?}");
                    meets_checked += 1;
                }
            }
            last_meet[gi] = meet;
        }
    }
    assert!(sets.len() >= 3, "the active hot spot changes over time: {sets:?}");
    assert!(meets_checked >= 8, "{meets_checked} meetings");
    let report = truth.report(600.0);
    let finished: Vec<_> = report.episodes.iter().filter(|e| !e.ongoing).collect();
    assert!(finished.len() >= 6, "{} finished episodes", finished.len());
    for e in &finished {
        // Standing time as drawn, to the pedestrian step.
        assert!(e.duration_s() >= 70.0 - 1e-6 && e.duration_s() <= 90.0 + PED_STEP_S + 1e-6, "{e:?}");
        assert_eq!(e.size, 3);
        assert!(!e.dispersed_after_cue && e.cued_at_s.is_none());
        // Standing where the squares are: within one of the hot spots (plus the slot ring).
        let near = spots.iter().any(|s| dist(e.centroid_world, s.center) <= s.radius_m + 0.6);
        assert!(near, "episode at {:?} is in no hot spot", e.centroid_world);
    }
    assert_eq!(report.crowds_formed, report.episodes.len());
    assert_eq!(report.crowds_standing_60s, report.episodes.iter().filter(|e| e.duration_s() >= 60.0).count());
    // Standing members close together: these crowds violate distancing.
    assert!(report.violation_person_seconds > 0.5 * 3.0 * finished.iter().map(|e| e.duration_s()).sum::<f64>(), "{}", report.violation_person_seconds);
}

#[test]
fn the_campus_crowd_forms_crowds_that_stand_over_a_minute() {
    let c = crowd_run(3, 900.0, CrowdConfig::default());
    let r = c.report(1.0);
    assert!(r.crowds.crowds_formed >= 10, "{}", r.crowds.crowds_formed);
    assert!(r.crowds.crowds_standing_60s >= 5, "{}", r.crowds.crowds_standing_60s);
    let spots = sheepdog_robot_io::sim::hotspots::campus_hot_spots();
    for e in &r.crowds.episodes {
        assert!(spots.iter().any(|s| dist(e.centroid_world, s.center) <= s.radius_m + 0.6), "{e:?}");
        assert!(c.world().within_patrol_area(e.centroid_world, 40.0), "{e:?}");
    }
}

#[test]
fn bodies_vary_per_seed_within_the_configured_ranges() {
    let world = World::new(WorldSpec::default());
    let body = |seed: u64| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = Crowd::new(CrowdConfig { count: 200, ..Default::default() }, &world, &mut rng).unwrap();
        c.peds.iter().map(|p| (p.height_m, p.radius_m)).collect::<Vec<_>>()
    };
    let a = body(1);
    assert_eq!(a, body(1));
    assert_ne!(a, body(2));
    let (hmin, hmax) = a.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.0), hi.max(p.0)));
    let (rmin, rmax) = a.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    assert!(hmin >= 1.50 && hmax <= 1.95 && hmax - hmin > 0.35, "{hmin} {hmax}");
    assert!(rmin >= 0.20 && rmax <= 0.30 && rmax - rmin > 0.08, "{rmin} {rmax}");
}

fn sweep(peds: &[Pedestrian]) -> Vec<sheepdog_robot_io::types::LidarPoint> {
    let mut lidar = SimLidar::new(SimLidarConfig { range_noise_m: 0.0, dropout: 0.0, ..Default::default() });
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut pkts = Vec::new();
    lidar.emit(0.1, Pose2::default(), &open_world(50.0), peds, &mut rng, &mut pkts);
    let mut dec = Rs16Decoder::default();
    let mut done = Vec::new();
    for p in &pkts {
        dec.push_packet(p, &mut done).unwrap();
    }
    dec.flush().unwrap().points
}

#[test]
fn the_sensors_see_each_body_at_its_own_size() {
    let body = |h: f64, r: f64| Pedestrian { height_m: h, radius_m: r, ..Pedestrian::at(0, [2.5, 0.0]) };
    // LiDAR: the top ring (+15 deg from 0.75 m) passes 1.42 m at the near
    // surface of a body 2.5 m ahead: it hits a 1.95 m person, not a 1.40 m one.
    let on_body = |pts: &[sheepdog_robot_io::types::LidarPoint]| pts.iter().filter(|p| p.x > 1.5 && p.x < 3.5 && p.y.abs() < 0.6 && p.z > -0.7).cloned().collect::<Vec<_>>();
    let tall = on_body(&sweep(&[body(1.95, 0.25)]));
    let short = on_body(&sweep(&[body(1.40, 0.25)]));
    assert!(tall.iter().any(|p| p.ring == 15) && !short.iter().any(|p| p.ring == 15), "{} {}", tall.len(), short.len());
    // The nearest return is the body's surface: centre minus its radius.
    let near = |pts: &[sheepdog_robot_io::types::LidarPoint]| pts.iter().map(|p| p.x as f64).fold(f64::MAX, f64::min);
    let wide = on_body(&sweep(&[body(1.7, 0.30)]));
    let thin = on_body(&sweep(&[body(1.7, 0.20)]));
    assert!((near(&wide) - 2.2).abs() < 0.03 && (near(&thin) - 2.3).abs() < 0.03, "{} {}", near(&wide), near(&thin));
    // Camera: the box's top is the head and its width the body.
    let cfg = SimCameraConfig::ideal();
    let rig = default_camera_rig();
    let boxed = |p: Pedestrian| {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let moved = Pedestrian { pos: [5.0, 0.0], ..p };
        render(&cfg, 0.0, Pose2::default(), &rig, &open_world(50.0), &[moved], None, &mut rng)[0].truth_boxes[0].bbox_px
    };
    let fx = 320.0 / 40f64.to_radians().tan();
    for (h, r) in [(1.5, 0.2), (1.95, 0.3)] {
        let b = boxed(body(h, r));
        // the camera sits 0.5 m up; the head's nearest edge is r closer
        let top = 240.0 - fx * (h - 0.5) / (5.0 - r);
        assert!((b[1] - top).abs() < 1.0, "height {h}: top {} vs {top}", b[1]);
        assert!((b[2] - b[0] - 2.0 * fx * r / (5.0 - r)).abs() < 3.0, "radius {r}: width {}", b[2] - b[0]);
    }
}

/// `n` groups of two standing at `meet`s on a grid 12 m apart.
fn standing_groups(n: usize, compliance: ComplianceConfig) -> (Crowd, World, Vec<[f64; 2]>) {
    let world = open_world(150.0);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cfg = CrowdConfig { count: 0, stand_s: [1e5, 1e5], compliance, ..Default::default() };
    let mut crowd = Crowd::new(cfg, &world, &mut rng).unwrap();
    let side = (n as f64).sqrt().ceil() as usize;
    let mut meets = Vec::new();
    for g in 0..n {
        let meet = [(g % side) as f64 * 12.0 - 100.0, (g / side) as f64 * 12.0 - 100.0];
        let members = vec![2 * g, 2 * g + 1];
        for (k, dx) in [-0.4, 0.4].into_iter().enumerate() {
            let pos = [meet[0] + dx, meet[1]];
            crowd.peds.push(Pedestrian { group: Some(g), ..Pedestrian::at((2 * g + k) as u32, pos) });
        }
        crowd.groups.push(Group { id: g as u32, members, phase: GroupPhase::Standing { meet, until: 1e5 }, standing_since_s: Some(0.0), cue: None });
        meets.push(meet);
    }
    (crowd, world, meets)
}

#[test]
fn about_the_configured_share_of_cued_groups_disperse_after_the_configured_delay() {
    let n = 400;
    let cfg = ComplianceConfig { audible_range_m: 6.0, probability: 0.5, delay_s: [10.0, 30.0], rehear_s: 10.0 };
    let (mut crowd, _, meets) = standing_groups(n, cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // Below group 0 (the grid's corner): its nearest member 6.11 m away
    // does not hear, 5.91 m away it does; the next group is 11 m off.
    let m0 = meets[0];
    assert!(crowd.hear_cue(2.0, [m0[0], m0[1] - 6.1], &mut rng).is_empty());
    assert_eq!(crowd.hear_cue(2.0, [m0[0], m0[1] - 5.9], &mut rng), vec![0]);
    // Every group cued from 2 m; the same cue again within the hold-off is not heard.
    for (g, m) in meets.iter().enumerate().skip(1) {
        assert_eq!(crowd.hear_cue(2.0, [m[0], m[1] + 2.0], &mut rng), vec![g as u32]);
        assert!(crowd.hear_cue(3.0, [m[0], m[1] + 2.0], &mut rng).is_empty(), "a burst of cues counts once");
    }
    let first: Vec<_> = crowd.groups.iter().map(|g| g.cue.unwrap()).collect();
    // Binomial(n, p) within four standard deviations.
    let within = |k: usize, p: f64| (k as f64 - p * n as f64).abs() < 4.0 * (n as f64 * p * (1.0 - p)).sqrt();
    let complied = first.iter().filter(|c| c.complies).count();
    assert!(within(complied, 0.5), "{complied} of {n} complied");
    for c in &first {
        let delay = c.disperse_at_s - c.heard_at_s;
        assert!((10.0..=30.0).contains(&delay), "delay {delay}");
    }
    let mean = first.iter().map(|c| c.disperse_at_s - c.heard_at_s).sum::<f64>() / n as f64;
    assert!((mean - 20.0).abs() < 1.5, "mean delay {mean}");
    // A second cue 12 s later: those that declined draw again, those
    // leaving keep their time. Together 1 - (1 - p)^2 of the groups.
    for m in &meets {
        crowd.hear_cue(14.0, [m[0], m[1] + 2.0], &mut rng);
    }
    let second: Vec<_> = crowd.groups.iter().map(|g| g.cue.unwrap()).collect();
    let complied = second.iter().filter(|c| c.complies).count();
    assert!(within(complied, 0.75), "{complied} of {n} complied after two cues");
    for (a, b) in first.iter().zip(&second) {
        assert_eq!((b.cues_heard, b.heard_at_s, b.last_heard_s), (2, 2.0, 14.0));
        if a.complies {
            assert_eq!(a.disperse_at_s, b.disperse_at_s, "an earlier decision to leave stands");
        } else if b.complies {
            assert!((24.0..=44.0).contains(&b.disperse_at_s), "delay from the second cue: {}", b.disperse_at_s);
        }
    }
}

#[test]
fn cued_groups_walk_off_apart_at_their_time_and_uncued_ones_stay() {
    let cfg = ComplianceConfig { audible_range_m: 6.0, probability: 0.5, delay_s: [10.0, 30.0], rehear_s: 10.0 };
    let (mut crowd, world, meets) = standing_groups(36, cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut cue_rng = ChaCha8Rng::seed_from_u64(8);
    // Half of the groups hear the cue at t = 1 s; the others never do.
    for m in meets.iter().step_by(2) {
        crowd.hear_cue(1.0, [m[0], m[1] + 2.0], &mut cue_rng);
    }
    let answers: Vec<_> = crowd.groups.iter().map(|g| g.cue).collect();
    let mut truth = CrowdTruth::default();
    let mut dispersed_at = vec![None; meets.len()];
    for k in 1..=(60.0 / PED_STEP_S) as usize {
        let t = k as f64 * PED_STEP_S;
        crowd.step(t, PED_STEP_S, &world, None, &mut rng);
        truth.observe(t, PED_STEP_S, &crowd);
        for (gi, g) in crowd.groups.iter().enumerate() {
            if dispersed_at[gi].is_none() && matches!(g.phase, GroupPhase::Dispersing { .. }) {
                dispersed_at[gi] = Some(t);
                let goals: Vec<[f64; 2]> = g.members.iter().map(|m| crowd.peds[*m].goal).collect();
                assert!(dist(goals[0], goals[1]) > 5.0, "separate goals {goals:?}");
                assert!(goals.iter().all(|q| dist(*q, meets[gi]) > 7.0), "goals away from the meeting point {goals:?}");
            }
        }
    }
    let report = truth.report(60.0);
    for (gi, g) in crowd.groups.iter().enumerate() {
        let Some(answer) = answers[gi] else {
            assert!(gi % 2 == 1, "every even group heard the cue");
            assert!(g.is_standing() && g.cue.is_none() && dispersed_at[gi].is_none(), "group {gi} was never cued: {:?}", g.phase);
            continue;
        };
        let e = report.episodes.iter().find(|e| e.group == g.id).unwrap();
        assert_eq!(e.cued_at_s, Some(1.0));
        assert_eq!(e.dispersed_after_cue, answer.complies);
        if answer.complies {
            // At the drawn time, to the pedestrian step.
            let t = dispersed_at[gi].expect("a complying group disperses");
            assert!(t >= answer.disperse_at_s && t <= answer.disperse_at_s + PED_STEP_S + 1e-9, "dispersed {t}, due {}", answer.disperse_at_s);
            assert!((e.end_s - t).abs() < 1e-9);
            let m = &g.members;
            assert!(dist(crowd.peds[m[0]].pos, crowd.peds[m[1]].pos) > 1.0, "members still together after dispersing");
        } else {
            assert!(g.is_standing() && dispersed_at[gi].is_none(), "a group that declined keeps standing");
        }
    }
    let dispersed = dispersed_at.iter().filter(|d| d.is_some()).count();
    assert!((3..=15).contains(&dispersed), "{dispersed} of 18 cued groups dispersed");
    assert_eq!(report.crowds_dispersed_after_cue, dispersed);
}

#[test]
fn violation_seconds_match_a_hand_computed_pair() {
    let world = open_world(50.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut crowd = Crowd::new(CrowdConfig { count: 0, ..Default::default() }, &world, &mut rng).unwrap();
    // Two people standing 0.8 m apart, a third 3 m from both.
    crowd.peds = vec![Pedestrian::at(0, [0.0, 0.0]), Pedestrian::at(1, [0.8, 0.0]), Pedestrian::at(2, [0.4, 3.0])];
    let mut truth = CrowdTruth::default();
    for k in 0..100 {
        truth.observe(k as f64 * 0.04, 0.04, &crowd);
    }
    // 100 steps of 0.04 s, two people each: 8 person-seconds.
    let r = truth.report(4.0);
    assert!((r.violation_person_seconds - 8.0).abs() < 1e-9, "{}", r.violation_person_seconds);
    assert!((r.close_person_seconds - 8.0).abs() < 1e-9);
    // Exactly 1 m apart is not closer than 1 m; 0.999 m is.
    crowd.peds[1].pos = [1.0, 0.0];
    truth.observe(4.04, 0.04, &crowd);
    assert!((truth.report(4.04).violation_person_seconds - 8.0).abs() < 1e-9);
    crowd.peds[1].pos = [0.999, 0.0];
    truth.observe(4.08, 0.04, &crowd);
    assert!((truth.report(4.08).violation_person_seconds - 8.08).abs() < 1e-9);
    // Someone walking past at 1.2 m/s is close but does not stand: only
    // the one standing counts.
    crowd.peds[1].vel = [1.2, 0.0];
    for k in 0..25 {
        truth.observe(4.12 + k as f64 * 0.04, 0.04, &crowd);
    }
    let r = truth.report(5.1);
    assert!((r.violation_person_seconds - 9.08).abs() < 1e-9, "{}", r.violation_person_seconds);
    assert!((r.close_person_seconds - 10.08).abs() < 1e-9, "{}", r.close_person_seconds);
    assert!(r.episodes.is_empty(), "no group, no crowd episode");
}

/// The full simulator with the robot standing still at `start`, and the
/// crowd alone, side by side: pedestrians identical (bit for bit) until
/// the robot first comes within someone's interaction range.
fn compare_with_and_without_robot(start: Pose2, duration_s: f64) -> (f64, Option<f64>) {
    let scn = Scenario { seed: 6, duration_s, start, crowd: CrowdConfig { count: 30, ..Default::default() }, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    let mut alone = CrowdOnly::new(&scn).unwrap();
    assert_eq!(sim.truth().pedestrians, alone.pedestrians(), "the same initial draws");
    let steps = (duration_s / scn.step_s).round() as usize;
    let stand = VelocityCommand::default();
    let mut first_near = None;
    let mut compared = 0.0;
    for _ in 0..steps {
        sim.step(scn.step_s, &stand).unwrap();
        alone.step(scn.step_s).unwrap();
        let truth = sim.truth();
        let r = [truth.pose_world.x, truth.pose_world.y];
        if first_near.is_none() && truth.pedestrians.iter().any(|p| dist(p.pos, r) <= INTERACTION_RANGE_M) {
            first_near = Some(truth.time_s);
        }
        if first_near.is_some() {
            break;
        }
        assert_eq!(truth.pedestrians, alone.pedestrians(), "t = {}", truth.time_s);
        assert_eq!(truth.groups, alone.groups());
        compared = truth.time_s;
    }
    (compared, first_near)
}

#[test]
fn without_the_robot_the_same_pedestrians_walk_the_same_paths() {
    // The robot far away in the campus's north-east corner: never near anyone.
    let (compared, near) = compare_with_and_without_robot(Pose2 { x: 45.0, y: 45.0, yaw: 0.0 }, 20.0);
    assert!(near.is_none() && compared > 19.9, "{compared} {near:?}");
    // On the plaza people come near at once: identical only until then
    // (the check above holds every step before that).
    let (_, near) = compare_with_and_without_robot(Pose2 { x: 0.0, y: -2.0, yaw: 0.0 }, 2.0);
    assert!(near.is_some());
}

#[test]
fn a_cue_through_the_robot_interface_reaches_the_group_beside_it() {
    // One group meeting 2 m from where the robot stands; everyone complies.
    let crowd = CrowdConfig {
        count: 2,
        group_fraction: 1.0,
        group_size: [2, 2],
        walk_s: [0.5, 1.0],
        stand_s: [500.0, 500.0],
        hot_spots: Some(vec![HotSpot { center: [2.0, -2.0], radius_m: 0.1 }]),
        compliance: ComplianceConfig { probability: 1.0, delay_s: [10.0, 10.0], ..Default::default() },
        ..Default::default()
    };
    // A small open world whose only path point is the meeting place.
    let world = WorldSpec { half_extent_m: 20.0, obstacles: Vec::new(), path_points: vec![[2.0, -2.0]], patrol: vec![[0.0, -2.0]] };
    let scn = Scenario { seed: 2, duration_s: 30.0, step_s: 0.05, world, crowd, ..Default::default() };
    let mut sim = Sim::new(&scn).unwrap();
    let stand = VelocityCommand::default();
    let mut cued = None;
    while sim.truth().time_s < 30.0 {
        Robot::step(&mut sim, &stand).unwrap();
        let standing = sim.truth().groups[0].is_standing();
        if standing && cued.is_none() {
            let t = sim.truth().time_s;
            sim.say(&VoiceCue { crowd_id: 0, text: "Please keep your distance.".into() }).unwrap();
            cued = Some(t);
        }
    }
    let t_cue = cued.expect("the group met and stood");
    let r = sim.report(1.0);
    let e = &r.crowds.episodes[0];
    assert_eq!(e.cued_at_s, Some(t_cue));
    assert!(e.dispersed_after_cue);
    assert!((e.end_s - t_cue - 10.0).abs() <= 0.05 + 1e-9, "{e:?}");
    assert_eq!(r.crowds.crowds_dispersed_after_cue, 1);
    assert!(r.robot_in_world);
    // The same run without the cue: the group keeps standing.
    let mut sim = Sim::new(&scn).unwrap();
    while sim.truth().time_s < 30.0 {
        Robot::step(&mut sim, &stand).unwrap();
    }
    let r = sim.report(1.0);
    assert!(r.crowds.episodes.iter().all(|e| e.ongoing && !e.dispersed_after_cue && e.cued_at_s.is_none()), "{:?}", r.crowds.episodes);
    assert_eq!(r.crowds.crowds_formed, 1);
}

#[test]
fn crowd_truth_is_deterministic_per_seed() {
    let a = crowd_run(8, 300.0, CrowdConfig::default()).report(1.0);
    let b = crowd_run(8, 300.0, CrowdConfig::default()).report(1.0);
    let c = crowd_run(9, 300.0, CrowdConfig::default()).report(1.0);
    assert_eq!(a.crowds, b.crowds);
    assert!(!a.robot_in_world);
    assert!(a.crowds.crowds_formed > 0);
    assert_ne!(a.crowds, c.crowds);
}

#[test]
fn malformed_crowd_config_is_an_error_naming_the_field() {
    let dir = std::env::temp_dir().join(format!("sheepdog-crowd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("[crowd.compliance]\nprobability = 1.5\n", "crowd.compliance.probability"),
        ("[crowd.compliance]\ndelay_s = [30.0, 10.0]\n", "crowd.compliance.delay_s"),
        ("[crowd.compliance]\naudible_range_m = -1.0\n", "crowd.compliance.audible_range_m"),
        ("[crowd.compliance]\nprobability = \"half\"\n", "probability"),
        ("[crowd]\nheight_m = [1.9, 1.5]\n", "crowd.height_m"),
        ("[crowd]\nradius_m = [0.0, 0.3]\n", "crowd.radius_m"),
        ("[crowd]\nactive_hot_spots = 0\n", "crowd.active_hot_spots"),
        ("[crowd]\nhot_spot_switch_s = [10.0, inf]\n", "crowd.hot_spot_switch_s"),
        ("[[crowd.hot_spots]]\ncenter = [0.0, 80.0]\nradius_m = 2.0\n", "crowd.hot_spots[0].center"),
        ("[[crowd.hot_spots]]\ncenter = [0.0, 0.0]\nradius_m = 0.0\n", "crowd.hot_spots[0].radius_m"),
        ("[[crowd.hot_spots]]\ncenter = [0.0, 0.0]\n", "radius_m"),
    ];
    for (i, (text, field)) in cases.iter().enumerate() {
        let path = dir.join(format!("crowd{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let e = Scenario::load(&path).unwrap_err().to_string();
        assert!(e.contains(&format!("crowd{i}.toml")) && e.contains(field), "{text}: {e}");
    }
    // A good one loads with the rest at its defaults.
    let path = dir.join("good.toml");
    std::fs::write(&path, "[crowd.compliance]\nprobability = 0.7\n[[crowd.hot_spots]]\ncenter = [1.0, 2.0]\nradius_m = 2.0\n").unwrap();
    let s = Scenario::load(&path).unwrap();
    assert_eq!(s.crowd.compliance, ComplianceConfig { probability: 0.7, ..Default::default() });
    assert_eq!(s.crowd.hot_spots, Some(vec![HotSpot { center: [1.0, 2.0], radius_m: 2.0 }]));
    std::fs::remove_dir_all(&dir).ok();
}
