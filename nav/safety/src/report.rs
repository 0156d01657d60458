//! What the safety layer did over a run. Interventions are counted once per
//! *episode* (the tick a condition starts, until it clears), so a robot held
//! by an obstacle for ten seconds counts one stop, not a hundred; the per-tick
//! counts stand beside them.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::{Action, Reason, Verdict};

/// The run's safety figures. Keys of the maps are [`Reason::name`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SafetyReport {
    /// Stop episodes: ticks where the action turned to `Stop`.
    pub stops: u64,
    /// Slow episodes: ticks where the action turned to `Slow`.
    pub slowdowns: u64,
    /// Episodes per reason: ticks where the reason appeared.
    pub interventions_by_reason: BTreeMap<String, u64>,
    /// Nearest relevant return ahead seen on any tick, metres from the
    /// footprint's edge; `None` if the corridor was always clear.
    pub min_clearance_m: Option<f64>,
    /// Commands filtered.
    pub ticks: u64,
    /// Ticks with action `Stop` / `Slow`.
    pub stop_ticks: u64,
    pub slow_ticks: u64,
    /// Ticks on which each reason applied.
    pub ticks_by_reason: BTreeMap<String, u64>,
}

/// Tracks episodes across ticks and accumulates the report.
#[derive(Debug, Clone)]
pub(crate) struct Bookkeeping {
    report: SafetyReport,
    active: BTreeSet<Reason>,
    last_action: Action,
}

/// Reasons that started and ended this tick.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct Changes {
    pub started: Vec<Reason>,
    pub ended: Vec<Reason>,
}

impl Default for Bookkeeping {
    fn default() -> Self {
        Self { report: SafetyReport::default(), active: BTreeSet::new(), last_action: Action::Pass }
    }
}

impl Bookkeeping {
    pub fn report(&self) -> &SafetyReport {
        &self.report
    }

    /// Counts one tick's verdict; returns the reasons whose episodes started
    /// and ended with it.
    pub fn record(&mut self, verdict: &Verdict) -> Changes {
        let r = &mut self.report;
        r.ticks += 1;
        match verdict.action {
            Action::Stop => r.stop_ticks += 1,
            Action::Slow => r.slow_ticks += 1,
            Action::Pass => {}
        }
        if verdict.action != self.last_action {
            match verdict.action {
                Action::Stop => r.stops += 1,
                Action::Slow => r.slowdowns += 1,
                Action::Pass => {}
            }
        }
        self.last_action = verdict.action;
        if let Some(d) = verdict.clearance_m {
            r.min_clearance_m = Some(r.min_clearance_m.map_or(d, |m| m.min(d)));
        }
        let now: BTreeSet<Reason> = verdict.reasons.iter().copied().collect();
        for reason in &now {
            *r.ticks_by_reason.entry(reason.name().to_string()).or_default() += 1;
        }
        let started: Vec<Reason> = now.difference(&self.active).copied().collect();
        for reason in &started {
            *r.interventions_by_reason.entry(reason.name().to_string()).or_default() += 1;
        }
        let ended = self.active.difference(&now).copied().collect();
        self.active = now;
        Changes { started, ended }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sheepdog_robot_io::types::VelocityCommand;

    fn verdict(action: Action, reasons: &[Reason], clearance_m: Option<f64>) -> Verdict {
        Verdict { command: VelocityCommand::default(), action, reasons: reasons.to_vec(), clearance_m }
    }

    #[test]
    fn counts_episodes_not_ticks() {
        use Reason::*;
        let mut b = Bookkeeping::default();
        let ticks = [
            verdict(Action::Pass, &[], None),
            verdict(Action::Slow, &[ObstacleSlow], Some(1.2)),
            verdict(Action::Slow, &[ObstacleSlow], Some(0.9)),
            verdict(Action::Stop, &[ObstacleStop], Some(0.3)),
            verdict(Action::Stop, &[ObstacleStop, LidarTimeout], Some(0.3)),
            verdict(Action::Stop, &[LidarTimeout], None),
            verdict(Action::Pass, &[], None),
            verdict(Action::Stop, &[LidarTimeout], None),
        ];
        let changes: Vec<Changes> = ticks.iter().map(|v| b.record(v)).collect();
        assert_eq!(changes[1].started, [ObstacleSlow]);
        assert_eq!(changes[3], Changes { started: vec![ObstacleStop], ended: vec![ObstacleSlow] });
        assert_eq!(changes[4].started, [LidarTimeout]);
        assert_eq!(changes[5].ended, [ObstacleStop]);
        let r = b.report();
        assert_eq!((r.stops, r.slowdowns, r.ticks, r.stop_ticks, r.slow_ticks), (2, 1, 8, 4, 2));
        let by = |m: &BTreeMap<String, u64>, k: &str| m.get(k).copied();
        assert_eq!(by(&r.interventions_by_reason, "lidar_timeout"), Some(2));
        assert_eq!(by(&r.interventions_by_reason, "obstacle_stop"), Some(1));
        assert_eq!(by(&r.interventions_by_reason, "obstacle_slow"), Some(1));
        assert_eq!(by(&r.ticks_by_reason, "lidar_timeout"), Some(3));
        assert_eq!(by(&r.ticks_by_reason, "obstacle_stop"), Some(2));
        assert_eq!(r.min_clearance_m, Some(0.3));
    }

    #[test]
    fn report_serialises_with_reason_names_as_keys() {
        let mut b = Bookkeeping::default();
        b.record(&verdict(Action::Stop, &[Reason::CameraTimeout], None));
        let json = serde_json::to_value(b.report()).unwrap();
        assert_eq!(json["stops"], 1);
        assert_eq!(json["interventions_by_reason"]["camera_timeout"], 1);
        assert!(json["min_clearance_m"].is_null());
        let back: SafetyReport = serde_json::from_value(json).unwrap();
        assert_eq!(&back, b.report());
    }
}
