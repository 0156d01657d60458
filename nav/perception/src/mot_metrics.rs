//! Multi-object tracking metrics against annotated ground truth, computed the
//! way the reference tools compute them so that figures compare with the
//! literature:
//! - CLEAR MOT (MOTA, MOTP, ID switches, recall, precision) as py-motmetrics'
//!   accumulator counts them: a ground-truth object keeps its previous
//!   hypothesis while their similarity passes the threshold; the rest are
//!   matched by a Hungarian assignment that first maximises the number of
//!   valid pairs, then their similarity; a match to another hypothesis than
//!   the object's last one is a switch.
//! - IDF1 (Ristani et al. 2016): one global assignment of ground-truth IDs to
//!   hypothesis IDs maximising the frames both share (IDTP).
//! - HOTA (Luiten et al. 2021) as TrackEval computes it: 19 localisation
//!   thresholds 0.05..0.95, per-frame matching weighted by the global
//!   alignment of the two IDs, DetA and AssA per threshold, averaged.
//!
//! The metrics run on any similarity in [0, 1]: boxes give their IoU (the
//! MOTChallenge convention, threshold 0.5), world positions a distance mapped
//! to a similarity ([`position_similarity`]).
//!
//! MOTChallenge ground truth marks regions it leaves out of scoring with
//! confidence 0; [`drop_ignored`] removes them and every hypothesis box that
//! matches one of them (as TrackEval's preprocessing does with distractors),
//! so a tracker is neither rewarded nor punished there.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::geometry::BoxXyxy;
use crate::hungarian::{max_weight_assignment, WeightMatrix};
use crate::{NavError, Vec2};

/// The MOTChallenge box-matching threshold (IoU).
pub const MOT_IOU_THRESHOLD: f64 = 0.5;

/// One annotated or tracked box of a MOTChallenge file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotRow {
    pub frame: i64,
    pub id: i64,
    pub box_px: BoxXyxy,
    /// Ground truth only: a region MOTChallenge leaves out of scoring (conf 0).
    pub ignored: bool,
}

/// Parses MOTChallenge text: `frame,id,left,top,width,height,conf,...` per
/// line (blank lines skipped); errors name the file and line.
pub fn parse_mot_challenge(text: &str, path: &Path) -> Result<Vec<MotRow>, NavError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let bad = |message: String| NavError::BadLine { path: path.to_path_buf(), line: i + 1, message };
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() < 6 {
            return Err(bad(format!("expected at least 6 comma-separated fields, found {}", fields.len())));
        }
        let num = |k: usize, what: &str| -> Result<f64, NavError> {
            let v: f64 = fields[k].parse().map_err(|_| bad(format!("{what} `{}` is not a number", fields[k])))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(bad(format!("{what} `{}` is not finite", fields[k])))
            }
        };
        let (frame, id) = (num(0, "frame")?, num(1, "id")?);
        let (left, top, width, height) = (num(2, "left")?, num(3, "top")?, num(4, "width")?, num(5, "height")?);
        if width < 0.0 || height < 0.0 {
            return Err(bad(format!("negative box size {width} x {height}")));
        }
        let conf = if fields.len() > 6 { num(6, "conf")? } else { 1.0 };
        rows.push(MotRow {
            frame: frame as i64,
            id: id as i64,
            box_px: BoxXyxy::new(left, top, left + width, top + height),
            ignored: conf == 0.0,
        });
    }
    Ok(rows)
}

/// Reads a MOTChallenge file (`gt.txt` or a tracker's output).
pub fn load_mot_challenge(path: &Path) -> Result<Vec<MotRow>, NavError> {
    let text = std::fs::read_to_string(path).map_err(|source| NavError::Io { path: path.to_path_buf(), source })?;
    parse_mot_challenge(&text, path)
}

/// Writes rows as MOTChallenge text (conf 1, world coordinates -1).
pub fn format_mot_challenge(rows: &[MotRow]) -> String {
    rows.iter()
        .map(|r| {
            let b = r.box_px;
            format!("{},{},{:.3},{:.3},{:.3},{:.3},1,-1,-1,-1\n", r.frame, r.id, b.x0, b.y0, b.width(), b.height())
        })
        .collect()
}

/// Removes the ignored ground-truth rows and every hypothesis row matched to
/// one of them in its frame (Hungarian on IoU, at least `iou_threshold`).
pub fn drop_ignored(gt: &[MotRow], hyp: &[MotRow], iou_threshold: f64) -> (Vec<MotRow>, Vec<MotRow>) {
    let mut ignored: HashMap<i64, Vec<BoxXyxy>> = HashMap::new();
    for r in gt.iter().filter(|r| r.ignored) {
        ignored.entry(r.frame).or_default().push(r.box_px);
    }
    let mut by_frame: BTreeMap<i64, Vec<&MotRow>> = BTreeMap::new();
    for r in hyp {
        by_frame.entry(r.frame).or_default().push(r);
    }
    let mut kept_hyp = Vec::with_capacity(hyp.len());
    for (frame, rows) in by_frame {
        let regions = ignored.get(&frame).map(Vec::as_slice).unwrap_or(&[]);
        let mut w = WeightMatrix::filled(rows.len(), regions.len(), f64::NEG_INFINITY);
        for (i, r) in rows.iter().enumerate() {
            for (j, g) in regions.iter().enumerate() {
                let iou = r.box_px.iou(g);
                if iou >= iou_threshold {
                    w.set(i, j, iou);
                }
            }
        }
        let assignment = max_weight_assignment(&w);
        for (i, r) in rows.iter().enumerate() {
            let matched = assignment.get(i).copied().flatten().is_some_and(|j| w.get(i, j).is_finite());
            if !matched {
                kept_hyp.push(**r);
            }
        }
    }
    (gt.iter().filter(|r| !r.ignored).copied().collect(), kept_hyp)
}

/// One frame to score: the ground-truth and hypothesis IDs present and their
/// similarity (rows ground truth, columns hypotheses, values in [0, 1]).
#[derive(Debug, Clone)]
pub struct ScoredFrame {
    pub gt_ids: Vec<i64>,
    pub hyp_ids: Vec<i64>,
    pub similarity: WeightMatrix,
}

/// Frames of boxes scored by IoU, over every frame that has a box on either side.
pub fn box_frames(gt: &[MotRow], hyp: &[MotRow]) -> Vec<ScoredFrame> {
    let mut frames: BTreeMap<i64, (Vec<&MotRow>, Vec<&MotRow>)> = BTreeMap::new();
    for r in gt {
        frames.entry(r.frame).or_default().0.push(r);
    }
    for r in hyp {
        frames.entry(r.frame).or_default().1.push(r);
    }
    frames
        .into_values()
        .map(|(g, h)| {
            let mut similarity = WeightMatrix::filled(g.len(), h.len(), 0.0);
            for (i, a) in g.iter().enumerate() {
                for (j, b) in h.iter().enumerate() {
                    similarity.set(i, j, a.box_px.iou(&b.box_px));
                }
            }
            ScoredFrame { gt_ids: g.iter().map(|r| r.id).collect(), hyp_ids: h.iter().map(|r| r.id).collect(), similarity }
        })
        .collect()
}

/// A world-position similarity: 1 at the same place, falling linearly to 0 at
/// twice `match_radius_m`, so that the threshold 0.5 accepts exactly the pairs
/// within `match_radius_m`.
pub fn position_similarity(a: Vec2, b: Vec2, match_radius_m: f64) -> f64 {
    (1.0 - (a - b).norm() / (2.0 * match_radius_m.max(1e-9))).max(0.0)
}

/// CLEAR MOT counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ClearMot {
    pub gt: usize,
    pub hyp: usize,
    /// Matched pairs, switches included (py-motmetrics' `num_detections`).
    pub matches: usize,
    pub misses: usize,
    pub false_positives: usize,
    pub id_switches: usize,
    /// Sum of (1 - similarity) over the matches.
    pub distance_sum: f64,
}

impl ClearMot {
    pub fn mota(&self) -> f64 {
        1.0 - (self.misses + self.false_positives + self.id_switches) as f64 / self.gt.max(1) as f64
    }
    /// Mean (1 - similarity) of the matches (py-motmetrics' MOTP for IoU).
    pub fn motp(&self) -> f64 {
        self.distance_sum / self.matches.max(1) as f64
    }
    pub fn recall(&self) -> f64 {
        self.matches as f64 / self.gt.max(1) as f64
    }
    pub fn precision(&self) -> f64 {
        self.matches as f64 / (self.matches + self.false_positives).max(1) as f64
    }
}

/// Whether a pair counts as matched: the distance 1 - s within 1 - threshold,
/// compared as py-motmetrics compares it.
fn valid(similarity: f64, threshold: f64) -> bool {
    1.0 - similarity <= 1.0 - threshold
}

/// CLEAR MOT over frames in order, with the pair threshold `threshold`.
pub fn clear_mot(frames: &[ScoredFrame], threshold: f64) -> ClearMot {
    let mut last: HashMap<i64, i64> = HashMap::new();
    let mut c = ClearMot::default();
    for f in frames {
        let (n, m) = (f.gt_ids.len(), f.hyp_ids.len());
        c.gt += n;
        c.hyp += m;
        let (mut gt_used, mut hyp_used) = (vec![false; n], vec![false; m]);
        // Continue established correspondences first.
        for i in 0..n {
            let Some(&prev) = last.get(&f.gt_ids[i]) else { continue };
            let Some(j) = (0..m).find(|&j| !hyp_used[j] && f.hyp_ids[j] == prev) else { continue };
            if valid(f.similarity.get(i, j), threshold) {
                gt_used[i] = true;
                hyp_used[j] = true;
                c.matches += 1;
                c.distance_sum += 1.0 - f.similarity.get(i, j);
            }
        }
        // The rest: most valid pairs first, then the smallest distance.
        let bonus = (n.min(m) + 2) as f64;
        let mut w = WeightMatrix::filled(n, m, f64::NEG_INFINITY);
        for i in (0..n).filter(|&i| !gt_used[i]) {
            for j in (0..m).filter(|&j| !hyp_used[j]) {
                let s = f.similarity.get(i, j);
                if valid(s, threshold) {
                    w.set(i, j, bonus + s);
                }
            }
        }
        for (i, j) in max_weight_assignment(&w).into_iter().enumerate().filter_map(|(i, j)| j.map(|j| (i, j))) {
            if !w.get(i, j).is_finite() {
                continue;
            }
            let (g, h) = (f.gt_ids[i], f.hyp_ids[j]);
            c.id_switches += usize::from(last.get(&g).is_some_and(|&p| p != h));
            last.insert(g, h);
            gt_used[i] = true;
            hyp_used[j] = true;
            c.matches += 1;
            c.distance_sum += 1.0 - f.similarity.get(i, j);
        }
        c.misses += gt_used.iter().filter(|u| !**u).count();
        c.false_positives += hyp_used.iter().filter(|u| !**u).count();
    }
    c
}

/// Identity scores (IDF1 and its parts).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    pub idtp: usize,
    pub idfp: usize,
    pub idfn: usize,
}

impl Identity {
    pub fn idf1(&self) -> f64 {
        2.0 * self.idtp as f64 / (2 * self.idtp + self.idfp + self.idfn).max(1) as f64
    }
    pub fn idp(&self) -> f64 {
        self.idtp as f64 / (self.idtp + self.idfp).max(1) as f64
    }
    pub fn idr(&self) -> f64 {
        self.idtp as f64 / (self.idtp + self.idfn).max(1) as f64
    }
}

/// Dense indices for IDs in order of first appearance.
fn index_ids(frames: &[ScoredFrame], gt: bool) -> HashMap<i64, usize> {
    let mut index = HashMap::new();
    for f in frames {
        for &id in if gt { &f.gt_ids } else { &f.hyp_ids } {
            let next = index.len();
            index.entry(id).or_insert(next);
        }
    }
    index
}

/// IDF1: the one-to-one ID assignment that maximises the frames in which the
/// assigned pair is matched (similarity at least `threshold`).
pub fn identity(frames: &[ScoredFrame], threshold: f64) -> Identity {
    let (gi, hi) = (index_ids(frames, true), index_ids(frames, false));
    let mut shared = WeightMatrix::filled(gi.len(), hi.len(), 0.0);
    let (mut n_gt, mut n_hyp) = (0usize, 0usize);
    for f in frames {
        n_gt += f.gt_ids.len();
        n_hyp += f.hyp_ids.len();
        for (i, g) in f.gt_ids.iter().enumerate() {
            for (j, h) in f.hyp_ids.iter().enumerate() {
                if valid(f.similarity.get(i, j), threshold) {
                    let (r, c) = (gi[g], hi[h]);
                    shared.set(r, c, shared.get(r, c) + 1.0);
                }
            }
        }
    }
    let idtp: f64 = max_weight_assignment(&shared).into_iter().enumerate().filter_map(|(r, c)| c.map(|c| shared.get(r, c))).sum();
    let idtp = idtp.round() as usize;
    Identity { idtp, idfp: n_hyp - idtp, idfn: n_gt - idtp }
}

/// HOTA and its detection and association parts, averaged over the thresholds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Hota {
    pub hota: f64,
    pub deta: f64,
    pub assa: f64,
    pub loca: f64,
}

/// TrackEval's localisation thresholds: 0.05, 0.10, ..., 0.95.
pub fn hota_thresholds() -> Vec<f64> {
    (1..=19).map(|k| 0.05 * k as f64).collect()
}

/// HOTA as TrackEval computes it.
pub fn hota(frames: &[ScoredFrame]) -> Hota {
    let (gi, hi) = (index_ids(frames, true), index_ids(frames, false));
    let (ng, nh) = (gi.len(), hi.len());
    let eps = f64::EPSILON;
    // Global alignment of every pair of IDs, from similarity-weighted co-occurrence.
    let mut potential = vec![0.0f64; ng * nh];
    let (mut gt_count, mut hyp_count) = (vec![0.0f64; ng], vec![0.0f64; nh]);
    for f in frames {
        let (n, m) = (f.gt_ids.len(), f.hyp_ids.len());
        let row_sum: Vec<f64> = (0..n).map(|i| (0..m).map(|j| f.similarity.get(i, j)).sum()).collect();
        let col_sum: Vec<f64> = (0..m).map(|j| (0..n).map(|i| f.similarity.get(i, j)).sum()).collect();
        for i in 0..n {
            for j in 0..m {
                let s = f.similarity.get(i, j);
                let denom = row_sum[i] + col_sum[j] - s;
                if denom > eps {
                    potential[gi[&f.gt_ids[i]] * nh + hi[&f.hyp_ids[j]]] += s / denom;
                }
            }
        }
        f.gt_ids.iter().for_each(|g| gt_count[gi[g]] += 1.0);
        f.hyp_ids.iter().for_each(|h| hyp_count[hi[h]] += 1.0);
    }
    let alignment: Vec<f64> = (0..ng * nh)
        .map(|k| {
            let (r, c) = (k / nh, k % nh);
            potential[k] / (gt_count[r] + hyp_count[c] - potential[k])
        })
        .collect();
    let alphas = hota_thresholds();
    let na = alphas.len();
    let (mut tp, mut fn_, mut fp, mut loc) = (vec![0.0f64; na], vec![0.0f64; na], vec![0.0f64; na], vec![0.0f64; na]);
    let mut matches: Vec<HashMap<(usize, usize), f64>> = vec![HashMap::new(); na];
    for f in frames {
        let (n, m) = (f.gt_ids.len(), f.hyp_ids.len());
        if n == 0 || m == 0 {
            for a in 0..na {
                fp[a] += m as f64;
                fn_[a] += n as f64;
            }
            continue;
        }
        let mut score = WeightMatrix::filled(n, m, 0.0);
        for i in 0..n {
            for j in 0..m {
                let k = gi[&f.gt_ids[i]] * nh + hi[&f.hyp_ids[j]];
                score.set(i, j, alignment[k] * f.similarity.get(i, j));
            }
        }
        let pairs: Vec<(usize, usize)> = max_weight_assignment(&score).into_iter().enumerate().filter_map(|(i, j)| j.map(|j| (i, j))).collect();
        for (a, &alpha) in alphas.iter().enumerate() {
            let mut k = 0usize;
            for &(i, j) in &pairs {
                let s = f.similarity.get(i, j);
                if s >= alpha - eps {
                    k += 1;
                    loc[a] += s;
                    *matches[a].entry((gi[&f.gt_ids[i]], hi[&f.hyp_ids[j]])).or_default() += 1.0;
                }
            }
            tp[a] += k as f64;
            fn_[a] += (n - k) as f64;
            fp[a] += (m - k) as f64;
        }
    }
    let mut out = Hota::default();
    for a in 0..na {
        let ass: f64 = matches[a]
            .iter()
            .map(|(&(r, c), &count)| count * count / (gt_count[r] + hyp_count[c] - count).max(1.0))
            .sum::<f64>()
            / tp[a].max(1.0);
        let det = tp[a] / (tp[a] + fn_[a] + fp[a]).max(1.0);
        out.hota += (det * ass).sqrt() / na as f64;
        out.deta += det / na as f64;
        out.assa += ass / na as f64;
        out.loca += loc[a].max(1e-10) / tp[a].max(1e-10) / na as f64;
    }
    out
}

/// The whole MOT evaluation of one sequence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotReport {
    pub mota: f64,
    pub motp: f64,
    pub idf1: f64,
    pub hota: f64,
    pub deta: f64,
    pub assa: f64,
    pub recall: f64,
    pub precision: f64,
    pub id_switches: usize,
    /// Frames with a box on either side.
    pub frames: usize,
    pub clear: ClearMot,
    pub identity: Identity,
}

/// Scores scored frames: CLEAR MOT and IDF1 at `threshold`, HOTA over its thresholds.
pub fn evaluate_frames(frames: &[ScoredFrame], threshold: f64) -> MotReport {
    let clear = clear_mot(frames, threshold);
    let identity = identity(frames, threshold);
    let h = hota(frames);
    MotReport {
        mota: clear.mota(),
        motp: clear.motp(),
        idf1: identity.idf1(),
        hota: h.hota,
        deta: h.deta,
        assa: h.assa,
        recall: clear.recall(),
        precision: clear.precision(),
        id_switches: clear.id_switches,
        frames: frames.len(),
        clear,
        identity,
    }
}

/// The MOTChallenge evaluation of tracker boxes: ignored regions dropped,
/// IoU 0.5. `frames` restricts both sides to these frame numbers (all when
/// `None`).
pub fn evaluate_boxes(gt: &[MotRow], hyp: &[MotRow], frames: Option<&BTreeSet<i64>>) -> MotReport {
    let keep = |r: &&MotRow| frames.is_none_or(|f| f.contains(&r.frame));
    let gt: Vec<MotRow> = gt.iter().filter(keep).copied().collect();
    let hyp: Vec<MotRow> = hyp.iter().filter(keep).copied().collect();
    let (gt, hyp) = drop_ignored(&gt, &hyp, MOT_IOU_THRESHOLD);
    evaluate_frames(&box_frames(&gt, &hyp), MOT_IOU_THRESHOLD)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(frame: i64, id: i64, x: f64) -> MotRow {
        MotRow { frame, id, box_px: BoxXyxy::new(x, 0.0, x + 10.0, 20.0), ignored: false }
    }

    #[test]
    fn perfect_tracking_scores_one() {
        let gt: Vec<MotRow> = (0..5).flat_map(|f| [row(f, 1, 0.0), row(f, 2, 50.0)]).collect();
        let hyp: Vec<MotRow> = gt.iter().map(|r| MotRow { id: r.id + 100, ..*r }).collect();
        let r = evaluate_boxes(&gt, &hyp, None);
        assert_eq!((r.mota, r.idf1, r.recall, r.precision, r.id_switches, r.frames), (1.0, 1.0, 1.0, 1.0, 0, 5));
        assert!((r.hota - 1.0).abs() < 1e-12 && (r.assa - 1.0).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn switch_miss_and_false_positive_by_hand() {
        // One person over 4 frames: hyp A for frames 0-1, hyp B for 2-3 (one
        // switch); frame 1 also has a far-away false positive; frame 3's box
        // is shifted by 5 px (IoU 1/3: a miss and a false positive).
        let gt: Vec<MotRow> = (0..4).map(|f| row(f, 1, 0.0)).collect();
        let hyp = vec![row(0, 10, 0.0), row(1, 10, 0.0), row(1, 99, 300.0), row(2, 20, 0.0), row(3, 20, 5.0)];
        let r = evaluate_boxes(&gt, &hyp, None);
        // Matches frames 0, 1, 2; misses 1; FP 2 (frame 1's and frame 3's); 1 switch.
        assert_eq!((r.clear.matches, r.clear.misses, r.clear.false_positives, r.id_switches), (3, 1, 2, 1));
        assert!((r.mota - (1.0 - 4.0 / 4.0)).abs() < 1e-12, "{r:?}");
        assert!((r.recall - 0.75).abs() < 1e-12 && (r.precision - 0.6).abs() < 1e-12);
        // IDF1: gt 1 assigned to hyp 10 (2 shared frames): 2*2 / (4 + 5).
        assert_eq!(r.identity, Identity { idtp: 2, idfp: 3, idfn: 2 });
        assert!((r.idf1 - 4.0 / 9.0).abs() < 1e-12);
    }

    #[test]
    fn hota_by_hand_on_one_split_track() {
        // One person over 4 frames, exact boxes: hyp A in frames 0-1, hyp B in
        // 2-3. Every threshold has TP 4, so DetA = 1; association per match:
        // A: 2 / (4 + 2 - 2) = 0.5, B likewise, so AssA = 0.5, HOTA = sqrt(0.5).
        let gt: Vec<MotRow> = (0..4).map(|f| row(f, 1, 0.0)).collect();
        let hyp = vec![row(0, 10, 0.0), row(1, 10, 0.0), row(2, 20, 0.0), row(3, 20, 0.0)];
        let r = evaluate_boxes(&gt, &hyp, None);
        assert!((r.deta - 1.0).abs() < 1e-12 && (r.assa - 0.5).abs() < 1e-12, "{r:?}");
        assert!((r.hota - 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn ignored_regions_remove_matching_hypotheses_only() {
        let mut far = row(0, 7, 200.0);
        far.ignored = true;
        let gt = vec![row(0, 1, 0.0), far];
        // A box on the ignored region, and one unmatched false positive.
        let hyp = vec![row(0, 10, 0.0), row(0, 11, 201.0), row(0, 12, 400.0)];
        let (g, h) = drop_ignored(&gt, &hyp, MOT_IOU_THRESHOLD);
        assert_eq!(g.len(), 1);
        assert_eq!(h.iter().map(|r| r.id).collect::<Vec<_>>(), vec![10, 12]);
        let r = evaluate_boxes(&gt, &hyp, None);
        assert_eq!((r.clear.matches, r.clear.false_positives, r.clear.misses), (1, 1, 0));
    }

    #[test]
    fn established_match_is_kept_over_a_better_newcomer() {
        // Frame 0: gt 1 with hyp 10. Frame 1: hyp 10 still overlaps (IoU 0.6),
        // hyp 20 overlaps exactly; the established pair continues, no switch.
        let gt = vec![row(0, 1, 0.0), row(1, 1, 0.0)];
        let shifted = MotRow { box_px: BoxXyxy::new(2.5, 0.0, 12.5, 20.0), ..row(1, 10, 0.0) };
        let hyp = vec![row(0, 10, 0.0), shifted, row(1, 20, 0.0)];
        let r = evaluate_boxes(&gt, &hyp, None);
        assert_eq!((r.clear.matches, r.id_switches, r.clear.false_positives), (2, 0, 1));
    }

    #[test]
    fn parse_reads_boxes_and_names_bad_lines() {
        let rows = parse_mot_challenge("0,9,499,158,31,75,1,-4.1,-7.3,0\n\n3,2,10,20,5,6,0,-1,-1,-1\n", Path::new("gt.txt")).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].box_px, BoxXyxy::new(499.0, 158.0, 530.0, 233.0));
        assert!(!rows[0].ignored && rows[1].ignored);
        let back = parse_mot_challenge(&format_mot_challenge(&rows[..1]), Path::new("x")).unwrap();
        assert_eq!(back[0].box_px, rows[0].box_px);
        let err = parse_mot_challenge("0,1,2,3,4,5\n1,2,x,3,4,5\n", Path::new("gt.txt")).unwrap_err().to_string();
        assert!(err.contains("gt.txt:2") && err.contains("left"), "{err}");
        let err = parse_mot_challenge("0,1,2\n", Path::new("t.txt")).unwrap_err().to_string();
        assert!(err.contains("t.txt:1"), "{err}");
    }

    #[test]
    fn position_similarity_threshold_is_the_radius() {
        let (a, b) = (Vec2::new(0.0, 0.0), Vec2::new(0.6, 0.8));
        assert!((position_similarity(a, b, 1.0) - 0.5).abs() < 1e-12);
        assert!(valid(position_similarity(a, b, 1.0), 0.5));
        assert!(!valid(position_similarity(a, Vec2::new(0.0, 1.01), 1.0), 0.5));
        assert_eq!(position_similarity(a, Vec2::new(5.0, 0.0), 1.0), 0.0);
    }
}
