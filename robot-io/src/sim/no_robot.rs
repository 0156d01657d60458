//! The crowd alone (`sheepdog sim --no-robot`): the same seed, the same
//! pedestrians and random streams as the full simulator, but no robot body
//! in the world (nobody sees or avoids it), no sensors, no control loop.
//! What it reports is the crowding people cause by themselves, on equal
//! terms with a run that has the robot in it.

use super::peds::{Group, Pedestrian};
use super::population::Population;
use super::scenario::Scenario;
use super::stepper::SimReport;
use super::world::World;
use crate::error::{Result, RobotIoError};

pub struct CrowdOnly {
    pub scenario: Scenario,
    world: World,
    people: Population,
    t: f64,
}

impl CrowdOnly {
    pub fn new(scn: &Scenario) -> Result<Self> {
        scn.validate().map_err(RobotIoError::Config)?;
        let world = World::new(scn.world.clone());
        let people = Population::new(scn, &world)?;
        Ok(Self { scenario: scn.clone(), world, people, t: 0.0 })
    }

    /// Advances the crowd by `dt` seconds (as `Sim::step` does its pedestrians).
    pub fn step(&mut self, dt: f64) -> Result<()> {
        if !(dt > 0.0 && dt <= 0.1) {
            return Err(RobotIoError::Config(format!("sim step {dt} s must be in (0, 0.1]")));
        }
        self.t += dt;
        self.people.advance_to(self.t, &self.world, None);
        Ok(())
    }

    /// Steps at the scenario's step until its duration; `progress` hears
    /// the simulated time now and then.
    pub fn run(&mut self, mut progress: impl FnMut(f64)) -> Result<()> {
        let steps = (self.scenario.duration_s / self.scenario.step_s).round() as u64;
        for k in 0..steps {
            self.step(self.scenario.step_s)?;
            if k % 1000 == 0 {
                progress(self.t);
            }
        }
        Ok(())
    }

    pub fn time_s(&self) -> f64 {
        self.t
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn pedestrians(&self) -> &[Pedestrian] {
        &self.people.crowd.peds
    }

    pub fn groups(&self) -> &[Group] {
        self.people.groups()
    }

    /// The report in the full simulator's shape: the robot's figures are
    /// zero, `robot_in_world` is false, `crowds` is the truth.
    pub fn report(&self, wall_seconds: f64) -> SimReport {
        let mut r = SimReport::empty(self.scenario.seed, self.people.crowd.peds.len(), false);
        r.sim_seconds = self.t;
        r.wall_seconds = wall_seconds;
        r.realtime_factor = self.t / wall_seconds.max(1e-9);
        r.crowds = self.people.truth_report(self.t);
        r
    }
}
