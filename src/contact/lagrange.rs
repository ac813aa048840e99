//! Pinball contact with Lagrange multipliers: all active pairs solved together (the seed's
//! approach; physics.md §3).
//!
//! # Problem
//!
//! Row k couples node `a` and node `b` (or a rigid wall when `b` is `None`) along the unit normal
//! n_k (from b to a). An impulse p_k ≥ 0 (N·s) adds +p_k n_k to the momentum of a and −p_k n_k to
//! that of b. With the predicted end-of-step gap g_k (computed by the caller from the velocities
//! before contact) the gap after the impulses is, to first order,
//!
//! w_k = g_k + dt · (H p)_k,   H = C M⁻¹ Cᵀ,
//!
//! H_kl = Σ over the nodes shared by rows k and l of (inverse mass) · (±n_k)·(±n_l). The impulses
//! solve the linear complementarity problem (LCP)
//!
//! p ≥ 0,  w ≥ 0,  p_k w_k = 0  (compression only; a closed contact ends with zero gap).
//!
//! # Method
//!
//! Block principal pivoting (Júdice & Pires, Comput. Oper. Res. 21:587, 1994): guess the active
//! set A (start: rows with g < 0), solve H_AA p_A = −g_A/dt, release rows with p < 0 and add rows
//! with w < 0, all at once while the number of infeasible rows keeps decreasing, else one at a time
//! (Murty's rule, finite for a P-matrix, which the regularized H is). Each solve is a sparse
//! Cholesky factorization from faer; the symbolic part (fill-reducing ordering, elimination tree,
//! supernodes) depends only on the sparsity pattern of H_AA and is cached: when the pattern of an
//! active set repeats (the next pivot, or the next time step of a steady contact) only the values
//! are refilled (O(nnz), through faer's argsort) and the numeric factorization is redone.
//!
//! # Redundant constraints
//!
//! H is only positive *semi*-definite when rows are linearly dependent: the same node pair twice, a
//! node touching a wall through two identical rows, more rows on a node than its 3 degrees of
//! freedom (flat faces pressed together). A plain Cholesky then meets a zero pivot (the EUROPLEXUS
//! pathology, physics.md §3). We factor H + ε·diag(H) instead (ε = [`LagrangeSolver::regularization`],
//! 1e-10): the regularized matrix is SPD, so its LCP has a unique solution and the pivoting is
//! finite. ε is chosen far above the Cholesky rounding error (~n·1e-16 relative) and far below the
//! penetration tolerance: on an active row the regularization leaves a gap −ε·dt·H_kk·p_k, of the
//! order ε·|g_k| (1e-10 of the penetration), which a few steps of iterative refinement with the
//! same factor (iterated Tikhonov) reduce further. If the factorization still fails, or the
//! pivoting does not settle within [`LagrangeSolver::max_iterations`], a projected Gauss-Seidel
//! solve (always convergent for a positive semi-definite H with a feasible LCP) takes over from the
//! last iterate. A final check rejects any remaining penetration above the tolerance.
//!
//! Rows whose two nodes are both fixed (inverse mass 0) cannot be moved by any impulse: they are
//! reported as `inert` in [`SolveStats`] and get zero impulse.
//!
//! Determinism: faer is called with `Par::Seq` (the high-level `Llt` wrapper uses the global
//! thread pool, whose splitting can change the last bits with the thread count), rows and nodes
//! are processed in index order, and no hash map is iterated.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymmetricOrdering,
};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par, Side};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::Error;

/// One pinball contact constraint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactRow {
    /// Node receiving +p·n (global node index).
    pub a: u32,
    /// Node receiving −p·n, or `None` for a rigid wall (infinite mass).
    pub b: Option<u32>,
    /// Unit normal pointing from b to a (dimensionless, |n| = 1).
    pub normal: Vector3<f64>,
    /// Predicted end-of-step gap without contact impulses (m); negative = penetration.
    pub gap: f64,
}

/// What happened in one [`LagrangeSolver::solve`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// Number of rows given.
    pub rows: usize,
    /// Rows with a positive impulse at the end.
    pub active: usize,
    /// Active-set (pivoting) iterations, each one sparse factorization and solve.
    pub iterations: usize,
    /// True when every factorization of this call reused a cached symbolic factorization (and at
    /// least one factorization was done).
    pub symbolic_reused: bool,
    /// Numeric sparse Cholesky factorizations done.
    pub factorizations: usize,
    /// Symbolic factorizations computed (cache misses).
    pub symbolic_builds: usize,
    /// Rows between two fixed nodes (or a fixed node and a wall): no impulse can move them.
    pub inert: usize,
    /// Projected Gauss-Seidel sweeps of the fallback (0 when the active-set solve succeeded).
    pub gauss_seidel_sweeps: usize,
    /// Largest remaining penetration max(0, −w_k) over the non-inert rows (m).
    pub max_penetration: f64,
    /// Largest complementarity product of the shifted (box) problem, N·s·m: |q_k z_k| at a row's
    /// lower bound, |(c_k − q_k) z_k| at its upper one, with q = p − l the impulse above its lower
    /// bound and z = w − h the gap above its level (the plain |p_k w_k| without bounds).
    pub max_complementarity: f64,
}

/// Cached sparsity pattern of one H_AA and its symbolic Cholesky factorization.
struct Pattern {
    /// Lower-triangle (row ≥ col) entry list, duplicates allowed, in assembly order: the cache key.
    pairs: Vec<Pair<usize, usize>>,
    /// Deduplicated column-compressed pattern.
    symbolic: SymbolicSparseColMat<usize>,
    /// Order mapping the assembly-order values onto `symbolic` (duplicates summed).
    argsort: Argsort<usize>,
    /// Symbolic Cholesky factorization (AMD ordering, elimination tree, supernodes).
    cholesky: SymbolicCholesky<usize>,
    /// Workspace for the numeric factorization and a one-column solve.
    scratch: StackReq,
}

/// A numeric factorization of the current H_AA (regularized).
struct Factor {
    pattern: Arc<Pattern>,
    values: Vec<f64>,
    buffer: MemBuffer,
}

impl Factor {
    fn solve_in_place(&mut self, x: &mut [f64]) {
        let n = x.len();
        let llt = LltRef::<usize, f64>::new(&self.pattern.cholesky, &self.values);
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(x, n, 1),
            Par::Seq,
            MemStack::new(&mut self.buffer),
        );
    }
}

/// Number of sparsity patterns kept (the pivoting alternates between a few active sets).
const PATTERN_CACHE: usize = 8;
/// Block pivots allowed without decreasing the number of infeasible rows before switching to
/// Murty's single pivot (Júdice & Pires use 3).
const BLOCK_BACKUP: usize = 3;

/// Multiplier contact solver; holds configuration and the symbolic-factorization cache.
///
/// Serde keeps the configuration only: the cache is rebuilt on demand after a rollback.
#[derive(Serialize, Deserialize)]
pub struct LagrangeSolver {
    /// Relative diagonal regularization ε (dimensionless): H_kk → (1 + ε) H_kk. Default 1e-10.
    pub regularization: f64,
    /// Admissible remaining penetration as a fraction of the largest initial penetration
    /// (dimensionless). Default 1e-9.
    pub tolerance: f64,
    /// Cap on the active-set iterations before the Gauss-Seidel fallback. Default 200.
    pub max_iterations: usize,
    /// Cap on the projected Gauss-Seidel sweeps of the fallback. Default 20000.
    pub max_sweeps: usize,
    /// Iterative-refinement steps on the final active set (removes the regularization bias).
    /// Default 2.
    pub refinement_steps: usize,
    #[serde(skip)]
    cache: Vec<Arc<Pattern>>,
    /// Gaps after the impulses of the last solve (m), one per row.
    #[serde(skip)]
    last_gaps: Vec<f64>,
}

impl Default for LagrangeSolver {
    fn default() -> Self {
        Self {
            regularization: 1e-10,
            tolerance: 1e-9,
            max_iterations: 200,
            max_sweeps: 20_000,
            refinement_steps: 2,
            cache: Vec::new(),
            last_gaps: Vec::new(),
        }
    }
}

impl Clone for LagrangeSolver {
    /// Clones the configuration and shares the (immutable) cached symbolic factorizations.
    fn clone(&self) -> Self {
        Self {
            regularization: self.regularization,
            tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            max_sweeps: self.max_sweeps,
            refinement_steps: self.refinement_steps,
            cache: self.cache.clone(),
            last_gaps: Vec::new(),
        }
    }
}

impl std::fmt::Debug for LagrangeSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LagrangeSolver")
            .field("regularization", &self.regularization)
            .field("tolerance", &self.tolerance)
            .field("max_iterations", &self.max_iterations)
            .field("max_sweeps", &self.max_sweeps)
            .field("refinement_steps", &self.refinement_steps)
            .field("cached_patterns", &self.cache.len())
            .finish()
    }
}

/// The rows in local form: mobile nodes compacted, node → rows adjacency.
struct System {
    /// Local index of the mobile a node of each row (None if fixed).
    ia: Vec<Option<usize>>,
    /// Local index of the mobile b node of each row (None if fixed or a wall).
    ib: Vec<Option<usize>>,
    normal: Vec<Vector3<f64>>,
    /// Diagonal H_kk (1/kg).
    hdiag: Vec<f64>,
    /// Inverse mass of each mobile local node (1/kg).
    node_w: Vec<f64>,
    /// Rows touching each mobile local node: start offsets.
    adj_start: Vec<usize>,
    /// (row, sign): sign +1 when the node is a, −1 when it is b. Rows ascending per node.
    adj: Vec<(usize, f64)>,
}

impl System {
    fn build(rows: &[ContactRow], inv_mass: &[f64]) -> Self {
        let mut nodes: Vec<u32> = Vec::with_capacity(2 * rows.len());
        for r in rows {
            if inv_mass[r.a as usize] > 0.0 {
                nodes.push(r.a);
            }
            if let Some(b) = r.b {
                if inv_mass[b as usize] > 0.0 {
                    nodes.push(b);
                }
            }
        }
        nodes.sort_unstable();
        nodes.dedup();
        let local = |g: u32| -> Option<usize> {
            if inv_mass[g as usize] > 0.0 {
                nodes.binary_search(&g).ok()
            } else {
                None
            }
        };
        let ia: Vec<Option<usize>> = rows.iter().map(|r| local(r.a)).collect();
        let ib: Vec<Option<usize>> = rows.iter().map(|r| r.b.and_then(local)).collect();
        let node_w: Vec<f64> = nodes.iter().map(|&g| inv_mass[g as usize]).collect();
        let normal: Vec<Vector3<f64>> = rows.iter().map(|r| r.normal).collect();
        let hdiag: Vec<f64> = (0..rows.len())
            .map(|k| {
                let nn = normal[k].norm_squared();
                ia[k].map_or(0.0, |j| node_w[j] * nn) + ib[k].map_or(0.0, |j| node_w[j] * nn)
            })
            .collect();
        let mut adj_start = vec![0usize; nodes.len() + 1];
        for k in 0..rows.len() {
            for j in [ia[k], ib[k]].into_iter().flatten() {
                adj_start[j + 1] += 1;
            }
        }
        for j in 0..nodes.len() {
            adj_start[j + 1] += adj_start[j];
        }
        let mut cursor = adj_start.clone();
        let mut adj = vec![(0usize, 0.0f64); adj_start[nodes.len()]];
        for k in 0..rows.len() {
            if let Some(j) = ia[k] {
                adj[cursor[j]] = (k, 1.0);
                cursor[j] += 1;
            }
            if let Some(j) = ib[k] {
                adj[cursor[j]] = (k, -1.0);
                cursor[j] += 1;
            }
        }
        Self {
            ia,
            ib,
            normal,
            hdiag,
            node_w,
            adj_start,
            adj,
        }
    }

    fn n_rows(&self) -> usize {
        self.normal.len()
    }

    /// du = M⁻¹ Cᵀ p over the mobile nodes (velocity change per node, m/s).
    fn node_velocity(&self, p: &[f64], du: &mut [Vector3<f64>]) {
        du.iter_mut().for_each(|d| *d = Vector3::zeros());
        for (k, &pk) in p.iter().enumerate() {
            if pk == 0.0 {
                continue;
            }
            if let Some(j) = self.ia[k] {
                du[j] += self.normal[k] * (self.node_w[j] * pk);
            }
            if let Some(j) = self.ib[k] {
                du[j] -= self.normal[k] * (self.node_w[j] * pk);
            }
        }
    }

    /// (C du)_k = n_k · (du_a − du_b), the gap rate change of row k (m/s).
    fn gap_rate(&self, k: usize, du: &[Vector3<f64>]) -> f64 {
        let ua = self.ia[k].map_or(Vector3::zeros(), |j| du[j]);
        let ub = self.ib[k].map_or(Vector3::zeros(), |j| du[j]);
        self.normal[k].dot(&(ua - ub))
    }
}

impl LagrangeSolver {
    /// A solver with the default configuration and an empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Gaps w_k after the impulses of the last [`LagrangeSolver::solve_bounded`] with bounds
    /// (m, linearized: g_k + Δt (H p)_k), one per row of that solve; empty after a solve
    /// without bounds.
    pub fn last_gaps(&self) -> &[f64] {
        &self.last_gaps
    }

    /// Number of sparsity patterns currently cached.
    pub fn cached_patterns(&self) -> usize {
        self.cache.len()
    }

    /// Solves for the contact impulses of all `rows` together (see the module documentation).
    ///
    /// - `inv_mass`: inverse node masses (1/kg; 0 = fixed node), indexed by global node index.
    /// - `dt`: time step (s), > 0.
    /// - `impulses`: output, resized to `rows.len()`: p_k ≥ 0 (N·s), +p_k n_k on a, −p_k n_k on b.
    ///
    /// Errors: [`Error::InvalidArgument`] for a node index out of range, a = b, a non-unit or
    /// non-finite normal, a non-finite gap, a negative or non-finite inverse mass, or a bad `dt`;
    /// [`Error::Numerical`] (time NaN: the caller knows the time) when a penetration above the
    /// tolerance remains after the fallback.
    pub fn solve(
        &mut self,
        rows: &[ContactRow],
        inv_mass: &[f64],
        dt: f64,
        impulses: &mut Vec<f64>,
    ) -> Result<SolveStats, Error> {
        self.solve_bounded(rows, &[], inv_mass, dt, impulses)
    }

    /// [`LagrangeSolver::solve`] with cohesive rows: row k of `bounds` (one per row, or none at
    /// all) may pull as well as push, down to the impulse `bounds[k].lower` ≤ 0 (N·s), and is
    /// held at the gap `bounds[k].level` ≥ 0 (m) instead of 0. Per row, with w_k the gap after
    /// the impulses:
    ///
    /// p_k ≥ l_k,  w_k ≥ h_k,  (p_k − l_k)(w_k − h_k) = 0:
    ///
    /// while the pull the row needs to stay at h_k is below −l_k/Δt the row stays there (a
    /// rigid-plastic cohesive law: no opening below its strength), and when it would need more
    /// it opens beyond h_k under the constant pull −l_k/Δt. A `pull_only` row also has p_k ≤ 0
    /// (a box row): at p_k = 0 it needs only w_k ≤ h_k, so a pair closing below its level feels
    /// nothing from it (its contact is another row, at gap 0). In the shifted unknowns
    /// q = p − l ∈ [0, c] (c = −l for pull-only rows, ∞ otherwise) and z = w − h this is the
    /// box LCP q = 0 ⇒ z ≥ 0, 0 < q < c ⇒ z = 0, q = c ⇒ z ≤ 0, with the gaps
    /// g_k − h_k + Δt (H l)_k, solved by the same pivoting with a third state (at the upper
    /// bound). A row with l = h = 0 is a plain contact row. Rows between two fixed nodes get
    /// l = 0 (nothing can move them).
    ///
    /// `impulses` receives p = q + l; [`LagrangeSolver::last_gaps`] the gaps w after the
    /// impulses (linearized, m). [`SolveStats::max_penetration`] is max(0, h_k − w_k).
    ///
    /// Errors as [`LagrangeSolver::solve`], and [`Error::InvalidArgument`] for bounds of
    /// another length than the rows, a positive or non-finite `lower` or a negative or
    /// non-finite `level`.
    pub fn solve_bounded(
        &mut self,
        rows: &[ContactRow],
        bounds: &[RowBound],
        inv_mass: &[f64],
        dt: f64,
        impulses: &mut Vec<f64>,
    ) -> Result<SolveStats, Error> {
        validate(rows, inv_mass, dt)?;
        validate_bounds(rows, bounds)?;
        let m = rows.len();
        impulses.clear();
        impulses.resize(m, 0.0);
        self.last_gaps.clear();
        let mut stats = SolveStats {
            rows: m,
            ..SolveStats::default()
        };
        let sys = System::build(rows, inv_mass);
        let inert: Vec<bool> = sys.hdiag.iter().map(|&h| h <= 0.0).collect();
        stats.inert = inert.iter().filter(|&&i| i).count();
        // shift to the plain LCP: lower bounds l (0 on inert rows), gaps g − h + Δt H l
        // Without bounds (plain contact, adhesion off or explicit) l = 0: no array, and no
        // gaps are kept (only the implicit links read them).
        let lower: Vec<f64> = (0..bounds.len())
            .map(|k| if inert[k] { 0.0 } else { bounds[k].lower })
            .collect();
        let mut gap: Vec<f64> = rows.iter().map(|r| r.gap).collect();
        if !bounds.is_empty() {
            let mut du = vec![Vector3::zeros(); sys.node_w.len()];
            sys.node_velocity(&lower, &mut du);
            for k in 0..m {
                gap[k] += dt * sys.gap_rate(k, &du) - bounds[k].level;
            }
        }
        let level = |k: usize| bounds.get(k).map_or(0.0, |b| b.level);
        // upper bounds c of the shifted unknowns: −l on pull-only rows, none otherwise (no array
        // without bounds)
        let cap: Vec<f64> = (0..bounds.len())
            .map(|k| {
                if bounds[k].pull_only {
                    -lower[k]
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let cap_of = |k: usize| cap.get(k).copied().unwrap_or(f64::INFINITY);
        let finish = |p: &[f64], w: &[f64], impulses: &mut Vec<f64>, gaps: &mut Vec<f64>| {
            gaps.clear();
            if lower.is_empty() {
                impulses.copy_from_slice(&p[..m]);
                return;
            }
            for k in 0..m {
                impulses[k] = p[k] + lower[k];
            }
            gaps.extend((0..m).map(|k| w[k] + level(k)));
        };

        // Scales for the tolerances: largest penetration (m) and the impulse that would close it
        // alone (N·s).
        let mut gap_scale = 0.0_f64;
        let mut p_scale = 0.0_f64;
        for k in 0..m {
            if !inert[k] && gap[k] < 0.0 {
                gap_scale = gap_scale.max(-gap[k]);
                p_scale = p_scale.max(-gap[k] / (dt * sys.hdiag[k]));
            }
        }
        if gap_scale == 0.0 {
            // nothing penetrates: q = 0 satisfies the LCP
            let zero = vec![0.0; m];
            finish(&zero, &gap, impulses, &mut self.last_gaps);
            return Ok(stats);
        }
        let tol_w = self.tolerance * gap_scale;
        let tol_p = 1e-3 * self.tolerance * p_scale;

        let mut p = vec![0.0; m];
        let mut w = vec![0.0; m];
        let mut du = vec![Vector3::zeros(); sys.node_w.len()];
        let residual = |p: &[f64], du: &mut [Vector3<f64>], w: &mut [f64]| {
            sys.node_velocity(p, du);
            for k in 0..m {
                w[k] = gap[k] + dt * sys.gap_rate(k, du);
            }
        };

        // Block principal pivoting on the regularized problem, each row at its lower bound,
        // free (on its level) or at its upper bound. A row that would close below its level
        // starts free, or at its upper bound if it has one (a pull-only row: no pull).
        let mut state: Vec<Bound> = (0..m)
            .map(|k| {
                if inert[k] || gap[k] >= 0.0 {
                    Bound::Lower
                } else if cap_of(k).is_finite() {
                    Bound::Upper
                } else {
                    Bound::Free
                }
            })
            .collect();
        let mut act: Vec<usize> = Vec::new();
        let mut x: Vec<f64> = Vec::new();
        let mut infeasible: Vec<(usize, Bound)> = Vec::new();
        // the free rows' gaps with the upper-bound rows pulling nothing (pull-only rows only)
        let mut w0 = if cap.is_empty() {
            Vec::new()
        } else {
            vec![0.0; m]
        };
        let mut best = usize::MAX;
        let mut backup = 0usize;
        let mut converged = false;
        let mut all_reused = true;
        let mut factor: Option<Factor> = None;
        while stats.iterations < self.max_iterations {
            stats.iterations += 1;
            act.clear();
            act.extend((0..m).filter(|&k| state[k] == Bound::Free));
            p.iter_mut().for_each(|v| *v = 0.0);
            let mut at_upper = false;
            for k in 0..m {
                if state[k] == Bound::Upper {
                    p[k] = cap_of(k);
                    at_upper = true;
                }
            }
            // the free rows' right-hand side: their gaps with the rows at their upper bound
            if at_upper {
                residual(&p, &mut du, &mut w0);
            }
            factor = None;
            if !act.is_empty() {
                match self.factorize(&sys, &act) {
                    Some((mut f, reused)) => {
                        stats.factorizations += 1;
                        if !reused {
                            stats.symbolic_builds += 1;
                            all_reused = false;
                        }
                        x.clear();
                        if at_upper {
                            x.extend(act.iter().map(|&k| -w0[k] / dt));
                        } else {
                            x.extend(act.iter().map(|&k| -gap[k] / dt));
                        }
                        f.solve_in_place(&mut x);
                        for (s, &k) in act.iter().enumerate() {
                            p[k] = x[s];
                        }
                        factor = Some(f);
                    }
                    None => break, // factorization failed: Gauss-Seidel fallback below
                }
            }
            residual(&p, &mut du, &mut w);
            infeasible.clear();
            infeasible.extend(
                (0..m)
                    .filter(|&k| !inert[k])
                    .filter_map(|k| match state[k] {
                        Bound::Free if p[k] < -tol_p => Some((k, Bound::Lower)),
                        Bound::Free if p[k] > cap_of(k) + tol_p => Some((k, Bound::Upper)),
                        Bound::Lower if w[k] < -tol_w => Some((k, Bound::Free)),
                        Bound::Upper if w[k] > tol_w => Some((k, Bound::Free)),
                        _ => None,
                    }),
            );
            if infeasible.is_empty() {
                converged = true;
                break;
            }
            if infeasible.len() < best {
                best = infeasible.len();
                backup = BLOCK_BACKUP;
                infeasible.iter().for_each(|&(k, to)| state[k] = to);
            } else if backup > 0 {
                backup -= 1;
                infeasible.iter().for_each(|&(k, to)| state[k] = to);
            } else {
                let (k, to) = *infeasible.last().expect("non-empty");
                state[k] = to;
            }
        }
        stats.symbolic_reused = all_reused && stats.factorizations > 0;

        if converged {
            // Iterative refinement on the final active set: solve H_AA δ = r with the regularized
            // factor, r the unregularized residual; keep the result only if it is better.
            if let Some(f) = factor.as_mut() {
                let before = complementarity_error(&p, &w, &inert, &cap_of);
                let mut q = p.clone();
                let mut wq = w.clone();
                for _ in 0..self.refinement_steps {
                    x.clear();
                    x.extend(act.iter().map(|&k| -wq[k] / dt));
                    f.solve_in_place(&mut x);
                    for (s, &k) in act.iter().enumerate() {
                        q[k] += x[s];
                    }
                    residual(&q, &mut du, &mut wq);
                }
                clamp_to_bounds(&mut q, &cap_of);
                residual(&q, &mut du, &mut wq);
                if complementarity_error(&q, &wq, &inert, &cap_of) <= before {
                    p = q;
                }
            }
        }
        clamp_to_bounds(&mut p, &cap_of);
        residual(&p, &mut du, &mut w);

        // NaN-propagating: `f64::max` would drop a NaN gap and let it pass the check below.
        // A pull-only row at its upper bound (no pull) may lie below its level: not a
        // penetration; its pair's contact row holds it at gap 0.
        let penetration = |p: &[f64], w: &[f64]| -> f64 {
            (0..m).filter(|&k| !inert[k]).fold(0.0_f64, |acc, k| {
                if acc.is_nan() || w[k].is_nan() {
                    f64::NAN
                } else if cap_of(k).is_finite() && p[k] >= cap_of(k) {
                    acc
                } else {
                    acc.max(-w[k])
                }
            })
        };
        if !converged || penetration(&p, &w) > tol_w {
            // Warm start from a converged active set (only polishing needed); after a failed or
            // capped pivoting start from zero: an iterate of a wrong active set can hold huge
            // impulses (~1/ε) on redundant rows.
            if !converged {
                p.iter_mut().for_each(|v| *v = 0.0);
            }
            stats.gauss_seidel_sweeps =
                self.gauss_seidel(&sys, &gap, &inert, &cap_of, dt, tol_w, &mut p);
            residual(&p, &mut du, &mut w);
        }
        stats.max_penetration = penetration(&p, &w);
        // q z on the lower side, (c − q)(−z) on the upper (0 at a solution)
        stats.max_complementarity = (0..m).filter(|&k| !inert[k]).fold(0.0_f64, |acc, k| {
            let c = cap_of(k);
            let upper = if c.is_finite() {
                (c - p[k]) * (-w[k]).max(0.0)
            } else {
                0.0
            };
            acc.max((p[k] * w[k]).abs().max(upper.abs()))
        });
        finish(&p, &w, impulses, &mut self.last_gaps);
        // counted on the impulses, not on the shifted unknowns: a pull-only row that does not
        // pull has q = c > 0 but no impulse, a cohesive row at its full pull q = 0
        stats.active = impulses[..m].iter().filter(|&&v| v > 0.0).count();
        if stats.max_penetration.is_nan() || stats.max_penetration > tol_w {
            let worst = (0..m)
                .filter(|&k| !inert[k])
                .max_by(|&i, &j| (-w[i]).total_cmp(&-w[j]))
                .unwrap_or(0);
            return Err(Error::Numerical {
                time: f64::NAN,
                particle: rows.get(worst).map_or(0, |r| r.a as usize),
                reason: format!(
                    "contact solve left a penetration of {:.3e} m on row {worst} \
                     (tolerance {:.3e} m) after {} pivots and {} Gauss-Seidel sweeps",
                    stats.max_penetration, tol_w, stats.iterations, stats.gauss_seidel_sweeps
                ),
            });
        }
        Ok(stats)
    }

    /// Assembles H_AA + ε·diag(H_AA) for the active rows `act` (ascending) and factorizes it,
    /// reusing a cached symbolic factorization when the pattern is known. Returns the factor and
    /// whether the symbolic part was reused, or None if faer reports a failure.
    fn factorize(&mut self, sys: &System, act: &[usize]) -> Option<(Factor, bool)> {
        let n = act.len();
        let mut pos = vec![usize::MAX; sys.n_rows()];
        for (s, &k) in act.iter().enumerate() {
            pos[k] = s;
        }
        // Entries in a deterministic assembly order: the regularized diagonal first (it also
        // guarantees every diagonal entry is in the pattern), then node by node the products of
        // the active rows sharing that node (lower triangle; duplicates are summed by faer).
        let mut pairs: Vec<Pair<usize, usize>> = Vec::with_capacity(4 * n);
        let mut values: Vec<f64> = Vec::with_capacity(4 * n);
        for (s, &k) in act.iter().enumerate() {
            pairs.push(Pair::new(s, s));
            values.push(self.regularization * sys.hdiag[k]);
        }
        let mut local: Vec<(usize, Vector3<f64>)> = Vec::new();
        for j in 0..sys.node_w.len() {
            local.clear();
            for &(k, sign) in &sys.adj[sys.adj_start[j]..sys.adj_start[j + 1]] {
                if pos[k] != usize::MAX {
                    local.push((pos[k], sys.normal[k] * sign));
                }
            }
            let wj = sys.node_w[j];
            for s in 0..local.len() {
                for t in 0..=s {
                    // adj is ascending in row index, so local[s].0 ≥ local[t].0.
                    pairs.push(Pair::new(local[s].0, local[t].0));
                    values.push(wj * local[s].1.dot(&local[t].1));
                }
            }
        }

        let hit = self
            .cache
            .iter()
            .position(|c| c.symbolic.nrows() == n && c.pairs == pairs);
        let (pattern, reused) = match hit {
            Some(i) => (self.cache[i].clone(), true),
            None => {
                let (symbolic, argsort) =
                    SymbolicSparseColMat::<usize>::try_new_from_indices(n, n, &pairs).ok()?;
                let cholesky = factorize_symbolic_cholesky(
                    symbolic.as_ref(),
                    Side::Lower,
                    SymmetricOrdering::Amd,
                    CholeskySymbolicParams::default(),
                )
                .ok()?;
                let scratch = cholesky
                    .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default())
                    .or(cholesky.solve_in_place_scratch::<f64>(1, Par::Seq));
                let pattern = Arc::new(Pattern {
                    pairs,
                    symbolic,
                    argsort,
                    cholesky,
                    scratch,
                });
                if self.cache.len() == PATTERN_CACHE {
                    self.cache.remove(0);
                }
                self.cache.push(pattern.clone());
                (pattern, false)
            }
        };
        let matrix = SparseColMat::<usize, f64>::new_from_argsort(
            pattern.symbolic.clone(),
            &pattern.argsort,
            &values,
        )
        .ok()?;
        let mut l_values = vec![0.0; pattern.cholesky.len_val()];
        let mut buffer = MemBuffer::try_new(pattern.scratch).ok()?;
        pattern
            .cholesky
            .factorize_numeric_llt::<f64>(
                &mut l_values,
                matrix.as_ref(),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut buffer),
                Default::default(),
            )
            .ok()?;
        Some((
            Factor {
                pattern,
                values: l_values,
                buffer,
            },
            reused,
        ))
    }

    /// Projected Gauss-Seidel on the LCP, started from `p` (clamped ≥ 0). Converges for a
    /// positive semi-definite H with a feasible LCP (redundant rows included). Returns the number
    /// of sweeps.
    #[allow(clippy::too_many_arguments)]
    fn gauss_seidel(
        &self,
        sys: &System,
        gap: &[f64],
        inert: &[bool],
        cap_of: &dyn Fn(usize) -> f64,
        dt: f64,
        tol_w: f64,
        p: &mut [f64],
    ) -> usize {
        clamp_to_bounds(p, cap_of);
        let mut du = vec![Vector3::zeros(); sys.node_w.len()];
        sys.node_velocity(p, &mut du);
        let mut sweeps = 0;
        while sweeps < self.max_sweeps {
            sweeps += 1;
            let mut worst = 0.0_f64;
            for k in 0..sys.n_rows() {
                if inert[k] {
                    continue;
                }
                let wk = gap[k] + dt * sys.gap_rate(k, &du);
                worst = worst.max(row_violation(p[k], wk, cap_of(k)));
                let new = (p[k] - wk / (dt * sys.hdiag[k])).clamp(0.0, cap_of(k));
                let delta = new - p[k];
                if delta != 0.0 {
                    p[k] = new;
                    if let Some(j) = sys.ia[k] {
                        du[j] += sys.normal[k] * (sys.node_w[j] * delta);
                    }
                    if let Some(j) = sys.ib[k] {
                        du[j] -= sys.normal[k] * (sys.node_w[j] * delta);
                    }
                }
            }
            if worst <= 0.1 * tol_w {
                break;
            }
        }
        sweeps
    }
}

/// A row's violation of the (box) LCP in gap units (m), for the shifted impulse `q` ∈ [0, `cap`]
/// and gap `w`: at the lower bound the gap must not be negative, at the upper one not positive,
/// in between it must be zero.
fn row_violation(q: f64, w: f64, cap: f64) -> f64 {
    if q <= 0.0 {
        -w
    } else if q >= cap {
        w
    } else {
        w.abs()
    }
}

/// Largest violation of the LCP in gap units (m) over the rows ([`row_violation`]).
fn complementarity_error(
    p: &[f64],
    w: &[f64],
    inert: &[bool],
    cap_of: &dyn Fn(usize) -> f64,
) -> f64 {
    (0..p.len())
        .filter(|&k| !inert[k])
        .fold(0.0_f64, |e, k| e.max(row_violation(p[k], w[k], cap_of(k))))
}

/// Clamps each shifted impulse into its bounds [0, c_k].
fn clamp_to_bounds(p: &mut [f64], cap_of: &dyn Fn(usize) -> f64) {
    for (k, v) in p.iter_mut().enumerate() {
        *v = v.clamp(0.0, cap_of(k));
    }
}

/// Where a row's shifted impulse sits in block principal pivoting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Bound {
    /// q = 0 (a push row not pushing; a cohesive row at its full pull)
    Lower,
    /// 0 < q < c: the row is on its level
    Free,
    /// q = c (a pull-only row not pulling)
    Upper,
}

fn validate(rows: &[ContactRow], inv_mass: &[f64], dt: f64) -> Result<(), Error> {
    let bad = |name: String, reason: String| Error::InvalidArgument { name, reason };
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(bad(
            "dt".into(),
            format!("time step must be > 0 s, got {dt}"),
        ));
    }
    let n = inv_mass.len();
    let check_node = |k: usize, which: &str, g: u32| -> Result<(), Error> {
        let name = format!("rows[{k}].{which}");
        let w = *inv_mass.get(g as usize).ok_or_else(|| {
            bad(
                name.clone(),
                format!("node {g} out of range (inverse masses given for {n} nodes)"),
            )
        })?;
        if !(w >= 0.0 && w.is_finite()) {
            return Err(bad(
                name,
                format!("node {g} has inverse mass {w} 1/kg (must be finite and >= 0)"),
            ));
        }
        Ok(())
    };
    for (k, r) in rows.iter().enumerate() {
        check_node(k, "a", r.a)?;
        if let Some(b) = r.b {
            check_node(k, "b", b)?;
            if b == r.a {
                return Err(bad(
                    format!("rows[{k}].b"),
                    format!("a row cannot couple node {b} with itself"),
                ));
            }
        }
        let nn = r.normal.norm_squared();
        let deviation = (nn - 1.0).abs();
        if deviation.is_nan() || deviation > 1e-6 {
            return Err(bad(
                format!("rows[{k}].normal"),
                format!("normal must be a unit vector, |n| = {}", nn.sqrt()),
            ));
        }
        if !r.gap.is_finite() {
            return Err(bad(
                format!("rows[{k}].gap"),
                format!("gap must be finite, got {} m", r.gap),
            ));
        }
    }
    Ok(())
}

/// A cohesive row's bounds for [`LagrangeSolver::solve_bounded`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RowBound {
    /// Most negative impulse the row may carry (N·s, ≤ 0): its largest pull times Δt.
    pub lower: f64,
    /// Gap the row is held at while its pull is below the bound (m, ≥ 0).
    pub level: f64,
    /// The row only pulls (impulse ≤ 0): below its level the pair closes freely, and the
    /// contact at gap 0 is another row's (a cohesive link opened to `level` > 0 beside its
    /// pair's contact row). Without it the row also pushes, at its level.
    #[serde(default)]
    pub pull_only: bool,
}

fn validate_bounds(rows: &[ContactRow], bounds: &[RowBound]) -> Result<(), Error> {
    let bad = |name: String, reason: String| Error::InvalidArgument { name, reason };
    if !bounds.is_empty() && bounds.len() != rows.len() {
        return Err(bad(
            "bounds".into(),
            format!(
                "{} bounds given for {} rows (one per row, or none)",
                bounds.len(),
                rows.len()
            ),
        ));
    }
    for (k, b) in bounds.iter().enumerate() {
        if !(b.lower <= 0.0 && b.lower.is_finite()) {
            return Err(bad(
                format!("bounds[{k}].lower"),
                format!("must be finite and <= 0 N·s, got {}", b.lower),
            ));
        }
        if !(b.level >= 0.0 && b.level.is_finite()) {
            return Err(bad(
                format!("bounds[{k}].level"),
                format!("must be finite and >= 0 m, got {}", b.level),
            ));
        }
    }
    Ok(())
}

/// Applies the impulses to the node velocities: v_a += p·n/m_a, v_b −= p·n/m_b (m/s).
/// `rows` and `impulses` must have the same length (extra entries of the longer one are ignored).
pub fn apply_impulses(
    rows: &[ContactRow],
    impulses: &[f64],
    inv_mass: &[f64],
    velocities: &mut [Vector3<f64>],
) {
    for (r, &p) in rows.iter().zip(impulses) {
        if p == 0.0 {
            continue;
        }
        let a = r.a as usize;
        velocities[a] += r.normal * (p * inv_mass[a]);
        if let Some(b) = r.b {
            let b = b as usize;
            velocities[b] -= r.normal * (p * inv_mass[b]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::ContactGrid;

    /// `SolveStats::active` counts the rows with a positive impulse (its doc), not the shifted
    /// unknowns: a closing pair with its contact row and a pull-only link row beside it (the
    /// link does not pull while the pair closes) has one active row, and a cohesive row at
    /// its full pull none. (Counted on q = p − l, a read-only review found 2 for the first.)
    #[test]
    fn active_rows_are_those_with_a_positive_impulse() {
        let (m, dt) = (1e-15, 1e-10);
        let inv_mass = [1.0 / m, 1.0 / m];
        let row = ContactRow {
            a: 1,
            b: Some(0),
            normal: Vector3::x(),
            gap: -2e-9,
        };
        let link = RowBound {
            lower: -1e-20,
            level: 1e-9,
            pull_only: true,
        };
        let mut p = Vec::new();
        let st = LagrangeSolver::new()
            .solve_bounded(
                &[row, row],
                &[link, RowBound::default()],
                &inv_mass,
                dt,
                &mut p,
            )
            .unwrap();
        let positive = p.iter().filter(|&&v| v > 0.0).count();
        assert_eq!(positive, 1, "impulses {p:?}");
        assert_eq!(st.active, positive, "impulses {p:?}");
        // an opening pair held by a cohesive row (not pull-only) too weak to hold it: the row
        // pulls at its bound, no positive impulse
        let opening = ContactRow { gap: 4e-9, ..row };
        let weak = RowBound {
            lower: -1e-20,
            level: 1e-9,
            pull_only: false,
        };
        let st = LagrangeSolver::new()
            .solve_bounded(&[opening], &[weak], &inv_mass, dt, &mut p)
            .unwrap();
        assert!(p[0] < 0.0, "impulse {p:?}");
        assert_eq!(st.active, 0, "impulse {p:?}");
    }

    /// Gaps after the impulses, computed independently of the solver internals: velocity changes
    /// from [`apply_impulses`], then w_k = g_k + dt·n_k·(Δv_a − Δv_b).
    fn gaps_after(rows: &[ContactRow], p: &[f64], inv_mass: &[f64], dt: f64) -> Vec<f64> {
        let mut dv = vec![Vector3::zeros(); inv_mass.len()];
        apply_impulses(rows, p, inv_mass, &mut dv);
        rows.iter()
            .map(|r| {
                let ub = r.b.map_or(Vector3::zeros(), |b| dv[b as usize]);
                r.gap + dt * r.normal.dot(&(dv[r.a as usize] - ub))
            })
            .collect()
    }

    /// Certificate of the LCP: returns (max penetration (m), max |p·w| (N·s·m)) and asserts p ≥ 0.
    fn lcp_certificate(rows: &[ContactRow], p: &[f64], inv_mass: &[f64], dt: f64) -> (f64, f64) {
        assert!(p.iter().all(|&v| v >= 0.0), "negative impulse");
        let w = gaps_after(rows, p, inv_mass, dt);
        let pen = w.iter().fold(0.0_f64, |a, &v| a.max(-v));
        let comp = p
            .iter()
            .zip(&w)
            .fold(0.0_f64, |a, (&pk, &wk)| a.max((pk * wk).abs()));
        (pen, comp)
    }

    /// A reproducible uniform generator on [0, 1) (xorshift64 from `seed`).
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn wall_row(a: u32, gap: f64) -> ContactRow {
        ContactRow {
            a,
            b: None,
            normal: Vector3::z(),
            gap,
        }
    }

    /// Two flat 10×10 faces of nodes (spacing s, pinball radius s/2), the upper one (a) staggered
    /// by half a spacing so every interior node touches 4 pinballs of the other face, pressed
    /// together at `speed`. Rows from the grid search, gaps linearly predicted over dt.
    fn pressed_faces(n: usize, b_fixed: bool, speed: f64, dt: f64) -> (Vec<ContactRow>, Vec<f64>) {
        let s = 1e-6;
        let r = 0.5 * s;
        let mut x = Vec::new();
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                x.push(Vector3::new(i as f64 * s, j as f64 * s, 0.0));
                v.push(Vector3::new(0.0, 0.0, if b_fixed { 0.0 } else { speed }));
            }
        }
        for i in 0..n {
            for j in 0..n {
                x.push(Vector3::new(
                    (i as f64 + 0.5) * s,
                    (j as f64 + 0.5) * s,
                    0.70 * s,
                ));
                v.push(Vector3::new(0.0, 0.0, -speed));
            }
        }
        let nb = (n * n) as u32;
        let b: Vec<u32> = (0..nb).collect();
        let a: Vec<u32> = (nb..2 * nb).collect();
        let radii = vec![r; x.len()];
        let mut pairs = Vec::new();
        ContactGrid::new().find_pairs(&a, &b, &x, &radii, 0.0, &mut pairs);
        let mass = 8960.0 * s * s * s;
        let inv_mass: Vec<f64> = (0..x.len())
            .map(|k| {
                if b_fixed && k < nb as usize {
                    0.0
                } else {
                    1.0 / mass
                }
            })
            .collect();
        let rows = pairs
            .iter()
            .map(|&(i, j)| {
                let d = x[i as usize] - x[j as usize];
                let normal = d / d.norm();
                let gap = d.norm() - 2.0 * r + dt * normal.dot(&(v[i as usize] - v[j as usize]));
                ContactRow {
                    a: i,
                    b: Some(j),
                    normal,
                    gap,
                }
            })
            .collect();
        (rows, inv_mass)
    }

    /// Momentum balance: a single free node predicted to penetrate a rigid wall by g must receive
    /// exactly the impulse p = −g·m/dt that brings the end-of-step gap to zero (the definition of
    /// the Lagrange multiplier for one row). Tolerance 1e-12 relative (rounding and the 1e-10
    /// regularization removed by refinement).
    #[test]
    fn single_node_on_wall_gets_exact_impulse() {
        let m = 2.0e-15;
        let (gap, dt) = (-3.0e-9, 1.0e-10);
        let rows = [wall_row(0, gap)];
        let inv_mass = [1.0 / m];
        let mut p = Vec::new();
        let stats = LagrangeSolver::new()
            .solve(&rows, &inv_mass, dt, &mut p)
            .unwrap();
        let expected = -gap * m / dt;
        assert!(
            (p[0] - expected).abs() <= 1e-12 * expected,
            "{} vs {expected}",
            p[0]
        );
        assert_eq!(stats.active, 1);
        let mut v = vec![Vector3::new(0.0, 0.0, -5.0)];
        apply_impulses(&rows, &p, &inv_mass, &mut v);
        assert!((v[0].z - (-5.0 - gap / dt)).abs() <= 1e-12 * 30.0);
        let w = gaps_after(&rows, &p, &inv_mass, dt);
        assert!(w[0].abs() <= 1e-12 * gap.abs());
    }

    /// Momentum conservation: two free nodes of different masses colliding head-on exchange an
    /// equal and opposite impulse, so m1 v1 + m2 v2 is unchanged (1e-14 relative to |m v|) and the
    /// end-of-step gap is zero (1e-12 of the initial penetration). Analytic impulse
    /// p = −g/(dt (1/m1 + 1/m2)).
    #[test]
    fn head_on_pair_conserves_momentum_and_closes_gap() {
        let (m1, m2) = (1.0e-15, 3.5e-15);
        let dt = 1.0e-10;
        let (v1, v2) = (Vector3::new(-40.0, 3.0, 0.0), Vector3::new(25.0, 0.0, -1.0));
        let normal = Vector3::x(); // node 0 sits at +x of node 1
        let gap = 1.0e-10 + dt * normal.dot(&(v1 - v2));
        let rows = [ContactRow {
            a: 0,
            b: Some(1),
            normal,
            gap,
        }];
        let inv_mass = [1.0 / m1, 1.0 / m2];
        let mut p = Vec::new();
        LagrangeSolver::new()
            .solve(&rows, &inv_mass, dt, &mut p)
            .unwrap();
        let expected = -gap / (dt * (1.0 / m1 + 1.0 / m2));
        assert!((p[0] - expected).abs() <= 1e-12 * expected);
        let mut v = vec![v1, v2];
        let before = v1 * m1 + v2 * m2;
        apply_impulses(&rows, &p, &inv_mass, &mut v);
        let after = v[0] * m1 + v[1] * m2;
        let scale = m1 * v1.norm() + m2 * v2.norm();
        assert!(
            (after - before).norm() <= 1e-14 * scale,
            "{:e}",
            (after - before).norm()
        );
        let w = gaps_after(&rows, &p, &inv_mass, dt);
        assert!(w[0].abs() <= 1e-12 * gap.abs());
    }

    /// Redundant constraints (EUROPLEXUS pathology, physics.md §3): two 10×10 faces pressed
    /// together give 4 rows per interior node; with the lower face fixed each node has 4 rows on 3
    /// degrees of freedom, so H is singular. The solve must succeed with no penetration above
    /// 1e-12 m (initial penetration ~1e-8 m), p ≥ 0, and complementarity |p·w| ≈ 0. Same with
    /// both faces free.
    #[test]
    fn pressed_flat_faces_with_dependent_rows() {
        let dt = 1e-9;
        for b_fixed in [true, false] {
            let (rows, inv_mass) = pressed_faces(10, b_fixed, 5.0, dt);
            assert!(rows.len() > 300, "only {} rows", rows.len());
            let min_gap = rows.iter().fold(0.0_f64, |a, r| a.min(r.gap));
            assert!(min_gap < -5e-9);
            let mut p = Vec::new();
            let stats = LagrangeSolver::new()
                .solve(&rows, &inv_mass, dt, &mut p)
                .unwrap();
            let (pen, comp) = lcp_certificate(&rows, &p, &inv_mass, dt);
            assert!(pen <= 1e-12, "b_fixed {b_fixed}: penetration {pen:e} m");
            // |p w| scale: impulse ~ m·v ~ 1e-14 N·s times gap ~1e-8 m.
            let p_max = p.iter().fold(0.0_f64, |a, &v| a.max(v));
            assert!(
                comp <= 1e-9 * p_max * min_gap.abs(),
                "complementarity {comp:e}"
            );
            assert_eq!(stats.gauss_seidel_sweeps, 0, "{stats:?}");
            assert!(stats.active > 0 && stats.max_penetration <= 1e-12);
            if b_fixed {
                // The pathology is real: without regularization the Cholesky factorization of the
                // singular H fails, and the projected Gauss-Seidel fallback must take over.
                let mut plain = LagrangeSolver::new();
                plain.regularization = 0.0;
                let st = plain.solve(&rows, &inv_mass, dt, &mut p).unwrap();
                assert!(
                    st.factorizations == 0 && st.gauss_seidel_sweeps > 0,
                    "{st:?}"
                );
                let (pen, _) = lcp_certificate(&rows, &p, &inv_mass, dt);
                assert!(pen <= 1e-12, "fallback penetration {pen:e} m");
            }
        }
    }

    /// Redundant constraints: the same row given twice (a node on a wall through two identical
    /// rows, and a node pair listed twice) has a singular 2×2 H. The total impulse must still be
    /// the single-row value (1e-12 relative) with a zero end gap.
    #[test]
    fn duplicate_rows_solve() {
        let (m, dt, gap) = (1e-15, 1e-10, -2e-9);
        let rows = [wall_row(0, gap), wall_row(0, gap)];
        let inv_mass = [1.0 / m, 1.0 / m];
        let mut p = Vec::new();
        let mut solver = LagrangeSolver::new();
        solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
        let total = p[0] + p[1];
        assert!((total + gap * m / dt).abs() <= 1e-12 * (gap * m / dt).abs());
        let (pen, _) = lcp_certificate(&rows, &p, &inv_mass, dt);
        assert!(pen <= 1e-12 * gap.abs());

        let pair = ContactRow {
            a: 1,
            b: Some(0),
            normal: Vector3::y(),
            gap,
        };
        let rows = [pair, pair, pair];
        solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
        let total: f64 = p.iter().sum();
        let expected = -gap / (dt * 2.0 / m);
        assert!((total - expected).abs() <= 1e-12 * expected);
        let (pen, _) = lcp_certificate(&rows, &p, &inv_mass, dt);
        assert!(pen <= 1e-12 * gap.abs());

        // Inconsistent duplicates: two wall rows on one node with different penetrations. The
        // deeper one decides; the shallower ends open (w = 1e-9 m) with zero impulse.
        let rows = [wall_row(0, -1e-9), wall_row(0, -2e-9)];
        solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
        assert_eq!(p[0], 0.0);
        assert!((p[1] - 2e-9 * m / dt).abs() <= 1e-12 * 2e-9 * m / dt);
        let w = gaps_after(&rows, &p, &inv_mass, dt);
        assert!((w[0] - 1e-9).abs() <= 1e-12 * 1e-9 && w[1].abs() <= 1e-12 * 2e-9);
    }

    /// Compression only: a separating pair (g > 0) gets no impulse, and a pair that starts
    /// penetrating but is opened by another contact (a wall pushing node 1 up and away from node
    /// 0 along a 45° pinball normal) must be released (p = 0, w > 0), not pulled together. The
    /// analytic solution is the wall row alone: p_wall = −g_wall·m/dt (1e-12 relative).
    #[test]
    fn tensile_pairs_get_zero_impulse() {
        let (m, dt) = (1e-15, 1e-10);
        let inv_mass = [1.0 / m, 1.0 / m];
        let separating = ContactRow {
            a: 1,
            b: Some(0),
            normal: Vector3::x(),
            gap: 4e-9,
        };
        let mut p = Vec::new();
        let mut solver = LagrangeSolver::new();
        let stats = solver.solve(&[separating], &inv_mass, dt, &mut p).unwrap();
        assert_eq!(p, vec![0.0]);
        assert_eq!(stats.active, 0);

        let diag = Vector3::new(1.0, 0.0, 1.0).normalize();
        let rows = [
            ContactRow {
                a: 1,
                b: Some(0),
                normal: diag,
                gap: -1e-10,
            },
            wall_row(1, -5e-9),
        ];
        let stats = solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
        assert_eq!(p[0], 0.0, "{stats:?}");
        assert!((p[1] - 5e-9 * m / dt).abs() <= 1e-12 * 5e-9 * m / dt);
        let w = gaps_after(&rows, &p, &inv_mass, dt);
        assert!(w[0] > 1e-9 && w[1].abs() <= 1e-12 * 5e-9);
        assert!(
            stats.iterations >= 2,
            "the pair row had to be released: {stats:?}"
        );
    }

    /// Symbolic reuse: solving the same contact configuration again (and again with different gap
    /// values but the same active set) must reuse the cached symbolic factorization, and give the
    /// same impulses bit for bit as a fresh solver (determinism).
    #[test]
    fn symbolic_factorization_is_reused_when_pattern_repeats() {
        let dt = 1e-9;
        let (rows, inv_mass) = pressed_faces(10, false, 5.0, dt);
        let mut solver = LagrangeSolver::new();
        let mut p1 = Vec::new();
        let s1 = solver.solve(&rows, &inv_mass, dt, &mut p1).unwrap();
        assert!(s1.symbolic_builds >= 1 && !s1.symbolic_reused, "{s1:?}");
        let mut p2 = Vec::new();
        let s2 = solver.solve(&rows, &inv_mass, dt, &mut p2).unwrap();
        assert!(s2.symbolic_reused && s2.symbolic_builds == 0, "{s2:?}");
        assert_eq!(p1, p2);
        // Same rows, slightly deeper penetration: same active sets, new values.
        let deeper: Vec<ContactRow> = rows
            .iter()
            .map(|r| ContactRow {
                gap: r.gap * 1.01,
                ..*r
            })
            .collect();
        let mut p3 = Vec::new();
        let s3 = solver.solve(&deeper, &inv_mass, dt, &mut p3).unwrap();
        assert!(s3.symbolic_reused, "{s3:?}");
        let (pen, _) = lcp_certificate(&deeper, &p3, &inv_mass, dt);
        assert!(pen <= 1e-12);
        // Determinism: a fresh solver gives identical bits.
        let mut p4 = Vec::new();
        LagrangeSolver::new()
            .solve(&rows, &inv_mass, dt, &mut p4)
            .unwrap();
        assert_eq!(p1, p4);
    }

    /// LCP certificate on a random contact cloud: p ≥ 0, end gaps w ≥ −1e-9·max|g|, and
    /// complementarity p_k·w_k ≈ 0 (1e-9 of the product scales) for every row; the projected
    /// Gauss-Seidel fallback (forced by max_iterations = 0) must satisfy the same certificate.
    #[test]
    fn complementarity_holds_on_random_cloud_and_in_fallback() {
        let dt = 1e-9;
        let mut rnd = uniform(12345);
        let n = 400;
        let s = 1e-6;
        let x: Vec<Vector3<f64>> = (0..n)
            .map(|_| Vector3::new(rnd() * 8.0 * s, rnd() * 8.0 * s, rnd() * 4.0 * s))
            .collect();
        let v: Vec<Vector3<f64>> = (0..n)
            .map(|_| Vector3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 20.0)
            .collect();
        let radii: Vec<f64> = (0..n).map(|_| 0.45 * s + 0.2 * s * rnd()).collect();
        let inv_mass: Vec<f64> = (0..n)
            // Some fixed nodes, all in set b, so no row is inert.
            .map(|k| {
                if k % 34 == 1 {
                    0.0
                } else {
                    1.0 / (1e-14 * (0.5 + rnd()))
                }
            })
            .collect();
        let a: Vec<u32> = (0..n as u32).filter(|k| k % 2 == 0).collect();
        let b: Vec<u32> = (0..n as u32).filter(|k| k % 2 == 1).collect();
        let mut pairs = Vec::new();
        ContactGrid::new().find_pairs(&a, &b, &x, &radii, 0.0, &mut pairs);
        let rows: Vec<ContactRow> = pairs
            .iter()
            .map(|&(i, j)| {
                let d = x[i as usize] - x[j as usize];
                let normal = d / d.norm();
                ContactRow {
                    a: i,
                    b: Some(j),
                    normal,
                    gap: d.norm() - radii[i as usize] - radii[j as usize]
                        + dt * normal.dot(&(v[i as usize] - v[j as usize])),
                }
            })
            .collect();
        assert!(rows.len() > 200);
        let gmax = rows.iter().fold(0.0_f64, |a, r| a.max(-r.gap));
        for forced_fallback in [false, true] {
            let mut solver = LagrangeSolver::new();
            if forced_fallback {
                solver.max_iterations = 0;
            }
            let mut p = Vec::new();
            let stats = solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
            assert_eq!(stats.gauss_seidel_sweeps > 0, forced_fallback, "{stats:?}");
            let (pen, comp) = lcp_certificate(&rows, &p, &inv_mass, dt);
            assert!(pen <= 1e-9 * gmax, "fallback {forced_fallback}: {pen:e}");
            let p_max = p.iter().fold(0.0_f64, |a, &v| a.max(v));
            assert!(
                comp <= 1e-8 * p_max * gmax,
                "fallback {forced_fallback}: {comp:e}"
            );
        }
    }

    /// Regression for progressive penetration in long, smooth contact (EUROPLEXUS, physics.md
    /// §3): a node pressed against a concave circular wall (radius 10 µm) while sliding along it
    /// for 20 000 steps. The linearized gap errs inwards by ~(v dt)²/(2 R_w) per step, but the next
    /// step's gap contains that error and removes it: the penetration must stay bounded by that
    /// one-step error (times 2) and must not grow (last 1000 steps vs first 1000).
    #[test]
    fn no_progressive_penetration_in_long_sliding_contact() {
        let (rw, ra) = (10e-6, 0.5e-6);
        let (m, dt, v_t, g) = (1e-15, 1e-10, 50.0, 1e11);
        let inv_mass = [1.0 / m];
        let mut x = Vector3::new(rw - ra, 0.0, 0.0);
        let mut v = Vector3::new(0.0, v_t, 0.0);
        let mut solver = LagrangeSolver::new();
        let mut p = Vec::new();
        let steps = 20_000;
        let mut pen = Vec::with_capacity(steps);
        for _ in 0..steps {
            // Outward body force (m/s²) pressing the node onto the wall.
            v += x.normalize() * (g * dt);
            let normal = -x.normalize(); // from the wall towards the node (inwards)
            let gap_now = rw - x.norm() - ra;
            let rows = [ContactRow {
                a: 0,
                b: None,
                normal,
                gap: gap_now + dt * normal.dot(&v),
            }];
            solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
            let mut vs = [v];
            apply_impulses(&rows, &p, &inv_mass, &mut vs);
            v = vs[0];
            x += v * dt;
            pen.push((x.norm() + ra - rw).max(0.0));
        }
        let one_step = (v_t * dt).powi(2) / (2.0 * rw);
        let first = pen[..1000].iter().fold(0.0_f64, |a, &b| a.max(b));
        let last = pen[steps - 1000..].iter().fold(0.0_f64, |a, &b| a.max(b));
        // The contact is really exercised: the one-step linearization error shows up.
        assert!(first > 0.1 * one_step, "{first:e} vs {one_step:e}");
        assert!(
            first <= 2.0 * one_step && last <= 2.0 * one_step,
            "{first:e} {last:e} {one_step:e}"
        );
        assert!(
            last <= 1.5 * first + 1e-20,
            "penetration grows: {first:e} → {last:e}"
        );
    }

    /// Bad input is an error naming the field, never a panic.
    #[test]
    fn invalid_rows_are_reported() {
        let mut solver = LagrangeSolver::new();
        let mut p = Vec::new();
        let inv_mass = [1.0, 1.0];
        let err = |rows: &[ContactRow], dt: f64, solver: &mut LagrangeSolver, p: &mut Vec<f64>| {
            match solver.solve(rows, &inv_mass, dt, p) {
                Err(Error::InvalidArgument { name, .. }) => name,
                other => panic!("expected an error, got {other:?}"),
            }
        };
        let good = wall_row(0, -1e-9);
        assert_eq!(err(&[good], 0.0, &mut solver, &mut p), "dt");
        let r = ContactRow { a: 5, ..good };
        assert_eq!(err(&[r], 1e-9, &mut solver, &mut p), "rows[0].a");
        let r = ContactRow { b: Some(0), ..good };
        assert_eq!(err(&[good, r], 1e-9, &mut solver, &mut p), "rows[1].b");
        let r = ContactRow {
            normal: Vector3::new(0.0, 0.0, 2.0),
            ..good
        };
        assert_eq!(err(&[r], 1e-9, &mut solver, &mut p), "rows[0].normal");
        let r = ContactRow {
            gap: f64::NAN,
            ..good
        };
        assert_eq!(err(&[r], 1e-9, &mut solver, &mut p), "rows[0].gap");
        // Rows between fixed nodes are inert: zero impulse, reported, no error.
        let stats = solver.solve(&[good], &[0.0], 1e-9, &mut p).unwrap();
        assert_eq!((stats.inert, p[0]), (1, 0.0));
        // bounds: one per row, lower ≤ 0, level ≥ 0, all finite; an inert row gets no pull
        let berr = |b: &[RowBound], solver: &mut LagrangeSolver, p: &mut Vec<f64>| match solver
            .solve_bounded(&[good], b, &inv_mass, 1e-9, p)
        {
            Err(Error::InvalidArgument { name, .. }) => name,
            other => panic!("expected an error, got {other:?}"),
        };
        let b = RowBound::default();
        assert_eq!(berr(&[b, b], &mut solver, &mut p), "bounds");
        let bad = RowBound { lower: 1e-20, ..b };
        assert_eq!(berr(&[bad], &mut solver, &mut p), "bounds[0].lower");
        let bad = RowBound { level: -1e-9, ..b };
        assert_eq!(berr(&[bad], &mut solver, &mut p), "bounds[0].level");
        let bad = RowBound {
            level: f64::NAN,
            ..b
        };
        assert_eq!(berr(&[bad], &mut solver, &mut p), "bounds[0].level");
        let pull = RowBound {
            lower: -1e-6,
            level: 0.0,
            pull_only: false,
        };
        solver
            .solve_bounded(&[good], &[pull], &[0.0], 1e-9, &mut p)
            .unwrap();
        assert_eq!(p[0], 0.0);
    }

    /// The box LCP of pull-only rows: the pressed faces (two 10×10 faces at 5 m/s), every
    /// third pair also linked by a pull-only cohesive row at a level h of 0–20 nm and a pull of
    /// up to the impulse that stops 2 m/s, beside its contact row (the solver's layout). The
    /// certificate, from gaps computed independently of the solver: contact rows p ≥ 0, w ≥ 0,
    /// p w = 0; pull-only rows l ≤ p ≤ 0 with p = l ⇒ w ≥ h, p = 0 ⇒ w ≤ h, in between w = h
    /// (tolerance 1e-12 m; the pivoting's is 1e-9 of the largest penetration, 5 nm here).
    #[test]
    fn pull_only_rows_solve_the_box_lcp() {
        let dt = 1e-9;
        let (mut rows, inv_mass) = pressed_faces(10, false, 5.0, dt);
        let n_contact = rows.len();
        let mut bounds = vec![RowBound::default(); n_contact];
        let mut rnd = uniform(777);
        for k in (0..n_contact).step_by(3) {
            let r = rows[k];
            let m = 1.0 / inv_mass[r.a as usize];
            rows.push(r);
            bounds.push(RowBound {
                lower: -2.0 * m * rnd(),
                level: 20e-9 * rnd(),
                pull_only: true,
            });
        }
        let mut solver = LagrangeSolver::new();
        let mut p = Vec::new();
        solver
            .solve_bounded(&rows, &bounds, &inv_mass, dt, &mut p)
            .unwrap();
        let w = gaps_after(&rows, &p, &inv_mass, dt);
        let tol = 1e-12;
        let mut free = 0;
        for k in 0..rows.len() {
            let (b, pk, wk) = (bounds[k], p[k], w[k]);
            if !b.pull_only {
                assert!(pk >= 0.0 && wk >= -tol, "row {k}: p {pk:e}, w {wk:e}");
                assert!(pk == 0.0 || wk.abs() <= tol, "row {k}: p {pk:e}, w {wk:e}");
                continue;
            }
            let z = wk - b.level;
            assert!(
                pk >= b.lower && pk <= 0.0,
                "row {k}: p {pk:e} outside [{:e}, 0]",
                b.lower
            );
            if pk == b.lower {
                assert!(
                    z >= -tol,
                    "row {k}: full pull, yet below its level by {z:e} m"
                );
            } else if pk == 0.0 {
                free += 1;
                assert!(
                    z <= tol,
                    "row {k}: no pull, yet beyond its level by {z:e} m"
                );
            } else {
                assert!(z.abs() <= tol, "row {k}: pulling off its level by {z:e} m");
            }
        }
        // the faces press together: most linked pairs close below their level, freely
        assert!(free > 0, "no pull-only row closed freely");
    }

    /// Performance record (printed): ~1000 rows of two staggered 16×16 faces pressed together;
    /// a cold solve (symbolic factorization built) and a warm one (reused). Asserts the LCP
    /// certificate only; timings are for the report.
    #[test]
    fn thousand_row_solve_timing() {
        let dt = 1e-9;
        let (rows, inv_mass) = pressed_faces(16, false, 5.0, dt);
        let mut solver = LagrangeSolver::new();
        let mut p = Vec::new();
        let t0 = std::time::Instant::now();
        let cold = solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
        let t_cold = t0.elapsed();
        let t1 = std::time::Instant::now();
        let warm = solver.solve(&rows, &inv_mass, dt, &mut p).unwrap();
        let t_warm = t1.elapsed();
        eprintln!(
            "lagrange: {} rows, cold {:?} ({} pivots, {} symbolic), warm {:?} (reused {})",
            rows.len(),
            t_cold,
            cold.iterations,
            cold.symbolic_builds,
            t_warm,
            warm.symbolic_reused
        );
        assert!(rows.len() >= 900);
        let (pen, _) = lcp_certificate(&rows, &p, &inv_mass, dt);
        assert!(pen <= 1e-12);
    }
}
