//! What a run of the control loop writes besides its report: the MCAP
//! recording (with the planning map as a `foxglove.Grid` whenever it
//! changed, at most every `MAP_EVERY_S`), the live Foxglove view, the ROS 2 topics and the
//! social-distancing result of every perception cycle as JSON lines. One
//! call per loop step.

use std::io::Write;
use std::net::SocketAddr;
use std::path::Path;

use sheepdog_localization::{Cell, OccupancyGrid};
use sheepdog_mission::control::StepOutput;
use sheepdog_mission::ControlLoop;
use sheepdog_perception::social_frame::social_frame;
use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::mcap::live::FoxgloveLive;
use sheepdog_robot_io::robot::Observations;
use sheepdog_robot_io::types::{CameraInfo, Pose2};

/// The planning map goes into the recording at most this often, seconds
/// (the planner rebuilds it every few seconds as the sweeps come in; each
/// copy is the whole grid).
pub const MAP_EVERY_S: f64 = 5.0;

/// A grid's cells as `foxglove.Grid` wants them: 0 free, 100 occupied, 255
/// unknown (ROS's -1), rows from the lowest y as the grid keeps them.
pub fn grid_cells(grid: &OccupancyGrid) -> Vec<u8> {
    grid.cells
        .iter()
        .map(|c| match c {
            Cell::Free => 0,
            Cell::Occupied => 100,
            Cell::Unknown => 255,
        })
        .collect()
}

/// The run's recording, live view, ROS 2 topics and JSON lines.
pub struct RunOutputs {
    pub recorder: RunRecorder,
    /// When the planning map was last recorded, and its version then.
    last_map: Option<(f64, u64)>,
    ros2: Option<super::ros2::Topics>,
    social: Option<Box<dyn Write>>,
    social_err: Option<std::io::Error>,
    cameras: Vec<String>,
    /// The mission's decisions already recorded.
    decisions_logged: usize,
}

impl RunOutputs {
    /// `live`: serve the Foxglove WebSocket protocol here; `social`: JSON
    /// lines of the social result per cycle to this file (`-`: stdout);
    /// `ros2`: the ROS 2 flags.
    pub fn new(
        mut recorder: RunRecorder,
        robot_from_lidar: nalgebra::Isometry3<f64>,
        rig: &[CameraInfo],
        live: Option<SocketAddr>,
        social: Option<&Path>,
        ros2: &super::ros2::Ros2Args,
    ) -> anyhow::Result<Self> {
        recorder.set_rig(robot_from_lidar, rig);
        #[allow(unused_mut)]
        let mut ros2 = super::ros2::open(ros2)?;
        #[cfg(feature = "ros2")]
        if let Some(t) = ros2.as_mut() {
            t.set_rig(robot_from_lidar, rig);
        }
        if let Some(addr) = live {
            let server = FoxgloveLive::start(addr)?;
            eprintln!("live view: Foxglove WebSocket on ws://{} (open it in Foxglove: Open connection -> Foxglove WebSocket)", server.addr());
            recorder.set_live(Box::new(server));
        }
        let social: Option<Box<dyn Write>> = match social {
            None => None,
            Some(p) if p == Path::new("-") => {
                Some(Box::new(std::io::BufWriter::new(std::io::stdout())))
            }
            Some(p) => Some(Box::new(std::io::BufWriter::new(super::create_out(p)?))),
        };
        Ok(Self {
            recorder,
            last_map: None,
            ros2,
            social,
            social_err: None,
            cameras: rig.iter().map(|c| c.name.clone()).collect(),
            decisions_logged: 0,
        })
    }

    /// The teleoperation source for the control loop, when `--ros2-teleop`
    /// opened one.
    pub fn teleop(&self) -> Option<Box<dyn FnMut(f64) -> Option<sheepdog_robot_io::types::VelocityCommand>>> {
        self.ros2.as_ref().and_then(super::ros2::teleop_source)
    }

    /// Records one step of the loop.
    pub fn step(
        &mut self,
        control: &ControlLoop,
        obs: &Observations,
        out: &StepOutput,
        truth: Option<(Pose2, &[[f64; 2]])>,
    ) {
        self.recorder.observe(obs, truth);
        let pose = out.pose.pose_world_from_robot;
        self.recorder.estimate(obs.time_s, &pose);
        #[cfg(feature = "ros2")]
        if let Some(t) = self.ros2.as_mut() {
            t.observe(obs);
            t.estimate(obs.time_s, &pose);
        }
        self.recorder
            .mission_state(obs.time_s, &control.mission().state());
        self.record_map(control, obs.time_s);
        let decisions = control.mission().decisions();
        for d in decisions.iter().skip(self.decisions_logged) {
            self.recorder
                .mission_decision(d.t_s, &format!("{}: {}", d.state, d.what));
        }
        self.decisions_logged = decisions.len();
        let Some(cycle) = &out.cycle else { return };
        if !self.recorder.is_recording() && self.social.is_none() && self.ros2.is_none() {
            return;
        }
        let tracks = control
            .perception()
            .map(|p| p.cycle().tracker().tracks())
            .unwrap_or(&[]);
        let frame = social_frame(
            obs.time_s,
            [pose.x, pose.y, pose.yaw],
            cycle,
            tracks,
            &self.cameras,
        );
        self.recorder.social(&frame, &self.cameras);
        #[cfg(feature = "ros2")]
        if let Some(t) = self.ros2.as_mut() {
            t.social(&frame, &self.cameras);
        }
        if let (Some(w), None) = (self.social.as_mut(), self.social_err.as_ref()) {
            let line = serde_json::to_string(&frame).unwrap_or_default();
            if let Err(e) = writeln!(w, "{line}") {
                self.social_err = Some(e);
            }
        }
    }

    /// The planner's map, when it has one, it changed since it was last
    /// recorded and `MAP_EVERY_S` have passed.
    fn record_map(&mut self, control: &ControlLoop, t: f64) {
        if !self.recorder.is_recording() {
            return;
        }
        let planner = control.global_planner();
        let Some(version) = planner.map_version() else { return };
        let due = self.last_map.is_none_or(|(t0, v0)| v0 != version && t - t0 >= MAP_EVERY_S);
        if !due {
            return;
        }
        if let Some(grid) = planner.map_grid() {
            let origin = Pose2 { x: grid.origin_world[0], y: grid.origin_world[1], ..Default::default() };
            self.recorder.occupancy(t, &origin, grid.resolution_m, grid.width as u32, &grid_cells(&grid));
            self.last_map = Some((t, version));
        }
    }

    /// Finishes the recording and flushes the JSON lines (a closed pipe
    /// ends them quietly); prints what went to ROS 2 and returns it as JSON
    /// (messages and bytes per topic, per second of the run).
    pub fn finish(mut self, seconds: f64) -> anyhow::Result<Option<serde_json::Value>> {
        self.recorder.finish()?;
        #[allow(unused_mut)]
        let mut ros2 = None;
        #[cfg(feature = "ros2")]
        if let Some(t) = self.ros2.take() {
            let stats = t.finish()?;
            let per_topic: Vec<String> = stats.by_topic.iter().map(|(k, (n, b))| format!("{k} {n} ({:.1} kB each)", *b as f64 / 1e3 / (*n).max(1) as f64)).collect();
            eprintln!("  ros2              {:>10} messages, {:.1} MB: {}", stats.messages, stats.bytes as f64 / 1e6, per_topic.join(", "));
            let s = seconds.max(1e-9);
            let topics: serde_json::Map<String, serde_json::Value> = stats
                .by_topic
                .iter()
                .map(|(k, (n, b))| (k.clone(), serde_json::json!({"messages": n, "bytes": b, "bytes_per_message": (*b as f64 / (*n).max(1) as f64).round(), "messages_per_s": (*n as f64 / s * 100.0).round() / 100.0})))
                .collect();
            ros2 = Some(serde_json::json!({"messages": stats.messages, "bytes": stats.bytes, "messages_per_s": (stats.messages as f64 / s * 10.0).round() / 10.0, "mb_per_s": (stats.bytes as f64 / 1e6 / s * 100.0).round() / 100.0, "seconds": seconds, "topics": topics}));
        }
        let _ = seconds;
        if let Some(w) = self.social.as_mut() {
            let r = w.flush();
            match self.social_err.take().map_or(r, Err) {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                r => r?,
            }
        }
        Ok(ros2)
    }
}
