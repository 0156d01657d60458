//! Maximum-weight assignment on a rectangular matrix (Kuhn-Munkres with
//! potentials, O(n^2 m) for n <= m): the tracker's step-two IoU matching and the
//! crowd graph's ID carry-over use it.
//!
//! Every row of the smaller side is assigned (a complete matching of size
//! `min(rows, cols)`); callers drop pairs whose weight is below their threshold.
//! With non-negative weights this is the maximum-weight matching outright.

/// A dense row-major matrix of weights.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightMatrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl WeightMatrix {
    /// A `rows x cols` matrix filled with `value`.
    pub fn filled(rows: usize, cols: usize, value: f64) -> Self {
        Self { rows, cols, data: vec![value; rows * cols] }
    }
    /// From row-major data; `None` if the length does not match.
    pub fn from_row_major(rows: usize, cols: usize, data: Vec<f64>) -> Option<Self> {
        (data.len() == rows * cols).then_some(Self { rows, cols, data })
    }
    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }
    pub fn set(&mut self, r: usize, c: usize, value: f64) {
        self.data[r * self.cols + c] = value;
    }
}

/// For every row, the column it is assigned to (`None` only when there are more
/// rows than columns). Maximises the total weight over complete matchings of the
/// smaller side. Non-finite weights are treated as lower than every finite one
/// (such pairs are taken only when nothing else is possible).
pub fn max_weight_assignment(w: &WeightMatrix) -> Vec<Option<usize>> {
    let (rows, cols) = (w.rows, w.cols);
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    let finite_min = w.data.iter().copied().filter(|x| x.is_finite()).fold(f64::INFINITY, f64::min);
    let finite_max = w.data.iter().copied().filter(|x| x.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if finite_min.is_finite() { (finite_min, finite_max) } else { (0.0, 0.0) };
    // Forbidden pairs cost more than any complete matching of allowed ones could gain.
    let forbidden = lo - (hi - lo + 1.0) * (rows.min(cols) as f64 + 1.0);
    let weight = |r: usize, c: usize| {
        let x = w.get(r, c);
        if x.is_finite() {
            x
        } else {
            forbidden
        }
    };
    // The algorithm wants n <= m: transpose if needed. Cost = -weight.
    let transpose = rows > cols;
    let (n, m) = if transpose { (cols, rows) } else { (rows, cols) };
    let cost = |i: usize, j: usize| if transpose { -weight(j, i) } else { -weight(i, j) };

    // 1-indexed potentials u (rows), v (cols); p[j] = row matched to column j.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0usize;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0usize;
            for j in 1..=m {
                if !used[j] {
                    let cur = cost(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        // Augment along the alternating path back to the virtual column 0.
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; rows];
    for (j, &row) in p.iter().enumerate().skip(1) {
        if row != 0 {
            let (i, jj) = (row - 1, j - 1);
            if transpose {
                out[jj] = Some(i);
            } else {
                out[i] = Some(jj);
            }
        }
    }
    out
}

/// Pairs `(row, col)` of the assignment whose weight is at least `min_weight`.
pub fn matched_pairs(w: &WeightMatrix, min_weight: f64) -> Vec<(usize, usize)> {
    max_weight_assignment(w)
        .into_iter()
        .enumerate()
        .filter_map(|(r, c)| c.map(|c| (r, c)))
        .filter(|&(r, c)| w.get(r, c) >= min_weight)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Best total over all complete matchings of the smaller side, by enumeration.
    fn brute_force(w: &WeightMatrix) -> f64 {
        fn rec(w: &WeightMatrix, r: usize, used: &mut Vec<bool>, t: bool) -> f64 {
            let (n, m) = if t { (w.cols, w.rows) } else { (w.rows, w.cols) };
            if r == n {
                return 0.0;
            }
            let mut best = f64::NEG_INFINITY;
            for c in 0..m {
                if !used[c] {
                    used[c] = true;
                    let x = if t { w.get(c, r) } else { w.get(r, c) };
                    best = best.max(x + rec(w, r + 1, used, t));
                    used[c] = false;
                }
            }
            best
        }
        let t = w.rows > w.cols;
        let m = if t { w.rows } else { w.cols };
        rec(w, 0, &mut vec![false; m], t)
    }

    fn total(w: &WeightMatrix, a: &[Option<usize>]) -> f64 {
        a.iter().enumerate().filter_map(|(r, c)| c.map(|c| w.get(r, c))).sum()
    }

    #[test]
    fn known_square_case() {
        // Greedy would take 9 first and end with 9 + 1 = 10; optimum is 8 + 7 = 15.
        let w = WeightMatrix::from_row_major(2, 2, vec![9.0, 8.0, 7.0, 1.0]).unwrap();
        assert_eq!(max_weight_assignment(&w), vec![Some(1), Some(0)]);
    }

    #[test]
    fn empty_and_rectangular() {
        assert!(max_weight_assignment(&WeightMatrix::filled(0, 3, 1.0)).is_empty());
        assert_eq!(max_weight_assignment(&WeightMatrix::filled(2, 0, 1.0)), vec![None, None]);
        // Three rows, one column: the heaviest row gets it.
        let w = WeightMatrix::from_row_major(3, 1, vec![0.2, 0.9, 0.5]).unwrap();
        assert_eq!(max_weight_assignment(&w), vec![None, Some(0), None]);
        assert_eq!(matched_pairs(&w, 0.95), vec![]);
        assert_eq!(matched_pairs(&w, 0.5), vec![(1, 0)]);
    }

    #[test]
    fn non_finite_weights_are_avoided() {
        let w = WeightMatrix::from_row_major(2, 2, vec![f64::NAN, 1.0, 0.5, f64::NEG_INFINITY]).unwrap();
        assert_eq!(max_weight_assignment(&w), vec![Some(1), Some(0)]);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]
        #[test]
        fn matches_brute_force(
            rows in 1usize..=6, cols in 1usize..=6,
            seed in prop::collection::vec(-50.0f64..100.0, 36),
            integral in any::<bool>(),
        ) {
            // Integral weights give many ties, real ones the general case.
            let data: Vec<f64> = seed[..rows * cols].iter().map(|&x| if integral { x.round() / 10.0 } else { x }).collect();
            let w = WeightMatrix::from_row_major(rows, cols, data).unwrap();
            let a = max_weight_assignment(&w);
            // A valid matching of size min(rows, cols)...
            let assigned: Vec<usize> = a.iter().flatten().copied().collect();
            prop_assert_eq!(assigned.len(), rows.min(cols));
            let mut sorted = assigned.clone();
            sorted.sort();
            sorted.dedup();
            prop_assert_eq!(sorted.len(), assigned.len());
            // ...as heavy as the best one.
            let best = brute_force(&w);
            prop_assert!((total(&w, &a) - best).abs() < 1e-9, "{} vs {}", total(&w, &a), best);
        }
    }
}
