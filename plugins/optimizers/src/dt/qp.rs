//! The QP of direct transcription's SQP iterations, built once per controller.

use super::*;

/// Why a QP could not be used.
pub(super) struct QpFailure(pub(super) String);

/// A solved QP (its step is in `QpWorkspace::w`): the largest multiplier of the dynamics and
/// state-bound rows, and the model's value gᵀw + ½wᵀPw.
pub(super) struct QpStep {
    pub(super) multiplier: f64,
    pub(super) model: f64,
}

/// The QP of every SQP iteration, built once per controller: its sparsity pattern is fixed
/// (dense stage and terminal blocks in P, dense A_t and B_t blocks and the bound rows in A), so
/// an iteration writes values in place and updates one Clarabel solver instead of setting up
/// a new one.
pub(super) struct QpWorkspace {
    pub(super) nvar: usize,
    pub(super) n_eq: usize,
    pub(super) n_state: usize,
    pub(super) p: CscMatrix<f64>,
    /// Position in `p.nzval` of each block entry (r ≤ c, blocks in order), then of the
    /// diagonal of each variable without a block; filled by `write_block`.
    pub(super) p_index: Vec<usize>,
    /// The number of block entries in `p_index`.
    pub(super) blocks_end: usize,
    pub(super) a: CscMatrix<f64>,
    /// Position in `a.nzval` of each constraint entry, in `solve_qp`'s order.
    pub(super) a_index: Vec<usize>,
    pub(super) q: Vec<f64>,
    pub(super) b: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
    pub(super) solver: Option<DefaultSolver<f64>>,
    pub(super) w: Vec<f64>,
    /// A k × k block and its Cholesky scratch (k ≤ n + m).
    pub(super) block: Vec<f64>,
    pub(super) factor: Vec<f64>,
}

/// `CscMatrix` of the distinct (row, col) entries in order, and each entry's position in its
/// `nzval` (the triplets carry their ordinal + 1, so no value is a structural zero).
pub(super) fn pattern(
    rows: usize,
    cols: usize,
    entries: &[(usize, usize)],
) -> (CscMatrix<f64>, Vec<usize>) {
    let (ri, ci): (Vec<usize>, Vec<usize>) = entries.iter().copied().unzip();
    let ordinals = (1..=entries.len()).map(|k| k as f64).collect();
    let mut m = CscMatrix::new_from_triplets(rows, cols, ri, ci, ordinals);
    let mut index = vec![0; entries.len()];
    for (at, v) in m.nzval.iter().enumerate() {
        index[*v as usize - 1] = at;
    }
    m.nzval.fill(0.0);
    (m, index)
}

impl QpWorkspace {
    pub(super) fn new(dims: Dims, h: usize, ocp: &Ocp) -> Self {
        let Dims { n, m, d } = dims;
        let nu = h * m;
        let nvar = nu + h * d;
        let iu = |t: usize, i: usize| t * m + i;
        let iz = |t: usize, j: usize| nu + (t - 1) * d + j;
        let mut p_entries = Vec::new();
        let mut push_block = |idx: &[usize]| {
            for a in 0..idx.len() {
                for b in a..idx.len() {
                    let (r, c) = (idx[a].min(idx[b]), idx[a].max(idx[b]));
                    p_entries.push((r, c));
                }
            }
        };
        for t in 0..h {
            let nx = if t == 0 { 0 } else { n };
            let idx: Vec<usize> = (0..nx)
                .map(|i| iz(t, i))
                .chain((0..m).map(|i| iu(t, i)))
                .collect();
            push_block(&idx);
        }
        let idx: Vec<usize> = (0..n).map(|i| iz(h, i)).collect();
        push_block(&idx);
        // The states n..d of a model state beyond the system's (history, lifting) have no cost
        // block: only the ridge.
        let mut covered = vec![false; nvar];
        for &(r, c) in &p_entries {
            if r == c {
                covered[r] = true;
            }
        }
        let blocks_end = p_entries.len();
        let extra: Vec<usize> = (0..nvar).filter(|&k| !covered[k]).collect();
        p_entries.extend(extra.iter().map(|&k| (k, k)));
        let (p, p_index) = pattern(nvar, nvar, &p_entries);

        let mut a_entries = Vec::new();
        let mut row = 0;
        for t in 0..h {
            for r in 0..d {
                a_entries.push((row, iz(t + 1, r)));
                if t > 0 {
                    a_entries.extend((0..d).map(|c| (row, iz(t, c))));
                }
                a_entries.extend((0..m).map(|c| (row, iu(t, c))));
                row += 1;
            }
        }
        let n_eq = row;
        if let Some(sb) = &ocp.state_bounds {
            for t in 1..=h {
                for (i, (lo, hi)) in sb.iter().enumerate() {
                    for finite in [hi.is_finite(), lo.is_finite()] {
                        if finite {
                            a_entries.push((row, iz(t, i)));
                            row += 1;
                        }
                    }
                }
            }
        }
        let n_state = row - n_eq;
        for t in 0..h {
            for i in 0..m {
                a_entries.push((row, iu(t, i)));
                a_entries.push((row + 1, iu(t, i)));
                row += 2;
            }
        }
        let (a, a_index) = pattern(row, nvar, &a_entries);
        let mut cones: Vec<SupportedConeT<f64>> = vec![ZeroConeT(n_eq)];
        if row > n_eq {
            cones.push(NonnegativeConeT(row - n_eq));
        }
        let k = n.max(d) + m;
        QpWorkspace {
            nvar,
            n_eq,
            n_state,
            p,
            p_index,
            blocks_end,
            a,
            a_index,
            q: vec![0.0; nvar],
            b: vec![0.0; row],
            cones,
            solver: None,
            w: vec![0.0; nvar],
            block: vec![0.0; k * k],
            factor: vec![0.0; k * k],
        }
    }

    /// Writes the symmetric k × k `block` (made positive semi-definite) plus the ridge into P
    /// at the block entries from `entry` on; returns the next block's first entry. The ridge
    /// of variables without a block comes after the last block.
    pub(super) fn write_block(&mut self, k: usize, entry: usize) -> usize {
        if !self.semidefinite(k) {
            project_psd(&mut self.block[..k * k], k);
        }
        let mut e = entry;
        for a in 0..k {
            for b in a..k {
                let v = self.block[a * k + b] + if a == b { RIDGE } else { 0.0 };
                self.p.nzval[self.p_index[e]] = v;
                e += 1;
            }
        }
        if e == self.blocks_end {
            for &at in &self.p_index[e..] {
                self.p.nzval[at] = RIDGE;
            }
        }
        e
    }

    /// Whether block + (RIDGE/2)·I is positive definite (Cholesky in `factor`): then the block,
    /// with P's ridge, needs no projection. No allocation.
    pub(super) fn semidefinite(&mut self, k: usize) -> bool {
        let f = &mut self.factor[..k * k];
        f.copy_from_slice(&self.block[..k * k]);
        for i in 0..k {
            f[i * k + i] += 0.5 * RIDGE;
        }
        for j in 0..k {
            let mut s = f[j * k + j];
            for p in 0..j {
                s -= f[j * k + p] * f[j * k + p];
            }
            // NaN is not positive either.
            if s.is_nan() || s <= 0.0 {
                return false;
            }
            let l = s.sqrt();
            f[j * k + j] = l;
            for i in j + 1..k {
                let mut s = f[i * k + j];
                for p in 0..j {
                    s -= f[i * k + p] * f[j * k + p];
                }
                f[i * k + j] = s / l;
            }
        }
        true
    }
}

/// The nearest positive semi-definite matrix (negative eigenvalues clipped to 0). Allocates;
/// reached only by a non-convex cost Hessian.
fn project_psd(block: &mut [f64], k: usize) {
    let eig = DMatrix::from_row_slice(k, k, block).symmetric_eigen();
    let clipped = eig.eigenvalues.map(|v| v.max(0.0));
    let psd = &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose();
    for a in 0..k {
        for b in 0..k {
            block[a * k + b] = psd[(a, b)];
        }
    }
}
