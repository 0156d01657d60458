//! Per-person position from a detection box (issue 5, item 2): robust LiDAR
//! depth over the box, and a visual estimate to fall back on.
//!
//! - LiDAR: the depths of the sweep's points that project into the inner part
//!   of the box (the engine collects them) go through an exhaustive 1D RANSAC:
//!   every depth is a hypothesis, its inliers are the depths within
//!   `inlier_band_m`; the *nearest* hypothesis with enough inliers wins (the
//!   person is the nearest consistent surface in their own box; background
//!   shows through around them), and the inliers' median is the depth.
//! - Visual: the ray through the foot point (bottom centre) meets the ground
//!   plane, and the box height with a 1.7 m person prior gives the range too;
//!   with both in view, their inverse-variance mean (the foot point is sharp
//!   near a low camera and vague far from it, the box height the opposite);
//!   with the feet cut off by the image border, the box height alone.
//! - The visual estimate also picks the LiDAR cluster: the person is the
//!   nearest cluster that agrees with it within its own uncertainty (which
//!   grows with range: a 2-pixel error at the foot point is centimetres at
//!   2 m, metres at 15 m). When no cluster agrees, something occludes the
//!   person from the LiDAR (or only background shows): the visual estimate
//!   is trusted, as the seed paper does.
//! - Every estimate comes with its ground-plane covariance (range and
//!   bearing errors), which the tracker's filter and gates use.
//!
//! Camera frame: x right, y down, z forward (optical axis); robot frame: x
//! forward, y left, z up, ground at z = 0.

use nalgebra::{Isometry3, Matrix2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::geometry::BoxXyxy;
use crate::Vec2;

/// A pinhole camera with radial-tangential (Brown-Conrady) distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    pub width_px: u32,
    pub height_px: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    pub pose_robot_from_camera: Isometry3<f64>,
}

impl PinholeCamera {
    /// Distorts normalised image coordinates.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let r2 = x * x + y * y;
        let radial = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Projects a point in the camera frame to pixels (`None` behind the camera).
    pub fn project_camera(&self, p: Vector3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-9 {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some((self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Projects a point in the robot frame to pixels.
    pub fn project_robot(&self, p: Vector3<f64>) -> Option<(f64, f64)> {
        let c = self.pose_robot_from_camera.inverse_transform_point(&Point3::from(p));
        self.project_camera(c.coords)
    }

    /// Undistorted normalised coordinates of a pixel (fixed-point iteration,
    /// ample for the mild distortion of the robot's lenses).
    pub fn undistort(&self, u: f64, v: f64) -> (f64, f64) {
        let (xd, yd) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            x += xd - dx;
            y += yd - dy;
        }
        (x, y)
    }

    /// Ray direction (not normalised, z = 1 in the camera frame) of a pixel, in the robot frame.
    pub fn ray_robot(&self, u: f64, v: f64) -> Vector3<f64> {
        let (x, y) = self.undistort(u, v);
        self.pose_robot_from_camera.rotation * Vector3::new(x, y, 1.0)
    }
}

/// One LiDAR point that projects into a detection box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxDepth {
    pub u: f64,
    pub v: f64,
    /// Depth along the optical axis (camera z), metres.
    pub depth_m: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct PositionConfig {
    /// Only points in the central part of the box count (this fraction of its
    /// width and height): the box's edges are mostly background.
    pub inner_fraction: f64,
    /// Depths within this of a hypothesis are its inliers, metres.
    pub inlier_band_m: f64,
    /// ...but at least this many pixels either side of the centre
    /// horizontally: far away a person is a few pixels wide, box noise can
    /// halve that, and the LiDAR's columns are a pixel or two apart.
    pub min_inner_half_width_px: f64,
    /// A cluster needs at least this many points...
    pub min_inliers: usize,
    /// ...and at least this fraction of the largest cluster's count.
    pub min_cluster_fraction: f64,
    /// Height of a standing person for the box-height estimate, metres.
    pub person_height_m: f64,
    /// A LiDAR cluster agrees with the visual depth when they differ by less
    /// than this margin plus `visual_gate_sigmas` times the visual estimate's
    /// standard deviation, metres.
    pub disagreement_margin_m: f64,
    pub visual_gate_sigmas: f64,
    /// Standard deviation of a box edge, pixels (the detector's or the
    /// simulated camera's box noise).
    pub box_noise_px: f64,
    /// Spread of people's heights around `person_height_m`, metres.
    pub person_height_sigma_m: f64,
    /// Standard deviation of a LiDAR cluster's depth as the person's depth
    /// (body shape and pose, not the sensor's centimetres), metres.
    pub lidar_depth_sigma_m: f64,
    /// Box edges within this of the image border count as cut off, pixels.
    pub border_px: f64,
    /// Every estimate sees the near side of the body (LiDAR returns from the
    /// front surface, the foot point at the nearest edge of the feet), so the
    /// person's centre is this much farther from the camera, horizontally:
    /// about half a torso's depth for real people; the simulator's people are
    /// 0.25 m-radius capsules.
    pub body_depth_offset_m: f64,
}

impl Default for PositionConfig {
    fn default() -> Self {
        Self {
            inner_fraction: 0.5,
            inlier_band_m: 0.25,
            min_inner_half_width_px: 3.0,
            min_inliers: 3,
            min_cluster_fraction: 0.3,
            person_height_m: 1.7,
            disagreement_margin_m: 0.5,
            visual_gate_sigmas: 3.0,
            box_noise_px: 2.0,
            person_height_sigma_m: 0.08,
            lidar_depth_sigma_m: 0.08,
            border_px: 2.0,
            body_depth_offset_m: 0.12,
        }
    }
}

impl PositionConfig {
    /// Half width and half height of the part of `b` whose LiDAR points count.
    pub fn inner_half_size(&self, b: &BoxXyxy) -> (f64, f64) {
        ((0.5 * self.inner_fraction * b.width()).max(self.min_inner_half_width_px), 0.5 * self.inner_fraction * b.height())
    }
}

/// Which estimate a position came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionSource {
    Lidar,
    FootPoint,
    BoxHeight,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PersonPosition {
    /// On the ground, robot frame.
    pub position_robot: Vector3<f64>,
    pub position_world: Vec2,
    pub source: PositionSource,
    /// The LiDAR cluster's depth and the visual depth (camera z), when available.
    pub lidar_depth_m: Option<f64>,
    pub visual_depth_m: Option<f64>,
    /// Covariance of `position_world` (ground plane, m^2): the chosen source's
    /// depth error along the viewing ray, the box centre's bearing error across it.
    pub covariance_world: Matrix2<f64>,
}

/// One cluster of a box's LiDAR depths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthCluster {
    /// Median depth of the cluster's inliers, metres.
    pub depth_m: f64,
    /// Number of inliers.
    pub support: usize,
}

/// Exhaustive 1D RANSAC over a box's depths: every depth is a hypothesis and
/// its inliers are the depths within `inlier_band_m`; the clusters are the
/// hypotheses with enough support, nearest first, each at the median of the
/// best-supported hypothesis's inliers within its band (the cluster's centre
/// rather than its front edge), and no two within one band of each other.
pub fn depth_clusters(depths: &[f64], cfg: &PositionConfig) -> Vec<DepthCluster> {
    let mut d: Vec<f64> = depths.iter().copied().filter(|x| x.is_finite() && *x > 0.0).collect();
    if d.is_empty() {
        return Vec::new();
    }
    d.sort_by(|a, b| a.total_cmp(b));
    // Support of each hypothesis (sorted, so a two-pointer window counts inliers).
    let n = d.len();
    let mut support = vec![0usize; n];
    let (mut lo, mut hi) = (0usize, 0usize);
    for i in 0..n {
        while d[lo] < d[i] - cfg.inlier_band_m {
            lo += 1;
        }
        while hi + 1 < n && d[hi + 1] <= d[i] + cfg.inlier_band_m {
            hi += 1;
        }
        support[i] = hi + 1 - lo;
    }
    let best = support.iter().copied().max().unwrap_or(0);
    let needed = cfg.min_inliers.max((cfg.min_cluster_fraction * best as f64).ceil() as usize).max(1);
    let mut clusters = Vec::new();
    let mut i = 0;
    while i < n {
        if support[i] < needed {
            i += 1;
            continue;
        }
        let centre = (i..n).take_while(|&j| d[j] <= d[i] + cfg.inlier_band_m).max_by_key(|&j| support[j]).unwrap_or(i);
        let inliers: Vec<f64> = d.iter().copied().filter(|x| (x - d[centre]).abs() <= cfg.inlier_band_m).collect();
        clusters.push(DepthCluster { depth_m: inliers[inliers.len() / 2], support: inliers.len() });
        // The next cluster starts beyond this one's band.
        let end = d[centre] + cfg.inlier_band_m;
        i = (centre..n).find(|&j| d[j] > end).unwrap_or(n);
    }
    clusters
}

/// The depth of the nearest cluster with enough support (see [`depth_clusters`]).
pub fn robust_depth(depths: &[f64], cfg: &PositionConfig) -> Option<f64> {
    depth_clusters(depths, cfg).first().map(|c| c.depth_m)
}

/// Position of the person in `bbox` seen by `camera`, from the LiDAR depths in
/// the box (may be empty) and the box itself. `None` (logged) when the box is
/// unusable: non-finite, empty, or entirely outside the image.
pub fn locate_person(
    bbox: &BoxXyxy,
    depths: &[BoxDepth],
    camera: &PinholeCamera,
    pose_world_from_robot: &Isometry3<f64>,
    cfg: &PositionConfig,
) -> Option<PersonPosition> {
    locate_person_behind(bbox, depths, camera, pose_world_from_robot, cfg, &[])
}

/// As [`locate_person`] for a person partly hidden behind others whose
/// surfaces are already claimed: LiDAR clusters within one inlier band of a
/// claimed depth belong to the people in front and are not this person's.
/// (Where the visual estimate is too coarse to tell two people a metre apart
/// in depth, at 15 m and beyond, both boxes would otherwise take the front
/// person's cluster and collapse onto one position.)
pub fn locate_person_behind(
    bbox: &BoxXyxy,
    depths: &[BoxDepth],
    camera: &PinholeCamera,
    pose_world_from_robot: &Isometry3<f64>,
    cfg: &PositionConfig,
    claimed_depths_m: &[f64],
) -> Option<PersonPosition> {
    let (w, h) = (camera.width_px as f64, camera.height_px as f64);
    if !bbox.is_finite() || bbox.area() <= 0.0 || bbox.x1 < 0.0 || bbox.y1 < 0.0 || bbox.x0 > w || bbox.y0 > h {
        tracing::warn!(?bbox, "unusable person box (non-finite, empty or outside the image)");
        return None;
    }
    let b = BoxXyxy::new(bbox.x0.max(0.0), bbox.y0.max(0.0), bbox.x1.min(w), bbox.y1.min(h));
    let c = b.center();
    let (hw, hh) = cfg.inner_half_size(&b);
    let inner: Vec<f64> = depths
        .iter()
        .filter(|p| (p.u - c.x).abs() <= hw && (p.v - c.y).abs() <= hh)
        .map(|p| p.depth_m)
        .collect();
    // Points on surfaces claimed by people in front are not this person's.
    let own: Vec<f64> = inner.iter().copied().filter(|d| claimed_depths_m.iter().all(|c| (d - c).abs() > cfg.inlier_band_m)).collect();
    let clusters = depth_clusters(&own, cfg);

    // Visual depth (camera z) and its standard deviation: foot point on the
    // ground (d = fy h / dv, so a pixel moves it by d^2 / (fy h)), else the
    // box height (d = fy H / h_px: relative error of the height and of the prior).
    let feet_visible = b.y1 < h - cfg.border_px;
    let head_visible = b.y0 > cfg.border_px;
    let origin = camera.pose_robot_from_camera.translation.vector;
    let foot_ray = camera.ray_robot(c.x, b.y1);
    let foot_depth = (feet_visible && foot_ray.z < -1e-6).then(|| -origin.z / foot_ray.z).filter(|t| *t > 0.0);
    let height_depth = head_visible
        .then(|| camera.fy * cfg.person_height_m / b.height())
        .filter(|d| d.is_finite() && *d > 0.0);
    let foot = foot_depth.map(|d| (d, d * d * cfg.box_noise_px / (camera.fy * origin.z.abs().max(0.1))));
    let height = height_depth.map(|d| {
        let rel = (std::f64::consts::SQRT_2 * cfg.box_noise_px / b.height()).hypot(cfg.person_height_sigma_m / cfg.person_height_m);
        (d, d * rel)
    });
    // Both: their inverse-variance mean (near, the foot point dominates; far,
    // from a low camera, the box height does), labelled by the weightier.
    let visual = match (foot, height) {
        (Some((f, sf)), Some((hd, sh))) => {
            let (wf, wh) = (sf.powi(-2), sh.powi(-2));
            let source = if wf >= wh { PositionSource::FootPoint } else { PositionSource::BoxHeight };
            Some(((f * wf + hd * wh) / (wf + wh), (wf + wh).sqrt().recip(), source))
        }
        (Some((f, sf)), None) => Some((f, sf, PositionSource::FootPoint)),
        (None, Some((hd, sh))) => Some((hd, sh, PositionSource::BoxHeight)),
        (None, None) => None,
    };

    // The LiDAR cluster that is the person: the nearest one that agrees with
    // the visual estimate, or simply the nearest when there is none.
    let lidar = match visual {
        Some((v, sigma, _)) => {
            let gate = cfg.disagreement_margin_m + cfg.visual_gate_sigmas * sigma;
            clusters.iter().find(|k| (k.depth_m - v).abs() <= gate).map(|k| k.depth_m)
        }
        None => clusters.first().map(|k| k.depth_m),
    };
    let (depth, depth_sigma, source) = match (lidar, visual) {
        (Some(l), _) => (l, cfg.lidar_depth_sigma_m, PositionSource::Lidar),
        (None, Some((v, sigma, src))) => {
            if !clusters.is_empty() {
                tracing::debug!(visual = v, clusters = clusters.len(), "no LiDAR cluster agrees with the visual depth: trusting the visual estimate");
            }
            (v, sigma, src)
        }
        (None, None) => {
            tracing::warn!(?bbox, "no LiDAR depth and no usable visual estimate for a person box");
            return None;
        }
    };
    // The foot point's ground intersection itself, or the point at that depth on
    // the ray through the box centre (rays have camera z = 1), dropped to the ground.
    let p = if source != PositionSource::Lidar && foot_depth.is_some() {
        origin + foot_ray * depth
    } else {
        origin + camera.ray_robot(c.x, c.y) * depth
    };
    let radial = Vector3::new(p.x - origin.x, p.y - origin.y, 0.0);
    let radial_len = radial.norm();
    let centre = if radial_len > 1e-9 { p + radial * (cfg.body_depth_offset_m / radial_len) } else { p };
    let position_robot = Vector3::new(centre.x, centre.y, 0.0);
    let world = pose_world_from_robot.transform_point(&Point3::from(position_robot));
    // Covariance: depth error along the horizontal viewing direction, the box
    // centre's horizontal pixel error across it.
    let along = pose_world_from_robot.rotation * radial;
    let along = Vec2::new(along.x, along.y).try_normalize(1e-9).unwrap_or(Vec2::new(1.0, 0.0));
    let across = Vec2::new(-along.y, along.x);
    let range = radial_len + cfg.body_depth_offset_m;
    let bearing_sigma_m = range * cfg.box_noise_px / (std::f64::consts::SQRT_2 * camera.fx);
    let covariance_world = along * along.transpose() * depth_sigma.powi(2) + across * across.transpose() * bearing_sigma_m.powi(2);
    Some(PersonPosition {
        position_robot,
        position_world: Vec2::new(world.x, world.y),
        source,
        // What the LiDAR saw first when no cluster was the person.
        lidar_depth_m: lidar.or(clusters.first().map(|k| k.depth_m)),
        visual_depth_m: visual.map(|v| v.0),
        covariance_world,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// A forward camera 1.2 m up, optical axis along robot x (camera z = robot x,
    /// camera x = -robot y, camera y = -robot z), mild distortion.
    fn camera() -> PinholeCamera {
        let rot = nalgebra::Rotation3::from_basis_unchecked(&[
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(1.0, 0.0, 0.0),
        ]);
        PinholeCamera {
            width_px: 640,
            height_px: 480,
            fx: 400.0,
            fy: 400.0,
            cx: 320.0,
            cy: 240.0,
            distortion: [-0.05, 0.01, 0.001, -0.001, 0.0],
            pose_robot_from_camera: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 1.2),
                UnitQuaternion::from_rotation_matrix(&rot),
            ),
        }
    }

    /// Box of a 1.7 m tall, 0.5 m wide person standing at `(x, y)` in the robot frame.
    fn person_box(cam: &PinholeCamera, x: f64, y: f64) -> BoxXyxy {
        let corners = [(y + 0.25, 0.0), (y - 0.25, 0.0), (y + 0.25, 1.7), (y - 0.25, 1.7)];
        let px: Vec<(f64, f64)> =
            corners.iter().map(|&(yy, z)| cam.project_robot(Vector3::new(x, yy, z)).unwrap()).collect();
        BoxXyxy::new(
            px.iter().map(|p| p.0).fold(f64::INFINITY, f64::min),
            px.iter().map(|p| p.1).fold(f64::INFINITY, f64::min),
            px.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max),
            px.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max),
        )
    }

    /// LiDAR points on a vertical surface at robot x = `x`, spread over the box.
    fn points_in_box(b: &BoxXyxy, depth: f64, n: usize, jitter: f64) -> Vec<BoxDepth> {
        (0..n)
            .map(|k| {
                let fu = (k % 7) as f64 / 6.0;
                let fv = (k % 11) as f64 / 10.0;
                let noise = jitter * (((k * 37) % 13) as f64 / 12.0 - 0.5);
                BoxDepth { u: b.x0 + fu * b.width(), v: b.y0 + fv * b.height(), depth_m: depth + noise }
            })
            .collect()
    }

    /// The synthetic scenes put the person's surface at their centre.
    fn surface_at_centre() -> PositionConfig {
        PositionConfig { body_depth_offset_m: 0.0, ..PositionConfig::default() }
    }

    #[test]
    fn centre_is_behind_the_seen_surface() {
        let cam = camera();
        let cfg = PositionConfig { body_depth_offset_m: 0.25, ..PositionConfig::default() };
        // A 0.25 m-radius person centred at (6, 2): the LiDAR sees the near
        // side, 0.25 m closer along the horizontal ray from the camera.
        let centre = Vector3::new(6.0, 2.0, 0.0);
        let dir = centre / centre.norm();
        let surface = centre - dir * 0.25;
        let b = person_box(&cam, centre.x, centre.y);
        let pts = points_in_box(&b, surface.x, 40, 0.0);
        let r = locate_person(&b, &pts, &cam, &Isometry3::identity(), &cfg).unwrap();
        assert_eq!(r.source, PositionSource::Lidar);
        assert!((r.position_robot - centre).norm() < 0.08, "{}", r.position_robot);
        // Without the offset the estimate sits on the surface, 0.25 m short.
        let r0 = locate_person(&b, &pts, &cam, &Isometry3::identity(), &surface_at_centre()).unwrap();
        assert!(((r0.position_robot - centre).norm() - 0.25).abs() < 0.08, "{}", r0.position_robot);
    }

    #[test]
    fn distortion_round_trip() {
        let cam = camera();
        for &(u, v) in &[(10.0, 10.0), (320.0, 240.0), (600.0, 400.0)] {
            let (x, y) = cam.undistort(u, v);
            let (xd, yd) = cam.distort(x, y);
            assert!((cam.fx * xd + cam.cx - u).abs() < 1e-6 && (cam.fy * yd + cam.cy - v).abs() < 1e-6);
        }
    }

    #[test]
    fn robust_depth_takes_nearest_consistent_cluster() {
        let cfg = surface_at_centre();
        // Two stray near returns, the person at 5 m, background at 12 m (larger).
        let mut d = vec![1.0, 2.5];
        d.extend((0..10).map(|k| 5.0 + 0.02 * k as f64));
        d.extend((0..30).map(|k| 12.0 + 0.01 * k as f64));
        let r = robust_depth(&d, &cfg).unwrap();
        assert!((r - 5.1).abs() < 0.06, "{r}");
        assert_eq!(robust_depth(&[f64::NAN, -1.0], &cfg), None);
    }

    #[test]
    fn lidar_position_of_a_person() {
        let cam = camera();
        let cfg = surface_at_centre();
        let b = person_box(&cam, 5.0, 1.0);
        let mut pts = points_in_box(&b, 5.0, 40, 0.1);
        // Background seen around the person's outline.
        pts.extend(points_in_box(&b, 15.0, 60, 0.2).into_iter().filter(|p| p.u < b.x0 + 0.2 * b.width()));
        let pose = Isometry3::translation(10.0, -3.0, 0.0);
        let r = locate_person(&b, &pts, &cam, &pose, &cfg).unwrap();
        assert_eq!(r.source, PositionSource::Lidar);
        assert!((r.position_robot - Vector3::new(5.0, 1.0, 0.0)).norm() < 0.15, "{}", r.position_robot);
        assert!((r.position_world - Vec2::new(15.0, -2.0)).norm() < 0.15, "{}", r.position_world);
        // The visual estimate agrees with the truth too.
        assert!((r.visual_depth_m.unwrap() - 5.0).abs() < 0.1);
    }

    #[test]
    fn occluded_person_falls_back_to_visual() {
        let cam = camera();
        let cfg = surface_at_centre();
        let b = person_box(&cam, 6.0, -0.5);
        // A pole at 2 m covers most of the box; a few returns from the person.
        let mut pts = points_in_box(&b, 2.0, 30, 0.05);
        pts.extend(points_in_box(&b, 6.0, 5, 0.05));
        let r = locate_person(&b, &pts, &cam, &Isometry3::identity(), &cfg).unwrap();
        assert_eq!(r.source, PositionSource::FootPoint);
        assert!((r.lidar_depth_m.unwrap() - 2.0).abs() < 0.1);
        assert!((r.position_robot - Vector3::new(6.0, -0.5, 0.0)).norm() < 0.05, "{}", r.position_robot);
    }

    #[test]
    fn visual_estimate_picks_the_person_behind_an_occluder() {
        let cam = camera();
        let cfg = surface_at_centre();
        let b = person_box(&cam, 6.0, -0.5);
        // A pole at 2 m in front covers much of the box, but enough of the
        // person shows: the cluster that agrees with the foot point wins.
        let mut pts = points_in_box(&b, 2.0, 30, 0.05);
        pts.extend(points_in_box(&b, 6.03, 20, 0.05));
        let clusters = depth_clusters(&pts.iter().map(|p| p.depth_m).collect::<Vec<_>>(), &cfg);
        assert_eq!(clusters.len(), 2, "{clusters:?}");
        let r = locate_person(&b, &pts, &cam, &Isometry3::identity(), &cfg).unwrap();
        assert_eq!(r.source, PositionSource::Lidar);
        assert!((r.lidar_depth_m.unwrap() - 6.03).abs() < 0.05, "{:?}", r.lidar_depth_m);
        assert!((r.position_robot - Vector3::new(6.03, -0.5, 0.0)).norm() < 0.08, "{}", r.position_robot);
    }

    #[test]
    fn a_claimed_surface_belongs_to_the_person_in_front() {
        let cam = camera();
        let cfg = surface_at_centre();
        // Far away, two people overlap in the image: the front one at 18 m
        // shows most of the points, the one behind at 19.5 m fewer.
        let b = person_box(&cam, 19.5, 0.2);
        let mut pts = points_in_box(&b, 18.0, 60, 0.05);
        pts.extend(points_in_box(&b, 19.5, 30, 0.05));
        let alone = locate_person(&b, &pts, &cam, &Isometry3::identity(), &cfg).unwrap();
        assert!((alone.lidar_depth_m.unwrap() - 18.0).abs() < 0.1, "the front surface is the nearest: {:?}", alone.lidar_depth_m);
        let behind = locate_person_behind(&b, &pts, &cam, &Isometry3::identity(), &cfg, &[18.02]).unwrap();
        assert_eq!(behind.source, PositionSource::Lidar);
        assert!((behind.lidar_depth_m.unwrap() - 19.5).abs() < 0.1, "{:?}", behind.lidar_depth_m);
        // Nothing left but the claimed surface: the visual estimate.
        let only_front = points_in_box(&b, 18.0, 30, 0.05);
        let r = locate_person_behind(&b, &only_front, &cam, &Isometry3::identity(), &cfg, &[18.0]).unwrap();
        assert_eq!(r.source, PositionSource::FootPoint);
    }

    #[test]
    fn covariance_follows_the_source() {
        let cam = camera();
        let cfg = surface_at_centre();
        let b = person_box(&cam, 12.0, 0.0);
        let lidar = locate_person(&b, &points_in_box(&b, 12.0, 40, 0.05), &cam, &Isometry3::identity(), &cfg).unwrap();
        let visual = locate_person(&b, &[], &cam, &Isometry3::identity(), &cfg).unwrap();
        assert_eq!((lidar.source, visual.source), (PositionSource::Lidar, PositionSource::FootPoint));
        // Straight ahead: x is along the ray, y across it.
        let (l, v) = (lidar.covariance_world, visual.covariance_world);
        assert!((l[(0, 0)].sqrt() - cfg.lidar_depth_sigma_m).abs() < 1e-9, "{l}");
        // Foot point at 12 m from 1.2 m up: 12^2 * 2 px / (400 px * 1.2 m) =
        // 0.6 m; box height (400 * 1.7 / 12 = 56.7 px): 12 m x hypot(sqrt 2 x
        // 2 / 56.7, 0.08 / 1.7) = 0.82 m; together 1 / sqrt(1/0.6^2 + 1/0.82^2).
        let sh = 12.0 * (std::f64::consts::SQRT_2 * 2.0 / (400.0 * 1.7 / 12.0)).hypot(0.08 / 1.7);
        let fused = (0.6f64.powi(-2) + sh.powi(-2)).sqrt().recip();
        assert!((v[(0, 0)].sqrt() - fused).abs() < 0.01, "{v} vs {fused}");
        assert!(fused < 0.5, "{fused}");
        // Bearing error across the ray is the same for both: 12 m * 2 px / (sqrt 2 * 400 px).
        assert!((l[(1, 1)].sqrt() - 12.0 * 2.0 / (std::f64::consts::SQRT_2 * 400.0)).abs() < 1e-3, "{l}");
        assert!((l[(1, 1)] - v[(1, 1)]).abs() < 1e-5 && l[(0, 1)].abs() < 1e-6, "{l} {v}");
    }

    #[test]
    fn no_lidar_and_cut_feet_use_box_height() {
        let cam = camera();
        let cfg = surface_at_centre();
        // 1.8 m away the feet are below the image: only the box height is
        // usable, and the clipped box is shorter than the person, so the
        // estimate errs long (by the cut fraction), not wildly.
        let near = person_box(&cam, 1.8, 0.3);
        assert!(near.y1 > cam.height_px as f64);
        let r = locate_person(&near, &[], &cam, &Isometry3::identity(), &cfg).unwrap();
        assert_eq!(r.source, PositionSource::BoxHeight);
        assert!(r.position_robot.x > 1.8 && r.position_robot.x < 2.2, "{}", r.position_robot);
        let b = person_box(&cam, 4.0, 0.3);
        // Whole box visible, no LiDAR: foot point, accurate.
        let r = locate_person(&b, &[], &cam, &Isometry3::identity(), &cfg).unwrap();
        assert_eq!(r.source, PositionSource::FootPoint);
        assert!((r.position_robot - Vector3::new(4.0, 0.3, 0.0)).norm() < 0.05, "{}", r.position_robot);
    }

    #[test]
    fn bad_boxes_are_refused() {
        let cam = camera();
        let cfg = surface_at_centre();
        let id = Isometry3::identity();
        assert!(locate_person(&BoxXyxy::new(f64::NAN, 0.0, 10.0, 10.0), &[], &cam, &id, &cfg).is_none());
        assert!(locate_person(&BoxXyxy::new(700.0, 10.0, 800.0, 100.0), &[], &cam, &id, &cfg).is_none());
        assert!(locate_person(&BoxXyxy::new(10.0, 10.0, 10.0, 100.0), &[], &cam, &id, &cfg).is_none());
    }
}
