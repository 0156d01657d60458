//! The simulated cameras' pictures: the people cut from the real PETS
//! footage, drawn where the truth boxes say, nearer ones in front, hidden
//! by walls; the campus from the perception evaluation's start pose as a
//! picture (written beside the test binary for a person to look at).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sheepdog_robot_io::sim::camera::{render, SimCameraConfig};
use sheepdog_robot_io::sim::peds::Pedestrian;
use sheepdog_robot_io::sim::sprites::PersonSprites;
use sheepdog_robot_io::sim::world::{ObstacleKind, ObstacleSpec, World, WorldSpec};
use sheepdog_robot_io::types::{default_camera_rig, CameraFrame, Pose2};

fn sprites() -> PersonSprites {
    let dir = sheepdog_robot_io::shared_dir().join("data/vtest");
    PersonSprites::from_pets(&dir).unwrap_or_else(|e| panic!("the PETS clip at {} is needed: {e}", dir.display()))
}

fn world(obstacles: Vec<ObstacleSpec>) -> World {
    World::new(WorldSpec { half_extent_m: 50.0, obstacles, path_points: vec![[0.0, 0.0]], patrol: vec![[0.0, 0.0]] })
}

fn front(cfg: &SimCameraConfig, w: &World, peds: &[Pedestrian], s: &PersonSprites) -> CameraFrame {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    render(cfg, 0.0, Pose2::default(), &default_camera_rig(), w, peds, Some(s), &mut rng).swap_remove(0)
}

/// The pixel box of what differs between two pictures of the same size.
fn changed_box(a: &CameraFrame, b: &CameraFrame) -> Option<[f64; 4]> {
    let w = a.camera.intrinsics.width as usize;
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, (p, q)) in a.pixels.chunks(3).zip(b.pixels.chunks(3)).enumerate() {
        if p != q {
            let (x, y) = (i % w, i / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
    }
    (x1 > 0).then_some([x0 as f64, y0 as f64, x1 as f64, y1 as f64])
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)
}

#[test]
fn every_isolated_pets_person_is_cut_out_as_a_person_shape() {
    let s = sprites();
    // The clip's ground truth names 8 people in frames 0-199, and each is
    // alone and at least 70 px tall in some frame: 8 cut-outs, each also mirrored.
    let ids: std::collections::BTreeSet<u32> = s.sprites.iter().map(|p| p.source_id).collect();
    assert_eq!((ids.len(), s.sprites.len()), (8, 16), "{ids:?}");
    // A contact sheet of the cut-outs over magenta, for a person to check.
    let sheet_h = s.sprites.iter().map(|p| p.levels[0].height()).max().unwrap();
    let mut sheet = image::RgbaImage::from_pixel(s.sprites.iter().map(|p| p.levels[0].width() + 4).sum(), sheet_h, image::Rgba([255, 0, 255, 255]));
    let mut x = 0;
    for sp in &s.sprites {
        image::imageops::overlay(&mut sheet, &sp.levels[0], x as i64, 0);
        x += sp.levels[0].width() + 4;
    }
    sheet.save(std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("sim-person-cutouts.png")).unwrap();
    for sp in &s.sprites {
        let img = &sp.levels[0];
        assert!((0.3..0.9).contains(&sp.fill), "person {} (frame {}): mask fills {:.2} of the box", sp.source_id, sp.source_frame, sp.fill);
        // A standing person: the mask is in the middle half of the columns
        // more than in the outer quarters, and reaches both head and feet rows.
        let (w, h) = img.dimensions();
        let (mut middle, mut outer) = (0usize, 0usize);
        for (x, _, _) in img.enumerate_pixels().filter(|(_, _, p)| p[3] == 255) {
            if x >= w / 4 && x < 3 * w / 4 {
                middle += 1;
            } else {
                outer += 1;
            }
        }
        assert!(middle > outer + outer / 10, "person {}: {middle} middle pixels, {outer} outer", sp.source_id);
        let row_has = |y: u32| (0..w).any(|x| img.get_pixel(x, y)[3] == 255);
        assert!((0..h / 8).any(row_has) && (7 * h / 8..h).any(row_has), "person {}: the mask misses the head or the feet", sp.source_id);
        assert!(sp.levels.windows(2).all(|l| l[1].height() == l[0].height() / 2));
    }
}

#[test]
fn a_person_is_drawn_over_their_truth_box() {
    let s = sprites();
    let cfg = SimCameraConfig { noise_px: 0.0, ..SimCameraConfig::rendered() };
    let cfg = SimCameraConfig { extrinsic_rotation_error_rad: 0.0, extrinsic_translation_error_m: 0.0, ..cfg };
    let w = world(vec![]);
    let empty = front(&cfg, &w, &[], &s);
    assert_eq!(empty.pixels.len(), 640 * 480 * 3);
    for (range, lateral) in [(3.0, 0.0), (6.0, 1.5), (12.0, -3.0)] {
        let person = Pedestrian::at(4, [range, lateral]);
        let frame = front(&cfg, &w, &[person], &s);
        let truth = frame.truth_boxes[0].bbox_px;
        let drawn = changed_box(&empty, &frame).expect("the person changes the picture");
        // The billboard is the cut-out's width, the truth box the body
        // capsule's: close, not equal; top and bottom agree to a few pixels.
        assert!(iou(drawn, truth) > 0.6, "at {range} m: drawn {drawn:?}, truth {truth:?}");
        assert!((drawn[1] - truth[1]).abs() < 0.06 * (truth[3] - truth[1]) + 2.0 && (drawn[3] - truth[3]).abs() < 0.06 * (truth[3] - truth[1]) + 2.0, "at {range} m: drawn {drawn:?}, truth {truth:?}");
    }
}

#[test]
fn nearer_people_are_in_front_and_walls_hide_people() {
    let s = sprites();
    let cfg = SimCameraConfig::rendered();
    let w = world(vec![]);
    let (near, far) = (Pedestrian::at(4, [4.0, 0.0]), Pedestrian::at(9, [8.0, 0.3]));
    let only_near = front(&cfg, &w, &[near.clone()], &s);
    let both = front(&cfg, &w, &[near.clone(), far.clone()], &s);
    let reversed = front(&cfg, &w, &[far.clone(), near.clone()], &s);
    assert_eq!(both.pixels, reversed.pixels, "the order people are listed in does not matter");
    // Where the near person is drawn, the far one does not show through.
    let near_box = changed_box(&front(&cfg, &w, &[], &s), &only_near).unwrap();
    let (cx, cy) = (((near_box[0] + near_box[2]) / 2.0) as usize, ((near_box[1] + near_box[3]) / 2.0) as usize);
    let i = 3 * (cy * 640 + cx);
    assert_eq!(both.pixels[i..i + 3], only_near.pixels[i..i + 3]);
    // A 3 m wall at 6 m hides a person at 8 m completely.
    let wall = world(vec![ObstacleSpec::Box { kind: ObstacleKind::Wall, center: [6.0, 0.0], size: [0.3, 6.0, 3.0], yaw_deg: 0.0 }]);
    assert_eq!(front(&cfg, &wall, &[far], &s).pixels, front(&cfg, &wall, &[], &s).pixels);
}

#[test]
fn the_campus_picture_from_the_evaluation_start() {
    let s = sprites();
    let cfg = SimCameraConfig::rendered();
    let w = World::new(WorldSpec::default());
    let start = Pose2 { x: 3.0, y: 3.0, yaw: 0.3 };
    // Eight people ahead, 3 to 13.5 m away, spread across the front camera's view.
    let peds: Vec<Pedestrian> = (0..8)
        .map(|k| {
            let (range, bearing) = (3.0 + 1.5 * k as f64, start.yaw + [-0.5, 0.3, -0.1, 0.45, 0.1, -0.35, 0.2, -0.2][k as usize]);
            Pedestrian::at(k, [start.x + range * bearing.cos(), start.y + range * bearing.sin()])
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let t = std::time::Instant::now();
    let frames = render(&cfg, 0.0, start, &default_camera_rig(), &w, &peds, Some(&s), &mut rng);
    let ms = t.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    for f in &frames {
        let img = image::RgbImage::from_raw(640, 480, f.pixels.clone()).unwrap();
        // The sky is above the horizon and the ground below it.
        let (sky, ground) = (img.get_pixel(320, 20), img.get_pixel(320, 470));
        assert!(sky[2] > sky[0] && ground[2] <= ground[0], "{}: sky {sky:?}, ground {ground:?}", f.camera.name);
        img.save(dir.join(format!("sim-picture-{}.png", f.camera.name))).unwrap();
    }
    eprintln!("{ms:.1} ms per picture; written to {}", dir.display());
    assert_eq!(frames[0].truth_boxes.len(), 8, "people in the front camera");
}

#[test]
fn a_missing_or_malformed_clip_is_an_error_naming_the_file() {
    let missing = std::path::Path::new("/nonexistent/vtest");
    let e = PersonSprites::from_pets(missing).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/vtest/gt.txt"), "{e}");
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bad-vtest");
    std::fs::create_dir_all(&dir).unwrap();
    for (text, says) in [("0,1,10,20,30\n", "line 1"), ("0,1,10,20,-30,40,1\n", "line 1"), ("0,1,10,20,30,40,1\n0,2,x,20,30,40,1\n", "line 2"), ("\u{0}\u{ff}garbage", "line 1")] {
        std::fs::write(dir.join("gt.txt"), text).unwrap();
        let e = PersonSprites::from_pets(&dir).unwrap_err().to_string();
        assert!(e.contains("gt.txt") && e.contains(says), "{text:?}: {e}");
    }
    // A well-formed ground truth without its frames names the first missing frame.
    std::fs::write(dir.join("gt.txt"), "0,1,10,20,30,80,1\n").unwrap();
    let e = PersonSprites::from_pets(&dir).unwrap_err().to_string();
    assert!(e.contains("0000.jpg"), "{e}");
}
