//! NDT voxel scoring on both backends against the f64 CPU reference
//! (`ndt_score_cpu`): score, gradient and Hessian within 1e-4 relative,
//! DIRECT7 and DIRECT1, near and far from the world origin; and the
//! shader's parameter structs laid out as the Rust ones.

mod common;

use std::mem::{offset_of, size_of};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use sheepdog_engine::ndt::{ndt_score_cpu, CpuNdtScorer, NdtGpuVoxel, NdtGrid, NdtNeighbours, NdtParams, NdtPoseDerivatives, NdtScoreConfig, NdtScorerEngine, NdtSums};
use sheepdog_engine::BackendKind;

type M3 = [[f64; 3]; 3];

fn mul(a: &M3, b: &M3) -> M3 {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

fn rot_z(t: f64) -> M3 {
    let (s, c) = t.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

fn rot_x(t: f64) -> M3 {
    let (s, c) = t.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

/// A grid of voxels around `centre` (integer keys), each with a random
/// mean inside it and a random SPD inverse covariance; a scan of points
/// near the means, moved into the scan frame of `pose`, keeping only points
/// whose world position is more than 1e-3 voxel from a voxel face (so f32
/// and f64 pick the same neighbours).
fn case(seed: u64, centre: [i32; 3], res: f64, n_points: usize) -> (NdtGrid, Vec<[f32; 3]>, NdtPoseDerivatives) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut keys = Vec::new();
    let mut means = Vec::new();
    let mut inv = Vec::new();
    for dx in -6..6 {
        for dy in -6..6 {
            for dz in -2..2 {
                if rng.gen_bool(0.3) {
                    continue;
                }
                let k = [centre[0] + dx, centre[1] + dy, centre[2] + dz];
                keys.push(k);
                means.push(k.map(|v| (v as f64 + rng.gen_range(0.2..0.8)) * res));
                // A A^T + small diagonal: SPD, anisotropic.
                let a: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rng.gen_range(-1.0..1.0) / res));
                let m: M3 = std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| a[r][k] * a[c][k]).sum::<f64>() + if r == c { 0.5 / (res * res) } else { 0.0 }));
                inv.push([m[0][0], m[0][1], m[0][2], m[1][1], m[1][2], m[2][2]]);
            }
        }
    }
    let rotation = mul(&rot_z(0.4), &rot_x(0.05));
    let translation = centre.map(|v| v as f64 * res + 0.37);
    // Derivative matrices: any matrices exercise the kernel's algebra.
    let d_rotation = std::array::from_fn(|_| std::array::from_fn(|_| std::array::from_fn(|_| rng.gen_range(-1.0..1.0))));
    let d2_rotation = std::array::from_fn(|_| std::array::from_fn(|_| std::array::from_fn(|_| rng.gen_range(-1.0..1.0))));
    let pose = NdtPoseDerivatives { rotation, translation, d_rotation, d2_rotation };
    let mut points = Vec::new();
    while points.len() < n_points {
        let m = means[rng.gen_range(0..means.len())];
        let y: [f64; 3] = std::array::from_fn(|a| m[a] + rng.gen_range(-0.6..0.6) * res);
        if y.iter().any(|v| ((v / res) - (v / res).round()).abs() < 1e-3) {
            continue;
        }
        // x = R^T (y - t)
        let d = [y[0] - translation[0], y[1] - translation[1], y[2] - translation[2]];
        points.push(std::array::from_fn(|c| (0..3).map(|r| rotation[r][c] * d[r]).sum::<f64>() as f32));
    }
    (NdtGrid::new(res, keys, means, inv).unwrap(), points, pose)
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    num / den.max(1e-30)
}

fn flat(s: &NdtSums) -> (Vec<f64>, Vec<f64>) {
    (s.gradient.to_vec(), s.hessian.iter().flatten().copied().collect())
}

fn check_backend(kind: BackendKind) {
    let dev = common::device(kind);
    for (seed, centre, res) in [(1, [0, 0, 0], 1.0), (2, [4000, -2500, 10], 2.0), (3, [-50, 70, 0], 0.5)] {
        let (grid, points, pose) = case(seed, centre, res, 6000);
        let grid = Arc::new(grid);
        let mut scorer = NdtScorerEngine::new(&dev, grid.clone(), 8000).unwrap();
        scorer.set_points(&points).unwrap();
        for neighbours in [NdtNeighbours::Direct7, NdtNeighbours::Direct1] {
            let config = NdtScoreConfig { d1: -2.2, d2: 0.38, neighbours, planar: false };
            let want = ndt_score_cpu(&grid, &points, &pose, &config, true);
            assert!(want.score > 100.0, "the case must exercise many voxels: {}", want.score);
            let got = scorer.score(&pose, &config, true).unwrap();
            let ((gw, hw), (gg, hg)) = (flat(&want), flat(&got));
            let es = (got.score - want.score).abs() / want.score.abs();
            let (eg, eh) = (rel(&gg, &gw), rel(&hg, &hw));
            assert!(es < 1e-4 && eg < 1e-4 && eh < 1e-4, "{kind:?} {neighbours:?} seed {seed}: score {es:e}, gradient {eg:e}, hessian {eh:e}");
            // Without the Hessian: the same score and gradient, a zero Hessian.
            let lean = scorer.score(&pose, &config, false).unwrap();
            assert!((lean.score - got.score).abs() <= 1e-6 * got.score.abs() && rel(&lean.gradient, &gw) < 1e-4);
            assert!(lean.hessian.iter().flatten().all(|v| *v == 0.0));
        }
        // An empty scan scores zero.
        scorer.set_points(&[]).unwrap();
        let config = NdtScoreConfig { d1: -2.2, d2: 0.38, neighbours: NdtNeighbours::Direct7, planar: false };
        assert_eq!(scorer.score(&pose, &config, true).unwrap(), NdtSums::default());
    }
}

#[test]
fn gpu_scores_match_the_f64_reference() {
    check_backend(BackendKind::Gpu);
}

#[test]
fn cpu_backend_scores_match_the_f64_reference() {
    check_backend(BackendKind::Cpu);
}

/// The planar reference: x, y and yaw's entries are the full reference's
/// (to rounding), every other entry zero, the score the same.
#[test]
fn the_planar_reference_keeps_the_full_references_x_y_yaw_terms() {
    let (grid, points, pose) = case(5, [-50, 70, 0], 0.5, 6000);
    for neighbours in [NdtNeighbours::Direct7, NdtNeighbours::Direct1] {
        let full = ndt_score_cpu(&grid, &points, &pose, &NdtScoreConfig { d1: -2.2, d2: 0.38, neighbours, planar: false }, true);
        let planar = ndt_score_cpu(&grid, &points, &pose, &NdtScoreConfig { d1: -2.2, d2: 0.38, neighbours, planar: true }, true);
        assert!(full.score > 100.0 && (planar.score - full.score).abs() <= 1e-12 * full.score.abs(), "{} vs {}", planar.score, full.score);
        let solved = [0usize, 1, 5];
        for k in 0..6 {
            let want = if solved.contains(&k) { full.gradient[k] } else { 0.0 };
            assert!((planar.gradient[k] - want).abs() <= 1e-9 * full.gradient[k].abs().max(1.0), "gradient {k}: {} vs {want}", planar.gradient[k]);
            for l in 0..6 {
                let want = if solved.contains(&k) && solved.contains(&l) { full.hessian[k][l] } else { 0.0 };
                assert!((planar.hessian[k][l] - want).abs() <= 1e-9 * full.hessian[k][l].abs().max(1.0), "hessian {k}{l}: {} vs {want}", planar.hessian[k][l]);
            }
        }
        let lean = ndt_score_cpu(&grid, &points, &pose, &NdtScoreConfig { d1: -2.2, d2: 0.38, neighbours, planar: true }, false);
        assert_eq!((lean.score, lean.gradient), (planar.score, planar.gradient));
        assert!(lean.hessian.iter().flatten().all(|v| *v == 0.0));
    }
}

/// The CPU backend's scorer (each point's neighbour voxels kept from the
/// last evaluation; over the pool or on one thread) gives the reference's
/// sums bit for bit along a run of poses that moves points into other
/// voxels, across a change of neighbourhood and of scan, planar or not.
#[test]
fn the_cached_cpu_scorer_equals_the_reference_bit_for_bit() {
    let (grid, points, pose) = case(6, [-50, 70, 0], 0.5, 5000);
    let grid = Arc::new(grid);
    let moved = |k: usize| {
        let mut p = pose;
        // Up to 0.4 voxels along x and y: many points change voxel.
        p.translation[0] += 0.02 * k as f64 * grid.resolution_m;
        p.translation[1] -= 0.015 * k as f64 * grid.resolution_m;
        p.rotation = mul(&rot_z(0.002 * k as f64), &pose.rotation);
        p
    };
    for parallel in [false, true] {
        let mut scorer = CpuNdtScorer::new(grid.clone());
        scorer.parallel = parallel;
        for (scan, half) in [(&points[..], false), (&points[..2500], true)] {
            scorer.set_points(scan);
            for neighbours in [NdtNeighbours::Direct7, NdtNeighbours::Direct1, NdtNeighbours::Direct7] {
                for planar in [false, true] {
                    let config = NdtScoreConfig { d1: -2.2, d2: 0.38, neighbours, planar };
                    for k in 0..20 {
                        let p = moved(k);
                        let with_hessian = k % 3 != 1;
                        let want = ndt_score_cpu(&grid, scan, &p, &config, with_hessian);
                        assert!(want.score > 50.0, "the case must exercise many voxels: {}", want.score);
                        assert_eq!(scorer.score(&p, &config, with_hessian), want, "parallel {parallel}, half scan {half}, {neighbours:?}, planar {planar}, pose {k}");
                    }
                }
            }
        }
    }
}

#[test]
fn too_many_points_is_an_error_not_a_panic() {
    let (grid, points, _) = case(4, [0, 0, 0], 1.0, 100);
    let mut scorer = NdtScorerEngine::new(&common::device(BackendKind::Gpu), Arc::new(grid), 50).unwrap();
    assert!(scorer.set_points(&points).is_err());
}

/// `Params` and `Voxel` in `shaders/ndt_score.wgsl` have the Rust structs' layout.
#[test]
fn shader_structs_mirror_the_rust_structs() {
    let src = sheepdog_engine::shaders::NDT_ACCUMULATE.source();
    let module = naga::front::wgsl::parse_str(&src).unwrap();
    let layout = |name: &str| -> (u32, Vec<(String, u32)>) {
        let (_, ty) = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).unwrap_or_else(|| panic!("no struct {name}"));
        match &ty.inner {
            naga::TypeInner::Struct { members, span } => (*span, members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset)).collect()),
            other => panic!("{name} is {other:?}"),
        }
    };
    let (span, members) = layout("Params");
    let want = [
        ("pose", offset_of!(NdtParams, pose)),
        ("d_rot", offset_of!(NdtParams, d_rot)),
        ("d2_rot", offset_of!(NdtParams, d2_rot)),
        ("gauss", offset_of!(NdtParams, gauss)),
        ("counts", offset_of!(NdtParams, counts)),
        ("run", offset_of!(NdtParams, run)),
    ];
    assert_eq!(members, want.iter().map(|(n, o)| (n.to_string(), *o as u32)).collect::<Vec<_>>());
    assert_eq!(span as usize, size_of::<NdtParams>());
    let (span, members) = layout("Voxel");
    let want = [("mean", offset_of!(NdtGpuVoxel, mean)), ("icov_a", offset_of!(NdtGpuVoxel, icov_a)), ("icov_b", offset_of!(NdtGpuVoxel, icov_b))];
    assert_eq!(members, want.iter().map(|(n, o)| (n.to_string(), *o as u32)).collect::<Vec<_>>());
    assert_eq!(span as usize, size_of::<NdtGpuVoxel>());
}
