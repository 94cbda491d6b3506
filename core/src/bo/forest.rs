//! A regression random forest in the style of SMAC's (pyrfr `binary_rss_forest`, as configured by
//! SMAC 1.x's HPO facade), used as the BO surrogate.
//!
//! Faithful to pyrfr/SMAC:
//! - `n_trees` trees (10), each grown on a bootstrap sample of n points drawn with replacement;
//!   all features are candidates at every split (`ratio_features` 1.0), in a freshly shuffled order
//!   per node so that equal-loss ties go to a random feature; a split must strictly beat the best
//!   so far.
//! - A node is split iff it has ≥ `min_samples_split` (2) points, depth < `max_depth` (2^20) and
//!   is not pure (some |y − y₀| > `eps_purity` = 1e-8). Splits minimise the residual sum of squares
//!   (= maximise variance reduction).
//! - Categorical features use subset splits: the node's categories sorted by mean response, best
//!   prefix chosen (optimal for RSS: Fisher 1958; Breiman et al. 1984, CART); categories absent from the node are
//!   sent left or right by a fair coin, as pyrfr does, so trees disagree on unseen values.
//! - Inactive values (NaN) are imputed as SMAC does: numeric → −1, categorical with k choices → k
//!   (an extra category).
//! - Prediction (SMAC `RandomForestWithInstances._predict`): with `log_y` (the HPO facade's
//!   setting; y are log costs) each tree's leaf value is ln(mean(exp(leaf responses)) + 1e-10), and
//!   the forest returns the mean and the *population* variance (numpy `var`) of the tree values;
//!   without `log_y` pyrfr's `predict_mean_var` returns the leaf-mean average and the *sample*
//!   variance across trees (`compute_law_of_total_variance = False`). The variance is floored at
//!   1e-10 (SMAC `VERY_SMALL_NUMBER`).
//!
//! Our choices where pyrfr differs or is silent:
//! - Continuous thresholds default to the midpoint between adjacent distinct values
//!   ([`SplitThreshold::Midpoint`]); pyrfr draws uniformly between them, available as
//!   [`SplitThreshold::Uniform`] (it spreads the forest's uncertainty across gaps in the data).
//! - `min_samples_leaf` restricts the split search (pyrfr instead turns a node whose best split
//!   violates it into a leaf). Irrelevant at the default of 1.
//! - Optional within-leaf variance (law of total variance), off by default as in SMAC.
//! - Every `fit` reseeds from the options' seed (tree t uses stream t of it), so a forest depends
//!   only on (seed, data): a resumed run rebuilds exactly the same surrogate.

use super::{Rows, Surrogate};
use crate::rng::{stream, Rng};
use crate::{Error, Result};
use rand::seq::SliceRandom;
use rand::Rng as _;

/// SMAC's `VERY_SMALL_NUMBER`: the leaf log-mean offset and the variance floor.
pub const VERY_SMALL_NUMBER: f64 = 1e-10;

/// Categorical features may have at most this many choices (plus the imputed one) because split
/// sets are 128-bit masks (pyrfr's limit is the same).
pub const MAX_CATEGORIES: usize = 127;

const CONTEXT: &str = "random forest";

/// How a column is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// A numeric value (normally in [0, 1]); NaN = inactive, imputed as −1.
    Continuous,
    /// A choice index in {0, …, choices − 1} (ConfigSpace's vector encoding); NaN = inactive,
    /// imputed as the extra category `choices`.
    Categorical { choices: usize },
}

impl FeatureKind {
    fn impute_value(self) -> f64 {
        match self {
            FeatureKind::Continuous => -1.0,
            FeatureKind::Categorical { choices } => choices as f64,
        }
    }
}

/// Where a continuous split puts its threshold between adjacent distinct values a < b.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SplitThreshold {
    /// (a + b)/2.
    Midpoint,
    /// a + u·(b − a), u ~ U[0, 1) (pyrfr).
    Uniform,
}

/// Forest settings; `Default` is SMAC 1.x's HPO facade.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ForestOptions {
    pub n_trees: usize,
    pub bootstrap: bool,
    /// Fraction of features tried per split; > 1 or 1 = all (SMAC: `max(1, ⌊d·ratio⌋)`).
    pub ratio_features: f64,
    pub min_samples_split: usize,
    pub min_samples_leaf: usize,
    pub max_depth: usize,
    pub eps_purity: f64,
    /// Responses are log costs; average leaves in cost space (see module docs).
    pub log_y: bool,
    pub threshold: SplitThreshold,
    /// Add the mean within-leaf variance to the across-tree variance.
    pub within_leaf_variance: bool,
    pub var_floor: f64,
    pub seed: u64,
}

impl Default for ForestOptions {
    fn default() -> Self {
        ForestOptions {
            n_trees: 10,
            bootstrap: true,
            ratio_features: 1.0,
            min_samples_split: 2,
            min_samples_leaf: 1,
            max_depth: 1 << 20,
            eps_purity: 1e-8,
            log_y: true,
            threshold: SplitThreshold::Midpoint,
            within_leaf_variance: false,
            var_floor: VERY_SMALL_NUMBER,
            seed: 0,
        }
    }
}

/// Flag in `Node::feature` marking a categorical (subset) split.
const CATEGORICAL: u32 = 1 << 31;

/// One node. A leaf is *absorbing* (threshold +∞ on feature 0, child = itself), so a row can take
/// a fixed number of steps — the tree's depth — with no branch on whether it has arrived.
#[derive(Clone, Copy, Debug)]
struct Node {
    /// Categorical split: the categories that go left.
    mask: u128,
    /// Continuous split: go left iff value ≤ threshold.
    threshold: f64,
    /// The split's feature, `| CATEGORICAL` for a subset split.
    feature: u32,
    /// The left child's index; the right child is the next node.
    child: u32,
}

impl Node {
    fn leaf(index: usize) -> Self {
        Node {
            mask: 0,
            threshold: f64::INFINITY,
            feature: 0,
            child: index as u32,
        }
    }

    /// One step from this node for the imputed row (finite values) starting at `rows[offset]`.
    #[inline(always)]
    fn step(&self, rows: &[f64], offset: usize) -> usize {
        let v = rows[offset + (self.feature & !CATEGORICAL) as usize];
        let categorical = self.feature & CATEGORICAL != 0;
        let cat_left = (self.mask >> ((v as u32) & 127)) & 1 == 1;
        let num_left = v <= self.threshold;
        // Selected without branching on the (unpredictable) direction.
        let go_left = (categorical & cat_left) | (!categorical & num_left);
        self.child as usize + usize::from(!go_left)
    }
}

#[derive(Clone, Debug)]
struct Tree {
    nodes: Vec<Node>,
    /// Per node (meaningful at leaves): (prediction, sample variance of the leaf's responses).
    values: Vec<(f64, f64)>,
    /// Longest root-to-leaf path, in steps.
    depth: usize,
}

/// Rows pushed through a tree together: independent traversals overlap in the pipeline, where
/// one alone waits on each node load.
const BLOCK: usize = 8;

impl Tree {
    /// Leaf values for up to `BLOCK` imputed rows stored row-major in `rows` (width `d`).
    #[inline]
    fn leaves(&self, rows: &[f64], d: usize, out: &mut [(f64, f64)]) {
        let nb = out.len();
        let mut idx = [0usize; BLOCK];
        if nb == BLOCK {
            // Constant trip count: the lanes unroll and stay in registers.
            for _ in 0..self.depth {
                for (b, i) in idx.iter_mut().enumerate() {
                    *i = self.nodes[*i].step(rows, b * d);
                }
            }
        } else {
            for _ in 0..self.depth {
                for (b, i) in idx[..nb].iter_mut().enumerate() {
                    *i = self.nodes[*i].step(rows, b * d);
                }
            }
        }
        for (o, &i) in out.iter_mut().zip(&idx[..nb]) {
            *o = self.values[i];
        }
    }
}

/// The random-forest surrogate. Construct with the column kinds, then [`Surrogate::fit`].
#[derive(Clone, Debug)]
pub struct RandomForest {
    kinds: Vec<FeatureKind>,
    impute: Vec<f64>,
    options: ForestOptions,
    trees: Vec<Tree>,
}

impl RandomForest {
    pub fn new(kinds: Vec<FeatureKind>, options: ForestOptions) -> Result<Self> {
        if kinds.is_empty() {
            return Err(Error::invalid(CONTEXT, "features", "no feature columns"));
        }
        for (i, k) in kinds.iter().enumerate() {
            if let FeatureKind::Categorical { choices } = *k {
                if choices == 0 || choices > MAX_CATEGORIES {
                    return Err(Error::invalid(
                        CONTEXT,
                        format!("feature {i}"),
                        format!("categorical with {choices} choices; need 1..={MAX_CATEGORIES}"),
                    ));
                }
            }
        }
        let o = &options;
        let bad = |field: &str, message: &str| Err(Error::invalid(CONTEXT, field, message));
        if o.n_trees == 0 {
            return bad("n_trees", "must be at least 1");
        }
        if o.min_samples_leaf == 0 {
            return bad("min_samples_leaf", "must be at least 1");
        }
        if o.max_depth == 0 {
            return bad("max_depth", "must be at least 1");
        }
        if o.ratio_features.is_nan() || o.ratio_features <= 0.0 {
            return bad("ratio_features", "must be positive");
        }
        if [o.eps_purity, o.var_floor]
            .iter()
            .any(|v| v.is_nan() || *v < 0.0)
        {
            return bad("eps_purity/var_floor", "must be non-negative numbers");
        }
        let impute = kinds.iter().map(|k| k.impute_value()).collect();
        Ok(RandomForest {
            kinds,
            impute,
            options,
            trees: Vec::new(),
        })
    }

    pub fn kinds(&self) -> &[FeatureKind] {
        &self.kinds
    }

    pub fn options(&self) -> &ForestOptions {
        &self.options
    }

    pub fn is_fitted(&self) -> bool {
        !self.trees.is_empty()
    }

    fn max_features(&self) -> usize {
        let d = self.kinds.len();
        if self.options.ratio_features >= 1.0 {
            d
        } else {
            ((d as f64 * self.options.ratio_features) as usize).clamp(1, d)
        }
    }

    /// Checks a row's width and values and writes it, inactive values imputed, into `out`;
    /// `what` names the matrix in messages.
    fn impute_row(&self, what: &str, i: usize, row: &[f64], out: &mut [f64]) -> Result<()> {
        if row.len() != self.kinds.len() {
            return Err(Error::invalid(
                CONTEXT,
                format!("{what} row {i}"),
                format!("has {} columns, expected {}", row.len(), self.kinds.len()),
            ));
        }
        for (j, ((&v, kind), o)) in row.iter().zip(&self.kinds).zip(out.iter_mut()).enumerate() {
            let ok = match *kind {
                _ if v.is_nan() => true,
                FeatureKind::Continuous => v.is_finite(),
                FeatureKind::Categorical { choices } => {
                    // (the cast check avoids a libm `trunc` call per value)
                    v >= 0.0 && v < choices as f64 && f64::from(v as u32) == v
                }
            };
            if !ok {
                return Err(Error::invalid(
                    CONTEXT,
                    format!("{what} row {i}, column {j}"),
                    format!("value {v} is not valid for {kind:?} (NaN marks inactive)"),
                ));
            }
            *o = if v.is_nan() { self.impute[j] } else { v };
        }
        Ok(())
    }

    /// Mean and variance from per-tree values (see module docs for the conventions).
    fn combine(&self, values: &[(f64, f64)]) -> (f64, f64) {
        let t = values.len() as f64;
        let mean = values.iter().map(|v| v.0).sum::<f64>() / t;
        let ss = values.iter().map(|v| (v.0 - mean).powi(2)).sum::<f64>();
        let ddof = if self.options.log_y { 0.0 } else { 1.0 };
        let mut var = if t > ddof { ss / (t - ddof) } else { 0.0 };
        if self.options.within_leaf_variance {
            var += values.iter().map(|v| v.1).sum::<f64>() / t;
        }
        if var.is_nan() || var < self.options.var_floor {
            var = self.options.var_floor;
        }
        (mean, var)
    }
}

impl Surrogate for RandomForest {
    fn fit(&mut self, x: Rows<'_>, y: &[f64]) -> Result<()> {
        let n = x.len();
        if n == 0 {
            return Err(Error::invalid(CONTEXT, "x", "no training rows"));
        }
        if y.len() != n {
            return Err(Error::invalid(
                CONTEXT,
                "y",
                format!("{} responses for {n} rows", y.len()),
            ));
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                CONTEXT,
                format!("y[{i}]"),
                format!(
                    "response {} is not finite; impute failed trials first",
                    y[i]
                ),
            ));
        }
        let d = self.kinds.len();
        // Column-major, imputed copy: the split search scans one feature at a time.
        let mut cols = vec![0.0; d * n];
        let mut buf = vec![0.0; d];
        for i in 0..n {
            self.impute_row("x", i, x.row(i), &mut buf)?;
            for (j, &v) in buf.iter().enumerate() {
                cols[j * n + i] = v;
            }
        }
        let mut builder =
            Builder::new(&cols, n, y, &self.kinds, &self.options, self.max_features());
        let mut trees = Vec::with_capacity(self.options.n_trees);
        for t in 0..self.options.n_trees {
            let mut rng = stream(self.options.seed, t as u64);
            let sample: Vec<u32> = if self.options.bootstrap {
                (0..n).map(|_| rng.random_range(0..n as u32)).collect()
            } else {
                (0..n as u32).collect()
            };
            trees.push(builder.build(&sample, &mut rng));
        }
        self.trees = trees;
        Ok(())
    }

    fn predict(&self, x: Rows<'_>) -> Result<(Vec<f64>, Vec<f64>)> {
        if self.trees.is_empty() {
            return Err(Error::invalid(
                CONTEXT,
                "predict",
                "the forest is not fitted",
            ));
        }
        let d = self.kinds.len();
        let n_trees = self.trees.len();
        let mut means = Vec::with_capacity(x.len());
        let mut vars = Vec::with_capacity(x.len());
        let mut rows = vec![0.0; BLOCK * d];
        // values[b * n_trees + t]: tree t's leaf for row b of the block.
        let mut values = vec![(0.0, 0.0); BLOCK * n_trees];
        let mut per_tree = [(0.0, 0.0); BLOCK];
        for start in (0..x.len()).step_by(BLOCK) {
            let nb = BLOCK.min(x.len() - start);
            for b in 0..nb {
                let i = start + b;
                self.impute_row("x", i, x.row(i), &mut rows[b * d..(b + 1) * d])?;
            }
            for (t, tree) in self.trees.iter().enumerate() {
                tree.leaves(&rows[..nb * d], d, &mut per_tree[..nb]);
                for (b, v) in per_tree[..nb].iter().enumerate() {
                    values[b * n_trees + t] = *v;
                }
            }
            for b in 0..nb {
                let (m, v) = self.combine(&values[b * n_trees..(b + 1) * n_trees]);
                means.push(m);
                vars.push(v);
            }
        }
        Ok((means, vars))
    }
}

/// The best split found for one node.
#[derive(Clone, Copy, Debug)]
struct Split {
    gain: f64,
    feature: usize,
    rule: Rule,
}

#[derive(Clone, Copy, Debug)]
enum Rule {
    /// Between adjacent distinct values lo < hi.
    Continuous { lo: f64, hi: f64 },
    /// `left` ⊆ `present` go left; categories not in `present` are assigned at random.
    Categorical {
        left: u128,
        present: u128,
        n_categories: usize,
    },
}

/// Grows trees over one data set. Per tree, the bootstrap sample's m draws are *slots* 0..m;
/// `orders[f]` lists the slots sorted by continuous feature f, and every node owns the same range
/// `start..end` of `slots` and of each `orders[f]` (kept so by stable partitioning), so the split
/// search never sorts after the tree's root (the classic presorting scheme).
struct Builder<'a> {
    cols: &'a [f64],
    n: usize,
    y: &'a [f64],
    kinds: &'a [FeatureKind],
    options: &'a ForestOptions,
    max_features: usize,
    features: Vec<usize>,
    /// Slot-major copy of the features: `xs[f * m + slot]`.
    xs: Vec<f64>,
    ys: Vec<f64>,
    slots: Vec<u32>,
    orders: Vec<Vec<u32>>,
    goes_left: Vec<bool>,
    tmp: Vec<u32>,
    /// inv[k] = 1/k: the split scan multiplies instead of dividing.
    inv: Vec<f64>,
    cat_count: Vec<usize>,
    cat_sum: Vec<f64>,
    cat_order: Vec<usize>,
}

impl<'a> Builder<'a> {
    fn new(
        cols: &'a [f64],
        n: usize,
        y: &'a [f64],
        kinds: &'a [FeatureKind],
        options: &'a ForestOptions,
        max_features: usize,
    ) -> Self {
        Builder {
            cols,
            n,
            y,
            kinds,
            options,
            max_features,
            features: (0..kinds.len()).collect(),
            xs: Vec::new(),
            ys: Vec::new(),
            slots: Vec::new(),
            orders: vec![Vec::new(); kinds.len()],
            goes_left: Vec::new(),
            tmp: Vec::new(),
            inv: Vec::new(),
            cat_count: Vec::new(),
            cat_sum: Vec::new(),
            cat_order: Vec::new(),
        }
    }

    #[inline]
    fn x(&self, feature: usize, slot: u32) -> f64 {
        self.xs[feature * self.ys.len() + slot as usize]
    }

    fn build(&mut self, sample: &[u32], rng: &mut Rng) -> Tree {
        let m = sample.len();
        self.xs.clear();
        for f in 0..self.kinds.len() {
            let col = &self.cols[f * self.n..(f + 1) * self.n];
            self.xs.extend(sample.iter().map(|&p| col[p as usize]));
        }
        self.ys.clear();
        self.ys.extend(sample.iter().map(|&p| self.y[p as usize]));
        self.slots.clear();
        self.slots.extend(0..m as u32);
        if self.inv.len() <= m {
            self.inv = (0..=m).map(|k| 1.0 / k as f64).collect();
        }
        let mut orders = std::mem::take(&mut self.orders);
        for (f, order) in orders.iter_mut().enumerate() {
            order.clear();
            if self.kinds[f] == FeatureKind::Continuous {
                let xs = &self.xs[f * m..(f + 1) * m];
                order.extend(0..m as u32);
                // Stable: equal values keep slot order, so the tree is reproducible.
                order.sort_by(|&a, &b| xs[a as usize].total_cmp(&xs[b as usize]));
            }
        }
        self.orders = orders;

        let mut tree = Tree {
            nodes: vec![Node::leaf(0)],
            values: vec![(0.0, 0.0)],
            depth: 0,
        };
        // (node, start, end, depth); left child processed first.
        let mut stack = vec![(0usize, 0usize, m, 0usize)];
        while let Some((id, start, end, depth)) = stack.pop() {
            match self.best_split(start, end, depth, rng) {
                None => {
                    tree.values[id] = self.leaf(start, end);
                    tree.depth = tree.depth.max(depth);
                }
                Some(split) => {
                    let node = self.finish_split(split, rng);
                    let n_left = self.partition(start, end, &node);
                    let left = tree.nodes.len();
                    tree.nodes[id] = Node {
                        child: left as u32,
                        ..node
                    };
                    tree.nodes.push(Node::leaf(left));
                    tree.nodes.push(Node::leaf(left + 1));
                    tree.values.extend([(0.0, 0.0); 2]);
                    stack.push((left + 1, start + n_left, end, depth + 1));
                    stack.push((left, start, start + n_left, depth + 1));
                }
            }
        }
        tree
    }

    fn leaf(&self, start: usize, end: usize) -> (f64, f64) {
        let ys = self.slots[start..end].iter().map(|&s| self.ys[s as usize]);
        let n = (end - start) as f64;
        let mean = ys.clone().sum::<f64>() / n;
        let within_var = if end - start > 1 {
            ys.clone().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        let value = if self.options.log_y {
            // ln(mean(exp(y)) + 1e-10), by log-sum-exp so that no exp overflows.
            let max = ys.clone().fold(f64::NEG_INFINITY, f64::max);
            let ln_mean_exp = max + (ys.map(|v| (v - max).exp()).sum::<f64>() / n).ln();
            log_add_exp(ln_mean_exp, VERY_SMALL_NUMBER.ln())
        } else {
            mean
        };
        (value, within_var)
    }

    fn best_split(
        &mut self,
        start: usize,
        end: usize,
        depth: usize,
        rng: &mut Rng,
    ) -> Option<Split> {
        let o = self.options;
        if end - start < o.min_samples_split.max(2) || depth >= o.max_depth {
            return None;
        }
        let slots = &self.slots[start..end];
        let y0 = self.ys[slots[0] as usize];
        if slots
            .iter()
            .all(|&s| (self.ys[s as usize] - y0).abs() <= o.eps_purity)
        {
            return None;
        }
        // Responses are centred on the node mean: the gain formula then has no large cancelling
        // terms.
        let mean = slots.iter().map(|&s| self.ys[s as usize]).sum::<f64>() / (end - start) as f64;
        let total: f64 = slots.iter().map(|&s| self.ys[s as usize] - mean).sum();
        let mut features = std::mem::take(&mut self.features);
        features.shuffle(rng);
        let mut best: Option<Split> = None;
        for &f in &features[..self.max_features] {
            let found = match self.kinds[f] {
                FeatureKind::Continuous => self.split_continuous(f, start, end, mean, total),
                FeatureKind::Categorical { choices } => {
                    self.split_categorical(f, choices + 1, start, end, mean, total)
                }
            };
            if let Some(s) = found {
                if beats(best, s.gain) {
                    best = Some(s);
                }
            }
        }
        self.features = features;
        best
    }

    /// Variance reduction of a split with left sum `sl` of `nl` centred responses, out of `n` with
    /// centred total `total`, up to the node's constant S²/n: SL²/nL + SR²/nR
    /// (= RSS(parent) − RSS(children) + S²/n).
    #[inline]
    fn gain(&self, sl: f64, nl: usize, total: f64, n: usize) -> f64 {
        let sr = total - sl;
        sl * sl * self.inv[nl] + sr * sr * self.inv[n - nl]
    }

    fn split_continuous(
        &self,
        f: usize,
        start: usize,
        end: usize,
        mean: f64,
        total: f64,
    ) -> Option<Split> {
        let n = end - start;
        let min_leaf = self.options.min_samples_leaf;
        let order = &self.orders[f][start..end];
        let xs = &self.xs[f * self.ys.len()..(f + 1) * self.ys.len()];
        let mut best: Option<Split> = None;
        let mut sl = 0.0;
        let mut lo = xs[order[0] as usize];
        for i in 0..n - 1 {
            sl += self.ys[order[i] as usize] - mean;
            let hi = xs[order[i + 1] as usize];
            let nl = i + 1;
            if hi > lo && nl >= min_leaf && n - nl >= min_leaf {
                let gain = self.gain(sl, nl, total, n);
                if beats(best, gain) {
                    best = Some(Split {
                        gain,
                        feature: f,
                        rule: Rule::Continuous { lo, hi },
                    });
                }
            }
            lo = hi;
        }
        best
    }

    fn split_categorical(
        &mut self,
        f: usize,
        n_categories: usize,
        start: usize,
        end: usize,
        mean: f64,
        total: f64,
    ) -> Option<Split> {
        let n = end - start;
        let min_leaf = self.options.min_samples_leaf;
        let mut count = std::mem::take(&mut self.cat_count);
        let mut sum = std::mem::take(&mut self.cat_sum);
        let mut order = std::mem::take(&mut self.cat_order);
        count.clear();
        count.resize(n_categories, 0);
        sum.clear();
        sum.resize(n_categories, 0.0);
        for &s in &self.slots[start..end] {
            let c = self.x(f, s) as usize;
            count[c] += 1;
            sum[c] += self.ys[s as usize] - mean;
        }
        order.clear();
        order.extend((0..n_categories).filter(|&c| count[c] > 0));
        let mut best: Option<Split> = None;
        if order.len() >= 2 {
            // Stable sort by mean response: ties keep category order, so results reproduce.
            order.sort_by(|&a, &b| {
                (sum[a] / count[a] as f64).total_cmp(&(sum[b] / count[b] as f64))
            });
            let present = order.iter().fold(0u128, |m, &c| m | (1 << c));
            let (mut sl, mut nl, mut left) = (0.0, 0usize, 0u128);
            for &c in &order[..order.len() - 1] {
                sl += sum[c];
                nl += count[c];
                left |= 1 << c;
                if nl < min_leaf || n - nl < min_leaf {
                    continue;
                }
                let gain = self.gain(sl, nl, total, n);
                if beats(best, gain) {
                    best = Some(Split {
                        gain,
                        feature: f,
                        rule: Rule::Categorical {
                            left,
                            present,
                            n_categories,
                        },
                    });
                }
            }
        }
        self.cat_count = count;
        self.cat_sum = sum;
        self.cat_order = order;
        best
    }

    /// Turns the chosen split into a node, drawing its random parts (threshold position, sides
    /// of unseen categories) only now, so the search itself consumes no randomness.
    fn finish_split(&self, split: Split, rng: &mut Rng) -> Node {
        match split.rule {
            Rule::Continuous { lo, hi } => {
                let t = match self.options.threshold {
                    SplitThreshold::Midpoint => lo + 0.5 * (hi - lo),
                    SplitThreshold::Uniform => lo + rng.random::<f64>() * (hi - lo),
                };
                Node {
                    mask: 0,
                    // Rounding must not put `hi` on the left.
                    threshold: if t < hi { t } else { lo },
                    feature: split.feature as u32,
                    child: 0,
                }
            }
            Rule::Categorical {
                left,
                present,
                n_categories,
            } => {
                let mut mask = left;
                for c in 0..n_categories {
                    if present & (1 << c) == 0 && rng.random_bool(0.5) {
                        mask |= 1 << c;
                    }
                }
                Node {
                    mask,
                    threshold: 0.0,
                    feature: split.feature as u32 | CATEGORICAL,
                    child: 0,
                }
            }
        }
    }

    /// Stable-partitions the node's range of `slots` and of every `orders[f]` into the left
    /// child's slots then the right child's; returns the left count.
    fn partition(&mut self, start: usize, end: usize, node: &Node) -> usize {
        let m = self.ys.len();
        self.goes_left.resize(m, false);
        let f = (node.feature & !CATEGORICAL) as usize;
        let categorical = node.feature & CATEGORICAL != 0;
        let mut n_left = 0;
        for i in start..end {
            let s = self.slots[i];
            let v = self.x(f, s);
            let left = if categorical {
                (node.mask >> (v as u32)) & 1 == 1
            } else {
                v <= node.threshold
            };
            self.goes_left[s as usize] = left;
            n_left += usize::from(left);
        }
        let goes_left = &self.goes_left;
        let tmp = &mut self.tmp;
        tmp.resize(end - start, 0);
        // One pass: lefts fill tmp from the front, rights from n_left on, both in order.
        let mut stable = |list: &mut [u32]| {
            let (mut l, mut r) = (0, n_left);
            for &s in list.iter() {
                let g = goes_left[s as usize];
                tmp[if g { l } else { r }] = s;
                l += usize::from(g);
                r += usize::from(!g);
            }
            list.copy_from_slice(&tmp[..list.len()]);
        };
        stable(&mut self.slots[start..end]);
        for order in &mut self.orders {
            if !order.is_empty() {
                stable(&mut order[start..end]);
            }
        }
        n_left
    }
}

/// Whether a split with `gain` beats the best so far (strictly, as pyrfr: ties keep the first).
fn beats(best: Option<Split>, gain: f64) -> bool {
    match best {
        Some(b) => gain > b.gain,
        None => true,
    }
}

/// ln(eᵃ + eᵇ) without overflow.
fn log_add_exp(a: f64, b: f64) -> f64 {
    let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
    hi + (lo - hi).exp().ln_1p()
}

#[cfg(test)]
mod tests;
