//! Yolo-FastestV2 (ShuffleNetV2 backbone, two anchor-based heads at strides
//! 16 and 32) as imported from ONNX: the network comes from the importer;
//! this file holds its output decode. Per cell row of the `[cells, 95]`
//! output: 12 box values (4 per anchor, sigmoid applied in the graph), 3
//! objectness values, 80 class probabilities (softmax in the graph).

/// Anchors (w, h) in input pixels for strides 16 and 32.
pub const ANCHORS: [[(f32, f32); 3]; 2] = [
    [(12.64, 19.39), (37.88, 51.48), (55.71, 138.31)],
    [(126.91, 78.23), (131.57, 214.55), (279.92, 258.87)],
];
pub const STRIDES: [usize; 2] = [16, 32];
pub const NUM_ANCHORS: usize = 3;

/// One decoded candidate: class, objectness x class score, xyxy in input pixels.
pub type Candidate = (usize, f32, [f32; 4]);

/// Candidates of image `b` of a batch of `batch` from the raw output
/// (levels stacked level-major, each level batch-major, as the graph's
/// final concatenations lay them out). A candidate needs objectness above
/// `obj_threshold` and its best class score above `cls_threshold`.
pub fn decode(raw: &[f32], input_size: usize, batch: usize, b: usize, nc: usize, obj_threshold: f32, cls_threshold: f32) -> Vec<Candidate> {
    let row_len = 4 * NUM_ANCHORS + NUM_ANCHORS + nc;
    let mut out = Vec::new();
    let mut level_base = 0;
    for (level, &stride) in STRIDES.iter().enumerate() {
        let g = input_size / stride;
        let cells = g * g;
        for cell in 0..cells {
            let row = &raw[(level_base + b * cells + cell) * row_len..][..row_len];
            let (gy, gx) = ((cell / g) as f32, (cell % g) as f32);
            let cls = &row[4 * NUM_ANCHORS + NUM_ANCHORS..];
            let (best, best_score) = cls.iter().enumerate().fold((0, f32::NEG_INFINITY), |acc, (k, &s)| if s > acc.1 { (k, s) } else { acc });
            // Negated comparisons so that NaN scores are rejected too.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            if !(best_score > cls_threshold) {
                continue;
            }
            for j in 0..NUM_ANCHORS {
                let obj = row[4 * NUM_ANCHORS + j];
                #[allow(clippy::neg_cmp_op_on_partial_ord)]
                if !(obj > obj_threshold) {
                    continue;
                }
                let [bx, by, bw, bh] = [row[4 * j], row[4 * j + 1], row[4 * j + 2], row[4 * j + 3]];
                let s = stride as f32;
                let cx = (2.0 * bx - 0.5 + gx) * s;
                let cy = (2.0 * by - 0.5 + gy) * s;
                let w = (2.0 * bw).powi(2) * ANCHORS[level][j].0;
                let h = (2.0 * bh).powi(2) * ANCHORS[level][j].1;
                out.push((best, obj * best_score, [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]));
            }
        }
        level_base += batch * cells;
    }
    out
}
