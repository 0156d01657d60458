//! Mapping from the robot's own patrol: scan-to-map NDT odometry with
//! keyframes. Each sweep (robot frame) is aligned against an NDT map of the
//! keyframes around the robot, from the odometry's increment as the prior;
//! a sweep becomes a keyframe when the robot has moved about a metre or
//! turned about ten degrees since the last one, and the local map is
//! updated with it (running sums per voxel: `ndt_incremental`). The map is every keyframe's cloud in the world frame,
//! voxel-filtered, written as PCD.
//!
//! Loop closure: when a new keyframe lies near a keyframe taken long
//! before (the robot came back), its cloud is aligned by NDT against the
//! map of that old keyframe's neighbourhood alone; a healthy match is an
//! edge of a planar pose graph over the keyframes (x, y, yaw; consecutive
//! keyframes tied by their scan-to-map poses), which is optimised and
//! written back into the keyframes, so the drift accumulated around the
//! loop is spread along it instead of tearing the map where it closes.

use nalgebra::Point3;

use crate::cloud::{voxel_grid, PointCloud};
use crate::error::Result;
use crate::ndt_incremental::IncrementalNdtMap;
use crate::ndt_map::{NdtMap, NdtMapConfig};
use crate::ndt_optimize::{NdtAlignConfig, NdtAligner};
use crate::ndt_score::{isometry_to_pose, pose_to_isometry, Pose6};
use crate::pose_graph::{between, information_of, Edge2, PoseGraph2};
use sheepdog_engine::Device;

#[derive(Debug, Clone, PartialEq)]
pub struct MappingConfig {
    /// A new keyframe after this much travel or this much turn since the last one.
    pub keyframe_distance_m: f64,
    pub keyframe_angle_rad: f64,
    /// Each keyframe's cloud is voxel-filtered to this leaf, metres.
    pub keyframe_leaf_m: f32,
    /// The written map is voxel-filtered to this leaf, metres.
    pub map_leaf_m: f32,
    /// The local map holds the keyframes within this distance of the robot.
    pub local_radius_m: f64,
    /// Only the sweep's points at least this high (robot frame, metres) are
    /// matched: a single keyframe's ground is a set of rings around where it
    /// was taken, and a sweep's own rings lock onto them (the pose sticks to
    /// the keyframe's). The keyframes keep their ground for the map.
    pub match_min_z_m: f32,
    /// The robot walks on the ground: height, roll and pitch are kept from
    /// the prior and only x, y and yaw are taken from the match.
    pub planar: bool,
    pub ndt: NdtMapConfig,
    pub align: NdtAlignConfig,
    /// Loop closure: an old keyframe at least `loop_min_gap` keyframes back
    /// and within `loop_radius_m`; the neighbourhood matched (keyframes
    /// either side); the NVTL and the largest correction a closure may have;
    /// the sigmas of the graph's edges. `loop_min_gap` 0 turns it off.
    pub loop_min_gap: usize,
    pub loop_radius_m: f64,
    pub loop_neighbourhood: usize,
    pub loop_min_nvtl: f64,
    pub loop_max_correction_m: f64,
    pub odom_sigma_m: f64,
    pub odom_sigma_rad: f64,
    pub loop_sigma_m: f64,
    pub loop_sigma_rad: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            keyframe_distance_m: 1.0,
            keyframe_angle_rad: 10f64.to_radians(),
            keyframe_leaf_m: 0.1,
            map_leaf_m: 0.1,
            local_radius_m: 40.0,
            match_min_z_m: 0.3,
            planar: true,
            ndt: NdtMapConfig::default(),
            // Tight: along a corridor the scan barely fixes the pose and a
            // Newton run stopped early stays near its prior. Planar (set
            // from `planar` by `Mapper::new`): a free z and pitch fit the
            // keyframe's ring pattern and pull x along (each keyframe
            // about 1 cm further along the route: the map's 0.09 m bias,
            // the same with the true increment as the prior).
            align: NdtAlignConfig { yaw_search_rad: 0.0, correlative_xy_m: 0.0, correlative_yaw_rad: 0.0, max_iterations: 40, epsilon: 1e-5, coarse_epsilon: 1e-3, planar: true, ..Default::default() },
            loop_min_gap: 40,
            loop_radius_m: 5.0,
            loop_neighbourhood: 10,
            loop_min_nvtl: 0.3,
            loop_max_correction_m: 2.0,
            odom_sigma_m: 0.02,
            odom_sigma_rad: 0.3f64.to_radians(),
            loop_sigma_m: 0.03,
            loop_sigma_rad: 0.3f64.to_radians(),
        }
    }
}

/// A sweep kept for the map: where it was taken and its points (robot frame).
#[derive(Debug, Clone)]
pub struct Keyframe {
    pub pose_world_from_robot: Pose6,
    /// The pose scan-to-map matching gave it, before any loop closure moved it.
    pub pose_before_loops: Pose6,
    pub cloud_robot: Vec<[f32; 3]>,
}

/// What one sweep did to the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MappingStep {
    pub pose_world_from_robot: Pose6,
    /// The match was taken (else the prior was kept).
    pub matched: bool,
    pub keyframe: bool,
    /// A loop was closed at this keyframe (the graph was optimised).
    pub loop_closed: bool,
}

pub struct Mapper {
    device: Device,
    config: MappingConfig,
    keyframes: Vec<Keyframe>,
    aligner: Option<NdtAligner>,
    pose: Pose6,
    /// Keyframes x, y, yaw and their edges.
    graph: PoseGraph2,
    /// Sweeps whose match failed (the prior was kept).
    pub failed_matches: u64,
    pub sweeps: u64,
    pub loop_candidates: u64,
    pub loop_closures: u64,
    /// The local map's running sums, which keyframes are in it, and
    /// whether a loop closure moved them since they were added.
    local: Option<IncrementalNdtMap>,
    in_local: Vec<bool>,
    local_stale: bool,
}

impl Mapper {
    /// A mapper from a known start pose (`world_from_robot`), scoring on `device`.
    pub fn new(device: &Device, start: Pose6, mut config: MappingConfig) -> Self {
        // A planar map is solved planar: see `NdtAlignConfig::planar`.
        config.align.planar = config.planar;
        // A bad map config is refused at the first keyframe (as building the map was).
        let local = IncrementalNdtMap::new(&config.ndt).ok();
        Self { device: device.clone(), config, keyframes: Vec::new(), aligner: None, pose: start, graph: PoseGraph2::default(), failed_matches: 0, sweeps: 0, loop_candidates: 0, loop_closures: 0, local, in_local: Vec::new(), local_stale: false }
    }

    pub fn keyframes(&self) -> &[Keyframe] {
        &self.keyframes
    }

    pub fn pose(&self) -> Pose6 {
        self.pose
    }

    /// One sweep (robot frame, deskewed) and the odometry's motion since the
    /// previous sweep (`previous_from_current`): the pose scan-to-map.
    pub fn add_scan(&mut self, scan_robot: &[[f32; 3]], increment: &Pose6) -> Result<MappingStep> {
        self.sweeps += 1;
        let prior = isometry_to_pose(&(pose_to_isometry(&self.pose) * pose_to_isometry(increment)));
        let cloud = voxel_grid(&PointCloud::from_points(scan_robot.to_vec()), self.config.keyframe_leaf_m)?.points;
        let mut matched = false;
        self.pose = prior;
        if let Some(aligner) = self.aligner.as_mut() {
            let above: Vec<[f32; 3]> = cloud.iter().filter(|p| p[2] >= self.config.match_min_z_m).copied().collect();
            let r = aligner.align(&above, &prior)?;
            if r.converged {
                self.pose = if self.config.planar { [r.pose[0], r.pose[1], prior[2], prior[3], prior[4], r.pose[5]] } else { r.pose };
                matched = true;
            } else {
                self.failed_matches += 1;
                tracing::debug!("mapping: sweep {} did not converge, keeping the odometry prior", self.sweeps);
            }
        }
        let keyframe = self.keyframes.last().is_none_or(|k| self.moved_enough(&k.pose_world_from_robot));
        let mut loop_closed = false;
        if keyframe {
            self.keyframes.push(Keyframe { pose_world_from_robot: self.pose, pose_before_loops: self.pose, cloud_robot: cloud });
            loop_closed = self.add_to_graph()?;
            self.rebuild_local_map()?;
        }
        Ok(MappingStep { pose_world_from_robot: self.pose, matched, keyframe, loop_closed })
    }

    /// The newest keyframe as a graph node tied to the previous one; a loop
    /// closure when one is found (then the graph is optimised and the
    /// keyframes and the current pose follow it).
    fn add_to_graph(&mut self) -> Result<bool> {
        let p = self.pose;
        let k = self.graph.add_pose([p[0], p[1], p[5]]);
        if k == 0 {
            return Ok(false);
        }
        let m = between(self.graph.poses[k - 1], self.graph.poses[k]);
        self.graph.add_edge(Edge2 { from: k - 1, to: k, measurement: m, information: information_of(self.config.odom_sigma_m, self.config.odom_sigma_rad) })?;
        let Some((old, matched)) = self.find_loop(k)? else { return Ok(false) };
        let m = between(self.graph.poses[old], [matched[0], matched[1], matched[5]]);
        self.graph.add_edge(Edge2 { from: old, to: k, measurement: m, information: information_of(self.config.loop_sigma_m, self.config.loop_sigma_rad) })?;
        self.graph.optimize(10, 1e-6);
        for (kf, g) in self.keyframes.iter_mut().zip(&self.graph.poses) {
            let q = &mut kf.pose_world_from_robot;
            (q[0], q[1], q[5]) = (g[0], g[1], g[2]);
        }
        self.pose = self.keyframes[k].pose_world_from_robot;
        self.local_stale = true;
        self.loop_closures += 1;
        Ok(true)
    }

    /// One sweep at a pose known from elsewhere (the simulator's truth: the
    /// perfect map that separates the map's error from the matcher's); no
    /// matching, no loop closure, keyframes on the same rule.
    pub fn add_scan_at(&mut self, scan_robot: &[[f32; 3]], pose: &Pose6) -> Result<MappingStep> {
        self.sweeps += 1;
        self.pose = *pose;
        let keyframe = self.keyframes.last().is_none_or(|k| self.moved_enough(&k.pose_world_from_robot));
        if keyframe {
            let cloud = voxel_grid(&PointCloud::from_points(scan_robot.to_vec()), self.config.keyframe_leaf_m)?.points;
            self.keyframes.push(Keyframe { pose_world_from_robot: self.pose, pose_before_loops: self.pose, cloud_robot: cloud });
            self.graph.add_pose([pose[0], pose[1], pose[5]]);
        }
        Ok(MappingStep { pose_world_from_robot: self.pose, matched: false, keyframe, loop_closed: false })
    }

    /// An old keyframe near keyframe `k` and the pose NDT gives `k` against
    /// the old keyframe's neighbourhood, when the match is healthy.
    fn find_loop(&mut self, k: usize) -> Result<Option<(usize, Pose6)>> {
        let c = &self.config;
        if c.loop_min_gap == 0 || k < c.loop_min_gap {
            return Ok(None);
        }
        let here = self.graph.poses[k];
        let dist = |i: usize, g: &PoseGraph2| (g.poses[i][0] - here[0]).hypot(g.poses[i][1] - here[1]);
        let Some(old) = (0..=k - c.loop_min_gap).filter(|&i| dist(i, &self.graph) < c.loop_radius_m).min_by(|&a, &b| dist(a, &self.graph).total_cmp(&dist(b, &self.graph))) else { return Ok(None) };
        self.loop_candidates += 1;
        let (lo, hi) = (old.saturating_sub(c.loop_neighbourhood), (old + c.loop_neighbourhood).min(k - c.loop_min_gap));
        let points = world_points(self.keyframes[lo..=hi].iter());
        let map = NdtMap::build(&points, &c.ndt)?;
        // The drift since the old keyframe may exceed NDT's basin: the correlative stage first.
        let align = NdtAlignConfig { correlative_xy_m: 2.0, correlative_yaw_rad: 10f64.to_radians(), ..c.align };
        let mut aligner = NdtAligner::new(&map, &self.device, 40_000, align)?;
        let above: Vec<[f32; 3]> = self.keyframes[k].cloud_robot.iter().filter(|p| p[2] >= c.match_min_z_m).copied().collect();
        let r = aligner.align(&above, &self.pose)?;
        let correction = (r.pose[0] - self.pose[0]).hypot(r.pose[1] - self.pose[1]);
        if !r.converged || r.nvtl < c.loop_min_nvtl || correction > c.loop_max_correction_m {
            tracing::debug!(k, old, nvtl = r.nvtl, correction, "mapping: loop candidate refused");
            return Ok(None);
        }
        tracing::debug!(k, old, nvtl = r.nvtl, correction, "mapping: loop closed");
        Ok(Some((old, r.pose)))
    }

    fn moved_enough(&self, last: &Pose6) -> bool {
        let d = pose_to_isometry(last).inverse() * pose_to_isometry(&self.pose);
        d.translation.vector.norm() >= self.config.keyframe_distance_m || d.rotation.angle() >= self.config.keyframe_angle_rad
    }

    /// The NDT map of the keyframes near the robot, and its aligner: the
    /// keyframes that came within `local_radius_m` added to the running
    /// map, those left behind taken away (all re-added after a loop
    /// closure moved them).
    fn rebuild_local_map(&mut self) -> Result<()> {
        let (x, y) = (self.pose[0], self.pose[1]);
        let r2 = self.config.local_radius_m.powi(2);
        let local = match self.local.as_mut() {
            Some(l) => l,
            None => return IncrementalNdtMap::new(&self.config.ndt).map(|_| ()),
        };
        if self.local_stale {
            local.clear();
            self.in_local.iter_mut().for_each(|v| *v = false);
            self.local_stale = false;
        }
        self.in_local.resize(self.keyframes.len(), false);
        for (k, kf) in self.keyframes.iter().enumerate() {
            let near = (kf.pose_world_from_robot[0] - x).powi(2) + (kf.pose_world_from_robot[1] - y).powi(2) <= r2;
            if near != self.in_local[k] {
                let points = world_points(std::iter::once(kf));
                if near {
                    local.add(&points);
                } else {
                    local.remove(&points);
                }
                self.in_local[k] = near;
            }
        }
        let map = local.map();
        self.aligner = Some(NdtAligner::tracking(&map, &self.device, 40_000, self.config.align)?);
        Ok(())
    }

    /// Every keyframe's cloud in the world frame, voxel-filtered: the map.
    pub fn map_cloud(&self) -> Result<PointCloud> {
        voxel_grid(&PointCloud::from_points(world_points(self.keyframes.iter())), self.config.map_leaf_m)
    }
}

fn world_points<'a>(keyframes: impl Iterator<Item = &'a Keyframe>) -> Vec<[f32; 3]> {
    keyframes
        .flat_map(|k| {
            let iso = pose_to_isometry(&k.pose_world_from_robot);
            k.cloud_robot.iter().map(move |p| {
                let q = iso * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                [q.x as f32, q.y as f32, q.z as f32]
            })
        })
        .collect()
}

#[cfg(all(test, feature = "testing"))]
mod tests {
    use super::*;
    use crate::testing::{sweep, SweepPattern};
    use sheepdog_robot_io::sim::world::{default_campus, World};

    /// Sweeps every 0.3 m along a leg of the campus, the prior from an
    /// odometry that claims 5 % more distance and turns 0.3 degrees per
    /// sweep too far: the mapper's poses stay on the truth, the map's
    /// points on the world's surfaces.
    #[test]
    fn scan_to_map_odometry_stays_on_the_truth_where_the_odometry_drifts() {
        let world = World::new(default_campus());
        let lidar_height = sheepdog_robot_io::types::LIDAR_HEIGHT_M;
        let pattern = SweepPattern { azimuth_steps: 900, ..Default::default() };
        let truth = |k: usize| -> Pose6 { [0.0, -2.0 + 0.3 * k as f64, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2] };
        let mut mapper = Mapper::new(&Device::Cpu, truth(0), MappingConfig::default());
        let drifted: Pose6 = [0.3 * 1.05, 0.0, 0.0, 0.0, 0.0, 0.3f64.to_radians()];
        let mut odometry_pose = truth(0);
        let mut max_err: f64 = 0.0;
        for k in 0..60 {
            let t = truth(k);
            let lidar = pose_to_isometry(&[t[0], t[1], lidar_height, 0.0, 0.0, t[5]]);
            let scan_lidar = sweep(&world, &lidar, &SweepPattern { seed: k as u64, ..pattern });
            let scan_robot: Vec<[f32; 3]> = scan_lidar.iter().map(|p| [p[0], p[1], p[2] + lidar_height as f32]).collect();
            let inc = if k == 0 { [0.0; 6] } else { drifted };
            odometry_pose = isometry_to_pose(&(pose_to_isometry(&odometry_pose) * pose_to_isometry(&inc)));
            let step = mapper.add_scan(&scan_robot, &inc).unwrap();
            let p = step.pose_world_from_robot;
            max_err = max_err.max((p[0] - t[0]).hypot(p[1] - t[1]));
        }
        let t = truth(59);
        let odo_err = (odometry_pose[0] - t[0]).hypot(odometry_pose[1] - t[1]);
        assert!(max_err < 0.05, "mapper {max_err} m off");
        assert!(odo_err > 1.0, "odometry only {odo_err} m off");
        assert_eq!(mapper.failed_matches, 0);
        // 17.7 m travelled: a keyframe about every metre.
        let n = mapper.keyframes().len();
        assert!((15..=22).contains(&n), "{n} keyframes");
        // The map's points lie on the ground or on an obstacle.
        let map = mapper.map_cloud().unwrap();
        assert!(map.len() > 5_000, "{}", map.len());
        let off = map.points.iter().filter(|p| p[2].abs() > 0.05 && world.clearance([p[0] as f64, p[1] as f64]) > 0.1).count();
        assert!(off * 100 < map.len(), "{off} of {} points off every surface", map.len());
    }
}
