//! What a run of the control loop writes besides its report: the MCAP
//! recording, the live Foxglove view and the social-distancing result of
//! every perception cycle as JSON lines. One call per loop step.

use std::io::Write;
use std::net::SocketAddr;
use std::path::Path;

use sheepdog_mission::control::StepOutput;
use sheepdog_mission::ControlLoop;
use sheepdog_perception::social_frame::social_frame;
use sheepdog_robot_io::capture::RunRecorder;
use sheepdog_robot_io::mcap::live::FoxgloveLive;
use sheepdog_robot_io::robot::Observations;
use sheepdog_robot_io::types::{CameraInfo, Pose2};

/// The run's recording, live view and JSON lines.
pub struct RunOutputs {
    pub recorder: RunRecorder,
    social: Option<Box<dyn Write>>,
    social_err: Option<std::io::Error>,
    cameras: Vec<String>,
    /// The mission's decisions already recorded.
    decisions_logged: usize,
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
            social,
            social_err: None,
            cameras: rig.iter().map(|c| c.name.clone()).collect(),
            decisions_logged: 0,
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
        let decisions = control.mission().decisions();
        for d in decisions.iter().skip(self.decisions_logged) {
            self.recorder
                .mission_decision(d.t_s, &format!("{}: {}", d.state, d.what));
        }
        self.decisions_logged = decisions.len();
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
