//! What a run of the control loop writes besides its report: the MCAP
//! recording (with the planning map as a `foxglove.Grid` whenever it
//! changed, at most every `MAP_EVERY_S`), the live Foxglove view and the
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

/// The run's recording, live view and JSON lines.
pub struct RunOutputs {
    pub recorder: RunRecorder,
    /// When the planning map was last recorded, and its version then.
    last_map: Option<(f64, u64)>,
    social: Option<Box<dyn Write>>,
    social_err: Option<std::io::Error>,
    cameras: Vec<String>,
}

impl RunOutputs {
    /// `live`: serve the Foxglove WebSocket protocol here; `social`: JSON
    /// lines of the social result per cycle to this file (`-`: stdout).
    pub fn new(
        mut recorder: RunRecorder,
        robot_from_lidar: nalgebra::Isometry3<f64>,
        rig: &[CameraInfo],
        live: Option<SocketAddr>,
        social: Option<&Path>,
    ) -> anyhow::Result<Self> {
        recorder.set_rig(robot_from_lidar, rig);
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
            social,
            social_err: None,
            cameras: rig.iter().map(|c| c.name.clone()).collect(),
        })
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
        self.recorder
            .mission_state(obs.time_s, &control.mission().state());
        self.record_map(control, obs.time_s);
        let Some(cycle) = &out.cycle else { return };
        if !self.recorder.is_recording() && self.social.is_none() {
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
    /// ends them quietly).
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.recorder.finish()?;
        if let Some(w) = self.social.as_mut() {
            let r = w.flush();
            match self.social_err.take().map_or(r, Err) {
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
                r => r?,
            }
        }
        Ok(())
    }
}
