//! How standing groups answer the robot's voice cue: a group that hears it
//! (its nearest member within the audible range of the robot) breaks up,
//! with probability `probability`, after a delay drawn in `delay_s`; its
//! members then walk off to separate goals. A group that declined may give
//! in to a later cue (a fresh draw), but hears one at most every
//! `rehear_s`: a cue repeated in a burst counts once.
//! About half of the cued groups dispersing within 10-30 s is what the
//! paper's field trial reports; both are configurable.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::laikago::in_range;

/// The cue response model (`[crowd.compliance]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ComplianceConfig {
    /// A group hears the cue when its nearest member is this close to the robot, metres.
    pub audible_range_m: f64,
    /// Probability that a group that hears the cue disperses.
    pub probability: f64,
    /// Seconds from the cue to the dispersal, drawn uniformly in `[lo, hi]`.
    pub delay_s: [f64; 2],
    /// A group hears at most one cue in this many seconds.
    pub rehear_s: f64,
}

impl Default for ComplianceConfig {
    fn default() -> Self {
        Self { audible_range_m: 6.0, probability: 0.5, delay_s: [10.0, 30.0], rehear_s: 10.0 }
    }
}

impl ComplianceConfig {
    pub fn validate(&self) -> Result<(), String> {
        in_range("crowd.compliance.audible_range_m", self.audible_range_m, 0.0, 1000.0)?;
        in_range("crowd.compliance.probability", self.probability, 0.0, 1.0)?;
        in_range("crowd.compliance.rehear_s", self.rehear_s, 0.0, 1e6)?;
        super::peds::check_range("crowd.compliance.delay_s", self.delay_s, 1e6)
    }
}

/// A group's answer to the cues it heard in its current standing episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CueResponse {
    /// When the group first heard the cue, seconds.
    pub heard_at_s: f64,
    /// When it last heard one, seconds.
    pub last_heard_s: f64,
    /// How many cues it heard.
    pub cues_heard: u32,
    /// Whether it will disperse.
    pub complies: bool,
    /// When it disperses (if it complies and is still standing then), seconds.
    pub disperse_at_s: f64,
}

/// The answer of a group hearing the cue at `t`, given its answer so far:
/// `None` when it does not hear this one (too soon after the last). Both
/// draws are always made for a cue heard, so the stream advances the same
/// whatever is decided.
pub fn answer(cfg: &ComplianceConfig, t: f64, before: Option<CueResponse>, rng: &mut ChaCha8Rng) -> Option<CueResponse> {
    if before.is_some_and(|b| t - b.last_heard_s < cfg.rehear_s) {
        return None;
    }
    let u: f64 = rng.gen();
    let delay = super::peds::rand_range(rng, cfg.delay_s);
    let fresh = CueResponse { heard_at_s: t, last_heard_s: t, cues_heard: 1, complies: u < cfg.probability, disperse_at_s: t + delay };
    Some(match before {
        None => fresh,
        // Already leaving: the earlier decision stands.
        Some(b) if b.complies => CueResponse { last_heard_s: t, cues_heard: b.cues_heard + 1, ..b },
        Some(b) => CueResponse { heard_at_s: b.heard_at_s, cues_heard: b.cues_heard + 1, ..fresh },
    })
}
