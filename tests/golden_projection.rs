//! LiDAR-to-camera projection on both backends against the geometry of a
//! known scene: a wall 4 m ahead, a person-sized slab 2 m ahead, a wall 6 m
//! to the left, four cameras at 90 degrees (the front one with lens
//! distortion). The front camera's depth image is also kept as a reviewed
//! golden PNG (16-bit, millimetres, 0 = no point).

#[path = "../engine/tests/common/mod.rs"]
mod common;

use sheepdog_engine::projection::{Projection, ProjectionBox, ProjectionCamera, Projector};
use sheepdog_engine::BackendKind;

/// Camera `i` looks along yaw i*90deg from 0.25 m below the LiDAR.
fn rig() -> Vec<ProjectionCamera> {
    (0..4)
        .map(|i| {
            let yaw = i as f32 * std::f32::consts::FRAC_PI_2;
            let (s, c) = yaw.sin_cos();
            // optical z = forward (c, s, 0); x = right (s, -c, 0); y = down (0, 0, -1)
            let t_l = [0.0f32, 0.0, -0.25]; // camera position in the LiDAR frame
            let r = [[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]];
            let row = |k: usize| {
                let t = -(r[k][0] * t_l[0] + r[k][1] * t_l[1] + r[k][2] * t_l[2]);
                [r[k][0], r[k][1], r[k][2], t]
            };
            let fx = 320.0 / (40f32.to_radians()).tan();
            let distort = i == 0;
            ProjectionCamera {
                width: 640,
                height: 480,
                fx,
                fy: fx,
                cx: 320.0,
                cy: 240.0,
                k1: if distort { -0.05 } else { 0.0 },
                k2: if distort { 0.01 } else { 0.0 },
                k3: 0.0,
                p1: if distort { 0.001 } else { 0.0 },
                p2: if distort { -0.0005 } else { 0.0 },
                camera_from_lidar: [row(0), row(1), row(2)],
                near: 0.2,
            }
        })
        .collect()
}

fn person_points() -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    for iy in 0..=20 {
        for iz in 0..=85 {
            pts.push([2.0, 0.3 + iy as f32 * 0.02, -0.75 + iz as f32 * 0.02]);
        }
    }
    pts
}

fn scene() -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    for iy in 0..=120 {
        for iz in 0..=44 {
            let (y, z) = (-3.0 + iy as f32 * 0.05, -0.7 + iz as f32 * 0.05);
            pts.push([4.0, y, z]); // wall ahead
            pts.push([y, 6.0, z]); // wall to the left
        }
    }
    pts.extend(person_points());
    pts.push([f32::NAN, 1.0, 0.0]);
    pts.push([f32::INFINITY, 0.0, 0.0]);
    pts
}

/// The person's box in the front camera: the bounds of its projected points.
fn person_box(cams: &[ProjectionCamera]) -> ProjectionBox {
    let mut b = [f32::MAX, f32::MAX, f32::MIN, f32::MIN];
    for p in person_points() {
        if let Some((u, v, _)) = cams[0].project(p) {
            b = [b[0].min(u), b[1].min(v), b[2].max(u + 1.0), b[3].max(v + 1.0)];
        }
    }
    ProjectionBox { camera: 0, xyxy: b }
}

fn run(kind: BackendKind) -> (Projection, ProjectionBox) {
    let cams = rig();
    let boxes = [person_box(&cams), ProjectionBox { camera: 1, xyxy: [300.0, 200.0, 340.0, 280.0] }];
    let pts = scene();
    let mut projector = Projector::new(&common::device(kind), &cams, pts.len(), boxes.len(), 4096).expect("projector");
    (projector.project(&pts, &boxes).expect("project"), boxes[0])
}

fn check_geometry(kind: BackendKind) {
    let (p, pbox) = run(kind);
    // Front camera: every hit is the person (2 m) or the wall (4 m).
    let front: Vec<f32> = p.depth[0].iter().copied().filter(|d| d.is_finite()).collect();
    assert!(front.len() > 3000, "{} pixels hit", front.len());
    assert!(front.iter().all(|d| (d - 2.0).abs() < 1e-4 || (d - 4.0).abs() < 1e-4));
    assert!(front.iter().filter(|d| (**d - 2.0).abs() < 1e-4).count() > 500);
    // Left camera sees its wall at 6 m; the back camera sees nothing.
    assert!(p.depth[1].iter().filter(|d| d.is_finite()).all(|d| (d - 6.0).abs() < 1e-4));
    assert!(p.depth[1].iter().any(|d| d.is_finite()));
    assert!(p.depth[2].iter().all(|d| d.is_infinite()));
    // The person's box holds all 1806 person points (plus the wall behind it).
    let at = |d: f32| p.box_depths[0].iter().filter(|x| (**x - d).abs() < 1e-4).count();
    assert_eq!(at(2.0), person_points().len(), "box {:?}", pbox.xyxy);
    assert_eq!(at(2.0) + at(4.0), p.box_depths[0].len());
    assert_eq!(p.box_hits[0], p.box_depths[0].len());
    assert!(p.box_depths[1].iter().all(|d| (d - 6.0).abs() < 1e-4) && !p.box_depths[1].is_empty());
}

#[test]
fn geometry_gpu() {
    check_geometry(BackendKind::Gpu);
}

#[test]
fn geometry_cpu() {
    check_geometry(BackendKind::Cpu);
}

#[test]
fn gpu_matches_cpu_reference_and_golden_depth_image() {
    let (gpu, _) = run(BackendKind::Gpu);
    let (cpu, _) = run(BackendKind::Cpu);
    for (c, (g, r)) in gpu.depth.iter().zip(&cpu.depth).enumerate() {
        let differ = g.iter().zip(r).filter(|(a, b)| !(a.is_infinite() && b.is_infinite()) && (*a - *b).abs() > 1e-5).count();
        // A point on a pixel boundary may land one pixel over (FMA rounding).
        assert!(differ * 500 <= g.len(), "camera {c}: {differ} pixels differ");
    }
    for (g, r) in gpu.box_depths.iter().zip(&cpu.box_depths) {
        let (mut g, mut r) = (g.clone(), r.clone());
        g.sort_by(f32::total_cmp);
        r.sort_by(f32::total_cmp);
        assert_eq!(g.len(), r.len());
        assert!(g.iter().zip(&r).all(|(a, b)| (a - b).abs() < 1e-5));
    }
    // Golden: the CPU reference's front depth image in millimetres.
    let mm: Vec<u16> = cpu.depth[0].iter().map(|d| if d.is_finite() { (d * 1000.0).round() as u16 } else { 0 }).collect();
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(640, 480, mm).expect("image");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/lidar-depth-front.png");
    if std::env::var_os("SHEEPDOG_BLESS").is_some() {
        img.save(&path).expect("write golden");
    }
    let golden = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_luma16();
    assert!(golden == img, "front depth image differs from {}", path.display());
}

/// Box depths as sorted multisets and depth images pixel by pixel, GPU
/// against the CPU reference (equal up to FMA rounding: 1e-5 m, and a
/// point on a pixel boundary may land one pixel over).
fn assert_same(gpu: &Projection, cpu: &Projection, what: &str) {
    assert_eq!(gpu.box_hits, cpu.box_hits, "{what}: box hits");
    for (b, (g, r)) in gpu.box_depths.iter().zip(&cpu.box_depths).enumerate() {
        let (mut g, mut r) = (g.clone(), r.clone());
        g.sort_by(f32::total_cmp);
        r.sort_by(f32::total_cmp);
        assert_eq!(g.len(), r.len(), "{what}: box {b} depth count");
        let worst = g.iter().zip(&r).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{what}: box {b} depths differ by up to {worst}");
    }
    assert_eq!(gpu.depth.len(), cpu.depth.len(), "{what}: images");
    for (c, (g, r)) in gpu.depth.iter().zip(&cpu.depth).enumerate() {
        let differ = g.iter().zip(r).filter(|(a, b)| !(a.is_infinite() && b.is_infinite()) && (*a - *b).abs() > 1e-5).count();
        assert!(differ * 500 <= g.len(), "{what}: camera {c}: {differ} pixels differ");
        let hit = |img: &[f32]| img.iter().filter(|d| d.is_finite()).count();
        assert!(hit(g).abs_diff(hit(r)) * 500 <= g.len(), "{what}: camera {c}: {} vs {} pixels hit", hit(g), hit(r));
    }
}

/// One projector over several sweeps, with and without depth images: the
/// GPU keeps its depth images empty between calls by resetting only the
/// pixels a sweep touched, so a later sweep must not see an earlier one.
#[test]
fn gpu_projector_reused_across_sweeps_matches_cpu() {
    let cams = rig();
    let boxes = [
        person_box(&cams),
        ProjectionBox { camera: 1, xyxy: [300.0, 200.0, 340.0, 280.0] },
        ProjectionBox { camera: 0, xyxy: [0.0, 0.0, 640.0, 480.0] },
        ProjectionBox { camera: 3, xyxy: [0.0, 0.0, 640.0, 480.0] },
    ];
    let full = scene();
    let near_wall: Vec<[f32; 3]> = (0..2000).map(|i| [1.5, -1.0 + (i % 50) as f32 * 0.04, -0.5 + (i / 50) as f32 * 0.025]).collect();
    let mut gpu = Projector::new(&common::device(BackendKind::Gpu), &cams, full.len(), boxes.len(), 16384).expect("gpu projector");
    let mut cpu = Projector::new(&common::device(BackendKind::Cpu), &cams, full.len(), boxes.len(), 16384).expect("cpu projector");
    // The cap holds every hit, so the kept depths are all of them (above
    // the cap which ones are kept is unspecified).
    for (step, (pts, nb, images)) in
        [(&full, 4, true), (&near_wall, 4, true), (&full, 2, false), (&near_wall, 3, true), (&full, 4, true)].into_iter().enumerate()
    {
        let g = gpu.project_with(pts, &boxes[..nb], images).expect("gpu project");
        let mut r = cpu.project_with(pts, &boxes[..nb], images).expect("cpu project");
        if !images {
            assert!(g.depth.is_empty(), "sweep {step}: images not asked for");
            r.depth.clear();
        }
        assert_same(&g, &r, &format!("sweep {step}"));
    }
}
