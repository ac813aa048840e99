//! Reference-configuration neighbour lists and the precomputed kernel data of every pair.
//!
//! Built once: total-Lagrangian SPH never searches neighbours in the time loop (unless the
//! scene moves the reference configuration, `numerics.reference_update`:
//! [`Neighbors::rebuild`]).
//! Gradient convention (physics.md §1): g_ij = ∇_{X_j} W(|X_j − X_i|) = W'(r) (X_j − X_i)/r,
//! shape matrix K_i = Σ_j V_j (X_j − X_i) ⊗ g_ij, corrected gradient g̃_ij = K_i⁻ᵀ g_ij, so that
//! F_i = Σ_j V_j (x_j − x_i) ⊗ g̃_ij reproduces any affine field exactly — at surface particles
//! too, where the kernel support is cut by the free surface (the special treatment of boundary
//! nodes: their K_i differs from the interior −I and is inverted per particle, by SVD
//! pseudo-inverse when ill-conditioned).

use super::{widen, Wendland, M3, V3};
use serde::{Deserialize, Serialize};

/// Unit outward normal of a boundary particle from Σ_j V_j g_ij over its pairs (zero if that
/// sum vanishes). g_ij points from j to i (W' < 0), so the sum points away from the missing
/// neighbours' side of the support, i.e. outward.
fn outward_normal(sum_grad_vol: V3) -> V3 {
    let n = sum_grad_vol.norm();
    if n > 0.0 {
        sum_grad_vol / n
    } else {
        V3::zeros()
    }
}

/// The fixed reference-kernel data of a pair (i → j), in single precision (the passes stream
/// it): every use — K, the passes, the normals — takes these rounded values, so the gradient
/// correction stays exact (F of an affine motion is its matrix to round-off).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PairKernel {
    /// V0_j g_ij, 1/m (m³ · 1/m⁴): F_i = (Σ (x_j − x_i) ⊗ V0_j g_ij) K_i⁻¹
    /// ([`Neighbors::def_grad`]).
    pub grad: [f32; 3],
    /// What the force pass's pair terms read: [W(|X_j − X_i|) (1/m³; the hourglass weight,
    /// after a reference update capped at W(dx) |X_j − X_i|²/dx²: [`Neighbors::rebuild`]),
    /// W'(|X_j − X_i|) (1/m⁴, ≤ 0), 1/|X_j − X_i|² (1/m²)]; all zero for a detached pair.
    pub coef: [f32; 3],
}

impl PairKernel {
    /// The pair's term V0_j W_ij / r0² of [`Neighbors::hg_weight`] (1/m²), for the
    /// neighbour's volume `vol0_j` (m³).
    #[inline]
    fn hg_weight(&self, vol0_j: f64) -> f64 {
        vol0_j * self.coef[0] as f64 * self.coef[2] as f64
    }

    /// The bit pattern, the key under which equal entries are shared.
    fn bits(&self) -> [u32; 6] {
        let (g, c) = (self.grad, self.coef);
        [g[0], g[1], g[2], c[0], c[1], c[2]].map(f32::to_bits)
    }
}

/// Compressed neighbour lists with per-pair kernel data.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Neighbors {
    /// CSR offsets: neighbours of i are `start[i]..start[i + 1]`.
    pub start: Vec<u32>,
    /// Neighbour indices.
    pub index: Vec<u32>,
    /// Per pair, the entry of [`Neighbors::kernels`] that holds its reference-kernel data. On
    /// a lattice most pairs of a body share one of a few dozen entries (one per neighbour
    /// offset), so the passes stream 4 bytes per pair instead of 24 and read the entries from
    /// a table that stays in cache (after a reference update, in a deformed configuration,
    /// nearly every pair has its own entry). Entry 0 is all zeros: a detached pair.
    pub pair_kernel: Vec<u32>,
    /// The distinct reference-kernel data of the pairs ([`PairKernel`]), in order of first
    /// appearance; entry 0 is a detached pair's (zeros).
    pub kernels: Vec<PairKernel>,
    /// W(|X_j − X_i|) per pair, 1/m³ (zero: the pair is detached).
    pub w: Vec<f64>,
    /// Reverse pair: for pair slot q of (i → j), the slot of (j → i) in j's list.
    pub rev: Vec<u32>,
    /// Per particle, its first owned pair slot (the suffix of its sorted list with j > i;
    /// [`Neighbors::owned_start`]), fixed with the lists: the passes read it instead of
    /// searching the list.
    pub own: Vec<u32>,
    /// Σ_j V0_j g_ij per particle (of the rounded gradients), 1/m (≈ 0 in the interior): the
    /// force pass's own term (P_i K_i⁻ᵀ) Σ_j V0_j g_ij.
    pub sum_grad: Vec<V3>,
    /// K_i⁻ᵀ per particle (dimensionless).
    pub kinv_t: Vec<M3>,
    /// Σ_j V0_j W_ij / |X_j − X_i|² per particle over its attached pairs (of the rounded
    /// hourglass weights, [`PairKernel::coef`]), 1/m²: the elastic hourglass springs' total
    /// stiffness on particle i is α E V0_i times this, and the stable step reads it
    /// (`tlsph::step_chunk`).
    pub hg_weight: Vec<f64>,
    /// Surface (boundary) particle flags, from the reference configuration.
    pub surface: Vec<bool>,
    /// Outward unit normal estimate at surface particles (zero inside).
    pub normal: Vec<V3>,
}

impl Neighbors {
    /// Builds the lists for particles at reference positions `x0` with volumes `vol0`; pairs
    /// only form within one body. `dx` is the lattice spacing (m) and `kernel` the kernel.
    pub fn build(x0: &[V3], vol0: &[f64], body: &[u8], dx: f64, kernel: &Wendland) -> Neighbors {
        let (mut nb, _) = Self::pairs(x0, vol0, body, None, None, kernel);
        // Surface particles: on the cubic lattice, a particle is on the boundary when any of
        // its 26 nearest sites (distance ≤ √3 dx) is missing — its kernel support is cut.
        let n = x0.len();
        for i in 0..n {
            let near = nb
                .range(i)
                .filter(|&p| (x0[nb.index[p] as usize] - x0[i]).norm() < 1.8 * dx)
                .count();
            if near < 26 {
                nb.surface[i] = true;
                nb.normal[i] = outward_normal(nb.sum_grad[i]);
            }
        }
        nb
    }

    /// The lists of a new reference configuration `x0` (the current positions, when the
    /// solver moves the reference there): neighbours searched again within the support,
    /// kernel data and corrections rebuilt; no pairs for `eroded` particles (their K⁻ᵀ and
    /// Σ g are zero, as after [`Neighbors::detach`]). The surface flags are this table's —
    /// the material's surface does not change with the reference — and the normals this
    /// table's mapped to the new configuration, `normal`, given by the caller (unit, zero
    /// inside). `dx` is the lattice spacing (m): a pair closer than it (a compressed
    /// direction) gets the hourglass weight W(dx) r0²/dx² instead of W(r0) where that is
    /// smaller ([`PairKernel::coef`]), so that its hourglass spring is no stiffer than a
    /// nearest lattice pair's — the stable step, which follows the pairs' stretch, would not
    /// hold for a spring W(r0)/r0² many times stiffer. Also returns, per particle, K's
    /// smallest over its largest singular value (1 for an eroded particle): a neighbourhood
    /// flattened to a sheet or a line has a nearly singular K.
    #[allow(clippy::too_many_arguments)]
    pub fn rebuild(
        &self,
        x0: &[V3],
        vol0: &[f64],
        body: &[u8],
        eroded: &[bool],
        normal: Vec<V3>,
        dx: f64,
        kernel: &Wendland,
    ) -> (Neighbors, Vec<f64>) {
        let cap = kernel.value(dx) / (dx * dx);
        let (mut nb, ratio) = Self::pairs(x0, vol0, body, Some(eroded), Some(cap), kernel);
        nb.surface = self.surface.clone();
        nb.normal = normal;
        (nb, ratio)
    }

    /// The pairs within the support (within one body, none of an `eroded` particle), their
    /// kernel data and corrections (and K's conditioning per particle, smallest over largest
    /// singular value); no surface particles yet. With `hourglass_cap` (1/m⁵),
    /// a pair's hourglass weight W/r0² is at most that ([`Neighbors::rebuild`]).
    fn pairs(
        x0: &[V3],
        vol0: &[f64],
        body: &[u8],
        eroded: Option<&[bool]>,
        hourglass_cap: Option<f64>,
        kernel: &Wendland,
    ) -> (Neighbors, Vec<f64>) {
        let n = x0.len();
        let gone = |i: usize| eroded.is_some_and(|e| e[i]);
        let h = kernel.support();
        // Cell grid with cell size h.
        // (eroded particles are free point masses that may have flown far: not in the grid)
        let (lo, hi) = bounds(
            x0.iter()
                .enumerate()
                .filter(|&(i, _)| !gone(i))
                .map(|(_, x)| x),
        );
        let dims = ((hi - lo) / h).map(|v| (v.floor() as i64 + 1).max(1));
        let cell_of = |p: &V3| -> (i64, i64, i64) {
            let c = (p - lo) / h;
            (c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64)
        };
        let ncell = (dims.x * dims.y * dims.z) as usize;
        let lin = |c: (i64, i64, i64)| (c.0 + dims.x * (c.1 + dims.y * c.2)) as usize;
        let mut head = vec![u32::MAX; ncell];
        let mut next = vec![u32::MAX; n];
        for i in (0..n).rev().filter(|&i| !gone(i)) {
            let c = lin(cell_of(&x0[i]));
            next[i] = head[c];
            head[c] = i as u32;
        }
        let mut start = Vec::with_capacity(n + 1);
        let mut index = Vec::new();
        start.push(0u32);
        let mut local: Vec<(f64, u32)> = Vec::new();
        for i in 0..n {
            local.clear();
            if gone(i) {
                start.push(index.len() as u32);
                continue;
            }
            let c = cell_of(&x0[i]);
            for dz in -1..=1 {
                for dy in -1..=1 {
                    for dxc in -1..=1 {
                        let cc = (c.0 + dxc, c.1 + dy, c.2 + dz);
                        if cc.0 < 0
                            || cc.1 < 0
                            || cc.2 < 0
                            || cc.0 >= dims.x
                            || cc.1 >= dims.y
                            || cc.2 >= dims.z
                        {
                            continue;
                        }
                        let mut j = head[lin(cc)];
                        while j != u32::MAX {
                            let ju = j as usize;
                            if ju != i && body[ju] == body[i] {
                                let r = (x0[ju] - x0[i]).norm();
                                // (coincident particles, only possible in a moved reference,
                                // have no pair direction)
                                if r < h && r > 1e-9 * h {
                                    local.push((r, j));
                                }
                            }
                            j = next[ju];
                        }
                    }
                }
            }
            // Neighbour order: by index, for cache locality of the gathers.
            local.sort_by_key(|a| a.1);
            index.extend(local.iter().map(|a| a.1));
            start.push(index.len() as u32);
        }
        let m = index.len();
        let mut pair_kernel = vec![0u32; m];
        let mut kernels = vec![PairKernel::default()];
        let mut entry_of: std::collections::HashMap<[u32; 6], u32> =
            std::collections::HashMap::from([(PairKernel::default().bits(), 0)]);
        let mut w = vec![0.0; m];
        let mut kinv_t = vec![M3::zeros(); n];
        let mut sum_grad_vol = vec![V3::zeros(); n];
        let mut hg_weight = vec![0.0; n];
        let mut k_ratio = vec![1.0; n];
        for i in 0..n {
            let mut k = M3::zeros();
            for p in start[i] as usize..start[i + 1] as usize {
                let j = index[p] as usize;
                let d = x0[j] - x0[i];
                let r = d.norm();
                let wd = kernel.derivative(r);
                let g = d * (wd / r);
                let gv = g * vol0[j];
                w[p] = kernel.value(r);
                let pk = PairKernel {
                    grad: [gv.x as f32, gv.y as f32, gv.z as f32],
                    coef: [
                        hourglass_cap.map_or(w[p], |cap| w[p].min(cap * d.norm_squared())) as f32,
                        wd as f32,
                        (1.0 / d.norm_squared()) as f32,
                    ],
                };
                // (a lookup of bit patterns: no map iteration, so the entry order is that of
                // first appearance)
                pair_kernel[p] = *entry_of.entry(pk.bits()).or_insert_with(|| {
                    kernels.push(pk);
                    (kernels.len() - 1) as u32
                });
                let gv = widen(pk.grad);
                k += d * gv.transpose();
                sum_grad_vol[i] += gv;
                hg_weight[i] += pk.hg_weight(vol0[j]);
            }
            kinv_t[i] = if gone(i) {
                M3::zeros()
            } else {
                let (inv, ratio) = robust_inverse_cond(&k);
                k_ratio[i] = ratio;
                inv.transpose()
            };
        }
        let surface = vec![false; n];
        let normal = vec![V3::zeros(); n];
        let rev = reverse_pairs(&start, &index);
        let own = owned_starts(&start, &index);
        let nb = Neighbors {
            start,
            index,
            pair_kernel,
            kernels,
            w,
            rev,
            own,
            sum_grad: sum_grad_vol,
            kinv_t,
            hg_weight,
            surface,
            normal,
        };
        (nb, k_ratio)
    }

    /// Makes particle `i` a surface particle (an erosion exposed it), with the outward normal of
    /// its remaining (not detached) support, as [`Neighbors::build`] gives it.
    pub fn expose(&mut self, i: usize) {
        let sum: V3 = self.range(i).map(|q| self.grad(q)).sum();
        self.surface[i] = true;
        self.normal[i] = outward_normal(sum);
    }

    /// Detaches particle `i` from all its neighbours (both directions of every pair lose their
    /// kernel weights) and re-corrects the gradients (and the hourglass weights,
    /// [`Neighbors::hg_weight`], of volumes `vol0`) of the neighbours from their remaining
    /// pairs. Linear momentum stays conserved: the pair forces vanish in both directions.
    pub fn detach(&mut self, i: usize, x0: &[V3], vol0: &[f64]) {
        let mine: Vec<usize> = self.range(i).map(|q| self.index[q] as usize).collect();
        for q in self.range(i) {
            self.zero_pair(q);
        }
        self.kinv_t[i] = M3::zeros();
        self.sum_grad[i] = V3::zeros();
        self.hg_weight[i] = 0.0;
        for j in mine {
            let r = self.range(j);
            if let Ok(k) = self.index[r.clone()].binary_search(&(i as u32)) {
                self.zero_pair(r.start + k);
            }
            // Re-correct j from its remaining pairs.
            let mut kmat = M3::zeros();
            let mut sum = V3::zeros();
            let mut weight = 0.0;
            for q in self.range(j) {
                let k = self.index[q] as usize;
                let d = x0[k] - x0[j];
                kmat += d * self.grad(q).transpose();
                sum += self.grad(q);
                weight += self.kernel(q).hg_weight(vol0[k]);
            }
            let kinv_t = robust_inverse(&kmat).transpose();
            self.kinv_t[j] = kinv_t;
            self.sum_grad[j] = sum;
            self.hg_weight[j] = weight;
        }
    }

    /// Connected components of the intact bond graph of particles `0..n` (e.g. the
    /// projectile): a bond is a pair with a non-zero kernel weight (not detached) whose two
    /// particles are both below `n` and not `eroded`. Union-find in index order, so the
    /// labels are deterministic. Particles with no intact bond (eroded ones included) are
    /// free; every other particle belongs to exactly one fragment (≥ 2 particles).
    pub fn fragments(&self, n: usize, eroded: &[bool]) -> Fragments {
        let n = n.min(self.start.len().saturating_sub(1)).min(eroded.len());
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn root(parent: &mut [u32], mut a: u32) -> u32 {
            while parent[a as usize] != a {
                let up = parent[parent[a as usize] as usize];
                parent[a as usize] = up; // path halving
                a = up;
            }
            a
        }
        let mut bonded = vec![false; n];
        for i in 0..n {
            if eroded[i] {
                continue;
            }
            for q in self.range(i) {
                let j = self.index[q] as usize;
                if j >= n || eroded[j] || self.w[q] == 0.0 {
                    continue;
                }
                bonded[i] = true;
                bonded[j] = true;
                let (a, b) = (root(&mut parent, i as u32), root(&mut parent, j as u32));
                if a != b {
                    // the smaller index becomes the root: labels independent of pair order
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    parent[hi as usize] = lo;
                }
            }
        }
        let mut label = vec![u32::MAX; n];
        let mut members: Vec<Vec<u32>> = Vec::new();
        let mut of_root: Vec<u32> = vec![u32::MAX; n];
        let mut free = Vec::new();
        for i in 0..n {
            if !bonded[i] {
                free.push(i as u32);
                continue;
            }
            let r = root(&mut parent, i as u32) as usize;
            if of_root[r] == u32::MAX {
                of_root[r] = members.len() as u32;
                members.push(Vec::new());
            }
            label[i] = of_root[r];
            members[of_root[r] as usize].push(i as u32);
        }
        Fragments {
            label,
            members,
            free,
        }
    }

    fn zero_pair(&mut self, q: usize) {
        self.pair_kernel[q] = 0;
        self.w[q] = 0.0;
    }

    /// The reference-kernel data of pair slot `q` ([`PairKernel`]).
    #[inline]
    pub fn kernel(&self, q: usize) -> &PairKernel {
        &self.kernels[self.pair_kernel[q] as usize]
    }

    /// V0_j g_ij of pair slot `q`, 1/m (the stored single-precision value).
    #[inline]
    pub fn grad(&self, q: usize) -> V3 {
        widen(self.kernel(q).grad)
    }

    /// The first of particle i's pair slots that it owns (j > i: its sorted list's suffix);
    /// the force pass evaluates those pairs, the summing pass reads the others' owner slots.
    #[inline]
    pub fn owned_start(&self, i: usize) -> usize {
        self.own[i] as usize
    }

    /// The deformation gradient of particle `i` at positions `x` (m): (Σ_j (x_j − x_i) ⊗ V0_j
    /// g_ij) K_i⁻¹, the stress pass's formula in the same order.
    pub fn def_grad(&self, i: usize, x: &[V3]) -> M3 {
        self.uncorrected_grad(i, x) * self.kinv_t[i].transpose()
    }

    /// The uncorrected gradient Σ_j (x_j − x_i) ⊗ V0_j g_ij of a field `x` at particle `i`
    /// ([`Self::def_grad`] without K_i⁻¹). With `x` the velocities, (P K⁻ᵀ) : this is the
    /// particle's stress power P : Ḟ, contracted as the force pass does.
    pub fn uncorrected_grad(&self, i: usize, x: &[V3]) -> M3 {
        let mut f = M3::zeros();
        for q in self.range(i) {
            f += (x[self.index[q] as usize] - x[i]) * self.grad(q).transpose();
        }
        f
    }

    /// Mean neighbours per particle.
    pub fn mean_count(&self) -> f64 {
        let n = self.start.len() - 1;
        if n == 0 {
            0.0
        } else {
            self.index.len() as f64 / n as f64
        }
    }

    /// Neighbour range of particle i.
    #[inline]
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.start[i] as usize..self.start[i + 1] as usize
    }

    /// Checks that the lists are a CSR table of `n` particles: offsets non-decreasing from 0 to
    /// the pair count, every per-pair array of that count, every neighbour index below `n`,
    /// the kernel table starting with the detached pair's zeros and every pair's entry in it,
    /// every particle's owned-slot start its list's first pair with j > i, every list strictly
    /// increasing without its own particle, and every reverse slot the slot of the same pair in
    /// the other particle's list. The TLSPH passes index without bounds checks
    /// on a table that passed it ([`crate::solver::Solver`] checks it before its first step
    /// and after a restore); [`crate::solver::Solver::check_layout`] reports it for a state
    /// read back from outside.
    pub fn check_table(&self, n: usize) -> Result<(), String> {
        let m = self.index.len();
        if self.start.len() != n + 1
            || self.start.first() != Some(&0)
            || self.start.last().map(|&e| e as usize) != Some(m)
            || self.start.windows(2).any(|w| w[0] > w[1])
        {
            return Err("neighbors.start is not a CSR offset table of the pairs".into());
        }
        let per_pair = [
            ("neighbors.pair_kernel", self.pair_kernel.len()),
            ("neighbors.w", self.w.len()),
            ("neighbors.rev", self.rev.len()),
        ];
        check_lengths(&per_pair, m, "pairs")?;
        let per_particle = [
            ("neighbors.sum_grad", self.sum_grad.len()),
            ("neighbors.kinv_t", self.kinv_t.len()),
            ("neighbors.hg_weight", self.hg_weight.len()),
            ("neighbors.surface", self.surface.len()),
            ("neighbors.normal", self.normal.len()),
        ];
        check_lengths(&per_particle, n, "particles")?;
        if self.hg_weight.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err("neighbors.hg_weight holds a negative or non-finite weight".into());
        }
        if self.kernels.first() != Some(&PairKernel::default()) {
            return Err("neighbors.kernels does not start with the detached pair's zeros".into());
        }
        if self
            .pair_kernel
            .iter()
            .any(|&k| k as usize >= self.kernels.len())
        {
            return Err("a pair's kernel entry is out of range".into());
        }
        if self.index.iter().any(|&j| j as usize >= n) || self.rev.iter().any(|&q| q as usize >= m)
        {
            return Err("a neighbour index or reverse-pair slot is out of range".into());
        }
        // (the lists are checked sorted below, so the owned suffix is the partition point)
        if self.own != owned_starts(&self.start, &self.index) {
            return Err("neighbors.own is not each list's first pair with j > i".into());
        }
        // The force pass evaluates pair (i, j) once, by i < j (a suffix of i's sorted list),
        // and writes the owner's slot through a raw pointer; the summing pass reads it for j
        // through `rev`: each list must be strictly increasing without i itself (or two chunks
        // could own one slot), and `rev` must pair every slot with the slot of the same pair
        // in the other particle's list (or j would take another pair's force).
        for i in 0..n {
            let list = self.range(i);
            let idx = &self.index[list.clone()];
            if idx.windows(2).any(|w| w[0] >= w[1]) || idx.contains(&(i as u32)) {
                return Err(format!(
                    "the neighbour list of particle {i} is not strictly increasing without itself"
                ));
            }
            for q in list {
                let (j, back) = (self.index[q] as usize, self.rev[q] as usize);
                if !self.range(j).contains(&back)
                    || self.index[back] as usize != i
                    || self.rev[back] as usize != q
                {
                    return Err(format!(
                        "reverse-pair slot {back} of pair slot {q} is not the pair ({j}, {i})"
                    ));
                }
            }
        }
        Ok(())
    }
}

/// For each particle of the CSR lists `start`/`index`, the first slot of its list whose
/// neighbour has a larger index (the pairs it owns; its list's end if none). Lists that are
/// not sorted get the partition point of their sorted prefix, which `check_table` then refuses
/// with the unsorted list.
fn owned_starts(start: &[u32], index: &[u32]) -> Vec<u32> {
    start
        .windows(2)
        .enumerate()
        .map(|(i, w)| {
            let (a, b) = (w[0] as usize, (w[1] as usize).min(index.len()));
            let a = a.min(b);
            (a + index[a..b].partition_point(|&j| j as usize <= i)) as u32
        })
        .collect()
}

/// For each pair slot q of (i → j) in CSR lists `start`/`index` (sorted per particle and
/// symmetric: j lists i whenever i lists j), the slot of (j → i).
fn reverse_pairs(start: &[u32], index: &[u32]) -> Vec<u32> {
    let n = start.len().saturating_sub(1);
    let mut rev = vec![0u32; index.len()];
    for i in 0..n {
        for q in start[i] as usize..start[i + 1] as usize {
            let j = index[q] as usize;
            let r = start[j] as usize..start[j + 1] as usize;
            let k = index[r.clone()]
                .binary_search(&(i as u32))
                .expect("neighbour lists are symmetric");
            rev[q] = (r.start + k) as u32;
        }
    }
    rev
}

/// Fragments of a body: connected components of its intact bond graph
/// ([`Neighbors::fragments`]).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Fragments {
    /// Fragment index of each particle (`u32::MAX` for a free particle).
    pub label: Vec<u32>,
    /// Particle indices of each fragment (each has ≥ 2), in order of their smallest index.
    pub members: Vec<Vec<u32>>,
    /// Free particles: eroded, or with no intact bond left.
    pub free: Vec<u32>,
}

impl Fragments {
    /// Index of the fragment with the largest mass (`mass` per particle, kg), the lowest index
    /// on a tie; `None` when no fragment is left.
    pub fn largest(&self, mass: &[f64]) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (k, m) in self.members.iter().enumerate() {
            let mk: f64 = m.iter().map(|&i| mass[i as usize]).sum();
            if best.is_none_or(|(_, b)| mk > b) {
                best = Some((k, mk));
            }
        }
        best.map(|(k, _)| k)
    }
}

fn bounds<'a>(x: impl Iterator<Item = &'a V3>) -> (V3, V3) {
    let mut lo = V3::repeat(f64::INFINITY);
    let mut hi = V3::repeat(f64::NEG_INFINITY);
    let mut any = false;
    for p in x {
        lo = lo.inf(p);
        hi = hi.sup(p);
        any = true;
    }
    if any {
        (lo, hi)
    } else {
        (V3::zeros(), V3::zeros())
    }
}

/// Inverse of K, or its SVD pseudo-inverse when K is ill-conditioned (few neighbours at a
/// corner, or a degenerate cloud): singular values below 1e-6 of the largest are dropped.
fn robust_inverse(k: &M3) -> M3 {
    robust_inverse_cond(k).0
}

/// [`robust_inverse`] and K's smallest over its largest singular value (0 for K = 0).
fn robust_inverse_cond(k: &M3) -> (M3, f64) {
    let svd = k.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let ratio = if smax > 0.0 { smin / smax } else { 0.0 };
    if smax > 0.0 && smin > 1e-3 * smax {
        if let Some(inv) = k.try_inverse() {
            return (inv, ratio);
        }
    }
    let inv = svd
        .pseudo_inverse(1e-6 * smax)
        .unwrap_or_else(|_| M3::zeros());
    (inv, ratio)
}

/// Checks that every named array of `lengths` (name, length) has `expected` entries, one per
/// `unit` ("particles", "pairs"): the first that does not is named in the error.
pub(crate) fn check_lengths(
    lengths: &[(&str, usize)],
    expected: usize,
    unit: &str,
) -> Result<(), String> {
    match lengths.iter().find(|(_, len)| *len != expected) {
        Some((name, len)) => Err(format!("{name} has {len} entries for {expected} {unit}")),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A neighbour structure with only the graph (start, index, w) filled in.
    fn graph(n: usize, edges: &[(u32, u32)], detached: &[(u32, u32)]) -> Neighbors {
        let mut adj: Vec<Vec<(u32, f64)>> = vec![Vec::new(); n];
        for &(a, b) in edges {
            let w = if detached.contains(&(a, b)) { 0.0 } else { 1.0 };
            adj[a as usize].push((b, w));
            adj[b as usize].push((a, w));
        }
        let mut start = vec![0u32];
        let (mut index, mut w) = (Vec::new(), Vec::new());
        for l in &mut adj {
            l.sort_by_key(|e| e.0);
            index.extend(l.iter().map(|e| e.0));
            w.extend(l.iter().map(|e| e.1));
            start.push(index.len() as u32);
        }
        let rev = super::reverse_pairs(&start, &index);
        let own = super::owned_starts(&start, &index);
        let bonded = PairKernel {
            grad: [0.0; 3],
            coef: [1.0, 0.0, 1.0],
        };
        let pair_kernel = w.iter().map(|&w| u32::from(w != 0.0)).collect();
        Neighbors {
            start,
            index,
            pair_kernel,
            kernels: vec![PairKernel::default(), bonded],
            w,
            rev,
            own,
            sum_grad: vec![V3::zeros(); n],
            kinv_t: vec![M3::zeros(); n],
            hg_weight: vec![0.0; n],
            surface: vec![false; n],
            normal: vec![V3::zeros(); n],
        }
    }

    /// The shared kernel table gives every pair exactly the single-precision data it would
    /// hold on its own (V0_j ∇W and W, W′, 1/r0² of its own reference vector, rounded), bit
    /// for bit; on a block of the cubic lattice (uniform volumes) the pairs share one entry
    /// per neighbour offset: at most the count of lattice offsets within the support
    /// (2.2 dx: 4/3 π 2.2³ ≈ 45, counted exactly below) plus the detached pair's zeros, and a
    /// few more where rounding of X_j − X_i differs by position. Detaching points a pair at
    /// entry 0.
    #[test]
    fn pairs_share_the_kernel_entries_of_their_offsets() {
        let dx = 1e-6;
        let x0 = super::super::lattice::block(8e-6, 6e-6, dx);
        let vol0 = vec![dx * dx * dx; x0.len()];
        let body = vec![1u8; x0.len()];
        let kernel = Wendland::new(crate::solver::SUPPORT_FACTOR * dx);
        let mut nb = Neighbors::build(&x0, &vol0, &body, dx, &kernel);
        nb.check_table(x0.len()).unwrap();
        for i in 0..x0.len() {
            for q in nb.range(i) {
                let j = nb.index[q] as usize;
                let d = x0[j] - x0[i];
                let r = d.norm();
                let wd = kernel.derivative(r);
                let g = d * (wd / r) * vol0[j];
                let k = nb.kernel(q);
                assert_eq!(k.grad, [g.x as f32, g.y as f32, g.z as f32], "pair {q}");
                assert_eq!(
                    k.coef,
                    [
                        kernel.value(r) as f32,
                        wd as f32,
                        (1.0 / d.norm_squared()) as f32
                    ]
                );
            }
        }
        let h = kernel.support() / dx;
        let m = h.ceil() as i64;
        let offsets = (-m..=m)
            .flat_map(|a| (-m..=m).flat_map(move |b| (-m..=m).map(move |c| (a, b, c))))
            .filter(|&(a, b, c)| {
                let r2 = (a * a + b * b + c * c) as f64;
                r2 > 0.0 && r2.sqrt() < h
            })
            .count();
        assert!(
            nb.kernels.len() <= 3 * (offsets + 1),
            "{} entries for {} pairs ({offsets} lattice offsets)",
            nb.kernels.len(),
            nb.index.len()
        );
        assert!(nb.kernels.len() * 20 < nb.index.len());
        // a full support's Σ_j V0_j W_ij / r0² on the cubic lattice, summed over the lattice
        // offsets within 2.2 dx in double precision: 0.586537 / dx² (f32 weights: 1e-6)
        let interior: Vec<usize> = (0..x0.len())
            .filter(|&i| nb.range(i).len() == offsets)
            .collect();
        assert!(!interior.is_empty(), "no particle with a full support");
        for &i in &interior {
            let s = nb.hg_weight[i] * dx * dx;
            assert!((s / 0.5865372067 - 1.0).abs() < 1e-6, "particle {i}: {s}");
        }
        let q = nb.range(0).start;
        nb.detach(0, &x0, &vol0);
        assert_eq!(nb.pair_kernel[q], 0);
        assert_eq!(nb.kernel(q), &PairKernel::default());
        nb.check_table(x0.len()).unwrap();
    }

    /// A rebuild (reference update) of an undeformed lattice block gives the original table:
    /// the same pairs and reverse slots, kernel gradients and derivatives bit for bit, the
    /// hourglass weights to f32 round-off (the cap W(dx) r0²/dx² is not below W(r0) for
    /// r0 ≥ dx); an eroded particle gets no pairs
    /// and nobody pairs with it; no particle's K is conditioned worse than
    /// [`crate::solver::MIN_K_CONDITION`] (the block's corners included). Compressed to
    /// 0.6 along z, the rebuilt pairs closer than dx have hourglass weights capped at
    /// W(dx) r0²/dx² (W/r0² at most the nearest lattice pair's).
    #[test]
    fn rebuild_of_the_reference_lattice_gives_its_table() {
        let dx = 1e-6;
        let x0 = super::super::lattice::block(8e-6, 6e-6, dx);
        let n = x0.len();
        let vol0 = vec![dx * dx * dx; n];
        let body = vec![1u8; n];
        let kernel = Wendland::new(crate::solver::SUPPORT_FACTOR * dx);
        let nb = Neighbors::build(&x0, &vol0, &body, dx, &kernel);
        let none = vec![false; n];
        let (re, ratio) = nb.rebuild(&x0, &vol0, &body, &none, nb.normal.clone(), dx, &kernel);
        re.check_table(n).unwrap();
        assert_eq!(
            (&re.start, &re.index, &re.rev),
            (&nb.start, &nb.index, &nb.rev)
        );
        for q in 0..nb.index.len() {
            let (a, b) = (nb.kernel(q), re.kernel(q));
            assert_eq!(
                (a.grad, a.coef[1], a.coef[2]),
                (b.grad, b.coef[1], b.coef[2])
            );
            assert!((a.coef[0] / b.coef[0] - 1.0).abs() < 1e-6, "pair {q}");
        }
        let worst = ratio.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            worst >= crate::solver::MIN_K_CONDITION,
            "K conditioning {worst}"
        );
        let mut gone = none.clone();
        gone[5] = true;
        let (re, _) = nb.rebuild(&x0, &vol0, &body, &gone, nb.normal.clone(), dx, &kernel);
        re.check_table(n).unwrap();
        assert!(re.range(5).is_empty() && !re.index.contains(&5));
        assert_eq!(re.kinv_t[5], M3::zeros());
        // detaching 5 leaves its neighbours the hourglass weights a table without it has
        // (the weights the stable step reads), to the rounding of the capped W
        let mut cut = nb.clone();
        cut.detach(5, &x0, &vol0);
        for i in 0..n {
            let (a, b) = (cut.hg_weight[i], re.hg_weight[i]);
            assert!((a - b).abs() <= 1e-6 * b.abs(), "particle {i}: {a} vs {b}");
        }
        assert_eq!(cut.hg_weight[5], 0.0);
        let squeezed: Vec<V3> = x0.iter().map(|x| V3::new(x.x, x.y, 0.6 * x.z)).collect();
        let (re, _) = nb.rebuild(
            &squeezed,
            &vol0,
            &body,
            &none,
            nb.normal.clone(),
            dx,
            &kernel,
        );
        re.check_table(n).unwrap();
        let cap = kernel.value(dx) / (dx * dx);
        let mut capped = 0;
        for i in 0..n {
            for q in re.range(i) {
                let r0 = (squeezed[re.index[q] as usize] - squeezed[i]).norm();
                let c = re.kernel(q).coef;
                assert!(f64::from(c[0]) * f64::from(c[2]) <= cap * (1.0 + 1e-6));
                if r0 < dx {
                    capped += 1;
                    assert!(f64::from(c[0]) < kernel.value(r0));
                }
            }
        }
        assert!(capped > n, "{capped} pairs closer than dx");
        eprintln!("worst K conditioning of the block: {worst:.3}");
    }

    #[test]
    fn fragment_counter_on_a_synthetic_graph() {
        // Connected components by union-find (Tarjan 1975) on a graph whose answer is known by
        // construction: a triangle 0-1-2, a chain 3-4-5-6 cut by a detached pair (5, 6), an
        // eroded particle 7 bonded to 8 and 9 (which stay bonded to each other), an isolated 10,
        // and 11 bonded to 12 ≥ n (another body: ignored). Expected: fragments {0,1,2}, {3,4,5},
        // {8,9}; free 6, 7, 10, 11. Exact.
        let edges = [
            (0, 1),
            (1, 2),
            (0, 2),
            (3, 4),
            (4, 5),
            (5, 6),
            (7, 8),
            (7, 9),
            (8, 9),
            (11, 12),
        ];
        let nb = graph(13, &edges, &[(5, 6)]);
        let mut eroded = vec![false; 13];
        eroded[7] = true;
        let f = nb.fragments(12, &eroded);
        assert_eq!(f.members, vec![vec![0, 1, 2], vec![3, 4, 5], vec![8, 9]]);
        assert_eq!(f.free, vec![6, 7, 10, 11]);
        assert_eq!(f.label[4], 1);
        assert_eq!(f.label[6], u32::MAX);
        // Every particle is counted once.
        let total: usize = f.members.iter().map(Vec::len).sum::<usize>() + f.free.len();
        assert_eq!(total, 12);
        // Largest by mass: a tie goes to the lowest index; {8, 9} when they are heavy enough.
        let mut mass = vec![1.0; 13];
        assert_eq!(f.largest(&mass), Some(0));
        mass[8] = 5.0;
        assert_eq!(f.largest(&mass), Some(2));
        // Everything eroded: no fragment.
        let none = nb.fragments(12, &[true; 13]);
        assert!(none.members.is_empty() && none.free.len() == 12);
        assert_eq!(none.largest(&mass), None);
    }
}
