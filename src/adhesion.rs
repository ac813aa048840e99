//! Dugdale adhesion per pinball pair (the seed's model, physics.md §4).
//!
//! When two pinballs of different bodies first touch, a cohesive link is created between them.
//! Its glued surface is S = ½ π (R₁² + R₂²) with the current (evolving) radii (seed eq. 1). While
//! the gap opens ([u̇] > 0) the link pulls the nodes together with the constant Dugdale stress:
//! F = σ_adh · S along the pair (eq. 3), until the critical opening u_c = G_adh / σ_adh is reached
//! (eq. 2), i.e. until the energy G_adh · S has been dissipated. The link is then broken for good:
//! it is never re-created, even if the pinballs touch again. No force acts while the gap closes or
//! the pair is still in compression.
//!
//! Exact consequences used as test oracles: a pair pulled apart dissipates exactly G_adh·S; a free
//! pair separating with reduced mass m* and speed v stays glued iff ½ m* v² < G_adh·S.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::contact::lagrange::RowBound;
use crate::contact::ContactRow;
use crate::Error;

/// Dugdale cohesive law: constant stress up to a critical opening.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DugdaleLaw {
    /// Adhesion energy per unit glued surface G_adh (J/m²), ≥ 0. An effective model parameter
    /// (bonding by local plastic flow), not the surface energy of the metal (physics.md §4).
    pub energy: f64,
    /// Adhesion stress σ_adh (Pa), > 0.
    pub stress: f64,
}

impl DugdaleLaw {
    /// A validated law. Errors name the field: `energy` must be finite and ≥ 0 J/m², `stress`
    /// finite and > 0 Pa.
    pub fn new(energy: f64, stress: f64) -> Result<Self, Error> {
        let law = Self { energy, stress };
        law.validate()?;
        Ok(law)
    }

    /// Checks the fields (see [`DugdaleLaw::new`]).
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.energy >= 0.0 && self.energy.is_finite()) {
            return Err(Error::InvalidArgument {
                name: "adhesion.energy".into(),
                reason: format!("must be finite and >= 0 J/m², got {}", self.energy),
            });
        }
        if !(self.stress > 0.0 && self.stress.is_finite()) {
            return Err(Error::InvalidArgument {
                name: "adhesion.stress".into(),
                reason: format!("must be finite and > 0 Pa, got {}", self.stress),
            });
        }
        Ok(())
    }

    /// Critical opening u_c = G_adh / σ_adh (m) at which the link is fully open (seed eq. 2).
    pub fn critical_opening(&self) -> f64 {
        self.energy / self.stress
    }
}

/// Glued surface of a pinball pair S = ½ π (r1² + r2²) (m²), radii in m (seed eq. 1).
/// Two equal radii R give π R².
pub fn glued_surface(r1: f64, r2: f64) -> f64 {
    0.5 * std::f64::consts::PI * (r1 * r1 + r2 * r2)
}

/// Shared glued surface of a pair (m²): each node's disc ½ π r² divided by its number of
/// links k (≥ 1), S = ½ π (r1²/k1 + r2²/k2). With one link per node it is seed eq. 1.
pub fn shared_surface(r1: f64, k1: u32, r2: f64, k2: u32) -> f64 {
    let k = |k: u32| f64::from(k.max(1));
    0.5 * std::f64::consts::PI * (r1 * r1 / k(k1) + r2 * r2 / k(k2))
}

/// Links per node of `links` into `degree` (cleared; indexed by global node index), the broken
/// ones included: the share of a node's disc a link has peeled stays unglued, it does not pass
/// to the node's other links (which would let a node's links, peeling one after another,
/// dissipate up to (1 + ½ + … + 1/k) times its disc's G_adh·½ π R², 1.83 times at k = 3).
fn link_degrees(links: &[Link], degree: &mut Vec<u32>) {
    let n = links
        .iter()
        .map(|l| l.a.max(l.b) as usize + 1)
        .max()
        .unwrap_or(0);
    degree.clear();
    degree.resize(n, 0);
    for l in links {
        degree[l.a as usize] += 1;
        degree[l.b as usize] += 1;
    }
}

/// One cohesive link between the pinballs of nodes `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Link {
    /// First node (global index); forces are reported on it.
    pub a: u32,
    /// Second node (global index).
    pub b: u32,
    /// Accumulated opening displacement while the adhesion force acted (m).
    pub opening: f64,
    /// Energy dissipated by the link so far (J), ≤ G_adh·S.
    pub dissipated: f64,
    /// The link has released its energy (or reached u_c): no force, never re-created.
    pub broken: bool,
    /// Largest gap at which the force has acted (m; `f64::MIN` before it first acts): with
    /// envelope opening the link acts only at or beyond it.
    #[serde(default = "no_gap_yet")]
    pub peak_gap: f64,
}

fn no_gap_yet() -> f64 {
    f64::MIN
}

/// Default onset tolerance: fraction of R_a + R_b by which a pair may still overlap and count as
/// "out of compression" (absorbs the residual gap of the contact solver and its linearization).
pub const DEFAULT_ONSET_TOLERANCE: f64 = 1e-2;

/// All adhesion links of a run, in creation order, with an index by node pair.
///
/// Serialized as the list of links (and the onset tolerance); the index is rebuilt on
/// deserialization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "LinksRepr", into = "LinksRepr")]
pub struct Links {
    links: Vec<Link>,
    /// (min node, max node) → position in `links`.
    index: BTreeMap<(u32, u32), usize>,
    /// The adhesion force starts once g > −onset_tolerance·(R_a + R_b) (dimensionless).
    /// Default [`DEFAULT_ONSET_TOLERANCE`].
    pub onset_tolerance: f64,
    /// Envelope opening (`adhesion.opening = "envelope"`): a link acts only while its gap is at
    /// or beyond the largest gap at which it has acted (`Link::peak_gap`), so a pair that
    /// closes and re-opens — the lattice-scale vibration of surface nodes — gets no force and
    /// dissipates nothing until its gap passes that envelope. With implicit links (below) the
    /// row holds the pair at its envelope: a pair that comes back to it is caught there, and
    /// the catch (its ½ m* s²) is paid from G_adh·S, so lattice vibration drains a held link
    /// slowly (measured after a stuck decision at resolution 8: 0.3 % of the links' capacity
    /// over 200 ns at the default σ_adh, 16 % over 100 ns at σ_adh = 1e11 Pa). False
    /// (`adhesion.opening = "cumulative"`; the scene's default is "envelope"): every opening
    /// increment counts, wherever the gap is.
    pub envelope: bool,
    /// Shared glued surface (`adhesion.glued_surface = "shared"`): a node's disc ½ π R² is
    /// split among its links, S = ½ π (R_a²/k_a + R_b²/k_b) with k the node's number of links
    /// (broken ones included: a peeled share stays unglued), so the Dugdale stress over a
    /// contact patch is σ_adh whatever the number of pinball pairs covering it, and a node's
    /// links made before any of them opened together dissipate at most its disc's
    /// G_adh·½ π R² (at the radii they open with; a link made later takes a share of the
    /// whole disc again). False (default, "pair"): seed eq. 1 per pair,
    /// which counts a node's disc once per partner.
    pub shared: bool,
    /// Implicit links (`adhesion.integration = "implicit"`, multiplier contact with envelope
    /// opening): the links are rows of the multiplier solve that may pull down to σ_adh·S
    /// ([`Links::match_rows`], [`Links::bound`], [`Links::book_implicit`]) instead of forces
    /// of the next force pass ([`Links::forces`]).
    pub implicit: bool,
    /// Links per node (global index, broken ones included), rebuilt by [`Links::forces`] and
    /// [`Links::match_rows`] when `shared`.
    degree: Vec<u32>,
}

/// No link: an entry of [`Links::match_rows`]'s row list for a row without an unbroken link.
pub const NO_LINK: usize = usize::MAX;

/// The relative motion of a contact row's pair at the start of the step: what an implicit
/// link's pull can take from it ([`Links::bound`]) and what it did take
/// ([`Links::book_implicit`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RowMotion {
    /// Opening speed n·(v_a − v_b) of the two nodes at the full step, before the step's first
    /// half kick and its impulses, m/s (positive: separating; the rows' normal points from b
    /// to a). The work of an impulse is booked on this speed, as the energy ledger books the
    /// contact's: an impulse that only cancels what the step's own forces added (a pair held
    /// against a steady pull below σ_adh·S) does no work on it.
    pub speed: f64,
    /// The pair's reduced mass 1/(1/m_a + 1/m_b), kg (a wall or a held node counts as
    /// infinitely heavy; 0 when neither node can move).
    pub reduced_mass: f64,
}

impl RowMotion {
    /// The motion of `row`'s pair from the full-step velocities `v(i)` (m/s) and the inverse
    /// masses (1/kg).
    pub fn of(row: &ContactRow, v: impl Fn(usize) -> Vector3<f64>, inv_mass: &[f64]) -> RowMotion {
        let a = row.a as usize;
        let (vb, ib) = row.b.map_or((Vector3::zeros(), 0.0), |b| {
            (v(b as usize), inv_mass[b as usize])
        });
        let inv = inv_mass[a] + ib;
        RowMotion {
            speed: row.normal.dot(&(v(a) - vb)),
            reduced_mass: if inv > 0.0 { 1.0 / inv } else { 0.0 },
        }
    }
}

#[derive(Serialize, Deserialize)]
struct LinksRepr {
    links: Vec<Link>,
    onset_tolerance: f64,
    #[serde(default)]
    envelope: bool,
    #[serde(default)]
    shared: bool,
    #[serde(default)]
    implicit: bool,
}

impl From<LinksRepr> for Links {
    fn from(r: LinksRepr) -> Self {
        let mut index = BTreeMap::new();
        let mut links = Vec::with_capacity(r.links.len());
        // A hand-edited state could hold a pair twice: keep the first occurrence.
        for l in r.links {
            let key = (l.a.min(l.b), l.a.max(l.b));
            if let std::collections::btree_map::Entry::Vacant(e) = index.entry(key) {
                e.insert(links.len());
                links.push(l);
            }
        }
        Self {
            links,
            index,
            onset_tolerance: r.onset_tolerance,
            envelope: r.envelope,
            shared: r.shared,
            implicit: r.implicit,
            degree: Vec::new(),
        }
    }
}

impl From<Links> for LinksRepr {
    fn from(l: Links) -> Self {
        Self {
            links: l.links,
            onset_tolerance: l.onset_tolerance,
            envelope: l.envelope,
            shared: l.shared,
            implicit: l.implicit,
        }
    }
}

impl Default for Links {
    fn default() -> Self {
        Self {
            links: Vec::new(),
            index: BTreeMap::new(),
            onset_tolerance: DEFAULT_ONSET_TOLERANCE,
            envelope: false,
            shared: false,
            implicit: false,
            degree: Vec::new(),
        }
    }
}

impl Links {
    /// No links.
    pub fn new() -> Self {
        Self::default()
    }

    /// Records that the pinballs of `a` and `b` are in contact (g ≤ 0): creates their link if the
    /// pair has never touched. Returns true if a link was created. A broken link is never
    /// re-created; a pair given as (b, a) is the same pair. `a == b` is ignored.
    ///
    /// Call it only for pairs actually touching (overlap or a closed contact row), not for every
    /// candidate of the detection margin: a link created at a positive gap would resist the
    /// separation of pinballs that never touched.
    pub fn touch(&mut self, a: u32, b: u32) -> bool {
        if a == b {
            return false;
        }
        let key = (a.min(b), a.max(b));
        match self.index.entry(key) {
            std::collections::btree_map::Entry::Occupied(_) => false,
            std::collections::btree_map::Entry::Vacant(e) => {
                e.insert(self.links.len());
                self.links.push(Link {
                    a,
                    b,
                    opening: 0.0,
                    dissipated: 0.0,
                    peak_gap: no_gap_yet(),
                    broken: false,
                });
                true
            }
        }
    }

    /// Adhesion forces of this step, written to `out` (cleared first) as (a, b, force on a) in
    /// link-creation order; the force on b is the opposite. Returns the energy dissipated by this
    /// call (J).
    ///
    /// For each unbroken link: gap g = |x_a − x_b| − (R_a + R_b) (m), unit normal n from b to a,
    /// opening rate ġ = n·(v_a − v_b) (m/s). If ġ > 0 and g > −onset_tolerance·(R_a + R_b), the
    /// force is −σ_adh·S·n on a (S from the current radii) and the link dissipates σ_adh·S·ġ·dt,
    /// capped at the remaining energy G_adh·S − dissipated and at the remaining opening
    /// u_c − opening: when a cap is reached within this step the force is scaled so that its work
    /// is exactly what remains, and the link breaks.
    ///
    /// `positions` (m), `velocities` (m/s) and `radii` (m) are indexed by global node index;
    /// `dt` (s) is the step over which the force acts. A law that fails
    /// [`DugdaleLaw::validate`] (or dt ≤ 0) produces no force.
    #[allow(clippy::too_many_arguments)]
    pub fn forces(
        &mut self,
        law: &DugdaleLaw,
        positions: &[Vector3<f64>],
        velocities: &[Vector3<f64>],
        radii: &[f64],
        dt: f64,
        out: &mut Vec<(u32, u32, Vector3<f64>)>,
    ) -> f64 {
        self.forces_with(law, positions, velocities, radii, &[], None, dt, out)
    }

    /// [`Links::forces`] with the gaps of ellipsoidal pinballs when `ellipsoids` is given
    /// (g = |x_a − x_b| minus the two extents along the pair; S still from `radii`), and with
    /// evolving radii when `radius_rate` (m/s, per node) is given: the gap opens at
    /// ġ = n·(v_a − v_b) − (Ṙ_a + Ṙ_b), so a pair whose pinballs grow as fast as its centres
    /// part is not opening (empty: the radii are fixed; with ellipsoids the centres' rate).
    #[allow(clippy::too_many_arguments)]
    pub fn forces_with(
        &mut self,
        law: &DugdaleLaw,
        positions: &[Vector3<f64>],
        velocities: &[Vector3<f64>],
        radii: &[f64],
        radius_rate: &[f64],
        ellipsoids: Option<&crate::contact::Ellipsoids>,
        dt: f64,
        out: &mut Vec<(u32, u32, Vector3<f64>)>,
    ) -> f64 {
        let radius_rate = if ellipsoids.is_none() && radius_rate.len() == radii.len() {
            radius_rate
        } else {
            &[]
        };
        out.clear();
        if law.validate().is_err() || !(dt > 0.0 && dt.is_finite()) {
            return 0.0;
        }
        let u_c = law.critical_opening();
        let mut total = 0.0;
        if self.shared {
            link_degrees(&self.links, &mut self.degree);
        }
        let (shared, degree) = (self.shared, &self.degree);
        for link in self.links.iter_mut().filter(|l| !l.broken) {
            let (a, b) = (link.a as usize, link.b as usize);
            let d = positions[a] - positions[b];
            let dist = d.norm();
            if !(dist > 0.0 && dist.is_finite()) {
                continue; // coincident nodes: no direction to pull along
            }
            let n = d / dist;
            let (ra, rb) = (radii[a], radii[b]);
            let gap = match ellipsoids {
                Some(e) => dist - e.extent(a, &n) - e.extent(b, &n),
                None => dist - (ra + rb),
            };
            let mut rate = n.dot(&(velocities[a] - velocities[b]));
            if !radius_rate.is_empty() {
                rate -= radius_rate[a] + radius_rate[b];
            }
            if !(rate > 0.0 && gap > -self.onset_tolerance * (ra + rb)) {
                continue; // closing, or still in compression
            }
            if self.envelope {
                if gap < link.peak_gap {
                    continue; // re-opening inside the envelope already paid for
                }
                link.peak_gap = gap;
            }
            let s = if shared {
                shared_surface(ra, degree[a], rb, degree[b])
            } else {
                glued_surface(ra, rb)
            };
            let step_opening = rate * dt;
            let full_work = law.stress * s * step_opening;
            if !(full_work > 0.0 && full_work.is_finite()) {
                continue; // no glued surface (or an underflowing step): nothing to dissipate
            }
            let remaining_energy = (law.energy * s - link.dissipated).max(0.0);
            let remaining_opening = (u_c - link.opening).max(0.0);
            let mut fraction = 1.0_f64;
            if full_work >= remaining_energy {
                fraction = remaining_energy / full_work;
                link.broken = true;
            }
            if step_opening >= remaining_opening {
                fraction = fraction.min(remaining_opening / step_opening);
                link.broken = true;
            }
            let work = fraction * full_work;
            link.dissipated += work;
            link.opening += step_opening;
            total += work;
            if fraction > 0.0 {
                out.push((link.a, link.b, n * (-fraction * law.stress * s)));
            }
        }
        total
    }

    /// Implicit links, step 1: the unbroken link of each row between two nodes (its index, or
    /// [`NO_LINK`]) into `row_link`, and the unbroken links no row covers, as (a, b, link
    /// index), into `missing` (both cleared first): the caller adds a row for each, so that a
    /// link keeps acting however far its pair has opened. Also counts the links per
    /// node for a shared glued surface.
    pub fn match_rows(
        &mut self,
        rows: &[ContactRow],
        row_link: &mut Vec<usize>,
        missing: &mut Vec<(u32, u32, usize)>,
    ) {
        row_link.clear();
        missing.clear();
        if self.shared {
            link_degrees(&self.links, &mut self.degree);
        }
        let mut covered = vec![false; self.links.len()];
        for r in rows {
            let li =
                r.b.and_then(|b| self.index.get(&(r.a.min(b), r.a.max(b))).copied())
                    .filter(|&li| !self.links[li].broken);
            if let Some(li) = li {
                covered[li] = true;
            }
            row_link.push(li.unwrap_or(NO_LINK));
        }
        for (li, l) in self.links.iter().enumerate() {
            if !l.broken && !covered[li] {
                missing.push((l.a, l.b, li));
            }
        }
    }

    /// Implicit links, step 2: the bounds of link `li`'s row in the multiplier solve
    /// ([`RowBound`]): it may pull down to the impulse −σ_adh·S·Δt (S from the current `radii`,
    /// m, as in [`Links::forces`]) and is held at its envelope h = max(0, peak gap) (m).
    /// The pull takes energy from the pair's motion whether the pair opens or is caught and
    /// held (the work [`Self::book_implicit`] books against G_adh·S), so it is also capped by
    /// what the link has left, E = G_adh·S − dissipated: when the pair separating at
    /// `motion`'s speed s with reduced mass m* carries more than E (½ m* s² > E), the pull
    /// impulse P is at most the one whose work on the isolated pair, P (s − P/(2 m*)), is E:
    /// P = 2E / (s + √(s² − 2E/m*)). Without the cap a link whose pull σ_adh·S·Δt could
    /// stop its pair within one step caught any pair, whatever its energy. A link
    /// that has opened (h > 0) only pulls (`pull_only`): closing below its envelope the pair
    /// feels nothing from it, as the seed's law has no force while the gap closes, and its
    /// contact at gap 0 needs a plain row of its own beside it (`RowBound::pull_only`).
    /// At h = 0 one row is both (it pushes at gap 0 and pulls). A broken link, one with
    /// nothing left of G_adh·S to dissipate (G_adh = 0, or radii shrunk below what it has
    /// spent: it breaks in [`Self::book_implicit`] as soon as its pair opens), or `li` =
    /// [`NO_LINK`], gives a plain contact row (0, 0): a spent link holds nothing.
    pub fn bound(
        &self,
        law: &DugdaleLaw,
        li: usize,
        radii: &[f64],
        dt: f64,
        motion: RowMotion,
    ) -> RowBound {
        match self.links.get(li) {
            Some(l) if !l.broken => {
                let surface = self.surface_of(l, radii);
                let left = law.energy * surface - l.dissipated;
                if left <= 0.0 {
                    return RowBound::default();
                }
                let level = l.peak_gap.max(0.0);
                let mut pull = law.stress * surface * dt;
                let (s, m) = (motion.speed, motion.reduced_mass);
                if s > 0.0 && m > 0.0 && 0.5 * m * s * s > left {
                    pull = pull.min(2.0 * left / (s + (s * s - 2.0 * left / m).max(0.0).sqrt()));
                }
                RowBound {
                    lower: -pull,
                    level,
                    pull_only: level > 0.0,
                }
            }
            _ => RowBound::default(),
        }
    }

    fn surface_of(&self, l: &Link, radii: &[f64]) -> f64 {
        let (ra, rb) = (radii[l.a as usize], radii[l.b as usize]);
        if self.shared {
            let k = |i: u32| self.degree.get(i as usize).copied().unwrap_or(1);
            shared_surface(ra, k(l.a), rb, k(l.b))
        } else {
            glued_surface(ra, rb)
        }
    }

    /// Implicit links, step 3: after the multiplier solve, books what each linked row's pull
    /// took from its pair's motion. Row k's pull impulse P = −p_k > 0 changed the pair's
    /// opening speed by Δs = (w_k − g_k)/Δt (w_k = `gaps[k]`, after the impulses; g_k =
    /// `rows[k].gap`, predicted without them; both linearized, m); its work on the motion is
    /// P (s + Δs/2) with s = `motions[k].speed`, the opening speed at the full step (the
    /// energy ledger's measure of the contact's work), and the link dissipates that, capped at
    /// what it has left of G_adh·S. It holds for a pair the link catches (stops within the
    /// step, no opening: ½ m* s²; before, such a catch dissipated nothing, so a link whose
    /// σ_adh·S·Δt could stop its pair caught any pair whatever its energy) as for one that
    /// opens under the full pull (σ_adh·S times the distance); a pair held against a steady
    /// pull, whose impulse only cancels what the step's forces added, does none. A row whose gap passed
    /// its envelope `bounds[k].level` opened by Δu = w_k − level: the envelope moves to the
    /// gap and the opening grows by Δu. The link breaks once G_adh·S is spent or the opening
    /// reaches u_c. Returns the energy dissipated (J). (In the step a link's energy runs out
    /// the pull takes about what it had left: exactly for an isolated pair, by
    /// [`Self::bound`]'s cap; the energy ledger, which books the impulses' work, has the
    /// exact figure.)
    #[allow(clippy::too_many_arguments)]
    pub fn book_implicit(
        &mut self,
        law: &DugdaleLaw,
        rows: &[ContactRow],
        row_link: &[usize],
        bounds: &[RowBound],
        motions: &[RowMotion],
        impulses: &[f64],
        gaps: &[f64],
        radii: &[f64],
        dt: f64,
    ) -> f64 {
        let u_c = law.critical_opening();
        let mut total = 0.0;
        let n = row_link.len().min(gaps.len()).min(impulses.len());
        for k in 0..n {
            let li = row_link[k];
            let Some(l) = self.links.get(li) else {
                continue;
            };
            let w = gaps[k];
            if l.broken || w.is_nan() {
                continue;
            }
            let surface = self.surface_of(l, radii);
            let du = w - bounds[k].level;
            let pull = (-impulses[k]).max(0.0);
            if pull == 0.0 && du <= 0.0 {
                continue;
            }
            let speed = motions.get(k).map_or(0.0, |m| m.speed);
            let change = (w - rows[k].gap) / dt;
            let taken = (pull * (speed + 0.5 * change)).max(0.0);
            let link = &mut self.links[li];
            if du > 0.0 {
                link.peak_gap = w;
                link.opening += du;
            }
            let remaining = (law.energy * surface - link.dissipated).max(0.0);
            let work = taken.min(remaining);
            link.dissipated += work;
            total += work;
            // (at the cap the work is what was left up to the rounding of the gaps: a link
            // left with 1e-12 of its G_adh·S is spent)
            if work >= remaining - 1e-12 * law.energy * surface || link.opening >= u_c {
                link.broken = true;
            }
        }
        total
    }

    /// Breaks every unbroken link of node `i` (an eroded particle: a free point mass leaves
    /// the contact surfaces, and its links stop gluing it). The energy they had dissipated
    /// stays booked; what they had left is not spent. Returns the number of links broken.
    pub fn break_node(&mut self, i: u32) -> usize {
        let mut n = 0;
        for l in self.links.iter_mut().filter(|l| !l.broken) {
            if l.a == i || l.b == i {
                l.broken = true;
                n += 1;
            }
        }
        n
    }

    /// Energy dissipated by all links so far (J).
    pub fn total_dissipated(&self) -> f64 {
        self.links.iter().map(|l| l.dissipated).sum()
    }

    /// Number of unbroken links.
    pub fn alive(&self) -> usize {
        self.links.iter().filter(|l| !l.broken).count()
    }

    /// Number of links ever created (broken ones included).
    pub fn len(&self) -> usize {
        self.links.len()
    }

    /// True if no link was ever created.
    pub fn is_empty(&self) -> bool {
        self.links.is_empty()
    }

    /// The links in creation order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// The link of a pair (either order), if it was ever created.
    pub fn get(&self, a: u32, b: u32) -> Option<&Link> {
        self.index
            .get(&(a.min(b), a.max(b)))
            .map(|&i| &self.links[i])
    }

    /// Energy the unbroken links can still dissipate (J): per link the smaller of
    /// G_adh·S − dissipated and σ_adh·S·(u_c − opening) (the energy left, and the constant
    /// force over the opening left: a link breaks at either), with S from the current
    /// `radii` (m).
    pub fn remaining_capacity(&self, law: &DugdaleLaw, radii: &[f64]) -> f64 {
        self.remaining_capacity_of(law, radii, |_| true)
    }

    /// [`Links::remaining_capacity`] of the unbroken links that `keep` selects (J).
    pub fn remaining_capacity_of(
        &self,
        law: &DugdaleLaw,
        radii: &[f64],
        keep: impl Fn(&Link) -> bool,
    ) -> f64 {
        let mut degree = Vec::new();
        if self.shared {
            link_degrees(&self.links, &mut degree);
        }
        self.links
            .iter()
            .filter(|l| !l.broken && keep(l))
            .map(|l| {
                let (a, b) = (l.a as usize, l.b as usize);
                let s = if self.shared {
                    shared_surface(radii[a], degree[a], radii[b], degree[b])
                } else {
                    glued_surface(radii[a], radii[b])
                };
                // a link ends at whichever limit comes first: its energy G·S spent, or its
                // opening at u_c (with evolving radii the two differ), where what it can
                // still take is the constant force σ·S over the opening left
                let by_energy = law.energy * s - l.dissipated;
                let by_opening = law.stress * s * (law.critical_opening() - l.opening);
                by_energy.min(by_opening).max(0.0)
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 0.25e-6; // pinball radius (m), ~ half a particle spacing of 0.5 µm
    const G: f64 = 10.0; // J/m²
    const SIGMA: f64 = 1e9; // Pa → u_c = 10 nm

    fn law() -> DugdaleLaw {
        DugdaleLaw::new(G, SIGMA).unwrap()
    }

    /// Seed eqs. 1–2: S = ½π(R₁² + R₂²) (π R² for equal radii) and u_c = G/σ. Exact up to
    /// rounding (1e-15 relative).
    #[test]
    fn glued_surface_and_critical_opening() {
        let pi = std::f64::consts::PI;
        assert!((glued_surface(R, R) - pi * R * R).abs() <= 1e-15 * pi * R * R);
        let s = glued_surface(1e-6, 2e-6);
        assert!((s - 2.5 * pi * 1e-12).abs() <= 1e-15 * s);
        assert!((law().critical_opening() - 1e-8).abs() <= 1e-15 * 1e-8);
        assert!(DugdaleLaw::new(-1.0, 1.0).is_err());
        assert!(DugdaleLaw::new(1.0, 0.0).is_err());
    }

    /// Pulls node 0 away from node 1 at constant speed and returns (energy per call, forces).
    fn pull_apart(
        r0: f64,
        r1: f64,
        speed: f64,
        dt: f64,
        steps: usize,
    ) -> (Links, Vec<f64>, Vec<Vector3<f64>>) {
        let mut links = Links::new();
        assert!(links.touch(0, 1));
        let radii = [r0, r1];
        let v = [Vector3::new(speed, 0.0, 0.0), Vector3::zeros()];
        let mut out = Vec::new();
        let mut energies = Vec::new();
        let mut forces = Vec::new();
        for k in 0..steps {
            let x = [
                Vector3::new(r0 + r1 + speed * dt * k as f64, 0.0, 0.0),
                Vector3::zeros(),
            ];
            energies.push(links.forces(&law(), &x, &v, &radii, dt, &mut out));
            forces.push(out.first().map_or(Vector3::zeros(), |f| f.2));
        }
        (links, energies, forces)
    }

    /// Explicit links with evolving radii: a pair whose centres part at v while each pinball
    /// grows at v/2 keeps its gap, so it is not opening and dissipates nothing (the gap rate is
    /// n·(v_a − v_b) − Ṙ_a − Ṙ_b); with the radii taken as fixed the same motion spends the
    /// link at σ·S·v per unit time, and the link remembers nothing it did not open.
    #[test]
    fn explicit_link_opens_with_the_gap_not_the_centres() {
        let dt = 1e-12;
        let speed = 10.0;
        let v = [Vector3::new(speed, 0.0, 0.0), Vector3::zeros()];
        let rates = [0.5 * speed, 0.5 * speed];
        let (mut growing, mut fixed) = (Links::new(), Links::new());
        growing.touch(0, 1);
        fixed.touch(0, 1);
        let mut out = Vec::new();
        let (mut spent_growing, mut spent_fixed) = (0.0, 0.0);
        for k in 0..100 {
            let r = R + 0.5 * speed * dt * k as f64;
            let x = [Vector3::new(2.0 * r, 0.0, 0.0), Vector3::zeros()];
            let radii = [r, r];
            spent_growing +=
                growing.forces_with(&law(), &x, &v, &radii, &rates, None, dt, &mut out);
            assert!(
                out.is_empty(),
                "step {k}: a pull on a pair that is not opening"
            );
            spent_fixed += fixed.forces_with(&law(), &x, &v, &radii, &[], None, dt, &mut out);
        }
        assert_eq!(spent_growing, 0.0);
        assert_eq!(growing.get(0, 1).unwrap().opening, 0.0);
        assert!(spent_fixed > 0.0);
    }

    /// Physics §4 oracle: a single pair pulled apart at constant opening speed dissipates exactly
    /// G_adh·S (1e-9 relative), with a force of exactly σ_adh·S pulling a towards b while open;
    /// then the link is broken and gives no force. Equal radii (S = πR²) and unequal radii.
    #[test]
    fn pulled_pair_dissipates_exactly_g_s_then_breaks() {
        for (r0, r1) in [(R, R), (R, 0.6 * R)] {
            let s = glued_surface(r0, r1);
            let dt = 1.3e-12; // 13 pm per step at 10 m/s: u_c is not a whole number of steps
            let (links, energies, forces) = pull_apart(r0, r1, 10.0, dt, 1200);
            let total: f64 = energies.iter().sum();
            assert!(
                (total - G * s).abs() <= 1e-9 * G * s,
                "{total:e} vs {:e}",
                G * s
            );
            assert!((links.total_dissipated() - G * s).abs() <= 1e-9 * G * s);
            let link = links.get(1, 0).unwrap();
            assert!(link.broken && links.alive() == 0);
            // The opening at rupture is u_c to within one step.
            assert!((link.opening - 1e-8).abs() <= 10.0 * dt);
            // Force while open: −σS along x on node 0.
            assert!((forces[10] + Vector3::new(SIGMA * s, 0.0, 0.0)).norm() <= 1e-12 * SIGMA * s);
            let last_active = forces.iter().rposition(|f| f.norm() > 0.0).unwrap();
            assert!(forces[last_active + 1..]
                .iter()
                .all(|f| *f == Vector3::zeros()));
            assert!(energies[last_active + 1..].iter().all(|&e| e == 0.0));
            assert_eq!(links.remaining_capacity(&law(), &[r0, r1]), 0.0);
        }
    }

    /// The free pair's start: masses m1, m2 (kg: 8960 kg/m³ · (0.5 µm)³ and 3×), reduced mass
    /// m*, relative speed v (m/s) with ½ m* v² = `energy_ratio` · G·S, positions (touching
    /// pinballs of radius R) and velocities (zero total momentum).
    #[allow(clippy::type_complexity)]
    fn pair_start(energy_ratio: f64) -> (f64, f64, f64, f64, [Vector3<f64>; 2], [Vector3<f64>; 2]) {
        let (m1, m2) = (1.12e-15, 3.36e-15);
        let m_red = m1 * m2 / (m1 + m2);
        let v = (energy_ratio * 2.0 * G * glued_surface(R, R) / m_red).sqrt();
        let x = [Vector3::new(2.0 * R, 0.0, 0.0), Vector3::zeros()];
        let vel = [
            Vector3::new(v * m2 / (m1 + m2), 0.0, 0.0),
            Vector3::new(-v * m1 / (m1 + m2), 0.0, 0.0),
        ];
        (m1, m2, m_red, v, x, vel)
    }

    /// The free pair's stop: glued and no longer opening (relative speed ≤ `at_rest`, m/s), or
    /// 50 steps after the link broke.
    fn pair_done(links: &Links, rel: f64, at_rest: f64, after_break: &mut u32) -> bool {
        if links.alive() == 1 {
            return rel <= at_rest;
        }
        *after_break += 1;
        *after_break >= 50
    }

    /// Integrates two free point masses (velocity Verlet, one force evaluation per step) that
    /// start touching and separate with relative speed v. Returns (links, relative speed when the
    /// run stops, steps): the run stops when the pair stops opening (glued) or 50 steps after the
    /// link breaks.
    fn free_pair(energy_ratio: f64) -> (Links, f64, f64) {
        let (m1, m2, m_red, v, mut x, mut vel) = pair_start(energy_ratio);
        let m = [m1, m2];
        let radii = [R, R];
        let p0 = vel[0] * m1 + vel[1] * m2;
        let dt = 1e-14; // s: ~30 000 steps to stop at 0.9 of the threshold
        let mut links = Links::new();
        links.touch(0, 1);
        let mut out = Vec::new();
        let force =
            |out: &Vec<(u32, u32, Vector3<f64>)>| out.first().map_or(Vector3::zeros(), |f| f.2);
        links.forces(&law(), &x, &vel, &radii, dt, &mut out);
        let mut f = force(&out);
        let mut after_break = 0;
        for _ in 0..1_000_000 {
            let half = [
                vel[0] + f * (0.5 * dt / m[0]),
                vel[1] - f * (0.5 * dt / m[1]),
            ];
            x[0] += half[0] * dt;
            x[1] += half[1] * dt;
            links.forces(&law(), &x, &half, &radii, dt, &mut out);
            f = force(&out);
            vel = [
                half[0] + f * (0.5 * dt / m[0]),
                half[1] - f * (0.5 * dt / m[1]),
            ];
            if pair_done(&links, (vel[0] - vel[1]).x, 0.0, &mut after_break) {
                break;
            }
        }
        // Momentum is conserved by the equal and opposite link forces, up to the rounding of the
        // ~6e4 velocity kicks (each ≤ 1 ulp of |v|, ~5e-17 of m1·v): 1e-11 relative.
        let p1 = vel[0] * m1 + vel[1] * m2;
        assert!(
            (p1 - p0).norm() <= 1e-11 * m1 * v,
            "{:e}",
            (p1 - p0).norm() / (m1 * v)
        );
        let rel = (vel[0] - vel[1]).x;
        (links, rel, 0.5 * m_red * rel * rel)
    }

    /// Physics §4 oracle: a free pair separating with reduced mass m* and speed v stays glued iff
    /// ½ m* v² < G_adh·S. At 0.9 of the threshold the link survives, the pair stops opening, and
    /// the dissipated energy equals the initial relative kinetic energy 0.9·G·S; at 1.1 the link
    /// breaks having dissipated G·S, and the pair leaves with ½ m* v_end² = 0.1·G·S. Tolerance
    /// 3e-4·G·S: the explicit integration has an O(dt) energy error ≈ v·dt/u_c = 6.5e-5 here
    /// (measured 6.5e-5; it was 6.5e-4 with a 10× larger step).
    #[test]
    fn free_pair_sticks_iff_kinetic_energy_below_adhesion_energy() {
        let gs = G * glued_surface(R, R);
        let (links, rel, _) = free_pair(0.9);
        assert_eq!(links.alive(), 1, "stuck below the threshold");
        assert!(rel <= 0.0);
        let d = links.total_dissipated();
        assert!(
            (d - 0.9 * gs).abs() <= 3e-4 * gs,
            "dissipated {:.6} G·S",
            d / gs
        );
        assert!((links.remaining_capacity(&law(), &[R, R]) - 0.1 * gs).abs() <= 3e-4 * gs);
        // radii grown 2× since (S × 4): the energy left would be 4 − 0.9 = 3.1 G·S, but the
        // link breaks at u_c, 0.1 u_c further, where σ·4S·0.1 u_c = 0.4 G·S is all it can take
        let grown = links.remaining_capacity(&law(), &[2.0 * R, 2.0 * R]);
        assert!(
            (grown - 0.4 * gs).abs() <= 4.0 * 3e-4 * gs,
            "{:.4} G·S",
            grown / gs
        );

        let (links, rel, ke_end) = free_pair(1.1);
        assert_eq!(links.alive(), 0, "rebounds above the threshold");
        assert!(rel > 0.0);
        assert!((links.total_dissipated() - gs).abs() <= 1e-9 * gs);
        assert!(
            (ke_end - 0.1 * gs).abs() <= 3e-4 * gs,
            "KE_end {:.6} G·S",
            ke_end / gs
        );
    }

    /// Seed: "this force only acts when the gap opens". A closing pair (ġ < 0), a pair at rest,
    /// and an opening pair still in compression (overlap deeper than the onset tolerance) get no
    /// force and dissipate nothing.
    #[test]
    fn no_force_while_closing_or_compressed() {
        let mut links = Links::new();
        links.touch(0, 1);
        let radii = [R, R];
        let mut out = Vec::new();
        let x = [Vector3::new(2.0 * R + 1e-9, 0.0, 0.0), Vector3::zeros()];
        for v0 in [-5.0, 0.0] {
            let v = [Vector3::new(v0, 0.0, 0.0), Vector3::zeros()];
            assert_eq!(links.forces(&law(), &x, &v, &radii, 1e-12, &mut out), 0.0);
            assert!(out.is_empty());
        }
        let compressed = [Vector3::new(2.0 * R * 0.9, 0.0, 0.0), Vector3::zeros()];
        let v = [Vector3::new(5.0, 0.0, 0.0), Vector3::zeros()];
        assert_eq!(
            links.forces(&law(), &compressed, &v, &radii, 1e-12, &mut out),
            0.0
        );
        assert!(out.is_empty());
        assert_eq!(links.total_dissipated(), 0.0);
        // The same opening pair at contact does feel the force (the test above can fail).
        let touching = [Vector3::new(2.0 * R, 0.0, 0.0), Vector3::zeros()];
        assert!(links.forces(&law(), &touching, &v, &radii, 1e-12, &mut out) > 0.0);
        assert_eq!(out.len(), 1);
    }

    /// Seed: once the energy is dissipated "the two pinballs are free to move" — for good. After
    /// rupture, touching the pair again (either order) creates nothing and gives no force.
    #[test]
    fn broken_link_is_never_recreated() {
        let (mut links, _, _) = pull_apart(R, R, 10.0, 1e-12, 1100);
        assert_eq!((links.len(), links.alive()), (1, 0));
        assert!(!links.touch(0, 1));
        assert!(!links.touch(1, 0));
        assert_eq!((links.len(), links.alive()), (1, 0));
        let x = [Vector3::new(2.0 * R, 0.0, 0.0), Vector3::zeros()];
        let v = [Vector3::new(5.0, 0.0, 0.0), Vector3::zeros()];
        let mut out = Vec::new();
        assert_eq!(links.forces(&law(), &x, &v, &[R, R], 1e-12, &mut out), 0.0);
        assert!(out.is_empty());
        // A new pair still gets its link.
        assert!(links.touch(2, 0));
        assert_eq!((links.len(), links.alive()), (2, 1));
    }

    /// An eroded node (a free point mass, out of the contact surfaces) loses its links: the
    /// links of node 0 break, keep what they dissipated and give no force; others hold; a zero
    /// glued surface (radius 0) gives no force and no NaN.
    #[test]
    fn eroded_node_loses_its_links() {
        let (mut links, energies, _) = pull_apart(R, R, 10.0, 1e-12, 3);
        let spent = links.total_dissipated();
        assert!(spent > 0.0 && (spent - energies.iter().sum::<f64>()).abs() <= 1e-15 * spent);
        assert!(links.touch(0, 2) && links.touch(3, 4));
        assert_eq!(links.break_node(0), 2);
        assert_eq!(links.break_node(0), 0);
        assert_eq!((links.len(), links.alive()), (3, 1));
        assert_eq!(links.total_dissipated(), spent);
        assert!(!links.touch(2, 0));
        // Everything opening at 5 m/s from contact: only (3, 4) pulls.
        let x = [
            Vector3::new(2.0 * R, 0.0, 0.0),
            Vector3::zeros(),
            Vector3::new(0.0, 2.0 * R, 0.0),
            Vector3::new(10.0 * R, 0.0, 0.0),
            Vector3::new(12.0 * R, 0.0, 0.0),
        ];
        let v = [
            Vector3::new(5.0, 0.0, 0.0),
            Vector3::zeros(),
            Vector3::new(0.0, 5.0, 0.0),
            Vector3::zeros(),
            Vector3::new(5.0, 0.0, 0.0),
        ];
        let mut out = Vec::new();
        let e = links.forces(&law(), &x, &v, &[R; 5], 1e-12, &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!((out[0].0, out[0].1), (3, 4));
        assert!(e > 0.0);
        // Radius 0 on both nodes: S = 0, no force, no NaN in the ledger.
        let mut zero = Links::new();
        assert!(zero.touch(0, 1));
        let x0 = [Vector3::new(1e-9, 0.0, 0.0), Vector3::zeros()];
        let e0 = zero.forces(&law(), &x0, &v[..2], &[0.0, 0.0], 1e-12, &mut out);
        assert_eq!(e0, 0.0);
        assert!(out.is_empty() && zero.total_dissipated() == 0.0);
    }

    /// FMU rollback: the link state round-trips through serde (JSON) and the rebuilt index still
    /// prevents re-creating a broken link. Floats compared to 1e-15 relative: serde_json without
    /// its `float_roundtrip` feature may change the last bit of an f64.
    #[test]
    fn links_round_trip_through_serde() {
        let (mut links, _, _) = pull_apart(R, R, 10.0, 1e-12, 300);
        links.touch(3, 2);
        let json = serde_json::to_string(&links).unwrap();
        let back: Links = serde_json::from_str(&json).unwrap();
        assert_eq!(back.len(), links.len());
        assert_eq!(back.onset_tolerance, links.onset_tolerance);
        for (l, m) in back.links().iter().zip(links.links()) {
            assert_eq!((l.a, l.b, l.broken), (m.a, m.b, m.broken));
            assert!((l.opening - m.opening).abs() <= 1e-15 * m.opening.abs());
            assert!((l.dissipated - m.dissipated).abs() <= 1e-15 * m.dissipated.abs());
        }
        assert_eq!(back.get(2, 3).map(|l| l.a), Some(3));
        let (mut broken, _, _) = pull_apart(R, R, 10.0, 1e-12, 1100);
        let mut back: Links =
            serde_json::from_str(&serde_json::to_string(&broken).unwrap()).unwrap();
        assert!(!back.touch(1, 0) && !broken.touch(0, 1));
        assert_eq!(back.alive(), 0);
    }

    /// A pair that vibrates: the gap opens to u₁ = 0.3 u_c, closes back to contact, five times
    /// (prescribed motion). Cumulative opening (the default) counts every opening: the link
    /// spends σ·S·u per cycle and breaks in the fourth (1/0.3 = 3.3 cycles' worth of G·S).
    /// Envelope opening counts only opening beyond the largest reached: it spends σ·S·u₁ once
    /// and stays alive with 70 % of G·S. Tolerances: cumulative 1e-9 of G·S (sums of ~10³
    /// increments); envelope one step's opening per cycle (the envelope is the gap at the last
    /// step that acted, one increment short of u₁, so each re-opening acts once more).
    #[test]
    fn envelope_opening_does_not_pay_for_vibration() {
        let u_c = law().critical_opening();
        let u1 = 0.3 * u_c;
        let s = glued_surface(R, R);
        let gs = law().energy * s;
        for envelope in [false, true] {
            let mut links = Links::new();
            links.envelope = envelope;
            assert!(links.touch(0, 1));
            let radii = [R, R];
            let n = 200;
            let dt = 1e-12; // s
            let speed = u1 / (n as f64 * dt); // m/s
            let mut out = Vec::new();
            let mut gap = 0.0;
            for _cycle in 0..5 {
                for dir in [1.0, -1.0] {
                    for _ in 0..n {
                        let x = [Vector3::new(2.0 * R + gap, 0.0, 0.0), Vector3::zeros()];
                        let v = [Vector3::new(dir * speed, 0.0, 0.0), Vector3::zeros()];
                        links.forces(&law(), &x, &v, &radii, dt, &mut out);
                        gap += dir * speed * dt;
                    }
                }
            }
            let spent = links.total_dissipated();
            if envelope {
                assert_eq!(links.alive(), 1);
                let once = law().stress * s * u1;
                assert!(
                    (spent - once).abs() <= 5.0 * once / n as f64 + 1e-9 * gs,
                    "{spent:e} J vs σ·S·u₁ {once:e} J"
                );
            } else {
                assert_eq!(links.alive(), 0);
                assert!(
                    (spent - gs).abs() <= 1e-9 * gs,
                    "{spent:e} J vs G·S {gs:e} J"
                );
            }
        }
    }

    /// Shared glued surface: the links' surfaces partition the linked nodes' discs,
    /// Σ_links S = Σ_linked nodes ½ π R² exactly (seed eq. 1 counts a node's disc once per
    /// partner: here node 0 with three partners is glued over three discs), and the Dugdale
    /// traction on a node with k partners is σ_adh over its own disc plus its partners' shares,
    /// not k discs. Node 0 (radius R) touches nodes 1, 2, 3 (radius 2R) lined up below it;
    /// nodes 4, 5 (radius R) form a lone pair.
    #[test]
    fn shared_glued_surface_partitions_the_linked_discs() {
        let radii = [R, 2.0 * R, 2.0 * R, 2.0 * R, R, R];
        let disc = |r: f64| 0.5 * std::f64::consts::PI * r * r;
        let mut pair = Links::new();
        let mut shared = Links::new();
        shared.shared = true;
        for l in [&mut pair, &mut shared] {
            for (a, b) in [(0, 1), (0, 2), (0, 3), (4, 5)] {
                assert!(l.touch(a, b));
            }
        }
        let discs: f64 = radii.iter().map(|&r| disc(r)).sum();
        let g = law().energy;
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        assert!(rel(shared.remaining_capacity(&law(), &radii), g * discs) <= 1e-14);
        let pair_sum = 3.0 * glued_surface(R, 2.0 * R) + glued_surface(R, R);
        assert!(rel(pair.remaining_capacity(&law(), &radii), g * pair_sum) <= 1e-14);
        assert!(
            pair_sum > discs + disc(R),
            "pair rule counts node 0's disc three times"
        );
        // All four pairs exactly at contact (gap 0) and opening at 5 m/s: force per link σ S.
        let x = [
            Vector3::new(0.0, 0.0, 3.0 * R),
            Vector3::new(-3.0 * R, 0.0, 3.0 * R),
            Vector3::zeros(),
            Vector3::new(3.0 * R, 0.0, 3.0 * R),
            Vector3::new(10.0 * R, 0.0, 0.0),
            Vector3::new(12.0 * R, 0.0, 0.0),
        ];
        let v = [
            Vector3::zeros(),
            Vector3::new(-5.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -5.0),
            Vector3::new(5.0, 0.0, 0.0),
            Vector3::zeros(),
            Vector3::new(5.0, 0.0, 0.0),
        ];
        let mut out = Vec::new();
        shared.forces(&law(), &x, &v, &radii, 1e-12, &mut out);
        assert_eq!(out.len(), 4);
        let sigma = law().stress;
        for &(a, b, f) in &out {
            let expected = if a == 0 {
                sigma * (disc(R) / 3.0 + disc(2.0 * R))
            } else {
                assert_eq!((a, b), (4, 5));
                sigma * 2.0 * disc(R)
            };
            assert!(rel(f.norm(), expected) <= 1e-12, "link ({a}, {b})");
        }
    }

    /// Shared glued surface, links peeling one after another: node 0 (radius R) linked to
    /// nodes 1, 2, 3 (radius 2R), each partner pulled off in turn until its link breaks. A
    /// peeled share of node 0's disc stays unglued, so the three links dissipate exactly
    /// G_adh (disc(R) + 3 disc(2R)), the discs' capacity (1e-12 relative: sums of the same
    /// terms). Counting only the unbroken links gave the later links the earlier ones' shares:
    /// node 0's disc paid 1/3 + 1/2 + 1 = 1.83 times.
    #[test]
    fn shared_links_peeling_in_turn_spend_each_disc_once() {
        let radii = [R, 2.0 * R, 2.0 * R, 2.0 * R];
        let disc = |r: f64| 0.5 * std::f64::consts::PI * r * r;
        let mut links = Links::new();
        links.shared = true;
        for b in 1..4 {
            assert!(links.touch(0, b));
        }
        let capacity = law().energy * (disc(R) + 3.0 * disc(2.0 * R));
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        assert!(rel(links.remaining_capacity(&law(), &radii), capacity) <= 1e-14);
        // partners at contact (gap 0) around node 0, on the three axes' directions
        let dirs = [
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(1.0, 0.0, 0.0),
        ];
        let mut x = vec![Vector3::zeros(); 4];
        for (k, d) in dirs.iter().enumerate() {
            x[k + 1] = d * (3.0 * R);
        }
        let (dt, speed) = (1e-12, 5.0);
        let mut total = 0.0;
        let mut out = Vec::new();
        for k in 0..3 {
            let mut v = vec![Vector3::zeros(); 4];
            v[k + 1] = dirs[k] * speed;
            let mut steps = 0;
            while !links.get(0, k as u32 + 1).unwrap().broken {
                total += links.forces(&law(), &x, &v, &radii, dt, &mut out);
                x[k + 1] += v[k + 1] * dt;
                steps += 1;
                assert!(steps < 100_000, "link {k} never broke");
            }
        }
        assert_eq!(links.alive(), 0);
        assert!(
            rel(total, capacity) <= 1e-12,
            "dissipated {total:e} J, the discs hold {capacity:e} J"
        );
    }

    /// The free pair of [`free_pair`] with the links inside the multiplier solve
    /// (`adhesion.integration = "implicit"`): each step one row between the two nodes, bounded
    /// by the link ([`Links::match_rows`], [`Links::bound`]), solved by
    /// [`LagrangeSolver::solve_bounded`], booked by [`Links::book_implicit`]. Returns (links,
    /// relative speed at the end, ½ m* v_end²).
    fn free_pair_implicit(energy_ratio: f64, dt: f64) -> (Links, f64, f64) {
        use crate::contact::{apply_impulses, LagrangeSolver};
        let (m1, m2, m_red, v, mut x, mut vel) = pair_start(energy_ratio);
        let inv_mass = [1.0 / m1, 1.0 / m2];
        let radii = [R, R];
        let p0 = vel[0] * m1 + vel[1] * m2;
        let mut links = Links::new();
        links.implicit = true;
        links.envelope = true;
        links.touch(0, 1);
        let mut solver = LagrangeSolver::new();
        let (mut row_link, mut missing, mut impulses) = (Vec::new(), Vec::new(), Vec::new());
        let mut after_break = 0;
        for _ in 0..1_000_000 {
            let d = (x[0] + dt * vel[0]) - (x[1] + dt * vel[1]);
            let rows = [ContactRow {
                a: 0,
                b: Some(1),
                normal: d / d.norm(),
                gap: d.norm() - 2.0 * R,
            }];
            links.match_rows(&rows, &mut row_link, &mut missing);
            assert!(missing.is_empty());
            let motions: Vec<RowMotion> = rows
                .iter()
                .map(|r| RowMotion::of(r, |i| vel[i], &inv_mass))
                .collect();
            let bounds: Vec<RowBound> = row_link
                .iter()
                .zip(&motions)
                .map(|(&li, &m)| links.bound(&law(), li, &radii, dt, m))
                .collect();
            solver
                .solve_bounded(&rows, &bounds, &inv_mass, dt, &mut impulses)
                .unwrap();
            apply_impulses(&rows, &impulses, &inv_mass, &mut vel);
            links.book_implicit(
                &law(),
                &rows,
                &row_link,
                &bounds,
                &motions,
                &impulses,
                solver.last_gaps(),
                &radii,
                dt,
            );
            x[0] += vel[0] * dt;
            x[1] += vel[1] * dt;
            if pair_done(&links, (vel[0] - vel[1]).x, 1e-9 * v, &mut after_break) {
                break;
            }
        }
        // equal and opposite impulses: momentum to rounding
        let p1 = vel[0] * m1 + vel[1] * m2;
        assert!((p1 - p0).norm() <= 1e-11 * m1 * v);
        let rel = (vel[0] - vel[1]).x;
        (links, rel, 0.5 * m_red * rel * rel)
    }

    /// Physics §4 oracle for the implicit links: a free pair separating with reduced mass m*
    /// and speed v stays glued iff ½ m* v² < G_adh·S, at any step, from Δt = 1e-14 s (7000
    /// steps to stop the pair at 0.9 of the threshold) to 1e-9 s (the pull σ_adh·S·Δt could
    /// stop a pair of 50 times the threshold's kinetic energy within one step; impacts step at
    /// 1e-11 to 1e-10 s). At 0.9 of the threshold the link holds (the pair ends at rest
    /// relative to each other, having dissipated 0.9·G·S); at 1.1 and at 4 it breaks having
    /// dissipated G·S, and the pair leaves with 0.1·G·S / 3·G·S. The booked work of each
    /// step is the pull's exact work on the isolated pair (the trapezoid of a velocity that
    /// changes linearly over the step) and the last step's pull is capped at what the link
    /// has left, so the figures hold to rounding: tolerance 1e-9 of G·S (1e-6 for the
    /// leaving pair's kinetic energy, a difference of two numbers up to 4·G·S, squared speeds).
    #[test]
    fn implicit_free_pair_sticks_iff_kinetic_energy_below_adhesion_energy() {
        let gs = G * glued_surface(R, R);
        for dt in [1e-14, 1e-13, 1e-11, 1e-10, 1e-9] {
            let (links, rel, _) = free_pair_implicit(0.9, dt);
            assert_eq!(links.alive(), 1, "dt {dt:e}: stuck below the threshold");
            assert!(rel.abs() <= 1e-6 * 65.0, "dt {dt:e}: rel {rel:e} m/s");
            let d = links.total_dissipated();
            assert!(
                (d - 0.9 * gs).abs() <= 1e-9 * gs,
                "dt {dt:e}: dissipated {:.12} G·S",
                d / gs
            );
            for (ratio, left) in [(1.1, 0.1), (4.0, 3.0)] {
                let (links, rel, ke_end) = free_pair_implicit(ratio, dt);
                assert_eq!(links.alive(), 0, "dt {dt:e}, {ratio} G·S: rebounds");
                assert!(rel > 0.0);
                assert!(
                    (links.total_dissipated() - gs).abs() <= 1e-9 * gs,
                    "dt {dt:e}, {ratio} G·S: dissipated {:.12} G·S",
                    links.total_dissipated() / gs
                );
                assert!(
                    (ke_end - left * gs).abs() <= 1e-6 * gs,
                    "dt {dt:e}, {ratio} G·S: KE_end {:.9} G·S",
                    ke_end / gs
                );
            }
        }
    }

    /// An implicit link holds its pair closed while the pull needed is below σ_adh·S: a pair
    /// at its envelope, separating so that less than σ·S stops it within the step, gets a
    /// negative impulse that keeps the gap (no opening) and the link dissipates the pair's
    /// relative kinetic energy ½ m* v², the pull's work (to 1e-9: rounding of the linearized
    /// gaps); a row without a link gets none.
    #[test]
    fn implicit_link_holds_below_its_strength() {
        use crate::contact::LagrangeSolver;
        let s = glued_surface(R, R);
        let (m1, m2) = (1.12e-15, 3.36e-15);
        let dt = 1e-12;
        let mut links = Links::new();
        links.implicit = true;
        links.envelope = true;
        links.touch(0, 1);
        // separating at a speed that needs 0.5 σ S over one step to stop
        let m_red = m1 * m2 / (m1 + m2);
        let v = 0.5 * SIGMA * s * dt / m_red;
        let rows = [ContactRow {
            a: 0,
            b: Some(1),
            normal: Vector3::x(),
            gap: v * dt,
        }];
        let (mut row_link, mut missing) = (Vec::new(), Vec::new());
        links.match_rows(&rows, &mut row_link, &mut missing);
        assert_eq!(row_link, vec![0]);
        let motion = RowMotion {
            speed: v,
            reduced_mass: m_red,
        };
        let bounds = vec![links.bound(&law(), 0, &[R, R], dt, motion)];
        assert!((bounds[0].lower + SIGMA * s * dt).abs() <= 1e-12 * SIGMA * s * dt);
        assert_eq!(bounds[0].level, 0.0);
        let mut solver = LagrangeSolver::new();
        let mut p = Vec::new();
        solver
            .solve_bounded(&rows, &bounds, &[1.0 / m1, 1.0 / m2], dt, &mut p)
            .unwrap();
        assert!((p[0] + m_red * v).abs() <= 1e-9 * m_red * v, "{:e}", p[0]);
        assert!(solver.last_gaps()[0].abs() <= 1e-9 * v * dt);
        let ke = 0.5 * m_red * v * v;
        let booked = links.book_implicit(
            &law(),
            &rows,
            &row_link,
            &bounds,
            &[motion],
            &p,
            solver.last_gaps(),
            &[R, R],
            dt,
        );
        assert!(
            (booked - ke).abs() <= 1e-9 * ke,
            "{booked:e} J against {ke:e} J"
        );
        assert_eq!(links.get(0, 1).unwrap().opening, 0.0);
        assert_eq!(links.alive(), 1);
        // the same row without the link: no pull
        let plain = Links::new();
        let b = plain.bound(&law(), NO_LINK, &[R, R], dt, motion);
        assert_eq!(b, RowBound::default());
        solver
            .solve_bounded(&rows, &[b], &[1.0 / m1, 1.0 / m2], dt, &mut p)
            .unwrap();
        assert_eq!(p[0], 0.0);
        // a link with nothing to dissipate (G_adh = 0: u_c = 0, seed eq. 2) holds nothing: a
        // plain row, and the pair's opening breaks it with nothing booked (it held the pair
        // for ever, a tensile strength σ_adh at no energy)
        let spent = DugdaleLaw::new(0.0, SIGMA).unwrap();
        let b = links.bound(&spent, 0, &[R, R], dt, motion);
        assert_eq!(b, RowBound::default());
        solver
            .solve_bounded(&rows, &[b], &[1.0 / m1, 1.0 / m2], dt, &mut p)
            .unwrap();
        assert_eq!(p[0], 0.0);
        assert_eq!(
            links.book_implicit(
                &spent,
                &rows,
                &row_link,
                &[b],
                &[motion],
                &p,
                solver.last_gaps(),
                &[R, R],
                dt
            ),
            0.0
        );
        assert_eq!(links.alive(), 0, "broken once its pair opened");
    }

    /// A link that holds its pair against a steady pull below σ_adh·S spends nothing: each
    /// step the pull impulse only cancels what the step's own force added (the opening speed
    /// at the full step is a Δt/2, the impulse's change −a Δt: work P (a Δt/2 − a Δt/2) = 0),
    /// as a rigid-plastic cohesive zone that does not open does no work. Leapfrog as the
    /// solver steps (half kick, rows, impulses, drift, half kick), 1000 steps of 1e-11 s at
    /// half the link's strength: booked below 1e-9 of G·S (rounding), the pair held at its
    /// gap. Booked on the post-kick speed instead, each step would cost ½ (F Δt)²/m*: 0.29 G·S
    /// over the run.
    #[test]
    fn implicit_link_held_against_a_steady_pull_books_nothing() {
        use crate::contact::{apply_impulses, LagrangeSolver};
        let (m1, m2) = (1.12e-15, 3.36e-15);
        let inv = [1.0 / m1, 1.0 / m2];
        let f = 0.5 * SIGMA * glued_surface(R, R);
        let force = [Vector3::new(f, 0.0, 0.0), Vector3::new(-f, 0.0, 0.0)];
        let dt = 1e-11;
        let mut x = [Vector3::new(2.0 * R, 0.0, 0.0), Vector3::zeros()];
        let mut v = [Vector3::zeros(); 2];
        let mut links = Links::new();
        links.implicit = true;
        links.envelope = true;
        links.touch(0, 1);
        let mut solver = LagrangeSolver::new();
        let (mut row_link, mut missing, mut p) = (Vec::new(), Vec::new(), Vec::new());
        let mut booked = 0.0;
        for _ in 0..1000 {
            let full = v;
            for i in 0..2 {
                v[i] += 0.5 * dt * force[i] * inv[i];
            }
            let d = (x[0] + dt * v[0]) - (x[1] + dt * v[1]);
            let rows = [ContactRow {
                a: 0,
                b: Some(1),
                normal: d / d.norm(),
                gap: d.norm() - 2.0 * R,
            }];
            links.match_rows(&rows, &mut row_link, &mut missing);
            let motions = [RowMotion::of(&rows[0], |i| full[i], &inv)];
            let bounds = [links.bound(&law(), row_link[0], &[R, R], dt, motions[0])];
            solver
                .solve_bounded(&rows, &bounds, &inv, dt, &mut p)
                .unwrap();
            apply_impulses(&rows, &p, &inv, &mut v);
            booked += links.book_implicit(
                &law(),
                &rows,
                &row_link,
                &bounds,
                &motions,
                &p,
                solver.last_gaps(),
                &[R, R],
                dt,
            );
            for i in 0..2 {
                x[i] += dt * v[i];
                v[i] += 0.5 * dt * force[i] * inv[i];
            }
        }
        let gs = G * glued_surface(R, R);
        assert_eq!(links.alive(), 1);
        assert!(booked <= 1e-9 * gs, "booked {:e} G·S", booked / gs);
        let gap = (x[0] - x[1]).norm() - 2.0 * R;
        assert!(gap.abs() <= 1e-12 * R, "gap {gap:e} m");
    }

    /// A link that has opened to its envelope h > 0 only pulls: a pair closing from h back
    /// towards contact feels nothing from it (the seed's law: no force while the gap closes),
    /// until the contact row, beside it, stops the pair at gap 0; pulled apart again it holds at
    /// h. (The links of the releases before held a closing pair at h with a push: a contact at a
    /// positive gap.)
    #[test]
    fn opened_implicit_link_lets_the_pair_close_freely() {
        use crate::contact::LagrangeSolver;
        let s = glued_surface(R, R);
        let (m1, m2) = (1.12e-15, 3.36e-15);
        let inv = [1.0 / m1, 1.0 / m2];
        let dt = 1e-12;
        let m_red = m1 * m2 / (m1 + m2);
        let mut links = Links::new();
        links.implicit = true;
        links.envelope = true;
        links.touch(0, 1);
        let row = |gap: f64| ContactRow {
            a: 0,
            b: Some(1),
            normal: Vector3::x(),
            gap,
        };
        let mut solver = LagrangeSolver::new();
        let mut p = Vec::new();
        let (mut row_link, mut missing) = (Vec::new(), Vec::new());
        // 1. separating at a speed that needs 3 σ S over the step to stop: the link opens
        let v = 3.0 * SIGMA * s * dt / m_red;
        let rows = [row(v * dt)];
        links.match_rows(&rows, &mut row_link, &mut missing);
        let motion = RowMotion {
            speed: v,
            reduced_mass: m_red,
        };
        let bounds = vec![links.bound(&law(), 0, &[R, R], dt, motion)];
        assert!(!bounds[0].pull_only, "a link at h = 0 pushes too");
        solver
            .solve_bounded(&rows, &bounds, &inv, dt, &mut p)
            .unwrap();
        assert!((p[0] - bounds[0].lower).abs() <= 1e-12 * bounds[0].lower.abs());
        links.book_implicit(
            &law(),
            &rows,
            &row_link,
            &bounds,
            &[motion],
            &p,
            solver.last_gaps(),
            &[R, R],
            dt,
        );
        let h = links.get(0, 1).unwrap().peak_gap;
        assert!(h > 0.0 && !links.get(0, 1).unwrap().broken);
        // the rows as the solver builds them: the link's pull-only row and a contact row
        let solve = |gap: f64, solver: &mut LagrangeSolver, p: &mut Vec<f64>| {
            let b = links.bound(&law(), 0, &[R, R], dt, RowMotion::default());
            assert!(b.pull_only && b.level == h);
            let rows = [row(gap), row(gap)];
            solver
                .solve_bounded(&rows, &[b, RowBound::default()], &inv, dt, p)
                .unwrap();
            solver.last_gaps()[0]
        };
        // 2. closing, still apart after the step: no impulse at all
        let w = solve(0.5 * h, &mut solver, &mut p);
        assert_eq!((p[0], p[1]), (0.0, 0.0), "a closing pair is pushed");
        assert!((w - 0.5 * h).abs() <= 1e-9 * h);
        // 3. closing through contact: the contact row stops it at 0, the link does nothing
        let w = solve(-0.5 * h, &mut solver, &mut p);
        assert_eq!(p[0], 0.0);
        assert!((p[1] - 0.5 * h * m_red / dt).abs() <= 1e-9 * 0.5 * h * m_red / dt);
        assert!(w.abs() <= 1e-9 * h, "gap after contact {w:e} m");
        // 4. pulled beyond h again, weakly: the link holds at h with a pull inside its bound
        let over = 0.5 * SIGMA * s * dt * dt / m_red;
        let w = solve(h + over, &mut solver, &mut p);
        assert!(
            p[0] < 0.0
                && p[0]
                    > links
                        .bound(&law(), 0, &[R, R], dt, RowMotion::default())
                        .lower
        );
        assert_eq!(p[1], 0.0);
        assert!(
            (w - h).abs() <= 1e-9 * h,
            "gap {w:e} m against the envelope {h:e} m"
        );
    }
}
