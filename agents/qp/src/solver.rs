//! The solver: set-up (Cholesky factor, `M = C L⁻ᵀ`) and the warm-started dual active-set
//! iteration with LDLᵀ updates. See the crate documentation for the method.

use nalgebra::DMatrix;

use crate::{ActiveSet, QpError, QpSettings, Side};

const NONE: usize = usize::MAX;

/// What a successful solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveInfo {
    /// Rows added plus rows removed.
    pub iterations: usize,
    /// Rows active at the solution.
    pub active: usize,
    /// `½ xᵀHx + fᵀx` at the solution.
    pub objective: f64,
}

/// A strictly convex QP with a constant Hessian and constraint matrix, set up once and solved
/// for many linear terms and bounds.
#[derive(Debug, Clone)]
pub struct DenseQp {
    n: usize,
    m: usize,
    settings: QpSettings,
    /// Cholesky factor `L` of `H` (lower, row-major n × n).
    chol: Vec<f64>,
    /// `M = C L⁻ᵀ`, row-major (n + m) × n.
    mrow: Vec<f64>,
    /// First structurally non-zero column of each row of `M`.
    mstart: Vec<usize>,
    /// `‖Mᵢ‖²`.
    mnorm2: Vec<f64>,
    /// `1 / ‖Mᵢ‖` (∞ for a zero row).
    minv: Vec<f64>,
    /// The general rows `A` in compressed-row form.
    a_ptr: Vec<usize>,
    a_idx: Vec<usize>,
    a_val: Vec<f64>,
    // --- per-solve workspaces ---
    w: Vec<f64>,
    x_unc: Vec<f64>,
    cx_unc: Vec<f64>,
    x: Vec<f64>,
    cx: Vec<f64>,
    y: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Working set: row, side, equality flag, bound in `y` coordinates, multiplier.
    ws_row: Vec<usize>,
    ws_side: Vec<Side>,
    ws_eq: Vec<bool>,
    ws_b: Vec<f64>,
    lam: Vec<f64>,
    lam_star: Vec<f64>,
    dir: Vec<f64>,
    scratch: Vec<f64>,
    /// Position of each row in the working set (NONE when not in it).
    pos: Vec<usize>,
    /// Unit lower factor of `M_W M_Wᵀ`, row-major with stride `cap`, and its diagonal `D`.
    ldl: Vec<f64>,
    d: Vec<f64>,
    cap: usize,
    // --- results ---
    lam_full: Vec<f64>,
    active: ActiveSet,
}

fn dot_from(a: &[f64], b: &[f64], from: usize) -> f64 {
    a[from..].iter().zip(&b[from..]).map(|(p, q)| p * q).sum()
}

/// Checks the dimensions, finiteness and settings of a problem.
/// Checks the dimensions and values of the problem data and the settings.
fn validate_problem(
    h: &DMatrix<f64>,
    a: &DMatrix<f64>,
    settings: &QpSettings,
) -> Result<(), QpError> {
    let n = h.nrows();
    let m = a.nrows();
    if h.ncols() != n {
        return Err(QpError::Dimension {
            what: "hessian columns",
            expected: n,
            got: h.ncols(),
        });
    }
    if n == 0 {
        return Err(QpError::Dimension {
            what: "variables",
            expected: 1,
            got: 0,
        });
    }
    if m > 0 && a.ncols() != n {
        return Err(QpError::Dimension {
            what: "constraint matrix columns",
            expected: n,
            got: a.ncols(),
        });
    }
    if !h.iter().all(|v| v.is_finite()) {
        return Err(QpError::NonFinite("hessian"));
    }
    if !a.iter().all(|v| v.is_finite()) {
        return Err(QpError::NonFinite("constraint matrix"));
    }
    if !(settings.max_iter > 0
        && settings.primal_tol > 0.0
        && settings.dual_tol > 0.0
        && settings.pivot_tol > 0.0)
    {
        return Err(QpError::NonFinite("settings"));
    }
    Ok(())
}

/// The Cholesky factor `H = L Lᵀ`, row-major lower (only the lower triangle of `h` is read).
fn cholesky(h: &DMatrix<f64>) -> Result<Vec<f64>, QpError> {
    let n = h.nrows();
    // Cholesky H = L Lᵀ (row-major lower)
    let mut chol = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut s = h[(i, j)];
            for k in 0..j {
                s -= chol[i * n + k] * chol[j * n + k];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return Err(QpError::NotPositiveDefinite);
                }
                chol[i * n + i] = s.sqrt();
            } else {
                chol[i * n + j] = s / chol[j * n + j];
            }
        }
    }
    Ok(chol)
}

/// `L⁻¹` (lower, row-major) of the Cholesky factor.
fn lower_inverse(chol: &[f64], n: usize) -> Vec<f64> {
    // L⁻¹ (lower): its column i, transposed, is row i of L⁻ᵀ = M's bound row i
    let mut linv = vec![0.0; n * n];
    for c in 0..n {
        for i in c..n {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                s -= chol[i * n + k] * linv[k * n + c];
            }
            linv[i * n + c] = s / chol[i * n + i];
        }
    }
    linv
}

impl DenseQp {
    /// Set up the QP with Hessian `h` (n × n, symmetric positive definite; only its lower
    /// triangle is read) and general rows `a` (m × n; m may be 0).
    pub fn new(h: &DMatrix<f64>, a: &DMatrix<f64>, settings: QpSettings) -> Result<Self, QpError> {
        let n = h.nrows();
        let m = a.nrows();
        validate_problem(h, a, &settings)?;
        let chol = cholesky(h)?;
        let linv = lower_inverse(&chol, n);
        let nr = n + m;
        let mut mrow = vec![0.0; nr * n];
        for i in 0..n {
            for k in i..n {
                // (L⁻ᵀ)_{i,k} = (L⁻¹)_{k,i}
                mrow[i * n + k] = linv[k * n + i];
            }
        }
        let (mut a_ptr, mut a_idx, mut a_val) = (vec![0], Vec::new(), Vec::new());
        for j in 0..m {
            for c in 0..n {
                let v = a[(j, c)];
                if v != 0.0 {
                    a_idx.push(c);
                    a_val.push(v);
                    // row j of A L⁻ᵀ = Σ_c A_jc · (row c of L⁻ᵀ)
                    for k in c..n {
                        mrow[(n + j) * n + k] += v * linv[k * n + c];
                    }
                }
            }
            a_ptr.push(a_idx.len());
        }
        let mut mstart = vec![n; nr];
        let mut mnorm2 = vec![0.0; nr];
        let mut minv = vec![f64::INFINITY; nr];
        for i in 0..nr {
            let row = &mrow[i * n..(i + 1) * n];
            mstart[i] = row.iter().position(|v| *v != 0.0).unwrap_or(n);
            mnorm2[i] = row.iter().map(|v| v * v).sum();
            // a zero row that is violated must still be picked (and then found infeasible)
            minv[i] = if mnorm2[i] > 0.0 {
                1.0 / mnorm2[i].sqrt()
            } else {
                f64::INFINITY
            };
        }
        let cap = n + 1;
        Ok(Self {
            n,
            m,
            settings,
            chol,
            mrow,
            mstart,
            mnorm2,
            minv,
            a_ptr,
            a_idx,
            a_val,
            w: vec![0.0; n],
            x_unc: vec![0.0; n],
            cx_unc: vec![0.0; nr],
            x: vec![0.0; n],
            cx: vec![0.0; nr],
            y: vec![0.0; n],
            lower: vec![0.0; nr],
            upper: vec![0.0; nr],
            ws_row: Vec::with_capacity(cap),
            ws_side: Vec::with_capacity(cap),
            ws_eq: Vec::with_capacity(cap),
            ws_b: Vec::with_capacity(cap),
            lam: Vec::with_capacity(cap),
            lam_star: vec![0.0; cap],
            dir: vec![0.0; cap],
            scratch: vec![0.0; cap.max(n)],
            pos: vec![NONE; nr],
            ldl: vec![0.0; cap * cap],
            d: vec![0.0; cap],
            cap,
            lam_full: vec![0.0; nr],
            active: ActiveSet::with_capacity(cap),
        })
    }

    /// Number of variables n.
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of general rows m.
    pub fn m(&self) -> usize {
        self.m
    }
    /// The settings.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }
    /// Replace the settings (e.g. the iteration cap).
    pub fn set_settings(&mut self, s: QpSettings) {
        self.settings = s;
    }
    /// The last solution `x` (valid after a successful [`Self::solve`]).
    pub fn x(&self) -> &[f64] {
        &self.x
    }
    /// `C x` of the last solution: the bounds' values then the general rows'.
    pub fn cx(&self) -> &[f64] {
        &self.cx
    }
    /// Multipliers of every row (length n + m): ≥ 0 at an upper bound, ≤ 0 at a lower one,
    /// so that `H x + f + Cᵀλ = 0`.
    pub fn multipliers(&self) -> &[f64] {
        &self.lam_full
    }
    /// The rows active at the last solution (for the next warm start).
    pub fn active_set(&self) -> &ActiveSet {
        &self.active
    }

    /// Solve for the linear term `f` (length n) and the row bounds `lower`, `upper` (length
    /// n + m: the n variable bounds, then the m general rows; `±∞` allowed), starting from the
    /// working set `warm`. Never panics.
    pub fn solve(
        &mut self,
        f: &[f64],
        lower: &[f64],
        upper: &[f64],
        warm: &ActiveSet,
    ) -> Result<SolveInfo, QpError> {
        self.check_problem(f, lower, upper)?;
        self.lower.copy_from_slice(lower);
        self.upper.copy_from_slice(upper);
        self.unconstrained(f);
        self.load_working_set(warm);
        let mut iterations = 0usize;
        loop {
            self.solve_lam_star()?;
            // most negative multiplier of the wrong sign, relative to the multipliers' size
            let scale = self
                .lam_star
                .iter()
                .take(self.ws_row.len())
                .fold(1.0f64, |a, v| a.max(v.abs()));
            let wrong_sign = (0..self.ws_row.len()).any(|k| {
                !self.ws_eq[k]
                    && self.ws_side[k].sign() * self.lam_star[k] < -self.settings.dual_tol * scale
            });
            if wrong_sign {
                self.drop_blocking(scale)?;
                iterations += 1;
                if iterations > self.settings.max_iter {
                    return Err(QpError::IterationLimit(self.settings.max_iter));
                }
                continue;
            }
            for k in 0..self.ws_row.len() {
                self.lam[k] = self.lam_star[k];
            }
            self.primal();
            let mut next = self.most_violated();
            if next.is_none() && self.refine() {
                // one step of iterative refinement of λ on the final working set (an
                // ill-conditioned set leaves its rows off their bounds by ε·cond), then check
                // again
                self.primal();
                next = self.most_violated();
            }
            let Some((j, side)) = next else {
                return self.finish(iterations);
            };
            iterations += 1;
            if iterations > self.settings.max_iter {
                return Err(QpError::IterationLimit(self.settings.max_iter));
            }
            if self.ws_row.len() >= self.cap {
                return Err(QpError::Numerical("working set larger than the variables"));
            }
            if !self.add(j, side, false) {
                // row j depends on W: move λ along the null-space direction of M_W M_Wᵀ
                // (y is unchanged, the dual objective decreases) until a multiplier of W
                // reaches zero, and drop that row
                self.drop_dependent()?;
                iterations += 1;
                if iterations > self.settings.max_iter {
                    return Err(QpError::IterationLimit(self.settings.max_iter));
                }
            }
        }
    }

    /// Checks the lengths and values of a step's data: a bound pair that no point satisfies
    /// is infeasible.
    fn check_problem(&self, f: &[f64], lower: &[f64], upper: &[f64]) -> Result<(), QpError> {
        let (n, nr) = (self.n, self.n + self.m);
        for (what, len, expected) in [
            ("linear term", f.len(), n),
            ("lower bounds", lower.len(), nr),
            ("upper bounds", upper.len(), nr),
        ] {
            if len != expected {
                return Err(QpError::Dimension {
                    what,
                    expected,
                    got: len,
                });
            }
        }
        if !f.iter().all(|v| v.is_finite()) {
            return Err(QpError::NonFinite("linear term"));
        }
        for i in 0..nr {
            let (l, u) = (lower[i], upper[i]);
            if l.is_nan() || u.is_nan() {
                return Err(QpError::NonFinite("bounds"));
            }
            if l > u || l == f64::INFINITY || u == f64::NEG_INFINITY {
                return Err(QpError::Infeasible);
            }
        }
        Ok(())
    }

    /// Resets the working set and loads the equality rows, then the warm start (rows now
    /// dependent, or without a finite bound on that side, are skipped).
    fn load_working_set(&mut self, warm: &ActiveSet) {
        let (n, nr) = (self.n, self.n + self.m);
        for &r in &self.ws_row {
            self.pos[r] = NONE;
        }
        self.ws_row.clear();
        self.ws_side.clear();
        self.ws_eq.clear();
        self.ws_b.clear();
        self.lam.clear();
        // equality rows first, then the warm start
        for i in 0..nr {
            if self.lower[i] == self.upper[i] && !self.add(i, Side::Upper, true) {
                self.pop_last();
            }
        }
        for &(r, side) in warm.rows() {
            if r >= nr || self.pos[r] != NONE {
                continue;
            }
            let b = match side {
                Side::Upper => self.upper[r],
                Side::Lower => self.lower[r],
            };
            if !b.is_finite() || self.ws_row.len() >= n {
                continue;
            }
            if !self.add(r, side, false) {
                self.pop_last();
            }
        }
    }

    /// Steps λ towards λ* until the first multiplier of the wrong sign reaches zero, and drops
    /// that row (ties: the most negative).
    fn drop_blocking(&mut self, scale: f64) -> Result<(), QpError> {
        let mut best = NONE;
        let (mut alpha, mut worst) = (f64::INFINITY, 0.0);
        for k in 0..self.ws_row.len() {
            if self.ws_eq[k] {
                continue;
            }
            let s = self.ws_side[k].sign();
            let p = self.lam_star[k] - self.lam[k];
            if s * p < 0.0 && s * self.lam_star[k] < -self.settings.dual_tol * scale {
                let ratio = (s * self.lam[k]).max(0.0) / (-s * p);
                if ratio < alpha || (ratio == alpha && s * p < worst) {
                    alpha = ratio;
                    worst = s * p;
                    best = k;
                }
            }
        }
        if best == NONE {
            return Err(QpError::Numerical("no blocking multiplier"));
        }
        let alpha = alpha.min(1.0);
        for k in 0..self.ws_row.len() {
            self.lam[k] += alpha * (self.lam_star[k] - self.lam[k]);
        }
        self.remove(best);
        Ok(())
    }

    /// Moves λ along the null-space direction of `M_W M_Wᵀ` (after a dependent row was
    /// appended) until a multiplier of W reaches zero and drops that row; no blocking
    /// multiplier means the dual is unbounded, the QP infeasible.
    fn drop_dependent(&mut self) -> Result<(), QpError> {
        self.null_direction();
        let mut best = NONE;
        let (mut alpha, mut size) = (f64::INFINITY, 0.0);
        let last = self.ws_row.len() - 1;
        // components at round-off level are zeros: removing such a row would leave
        // the set dependent
        let pmax = self.dir[..=last].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for k in 0..last {
            if self.ws_eq[k] {
                continue;
            }
            let s = self.ws_side[k].sign();
            let p = self.dir[k];
            if s * p < -1e-9 * pmax {
                // ties (degenerate rows with zero multipliers): the largest component,
                // whose removal leaves the best-conditioned set
                let ratio = (s * self.lam[k]).max(0.0) / (-s * p);
                if ratio < alpha || (ratio == alpha && p.abs() > size) {
                    alpha = ratio;
                    size = p.abs();
                    best = k;
                }
            }
        }
        if best == NONE {
            return Err(QpError::Infeasible);
        }
        for k in 0..=last {
            self.lam[k] += alpha * self.dir[k];
        }
        self.remove(best);
        Ok(())
    }

    /// `w = L⁻¹ f`, `x_u = −L⁻ᵀ w`, `C x_u`.
    fn unconstrained(&mut self, f: &[f64]) {
        let n = self.n;
        for (i, fi) in f.iter().enumerate() {
            let row = &self.chol[i * n..i * n + i];
            let s: f64 = row.iter().zip(&self.w[..i]).map(|(a, b)| a * b).sum();
            self.w[i] = (fi - s) / self.chol[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = self.w[i];
            for k in i + 1..n {
                s -= self.chol[k * n + i] * self.x_unc[k];
            }
            self.x_unc[i] = s / self.chol[i * n + i];
        }
        for v in self.x_unc.iter_mut() {
            *v = -*v;
        }
        let (cx, x) = (&mut self.cx_unc, &self.x_unc);
        cx[..n].copy_from_slice(x);
        for j in 0..self.m {
            let (a, b) = (self.a_ptr[j], self.a_ptr[j + 1]);
            cx[n + j] = self.a_idx[a..b]
                .iter()
                .zip(&self.a_val[a..b])
                .map(|(&c, v)| v * x[c])
                .sum();
        }
    }

    /// Append row `r` to the working set and the LDLᵀ factor. Returns false when its pivot is
    /// (numerically) zero: the row depends on the set (it stays appended; see [`Self::pop_last`]).
    fn add(&mut self, r: usize, side: Side, eq: bool) -> bool {
        let (n, cap) = (self.n, self.cap);
        let k_new = self.ws_row.len();
        let mr = &self.mrow[r * n..(r + 1) * n];
        // g = M_W Mᵣᵀ, then z = L⁻¹ g and l = D⁻¹ z
        for k in 0..k_new {
            let q = self.ws_row[k];
            let from = self.mstart[q].max(self.mstart[r]);
            self.scratch[k] = dot_from(&self.mrow[q * n..(q + 1) * n], mr, from);
        }
        let mut dnew = self.mnorm2[r];
        for k in 0..k_new {
            let lk = &self.ldl[k * cap..k * cap + k];
            let s: f64 = lk.iter().zip(&self.scratch[..k]).map(|(a, b)| a * b).sum();
            let z = self.scratch[k] - s;
            self.scratch[k] = z;
            let l = z / self.d[k];
            self.ldl[k_new * cap + k] = l;
            dnew -= z * l;
        }
        self.ldl[k_new * cap + k_new] = 1.0;
        self.d[k_new] = dnew;
        let b = match side {
            Side::Upper => self.upper[r],
            Side::Lower => self.lower[r],
        } - self.cx_unc[r];
        self.ws_row.push(r);
        self.ws_side.push(side);
        self.ws_eq.push(eq);
        self.ws_b.push(b);
        self.lam.push(0.0);
        self.pos[r] = k_new;
        // more rows than variables are dependent whatever the round-off says
        k_new < self.n && dnew > self.settings.pivot_tol * self.mnorm2[r]
    }

    /// Drop the last row of the working set (its factor row needs no update).
    fn pop_last(&mut self) {
        if let Some(r) = self.ws_row.pop() {
            self.pos[r] = NONE;
        }
        self.ws_side.pop();
        self.ws_eq.pop();
        self.ws_b.pop();
        self.lam.pop();
    }

    /// Remove position `k` of the working set: rank-one update of the trailing block of the
    /// LDLᵀ factor with column k (weight D_k), then shift rows and columns up.
    fn remove(&mut self, k: usize) {
        let cap = self.cap;
        let r = self.ws_row.len();
        // w = L[k+1.., k], α = D_k
        let mut alpha = self.d[k];
        for i in k + 1..r {
            self.scratch[i] = self.ldl[i * cap + k];
        }
        for j in k + 1..r {
            let p = self.scratch[j];
            let dj = self.d[j];
            let dnew = dj + alpha * p * p;
            let beta = p * alpha / dnew;
            alpha = dj * alpha / dnew;
            self.d[j] = dnew;
            for i in j + 1..r {
                self.scratch[i] -= p * self.ldl[i * cap + j];
                self.ldl[i * cap + j] += beta * self.scratch[i];
            }
        }
        // shift: row i → i − 1 for i > k, dropping column k
        for i in k + 1..r {
            for c in 0..k {
                self.ldl[(i - 1) * cap + c] = self.ldl[i * cap + c];
            }
            for c in k + 1..=i {
                self.ldl[(i - 1) * cap + c - 1] = self.ldl[i * cap + c];
            }
            self.d[i - 1] = self.d[i];
        }
        self.pos[self.ws_row[k]] = NONE;
        self.ws_row.remove(k);
        self.ws_side.remove(k);
        self.ws_eq.remove(k);
        self.ws_b.remove(k);
        self.lam.remove(k);
        for i in k..self.ws_row.len() {
            self.pos[self.ws_row[i]] = i;
        }
    }

    /// One refinement step `λ ← λ − (M_W M_Wᵀ)⁻¹ (b_W − M_W y)` when the active rows are off
    /// their bounds by more than round-off. Returns true when λ changed.
    fn refine(&mut self) -> bool {
        let (n, cap) = (self.n, self.cap);
        let r = self.ws_row.len();
        let mut worst: f64 = 0.0;
        for k in 0..r {
            let q = self.ws_row[k];
            let from = self.mstart[q];
            let my = dot_from(&self.mrow[q * n..(q + 1) * n], &self.y, from);
            let rho = self.ws_b[k] - my;
            worst = worst.max(rho.abs() / self.ws_b[k].abs().max(1.0));
            self.dir[k] = -rho;
        }
        if worst <= 1e-14 {
            return false;
        }
        for k in 0..r {
            let lk = &self.ldl[k * cap..k * cap + k];
            let s: f64 = lk.iter().zip(&self.dir[..k]).map(|(a, b)| a * b).sum();
            self.dir[k] -= s;
        }
        for k in 0..r {
            self.dir[k] /= self.d[k];
        }
        for k in (0..r).rev() {
            let mut s = self.dir[k];
            for i in k + 1..r {
                s -= self.ldl[i * cap + k] * self.dir[i];
            }
            self.dir[k] = s;
        }
        if !self.dir[..r].iter().all(|v| v.is_finite()) {
            return false;
        }
        for k in 0..r {
            self.lam[k] += self.dir[k];
        }
        true
    }

    /// `λ* = −(M_W M_Wᵀ)⁻¹ b_W` through the LDLᵀ factor.
    fn solve_lam_star(&mut self) -> Result<(), QpError> {
        let cap = self.cap;
        let r = self.ws_row.len();
        for k in 0..r {
            let floor = self.settings.pivot_tol * 1e-3 * self.mnorm2[self.ws_row[k]];
            if self.d[k].is_nan() || self.d[k] <= floor {
                return Err(QpError::Numerical("working-set pivot lost its sign"));
            }
            let lk = &self.ldl[k * cap..k * cap + k];
            let s: f64 = lk.iter().zip(&self.lam_star[..k]).map(|(a, b)| a * b).sum();
            self.lam_star[k] = -self.ws_b[k] - s;
        }
        for k in 0..r {
            self.lam_star[k] /= self.d[k];
        }
        for k in (0..r).rev() {
            let mut s = self.lam_star[k];
            for i in k + 1..r {
                s -= self.ldl[i * cap + k] * self.lam_star[i];
            }
            self.lam_star[k] = s;
        }
        if self.lam_star[..r].iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(QpError::Numerical("non-finite multipliers"))
        }
    }

    /// The null-space direction of `M_W M_Wᵀ` when its last pivot is zero: `Lᵀ p = e_last`,
    /// signed so that the last row's multiplier grows in its feasible direction.
    fn null_direction(&mut self) {
        let cap = self.cap;
        let r = self.ws_row.len();
        let last = r - 1;
        self.dir[last] = 1.0;
        for k in (0..last).rev() {
            let mut s = 0.0;
            for i in k + 1..r {
                s -= self.ldl[i * cap + k] * self.dir[i];
            }
            self.dir[k] = s;
        }
        let s = self.ws_side[last].sign();
        for v in self.dir[..r].iter_mut() {
            *v *= s;
        }
    }

    /// `y = −M_Wᵀ λ`, `x = x_u + L⁻ᵀ y`, `C x`.
    fn primal(&mut self) {
        let n = self.n;
        self.y.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..self.ws_row.len() {
            let q = self.ws_row[k];
            let l = self.lam[k];
            let from = self.mstart[q];
            for (yv, mv) in self.y[from..]
                .iter_mut()
                .zip(&self.mrow[q * n + from..(q + 1) * n])
            {
                *yv -= l * mv;
            }
        }
        // Lᵀ t = y
        for i in (0..n).rev() {
            let mut s = self.y[i];
            for k in i + 1..n {
                s -= self.chol[k * n + i] * self.scratch[k];
            }
            self.scratch[i] = s / self.chol[i * n + i];
        }
        for i in 0..n {
            self.x[i] = self.x_unc[i] + self.scratch[i];
        }
        let (cx, x) = (&mut self.cx, &self.x);
        cx[..n].copy_from_slice(x);
        for j in 0..self.m {
            let (a, b) = (self.a_ptr[j], self.a_ptr[j + 1]);
            cx[n + j] = self.a_idx[a..b]
                .iter()
                .zip(&self.a_val[a..b])
                .map(|(&c, v)| v * x[c])
                .sum();
        }
    }

    /// The row outside the working set with the largest violation over its norm in `y`.
    fn most_violated(&self) -> Option<(usize, Side)> {
        let tol = self.settings.primal_tol;
        let mut best = None;
        let mut score = 0.0;
        for i in 0..self.n + self.m {
            if self.pos[i] != NONE {
                continue;
            }
            let v = self.cx[i];
            let (l, u) = (self.lower[i], self.upper[i]);
            if v > u {
                let e = v - u;
                if e > tol * u.abs().max(1.0) && e * self.minv[i] > score {
                    score = e * self.minv[i];
                    best = Some((i, Side::Upper));
                }
            } else if v < l {
                let e = l - v;
                if e > tol * l.abs().max(1.0) && e * self.minv[i] > score {
                    score = e * self.minv[i];
                    best = Some((i, Side::Lower));
                }
            }
        }
        best
    }

    /// Fill the results of an optimal working set.
    fn finish(&mut self, iterations: usize) -> Result<SolveInfo, QpError> {
        if !self.x.iter().all(|v| v.is_finite()) {
            return Err(QpError::Numerical("non-finite solution"));
        }
        self.lam_full.iter_mut().for_each(|v| *v = 0.0);
        self.active.clear();
        for k in 0..self.ws_row.len() {
            let r = self.ws_row[k];
            self.lam_full[r] = self.lam[k];
            self.active.push(r, self.ws_side[k]);
        }
        // ½xᵀHx + fᵀx = ½‖y‖² − ½‖L⁻¹f‖²
        let yy: f64 = self.y.iter().map(|v| v * v).sum();
        let ww: f64 = self.w.iter().map(|v| v * v).sum();
        Ok(SolveInfo {
            iterations,
            active: self.ws_row.len(),
            objective: 0.5 * (yy - ww),
        })
    }
}

#[cfg(test)]
mod tests;
