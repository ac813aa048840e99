//! The time loop: velocity Verlet (kick-drift-kick) over all bodies, with contact constraints
//! applied to the mid-step velocities so that the end-of-step positions are admissible, and an
//! energy ledger that accounts for every force's work.
//!
//! Pipeline of one step (each stage gets what it needs explicitly):
//! 1. kick: v½ = vₙ + ½Δt aₙ
//! 2. contact: pinball pairs (or the rigid wall) on the predicted positions xₙ + Δt v½; Lagrange
//!    multipliers give impulses that make every gap ≥ 0 at the end of the step
//! 3. drift: xₙ₊₁ = xₙ + Δt v½
//! 4. stress pass and force pass at xₙ₊₁ (TLSPH), external forces (penalty, adhesion, dashpots)
//! 5. kick: vₙ₊₁ = v½ + ½Δt aₙ₊₁
//!
//! Energy ledger: E = KE + E_stress − W_other − W_contact, where E_stress is the stress work
//! Σ V0 ½(Pₙ + Pₙ₊₁):(Fₙ₊₁ − Fₙ) (elastic + plastic), W_other the trapezoidal work of all
//! non-stress forces (hourglass, viscosity, penalty, adhesion, dashpots) and W_contact the work
//! of the contact impulses, Σ m Δv·(vₙ + ½Δv). For velocity Verlet this balance closes up to
//! Δt²/8 Σ m (|aₙ|² − |a₀|²), which does not accumulate.

use crate::adhesion::{DugdaleLaw, Links};
use crate::contact::{ContactGrid, ContactRow, Ellipsoids, LagrangeSolver};
use crate::scene::{ContactMethod, Scene, Shape, SubstrateKind};
use crate::sph::tlsph::{self, BodyParams, Kernel, PassParams};
use crate::sph::{lattice, EffectState, Neighbors, Particles, Wendland, M3, V3};
use crate::Error;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Kernel support radius in lattice spacings (32 neighbours in the interior).
pub const SUPPORT_FACTOR: f64 = 2.2;
/// Initial gap between the projectile's pinballs and the substrate, in lattice spacings.
pub const INITIAL_GAP: f64 = 0.1;

/// Per-slot values of the table `old` moved to the slots of the same pairs (i, j) in `new`
/// (0 for a pair new to the lists); empty if `values` is not one per slot of `old`. Both
/// tables list each particle's neighbours in increasing order.
fn carry_pair_values(old: &Neighbors, new: &Neighbors, values: &[f32]) -> Vec<f32> {
    if values.len() != old.index.len() || old.start.len() != new.start.len() {
        return Vec::new();
    }
    let mut out = vec![0.0; new.index.len()];
    for i in 0..new.start.len() - 1 {
        let (mut a, a_end) = (old.range(i).start, old.range(i).end);
        for q in new.range(i) {
            let j = new.index[q];
            while a < a_end && old.index[a] < j {
                a += 1;
            }
            if a < a_end && old.index[a] == j {
                out[q] = values[a];
            }
        }
    }
    out
}

/// Energy ledger (J).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Ledger {
    /// Total energy at the start (kinetic), J.
    pub initial: f64,
    /// Stress work (elastic + plastic), J.
    pub stress_energy: f64,
    /// Plastic work, J.
    pub plastic_work: f64,
    /// Work of the non-stress forces (trapezoidal), J.
    pub other_work: f64,
    /// Energy removed by hourglass control (−∫ P_hg dt), J.
    pub hourglass_dissipated: f64,
    /// Energy removed by artificial viscosity, J.
    pub viscous_dissipated: f64,
    /// Work of the contact impulses, J.
    pub contact_work: f64,
    /// Energy dissipated by adhesion links, J.
    pub adhesion_dissipated: f64,
    /// Current kinetic energy, J.
    pub kinetic: f64,
    /// Kinetic energy removed by selective mass scaling (momentum-conserving), J.
    #[serde(default)]
    pub mass_scaling: f64,
}

impl Ledger {
    /// Balance E_now − E_initial, J.
    pub fn imbalance(&self) -> f64 {
        self.kinetic + self.stress_energy - self.other_work - self.contact_work + self.mass_scaling
            - self.initial
    }
    /// |E_now − E_initial| / E_initial.
    pub fn error(&self) -> f64 {
        if self.initial > 0.0 {
            self.imbalance().abs() / self.initial
        } else {
            0.0
        }
    }
}

/// Wall-clock time spent in each stage of the step, s (for `coldspray bench`).
#[derive(Clone, Copy, Debug, Default)]
pub struct StageTimes {
    /// Stress pass (F, constitutive update).
    pub stress: f64,
    /// Force pass (internal, hourglass, viscosity).
    pub forces: f64,
    /// Dashpots, penalty contact and adhesion.
    pub external: f64,
    /// Contact search and the multiplier solve.
    pub contact: f64,
    /// Kicks, drift, energy sums.
    pub integrate: f64,
    /// Contact statistics for the outcome decision.
    pub stats: f64,
}

impl StageTimes {
    /// Adds `other`'s times to these.
    pub fn add(&mut self, other: &StageTimes) {
        self.stress += other.stress;
        self.forces += other.forces;
        self.external += other.external;
        self.contact += other.contact;
        self.integrate += other.integrate;
        self.stats += other.stats;
    }

    /// Total, s.
    pub fn total(&self) -> f64 {
        self.stress + self.forces + self.external + self.contact + self.integrate + self.stats
    }
}

/// Serde form of a non-negative quantity that may be +∞: serde_json writes non-finite floats
/// as null and refuses to read null as a float, so a state holding ∞ would not restore.
mod infinite_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if *v == f64::INFINITY {
            s.serialize_none()
        } else {
            s.serialize_f64(*v)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

fn lap(t: &mut std::time::Instant) -> f64 {
    let now = std::time::Instant::now();
    let d = now.duration_since(*t).as_secs_f64();
    *t = now;
    d
}

/// Contact diagnostics of the run.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct ContactStats {
    /// Active contact pairs in the last step.
    pub active: usize,
    /// Time of the first contact, s.
    pub first: Option<f64>,
    /// Time of the last contact, s.
    pub last: Option<f64>,
    /// Largest contact force, N: the sum of the pairs' force magnitudes averaged over the
    /// last [`FORCE_WINDOW`] steps (see `Outputs::max_contact_force`).
    pub max_force: f64,
    /// Largest pinball interpenetration at the end of a step, m.
    pub max_penetration: f64,
    /// Smallest pinball gap among the candidate pairs after the last step, m (∞ if none; JSON
    /// has no ∞, so it is written as null and read back as ∞).
    #[serde(with = "infinite_as_null")]
    pub min_gap: f64,
    /// Multiplier contact: the normal (z) impulse the contact has given the projectile away
    /// from the substrate so far, N·s (the sum of the rows' positive z components).
    #[serde(default)]
    pub impulse_out: f64,
    /// Multiplier contact: the magnitude of the z impulse that pushed projectile nodes towards
    /// the substrate so far, N·s — rows whose substrate node lies above the projectile node:
    /// the two surfaces interlock (a frictionless flat or convex contact gives none).
    #[serde(default)]
    pub impulse_in: f64,
    /// Implicit adhesion (`adhesion.integration = "implicit"`): the z impulse the links' pulls
    /// have given the projectile so far, N·s (negative: towards the substrate). With it the
    /// projectile's momentum change is `impulse_out − impulse_in + impulse_pull`.
    #[serde(default)]
    pub impulse_pull: f64,
}

/// Which nodes take part in contact and how.
#[derive(Clone, Debug, Serialize, Deserialize)]
enum Substrate {
    /// Rigid wall z = 0.
    Wall,
    /// SPH block: its surface nodes.
    Sph { surface: Vec<u32> },
}

/// The ellipsoidal pinballs of `p` (None unless `on`; an eroded particle keeps its sphere of
/// radius `radii`), at the current F: the rows predict the
/// positions x + Δt·v but not F + Δt·Ḟ, whose one-step rate at a surface node is mostly its
/// lattice-scale vibration (measured: with the prediction a 15 µm particle at resolution 12
/// rebounded at 10.8 / 17.4 / 18.0 m/s at CFL 0.15 / 0.3 / 0.45, a step dependence the
/// current F does not have: stuck at every CFL from 0.15 to 0.9;
/// docs/experiments/ellipsoid_extent_prediction.patch).
fn ellipsoids_of<'a>(on: bool, p: &'a Particles, radii: &'a [f64]) -> Option<Ellipsoids<'a>> {
    on.then(|| Ellipsoids {
        radius: 0.5 * p.spacing,
        def_grad: &p.def_grad,
        reference: p.reference.as_ref().map(|r| r.def_grad.as_slice()),
        spheres: Some((&p.eroded, radii)),
    })
}

/// W(0) of the kernel the neighbour lists of a lattice of spacing `dx` (m) are built with,
/// 1/m³: the particle's own weight in [`tlsph::kernel_average`].
pub fn kernel_self_weight(dx: f64) -> f64 {
    Wendland::new(SUPPORT_FACTOR * dx).value(0.0)
}

/// Particle `i`'s velocity at the full step, m/s: its current (mid-step) velocity without the
/// step's first half kick, whose forces (`f_int`, `f_other`, N) are the previous pass's.
fn full_step_velocity(p: &Particles, f_int: &[V3], f_other: &[V3], dt: f64, i: usize) -> V3 {
    p.v[i] - 0.5 * dt * (f_int[i] + f_other[i]) * p.inv_mass[i]
}

/// The state of one simulation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Solver {
    pub particles: Particles,
    /// Private: the passes index it without bounds checks once it has been checked
    /// ([`Neighbors::check_table`], `table_checked`); read it with [`Solver::neighbors`].
    neighbors: Neighbors,
    /// The particle count the neighbour table was last checked for (None after a restore:
    /// the next step checks it).
    #[serde(skip)]
    table_checked: Option<usize>,
    /// The kernel-averaged total J of the last stress pass with `numerics.volumetric =
    /// "averaged"` (scratch, filled before each pass; empty otherwise).
    #[serde(skip, default)]
    j_avg: Vec<f64>,
    /// Scratch of the kernel averages (the particles' own J, the damage pressure's first
    /// average), kept so that no step allocates it anew; empty without those averages.
    #[serde(skip, default)]
    avg_scratch: Vec<f64>,
    /// Scratch of the averaged J: the particles left out of it (eroded, or J out of range).
    #[serde(skip, default)]
    skip_scratch: Vec<bool>,
    pub bodies: Vec<BodyParams>,
    pub pass: PassParams,
    pub kernel: Kernel,
    /// Pinball radii (m), R = ½ dx J^{1/3} at the surface nodes (the only ones that carry
    /// pinballs); interior entries keep their initial ½ dx.
    pub radii: Vec<f64>,
    /// Ellipsoidal pinballs (`contact.pinball_radius = "ellipsoid"`): the contact gaps take
    /// each node's extent ½ dx |Fᵀ n| along the pair (`radii`, the area radii, give the glued
    /// surface).
    #[serde(default)]
    ellipsoid: bool,
    /// Scratch of the contact search with ellipsoids: each surface node's bounding-sphere
    /// radius (m); empty without them.
    #[serde(skip)]
    ellipsoid_bound: Vec<f64>,
    /// Rate of the pinball radii over the last step (m/s), kept only with area radii
    /// (`PassParams::pinball_area` without ellipsoids; empty otherwise): the multiplier rows between the two SPH
    /// bodies predict the gap at the end of the next step with R + Δt·Ṙ, as they do the
    /// positions with x + Δt·v (rigid-wall rows use R).
    #[serde(default)]
    radius_rate: Vec<f64>,
    /// Nodes an erosion exposed (they join the contact surface), with the step count then:
    /// the next stress pass gives each its area radius in place of the interior one, a jump
    /// that is no rate, so that pass's rate of theirs is set to zero (with area radii only).
    #[serde(default)]
    exposed: Vec<(u32, u64)>,
    /// Projectile surface nodes (carry pinballs).
    pub projectile_surface: Vec<u32>,
    substrate: Substrate,
    method: ContactMethod,
    penalty_factor: f64,
    e_star: f64,
    /// Number of projectile particles (indices 0..n_projectile).
    pub n_projectile: usize,
    f_int: Vec<V3>,
    f_other: Vec<V3>,
    /// Scratch of the force pass: one slot per pair (rebuilt after a restore).
    #[serde(skip)]
    pair_force: Vec<tlsph::PairSlot>,
    /// The last force pass's hourglass force scalar per pair slot (N/m; empty before the
    /// first): state, for the trapezoid rule of the hourglass work
    /// ([`tlsph::ForceSums::hourglass_work`]).
    #[serde(default)]
    hourglass_scalar: Vec<f32>,
    /// Scratch of the force pass: the viscous hourglass form's damper per pair slot, kg/s, for
    /// the step limit (empty when the form is off).
    #[serde(skip)]
    pair_damping: Vec<f32>,
    f_int_prev: Vec<V3>,
    f_other_prev: Vec<V3>,
    /// Relative speed bound for the contact search margin (2 × impact speed), m/s.
    speed_scale: f64,
    /// Absorbing-boundary dashpots: (node, damping coefficient along x, y and z, kg/s). The
    /// faces are coordinate planes, so the per-face sum Σ_f A ρ0 [c_p e_f e_fᵀ + c_s (I − e_f
    /// e_fᵀ)] is diagonal.
    dashpots: Vec<(u32, V3)>,
    links: Option<Links>,
    law: DugdaleLaw,
    #[serde(skip)]
    grid: ContactGrid,
    #[serde(skip)]
    lagrange: LagrangeSolver,
    #[serde(skip)]
    rows: Vec<ContactRow>,
    /// The rows of the last multiplier solve, which `impulses` belong to (`rows` is rebuilt
    /// at the end of the step for the contact statistics).
    #[serde(skip)]
    solved_rows: Vec<ContactRow>,
    #[serde(skip)]
    impulses: Vec<f64>,
    #[serde(skip)]
    pairs: Vec<(u32, u32)>,
    #[serde(skip)]
    ext_scratch: Vec<(u32, u32, V3)>,
    /// Implicit adhesion: the link of each contact row, its bounds, and the links no row
    /// covered (scratch of the step).
    #[serde(skip)]
    row_link: Vec<usize>,
    #[serde(skip)]
    row_bounds: Vec<crate::contact::lagrange::RowBound>,
    /// Each row's pair motion before the impulses (implicit adhesion's scratch of the step).
    #[serde(skip)]
    row_motion: Vec<crate::adhesion::RowMotion>,
    #[serde(skip)]
    missing_links: Vec<(u32, u32, usize)>,
    /// Current time, s.
    pub time: f64,
    /// Time step of the next step, s.
    pub dt: f64,
    /// Initial time step, s.
    pub dt0: f64,
    /// Steps taken.
    pub steps: u64,
    pub ledger: Ledger,
    pub contact: ContactStats,
    /// Contact force of the last step, N.
    pub last_contact_force: f64,
    /// Particles eroded so far.
    pub eroded_count: usize,
    /// Eroded particles by cause, indexed by [`tlsph::Erosion::index`].
    pub erosions: [usize; 6],
    /// Mass added by selective mass scaling (`numerics.mass_scaling`), kg.
    #[serde(default)]
    pub added_mass: f64,
    /// Largest net work absorbed by the hourglass control so far
    /// (max over steps of `ledger.hourglass_dissipated`), J.
    #[serde(default)]
    pub hourglass_peak: f64,
    /// Contact forces of the last steps, N.
    force_window: [f64; FORCE_WINDOW],
    /// Time per stage, accumulated over the run.
    #[serde(skip)]
    pub stage_times: StageTimes,
    /// `numerics.reference_update`: the smallest pair stretch r/r0 below which the reference
    /// configuration moves to the current one (dimensionless; 0 = never).
    #[serde(default)]
    reference_update: f64,
    /// The smallest pair stretch r/r0 of the last force pass (dimensionless).
    #[serde(default = "infinite", with = "infinite_as_null")]
    least_stretch: f64,
    /// After a refused reference update, the stretch below which the next is tried
    /// (dimensionless; ∞ otherwise).
    #[serde(default = "infinite", with = "infinite_as_null")]
    reference_retry: f64,
}

fn infinite() -> f64 {
    f64::INFINITY
}

/// The run stops with a numerical failure when the stable time step falls below this fraction
/// of its initial value.
pub const MIN_DT_FRACTION: f64 = 0.01;

/// Fewest particles per task of the integration loops (kicks, drift): a few flops per
/// particle, so below 2 × this many particles waking a second thread costs more than it
/// saves (measured at 7824 particles: these loops took 1.4× longer on 2 threads than on 1).
const LIGHT_LOOP_MIN_LEN: usize = 16_384;

/// Particles that may be eroded in one step to restore the time step.
pub const MAX_DT_EROSIONS: usize = 16;

/// A particle left with fewer intact neighbour pairs than this by erosion is eroded too: its
/// corrected gradient no longer spans 3D (a cubic lattice corner has 7 of 26 nearest sites).
pub const MIN_INTACT_PAIRS: usize = 6;

/// A reference update is refused when some particle's new shape matrix K would have a
/// smallest singular value below this fraction of its largest (a neighbourhood flattened to a
/// sheet or a line, e.g. in a thin jet): its F would be ill-determined in one direction.
/// (An undeformed lattice block has 0.48 at its corners, 1 inside.)
pub const MIN_K_CONDITION: f64 = 0.1;

/// The run stops with a numerical failure when the energy ledger is off by more than this
/// fraction of the initial energy (or is not finite): the solution is no longer physics. Sound
/// runs stay below 5e-3 (the hard cases assert ≤ 5 %); copper onto a rigid wall at 1000 m/s
/// with sphere pinballs, the known limit, drifts past 10 % and would otherwise return a
/// rebound at 235 m/s with a 13.5 % error (it was 0.5 until the equation of state's cold curve
/// became the Hugoniot, with which that run no longer ran away to 2 × the initial energy).
pub const MAX_ENERGY_ERROR: f64 = 0.1;

/// Steps over which the reported contact force is averaged.
pub const FORCE_WINDOW: usize = 8;

impl Solver {
    /// Builds the bodies of a validated scene.
    pub fn new(scene: &Scene) -> Result<Solver, Error> {
        Self::build(scene, false)
    }

    /// Two identical projectiles of `scene` hitting head-on: the second is the mirror image of
    /// the first in the plane z = 0, moving up at the impact speed (the substrate of the scene is
    /// ignored). For symmetry and conservation tests of the pinball contact.
    pub fn head_on(scene: &Scene) -> Result<Solver, Error> {
        Self::build(scene, true)
    }

    fn build(scene: &Scene, mirror: bool) -> Result<Solver, Error> {
        let d = scene.particle.diameter;
        let res = scene.numerics.resolution as f64;
        let dx = d / res;
        let kernel = Wendland::new(SUPPORT_FACTOR * dx);
        let pmat = scene.particle_material()?;
        let mut shell = Vec::new();
        let mut sites = match scene.particle.shape {
            Shape::Sphere => {
                let mut s = lattice::sphere(d, dx);
                shell = lattice::conform_sphere(&mut s, d, dx);
                s
            }
            Shape::Cylinder => {
                let l = scene.particle.length.ok_or_else(|| {
                    Error::scene("particle.length", "a cylinder needs a length (m)")
                })?;
                lattice::cylinder(d, l, dx)
            }
        };
        let zmin = sites.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let lift = INITIAL_GAP * dx + 0.5 * dx - zmin;
        for s in &mut sites {
            s.z += lift;
        }
        // memory order along a Z-curve, each body on its own (the projectile stays first)
        let order = lattice::locality_order(&sites, dx);
        let mut sites: Vec<V3> = order.iter().map(|&i| sites[i]).collect();
        if !shell.is_empty() {
            shell = order.iter().map(|&i| shell[i]).collect();
        }
        let n_projectile = sites.len();
        let mut body = vec![0u8; n_projectile];
        let mut bodies = vec![BodyParams::new(pmat.clone(), scene.particle.temperature)];
        let mut e_star_inv = (1.0 - pmat.poisson_ratio.powi(2)) / pmat.youngs_modulus;
        let sub_kind = if mirror {
            SubstrateKind::Sph
        } else {
            scene.substrate.kind
        };
        if mirror {
            e_star_inv *= 2.0;
            let image: Vec<V3> = sites.iter().map(|p| V3::new(p.x, p.y, -p.z)).collect();
            body.extend(std::iter::repeat_n(1u8, image.len()));
            sites.extend(image);
            shell.extend(shell.clone());
            bodies.push(bodies[0].clone());
        } else if sub_kind == SubstrateKind::Sph {
            let smat = scene.substrate_material()?;
            e_star_inv += (1.0 - smat.poisson_ratio.powi(2)) / smat.youngs_modulus;
            let (w, depth) = scene.substrate_size();
            let block = lattice::block(w, depth, dx);
            let block: Vec<V3> = lattice::locality_order(&block, dx)
                .into_iter()
                .map(|i| block[i])
                .collect();
            body.extend(std::iter::repeat_n(1u8, block.len()));
            sites.extend(block);
            bodies.push(BodyParams::new(smat, scene.substrate.temperature));
        }
        if !scene.effects.thermal {
            // no temperature state: each body flows at its initial temperature's softening
            for b in &mut bodies {
                b.soften_at_initial_temperature();
            }
        }
        let n = sites.len();
        let vol0 = vec![dx * dx * dx; n];
        let mass: Vec<f64> = (0..n)
            .map(|i| bodies[body[i] as usize].material.density * vol0[i])
            .collect();
        let mut inv_mass: Vec<f64> = mass.iter().map(|m| 1.0 / m).collect();
        let mut neighbors = Neighbors::build(&sites, &vol0, &body, dx, &kernel);
        for (i, &moved) in shell.iter().enumerate() {
            neighbors.surface[i] |= moved;
        }
        let mut v = vec![V3::zeros(); n];
        for vi in v.iter_mut().take(n_projectile) {
            *vi = V3::new(0.0, 0.0, -scene.particle.velocity);
        }
        if mirror {
            for vi in v.iter_mut().skip(n_projectile) {
                *vi = V3::new(0.0, 0.0, scene.particle.velocity);
            }
        }
        let projectile_surface: Vec<u32> = (0..n_projectile)
            .filter(|&i| neighbors.surface[i])
            .map(|i| i as u32)
            .collect();
        let mut dashpots = Vec::new();
        let substrate = if mirror {
            let surface = (n_projectile..n)
                .filter(|&i| neighbors.surface[i])
                .map(|i| i as u32)
                .collect();
            Substrate::Sph { surface }
        } else if sub_kind == SubstrateKind::Sph {
            let (w, depth) = scene.substrate_size();
            let half = 0.5 * (w / dx).round() * dx;
            let bottom = -(depth / dx).round() * dx;
            let smat = &bodies[1].material;
            let cp = smat.wave_speed();
            let cs = (smat.shear_modulus() / smat.density).sqrt();
            let area = dx * dx;
            for i in n_projectile..n {
                let p = sites[i];
                let mut nrm = V3::zeros();
                if p.x + dx > half {
                    nrm.x = 1.0;
                } else if p.x - dx < -half {
                    nrm.x = -1.0;
                }
                if p.y + dx > half {
                    nrm.y = 1.0;
                } else if p.y - dx < -half {
                    nrm.y = -1.0;
                }
                let at_bottom = p.z - dx < bottom;
                if at_bottom {
                    nrm.z = -1.0;
                }
                if scene.substrate.absorbing {
                    if nrm.norm() > 0.0 {
                        // Lysmer-Kuhlemeyer dashpots, σ_n = −ρ c_p v_n and τ = −ρ c_s v_t, on
                        // each face the node's area A lies on (an edge node on two, a corner
                        // node on three): along an axis, c_p A from the face normal to it
                        // and c_s A from each face it lies in.
                        let faces = nrm.norm_squared();
                        let coef = nrm.map(|e| {
                            let normal = e * e;
                            smat.density * area * (cp * normal + cs * (faces - normal))
                        });
                        dashpots.push((i as u32, coef));
                    }
                } else if at_bottom {
                    inv_mass[i] = 0.0;
                }
            }
            let surface = (n_projectile..n)
                .filter(|&i| neighbors.surface[i] && sites[i].z > -1.5 * dx)
                .map(|i| i as u32)
                .collect();
            Substrate::Sph { surface }
        } else {
            Substrate::Wall
        };
        let fx = scene.effects;
        // Heating and rate hardening act through plastic flow only: without plasticity they
        // have no state and no loop work ([`Scene::inactive_settings`] warns).
        let kernel_flags = Kernel {
            plasticity: fx.plasticity,
            strain_rate: fx.plasticity && fx.strain_rate,
            thermal: fx.plasticity && fx.thermal,
            damage: fx.damage,
        };
        let effects = EffectState {
            plastic_strain: fx.plasticity.then(|| vec![0.0; n]),
            plastic_rate: fx.plasticity.then(|| vec![0.0; n]),
            temperature: kernel_flags.thermal.then(|| {
                (0..n)
                    .map(|i| bodies[body[i] as usize].initial_temperature)
                    .collect()
            }),
            damage: fx.damage.then(|| vec![0.0; n]),
            damage_pressure: fx.damage.then(|| vec![0.0; n]),
            local_pressure: fx.damage.then(|| vec![0.0; n]),
        };
        let eye = M3::identity();
        let particles = Particles {
            spacing: dx,
            body,
            x0: sites.clone(),
            vol0,
            mass,
            inv_mass,
            x: sites,
            v,
            def_grad: vec![eye; n],
            det_f: vec![1.0; n],
            dev_stress: vec![M3::zeros(); n],
            pressure: vec![0.0; n],
            pk1: vec![M3::zeros(); n],
            pk1_kinv_t: vec![[[0.0; 4]; 3]; n],
            effects,
            eroded: vec![false; n],
            reference: None,
        };
        let pass = PassParams {
            hourglass: scene.numerics.hourglass,
            q1: scene.numerics.viscosity_linear,
            q2: scene.numerics.viscosity_quadratic,
            h: 0.5 * SUPPORT_FACTOR * dx,
            cfl: scene.numerics.cfl,
            damage_model: scene.damage.model,
            hourglass_viscous_plastic: scene.numerics.hourglass_plastic
                == crate::scene::HourglassForm::Viscous,
            dt_floor: 0.0,
            pinball_area: match scene.contact.pinball_radius {
                crate::scene::PinballRadius::Area | crate::scene::PinballRadius::Ellipsoid => true,
                crate::scene::PinballRadius::Volume => false,
                crate::scene::PinballRadius::Auto => sub_kind == SubstrateKind::Sph,
            },
            volumetric_average: scene.numerics.volumetric == crate::scene::Volumetric::Averaged,
        };
        let ellipsoid = scene.contact.pinball_radius == crate::scene::PinballRadius::Ellipsoid;
        let vmax = scene.particle.velocity;
        // the undeformed lattice's step (λ = 1, J = 1), with the hourglass springs as the
        // passes take them (`tlsph::with_hourglass_springs`)
        let cmax = (0..n)
            .map(|i| {
                let bp = &bodies[particles.body[i] as usize];
                let hg = neighbors.hg_weight[i];
                tlsph::with_hourglass_springs(
                    tlsph::signal_speed(bp, 1.0),
                    pass.hourglass,
                    bp,
                    hg,
                    dx,
                )
            })
            .fold(0.0, f64::max);
        let dt0 = pass.cfl * dx / (cmax + vmax);
        let mut pass = pass;
        pass.dt_floor = scene.numerics.mass_scaling * dt0;
        let ke = particles.kinetic_energy();
        let mut s = Solver {
            radii: vec![0.5 * dx; n],
            ellipsoid,
            ellipsoid_bound: Vec::new(),
            radius_rate: if pass.pinball_area && !ellipsoid {
                vec![0.0; n]
            } else {
                Vec::new()
            },
            exposed: Vec::new(),
            particles,
            neighbors,
            j_avg: Vec::new(),
            avg_scratch: Vec::new(),
            skip_scratch: Vec::new(),
            table_checked: None,
            bodies,
            pass,
            kernel: kernel_flags,
            projectile_surface,
            substrate,
            method: scene.contact.method,
            penalty_factor: scene.contact.penalty_factor,
            e_star: 1.0 / e_star_inv,
            n_projectile,
            f_int: vec![V3::zeros(); n],
            f_other: vec![V3::zeros(); n],
            pair_force: Vec::new(),
            hourglass_scalar: Vec::new(),
            pair_damping: Vec::new(),
            f_int_prev: vec![V3::zeros(); n],
            f_other_prev: vec![V3::zeros(); n],
            speed_scale: 2.0 * scene.particle.velocity,
            dashpots,
            // no links where none could act: a rigid wall, or G_adh = 0 (nothing to dissipate)
            links: (fx.adhesion && sub_kind == SubstrateKind::Sph && scene.adhesion.energy > 0.0)
                .then(|| {
                    let mut l = Links::default();
                    l.envelope = scene.adhesion.opening == crate::scene::AdhesionOpening::Envelope;
                    l.shared = scene.adhesion.glued_surface == crate::scene::GluedSurface::Shared;
                    l.implicit = scene.adhesion.integration
                        == crate::scene::AdhesionIntegration::Implicit
                        && scene.contact.method == ContactMethod::Lagrange
                        && l.envelope;
                    l
                }),
            law: DugdaleLaw {
                energy: scene.adhesion.energy,
                stress: scene.adhesion.stress,
            },
            grid: ContactGrid::default(),
            lagrange: LagrangeSolver::default(),
            rows: Vec::new(),
            solved_rows: Vec::new(),
            impulses: Vec::new(),
            pairs: Vec::new(),
            ext_scratch: Vec::new(),
            row_link: Vec::new(),
            row_bounds: Vec::new(),
            row_motion: Vec::new(),
            missing_links: Vec::new(),
            time: 0.0,
            dt: dt0,
            dt0,
            steps: 0,
            ledger: Ledger {
                initial: ke,
                kinetic: ke,
                ..Default::default()
            },
            contact: ContactStats::default(),
            last_contact_force: 0.0,
            eroded_count: 0,
            erosions: [0; 6],
            added_mass: 0.0,
            hourglass_peak: 0.0,
            force_window: [0.0; FORCE_WINDOW],
            stage_times: StageTimes::default(),
            reference_update: scene.numerics.reference_update,
            least_stretch: f64::INFINITY,
            reference_retry: f64::INFINITY,
        };
        // Forces at t = 0 (zero stress, but hourglass/viscosity terms are evaluated consistently).
        s.compute_forces(s.dt)?;
        Ok(s)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// The neighbour lists (reference configuration; erosion detaches pairs).
    pub fn neighbors(&self) -> &Neighbors {
        &self.neighbors
    }

    /// With `numerics.volumetric = "averaged"`: the total J of every particle at the current
    /// positions, averaged over its reference kernel ([`tlsph::kernel_average`]), into
    /// `j_avg` for the stress pass's equation of state. Otherwise `j_avg` stays empty.
    fn average_volume(&mut self) {
        if !self.pass.volumetric_average {
            return;
        }
        let p = &self.particles;
        let nb = &self.neighbors;
        let own = &mut self.avg_scratch;
        own.resize(p.len(), 1.0);
        own.par_iter_mut().enumerate().for_each(|(i, o)| {
            *o = if p.eroded[i] {
                p.det_f[i]
            } else {
                let j = nb.def_grad(i, &p.x).determinant();
                p.reference.as_ref().map_or(j, |r| j * r.det_f[i])
            };
        });
        // a particle whose J left the admissible range (the stress pass erodes it now) or is
        // not finite is left out of its neighbours' averages, as an eroded one is
        let skip = &mut self.skip_scratch;
        skip.clear();
        skip.extend(
            own.iter()
                .zip(&p.eroded)
                .map(|(&j, &e)| e || !(tlsph::J_MIN..=tlsph::J_MAX).contains(&j)),
        );
        self.j_avg.resize(own.len(), 1.0);
        let w_self = kernel_self_weight(p.spacing);
        tlsph::kernel_average(nb, &p.vol0, skip, w_self, own, &mut self.j_avg);
    }

    /// With damage: the pressure the damage criteria read in the next stress pass, this pass's
    /// particle pressures averaged twice over the reference kernel
    /// ([`tlsph::kernel_average`]; [`crate::sph::particles::EffectState::damage_pressure`]).
    /// Without damage there is nothing to do (no arrays, no loop).
    fn average_damage_pressure(&mut self) {
        let p = &mut self.particles;
        let (Some(local), Some(averaged)) = (
            p.effects.local_pressure.as_ref(),
            p.effects.damage_pressure.as_mut(),
        ) else {
            return;
        };
        let w_self = kernel_self_weight(p.spacing);
        let once = &mut self.avg_scratch;
        once.resize(local.len(), 0.0);
        let nb = &self.neighbors;
        tlsph::kernel_average(nb, &p.vol0, &p.eroded, w_self, local, once);
        tlsph::kernel_average(nb, &p.vol0, &p.eroded, w_self, once, averaged);
    }

    /// Stress pass + force pass + external forces at the current positions and velocities.
    pub fn compute_forces(&mut self, dt: f64) -> Result<(), Error> {
        let mut t = std::time::Instant::now();
        let n = self.particles.len();
        if self.table_checked != Some(n) {
            // once per run (and after a restore): the passes rely on it
            self.neighbors
                .check_table(n)
                .map_err(|reason| Error::InvalidArgument {
                    name: "solver state".into(),
                    reason: format!("corrupted neighbour table: {reason}"),
                })?;
            self.table_checked = Some(n);
        }
        let track_rate = self.radius_rate.len() == self.radii.len();
        if track_rate {
            self.radius_rate.copy_from_slice(&self.radii); // the radii before the pass
        }
        self.average_volume();
        // SAFETY: the table was checked for this particle count above; only this Solver holds
        // it (private field) and it changes only values (erosion detaches pairs), not the table
        // — except a reference update, which replaces it and resets `table_checked`.
        let sums = unsafe {
            tlsph::stress_pass(
                self.kernel,
                &mut self.particles,
                &self.neighbors,
                &self.bodies,
                &self.pass,
                &mut self.radii,
                &self.j_avg,
                dt,
            )
        };
        if let Some((i, why)) = sums.failure {
            return Err(Error::Numerical {
                time: self.time,
                particle: i,
                reason: why.to_string(),
            });
        }
        // The stress pass booked only the first half of the step's work for the particles it
        // fails (½ Pₙ:ΔF, the kick that used Pₙ): their stress carries no second half, which
        // `erode` reads from P (its booking correction).
        for &(i, _) in &sums.erode {
            self.particles.pk1[i] = M3::zeros();
        }
        // (the first call, from the constructor, has had no drift: nothing to correct)
        let book_dt = if self.steps > 0 { dt } else { 0.0 };
        for &(i, cause) in &sums.erode {
            self.erode(i, cause, book_dt);
        }
        self.average_damage_pressure();
        if track_rate {
            let inv = if dt > 0.0 { 1.0 / dt } else { 0.0 };
            for (rate, &r) in self.radius_rate.iter_mut().zip(&self.radii) {
                *rate = (r - *rate) * inv;
            }
            // exposed in an earlier step: this pass gave them their surface radius
            let now = self.steps;
            for &(j, at) in &self.exposed {
                if at < now {
                    self.radius_rate[j as usize] = 0.0;
                }
            }
            self.exposed.retain(|&(_, at)| at == now);
        }
        self.ledger.stress_energy += sums.stress_work;
        self.ledger.plastic_work += sums.plastic_work;
        self.stage_times.stress += lap(&mut t);
        let mut fs = self.force_pass();
        // Erosion on the minimum time step (as explicit FE codes delete elements): a particle so
        // crushed or stretched that it alone would force the step below MIN_DT_FRACTION of the
        // initial one is detached; if a few such particles do not restore the step, the run
        // stops below with a numerical failure.
        let mut eroded_now = 0;
        while self.steps > 0
            && fs.dt_limit < MIN_DT_FRACTION * self.dt0
            && eroded_now < MAX_DT_EROSIONS
            && !self.particles.eroded[fs.dt_particle]
        {
            self.erode(fs.dt_particle, tlsph::Erosion::TimeStep, book_dt);
            eroded_now += 1;
            // the first pass read the previous step's hourglass forces (and replaced them):
            // its share of the trapezoid stands (erosion changes no velocity)
            let prev = fs.hourglass_prev_power;
            fs = self.force_pass();
            fs.hourglass_prev_power = prev;
        }
        if !fs.rescale.is_empty() {
            self.scale_masses(&fs.rescale);
        }
        self.least_stretch = fs.least_stretch;
        self.ledger.hourglass_dissipated -= fs.hourglass_work(dt);
        self.hourglass_peak = self.hourglass_peak.max(self.ledger.hourglass_dissipated);
        self.ledger.viscous_dissipated -= fs.viscous_power * dt;
        self.stage_times.forces += lap(&mut t);
        self.external_forces(dt);
        self.stage_times.external += lap(&mut t);
        let next = fs.dt_limit.min(self.dashpot_step_limit());
        self.dt = if next.is_finite() { next } else { self.dt };
        if self.steps > 0 && self.dt < MIN_DT_FRACTION * self.dt0 {
            return Err(Error::Numerical {
                time: self.time,
                particle: fs.dt_particle,
                reason: format!(
                    "time step collapsed to {:.3e} s ({:.2e} of the initial {:.3e} s): the particle is crushed or torn beyond what the discretisation resolves",
                    self.dt,
                    self.dt / self.dt0,
                    self.dt0
                ),
            });
        }
        Ok(())
    }

    /// Selective mass scaling: raises each listed particle's mass to the given value (never
    /// lowers it), keeping its momentum (v ← v m/m'); the kinetic energy this removes,
    /// ½ m |v|² (1 − m/m'), is booked in the ledger, the added mass in `added_mass`.
    fn scale_masses(&mut self, rescale: &[(u32, f64)]) {
        let p = &mut self.particles;
        for &(i, m_new) in rescale {
            let i = i as usize;
            let m = p.mass[i];
            if m_new <= m || !m_new.is_finite() {
                continue;
            }
            let v = p.v[i];
            self.ledger.mass_scaling += 0.5 * m * v.norm_squared() * (1.0 - m / m_new);
            p.v[i] = v * (m / m_new);
            p.mass[i] = m_new;
            p.inv_mass[i] = 1.0 / m_new;
            self.added_mass += m_new - m;
        }
    }

    fn force_pass(&mut self) -> tlsph::ForceSums {
        assert_eq!(
            self.table_checked,
            Some(self.particles.len()),
            "force pass before the neighbour table was checked"
        );
        // SAFETY: the table was checked for this particle count (asserted above; see
        // `compute_forces`, the only caller after it).
        unsafe {
            tlsph::force_pass(
                self.kernel,
                &self.particles,
                &self.neighbors,
                &self.bodies,
                &self.pass,
                &mut self.f_int,
                &mut self.f_other,
                &mut self.pair_force,
                &mut self.hourglass_scalar,
                &mut self.pair_damping,
            )
        }
    }

    /// The largest step the absorbing dashpots allow (s; ∞ without them): an explicit damper
    /// c on a mass m is stable for c Δt/m < 2, taken with a margin as 1.8 m/c over the
    /// node's largest coefficient. At a block's corner c = ρ (c_p + 2 c_s) A: against the
    /// wave speed's step alone this would bind above a Courant number of about 0.9, against
    /// the step with the default hourglass springs (`tlsph::with_hourglass_springs`) only
    /// above ≈ 1.1, so by the estimate it does not bind at the default coefficient; without it
    /// elastic impacts lost their energy balance from a Courant number of 0.67 on (with the
    /// corner dampers lumped along the diagonal, 3 ρ c_p A, and the wave speed's step).
    fn dashpot_step_limit(&self) -> f64 {
        let m = &self.particles.mass;
        self.dashpots
            .iter()
            .map(|&(i, c)| 1.8 * m[i as usize] / c.max())
            .fold(f64::INFINITY, f64::min)
    }

    /// Penalty contact, adhesion and absorbing-boundary forces, added to `f_other`.
    fn external_forces(&mut self, dt: f64) {
        let p = &self.particles;
        for &(i, c) in &self.dashpots {
            let i = i as usize;
            self.f_other[i] -= c.component_mul(&p.v[i]);
        }
        if self.method == ContactMethod::Penalty {
            let mut total = 0.0;
            self.rows.clear();
            self.current_rows(false);
            for r in &self.rows {
                let a = r.a as usize;
                let rb = r.b.map_or(0.0, |b| self.radii[b as usize]);
                let f = crate::contact::penalty_force(
                    r.gap,
                    self.radii[a],
                    if r.b.is_some() {
                        rb
                    } else {
                        self.radii[a] * 1e6
                    },
                    self.e_star,
                    self.penalty_factor,
                );
                if f > 0.0 {
                    total += f;
                    self.f_other[a] += r.normal * f;
                    if let Some(b) = r.b {
                        self.f_other[b as usize] -= r.normal * f;
                    }
                    self.contact.max_penetration = self.contact.max_penetration.max(-r.gap);
                    if let (Some(links), Some(b)) = (self.links.as_mut(), r.b) {
                        links.touch(r.a, b);
                    }
                }
            }
            self.last_contact_force = total;
        }
        if let Some(links) = self.links.as_mut().filter(|l| !l.implicit) {
            let ellipsoids = ellipsoids_of(self.ellipsoid, &self.particles, &self.radii);
            self.ext_scratch.clear();
            let d = links.forces_with(
                &self.law,
                &self.particles.x,
                &self.particles.v,
                &self.radii,
                &self.radius_rate,
                ellipsoids.as_ref(),
                dt,
                &mut self.ext_scratch,
            );
            self.ledger.adhesion_dissipated += d;
            for &(a, b, f) in &self.ext_scratch {
                self.f_other[a as usize] += f;
                self.f_other[b as usize] -= f;
            }
        }
    }

    /// Contact rows at the current positions (`predict = false`) or at the predicted end-of-step
    /// positions x + Δt v (`predict = true`).
    fn current_rows(&mut self, predict: bool) {
        let dt = if predict { self.dt } else { 0.0 };
        let p = &self.particles;
        match &self.substrate {
            Substrate::Wall => {
                let ellipsoids = ellipsoids_of(self.ellipsoid, p, &self.radii);
                for &a in &self.projectile_surface {
                    let ai = a as usize;
                    let z = p.x[ai].z + dt * p.v[ai].z;
                    // the radius predicted as the pair rows' (R + Δt·Ṙ with area radii)
                    let gap = z - match &ellipsoids {
                        Some(e) => e.extent(ai, &V3::z()),
                        None => self.radius_at(ai, dt),
                    };
                    if gap < 0.25 * p.spacing {
                        self.rows.push(ContactRow {
                            a,
                            b: None,
                            normal: V3::z(),
                            gap,
                        });
                    }
                }
            }
            Substrate::Sph { surface } => {
                let margin = 0.25 * p.spacing;
                self.pairs.clear();
                let mut bound = std::mem::take(&mut self.ellipsoid_bound);
                if let Some(e) = ellipsoids_of(self.ellipsoid, p, &self.radii) {
                    // the search takes each ellipsoid's bounding sphere
                    bound.resize(p.len(), 0.0);
                    for &i in self.projectile_surface.iter().chain(surface.iter()) {
                        bound[i as usize] = e.bound(i as usize);
                    }
                }
                self.grid.find_pairs(
                    &self.projectile_surface,
                    surface,
                    &p.x,
                    if bound.is_empty() {
                        &self.radii
                    } else {
                        &bound
                    },
                    margin + dt * self.speed_scale,
                    &mut self.pairs,
                );
                self.ellipsoid_bound = bound;
                self.rows_from_pairs(dt);
            }
        }
    }

    /// The ellipsoidal pinballs (None without them).
    fn ellipsoids(&self) -> Option<Ellipsoids<'_>> {
        ellipsoids_of(self.ellipsoid, &self.particles, &self.radii)
    }

    /// Pinball radius of node i predicted Δt = `dt` ahead (m): R + Δt·Ṙ with area radii, R
    /// otherwise.
    fn radius_at(&self, i: usize, dt: f64) -> f64 {
        self.radius_rate
            .get(i)
            .map_or(self.radii[i], |&rate| self.radii[i] + dt * rate)
    }

    /// Rows of the candidate pairs found by the last search, at x + Δt·v (Δt = `dt`).
    fn rows_from_pairs(&mut self, dt: f64) {
        for k in 0..self.pairs.len() {
            let (a, b) = self.pairs[k];
            if let Some(row) = self.row_between(a, b, dt) {
                self.rows.push(row);
            }
        }
    }

    /// The contact row of nodes a (projectile) and b (substrate) at x + Δt·v (Δt = `dt`), or
    /// None for coincident nodes (no normal).
    fn row_between(&self, a: u32, b: u32, dt: f64) -> Option<ContactRow> {
        let p = &self.particles;
        let (ai, bi) = (a as usize, b as usize);
        let d = (p.x[ai] + dt * p.v[ai]) - (p.x[bi] + dt * p.v[bi]);
        if let Some(e) = self.ellipsoids() {
            let (normal, gap) = e.gap(ai, bi, &d)?;
            return Some(ContactRow {
                a,
                b: Some(b),
                normal,
                gap,
            });
        }
        let r = d.norm();
        if r <= 0.0 {
            return None;
        }
        Some(ContactRow {
            a,
            b: Some(b),
            normal: d / r,
            gap: r - self.radius_at(ai, dt) - self.radius_at(bi, dt),
        })
    }

    /// Detaches particle i (distortion out of range, or failed by damage): no stress, no pair
    /// forces; it goes on as a free point mass with its momentum and leaves the contact
    /// surfaces. A neighbour left with fewer than [`MIN_INTACT_PAIRS`] intact pairs cannot
    /// define a 3D deformation gradient any more and is eroded too (cascade). Idempotent.
    ///
    /// Called between the stress pass and the kick that ends a step of `dt` (velocities v½,
    /// xₙ₊₁ = xₙ + Δt v½; `dt` = 0 books nothing), it corrects the ledger's stress work to
    /// what the kick will do: the pass booked the second half ½ Pₙ₊₁:ΔF of every particle
    /// with the gradients before the erosion, but the eroded particle's force is now zero,
    /// and each affected neighbour's force comes from its re-corrected gradients. ΔF is
    /// linear in the positions, Δt times F's rate from v½ ([`Neighbors::def_grad`] on the
    /// velocities), so the correction is exact: −½ V0 Pₙ₊₁:ΔF for the eroded particle and
    /// ½ V0 Pₙ₊₁:(ΔF_after − ΔF_before) for each neighbour (the particles the stress pass
    /// failed carry P = 0 here: only their first half was booked).
    fn erode(&mut self, first: usize, cause: tlsph::Erosion, dt: f64) {
        let mut stack = vec![(first, cause)];
        while let Some((i, cause)) = stack.pop() {
            let p = &mut self.particles;
            if p.eroded[i] {
                continue;
            }
            let half = 0.5 * dt;
            // The booking uses the stress as the kick does: its single-precision P K⁻ᵀ
            // (`kick_power`); with P itself it missed the kick's change by the rounding, ≈ 1e-8
            // of the step's work per erosion (test
            // `erosion_corrects_the_stress_work_to_what_the_kick_does`).
            let nb = &self.neighbors;
            let mut booked = -half
                * p.vol0[i]
                * kick_power(&p.pk1[i], &nb.kinv_t[i], &nb.uncorrected_grad(i, &p.v));
            p.eroded[i] = true;
            p.dev_stress[i] = M3::zeros();
            p.pressure[i] = 0.0;
            p.pk1[i] = M3::zeros();
            p.pk1_kinv_t[i] = [[0.0; 4]; 3];
            let affected: Vec<usize> = self
                .neighbors
                .range(i)
                .filter(|&q| self.neighbors.w[q] != 0.0)
                .map(|q| self.neighbors.index[q] as usize)
                .collect();
            // the stress power of each affected neighbour with the gradients before the detach
            let power_before: Vec<f64> = affected
                .iter()
                .map(|&j| {
                    let nb = &self.neighbors;
                    kick_power(&p.pk1[j], &nb.kinv_t[j], &nb.uncorrected_grad(j, &p.v))
                })
                .collect();
            self.neighbors.detach(i, &p.x0, &p.vol0);
            for (&j, before) in affected.iter().zip(&power_before) {
                if !p.eroded[j] {
                    let nb = &self.neighbors;
                    let after = kick_power(&p.pk1[j], &nb.kinv_t[j], &nb.uncorrected_grad(j, &p.v));
                    booked += half * p.vol0[j] * (after - before);
                    // the force pass's P K⁻ᵀ with the re-corrected K, the one just booked
                    // (also for a neighbour the loop below fails: it keeps it until eroded)
                    p.pk1_kinv_t[j] = crate::sph::particles::round_cols(&(p.pk1[j] * nb.kinv_t[j]));
                }
            }
            self.ledger.stress_energy += booked;
            // The neighbours' gradients changed: restart their F from the current positions
            // with the new gradients, so that the next increment ΔF carries no jump (the stress
            // history stays).
            for j in affected {
                if p.eroded[j] {
                    continue;
                }
                let intact = self
                    .neighbors
                    .range(j)
                    .filter(|&q| self.neighbors.w[q] != 0.0)
                    .count();
                let j_old = p.det_f[j];
                p.def_grad[j] = self.neighbors.def_grad(j, &p.x);
                // The particle's volume does not change because a neighbour left, but the
                // re-corrected F of a non-affine field has another determinant, and the
                // pressure follows J: keep J by folding the ratio into the reference's J
                // factor (a reference with F_ref = I, made on the first such erosion; damage
                // and reference updates exclude each other). A jump of J here used to pump
                // energy into damaged runs.
                let j_ref = p.reference.as_ref().map_or(1.0, |r| r.det_f[j]);
                let j_new = p.def_grad[j].determinant() * j_ref;
                let ratio = j_old / j_new;
                if !(0.5..=2.0).contains(&ratio) && intact >= MIN_INTACT_PAIRS {
                    // a re-corrected F that far from the particle's own volume has lost the
                    // support that defined it: the particle fails with its neighbour
                    stack.push((j, tlsph::Erosion::Cascade));
                    continue;
                }
                if j_new.is_finite() && j_new > 0.0 && j_old > 0.0 && j_new != j_old {
                    let n = p.x0.len();
                    let x0 = &p.x0;
                    let r = p
                        .reference
                        .get_or_insert_with(|| crate::sph::particles::Reference {
                            x_init: x0.clone(),
                            def_grad: vec![M3::identity(); n],
                            det_f: vec![1.0; n],
                            area: vec![1.0; n],
                            updates: 0,
                        });
                    r.det_f[j] *= j_old / j_new;
                }
                let j_ref = p.reference.as_ref().map_or(1.0, |r| r.det_f[j]);
                p.det_f[j] = p.def_grad[j].determinant() * j_ref;
                if intact < MIN_INTACT_PAIRS {
                    stack.push((j, tlsph::Erosion::Cascade));
                } else if !self.neighbors.surface[j] {
                    // The erosion exposed j: it joins its body's contact surface (with a
                    // pinball), so that the other body cannot sink into the hole.
                    self.neighbors.expose(j);
                    if !self.radius_rate.is_empty() {
                        self.exposed.push((j as u32, self.steps));
                    }
                    if let Some(r) = p.reference.as_mut() {
                        // the area stretch of its new patch up to the reference, by inverse
                        // Nanson: the reference normal n is F_ref⁻ᵀ N0 normalised, so
                        // da_ref/dA0 = J_ref / |F_refᵀ n|
                        let n = self.neighbors.normal[j];
                        let back = (r.def_grad[j].transpose() * n).norm();
                        if n.norm_squared() > 0.5 && back > 0.0 && back.is_finite() {
                            r.area[j] = r.det_f[j] / back;
                        }
                    }
                    if j < self.n_projectile {
                        self.projectile_surface.push(j as u32);
                    } else if let Substrate::Sph { surface } = &mut self.substrate {
                        surface.push(j as u32);
                    }
                }
            }
            // A free point mass does not touch the bodies any more (its pinball would only
            // pile redundant contact rows on the exposed surface).
            self.projectile_surface.retain(|&a| a as usize != i);
            if let Some(links) = self.links.as_mut() {
                links.break_node(i as u32);
            }
            if let Substrate::Sph { surface } = &mut self.substrate {
                surface.retain(|&b| b as usize != i);
            }
            self.eroded_count += 1;
            self.erosions[cause.index()] += 1;
        }
    }

    /// Checks that a deserialized state is self-consistent before it is stepped: every
    /// per-particle array has the particle count, the neighbour lists are a valid CSR table
    /// (offsets increasing, indices, reverse-pair slots and kernel entries in range, per-pair
    /// arrays of the pair count, owned-slot starts right: [`Neighbors::check_table`]), and every
    /// node index (surfaces, links, dashpots) and body id is in range. The passes write through
    /// raw per-slot pointers, so a state that fails this must never be stepped (an FMU state
    /// read back by fmi2DeSerializeFMUstate is checked with it).
    pub fn check_layout(&self) -> Result<(), String> {
        let p = &self.particles;
        let n = p.len();
        let per_particle = [
            ("particles.body", p.body.len()),
            ("particles.x0", p.x0.len()),
            ("particles.vol0", p.vol0.len()),
            ("particles.mass", p.mass.len()),
            ("particles.inv_mass", p.inv_mass.len()),
            ("particles.v", p.v.len()),
            ("particles.def_grad", p.def_grad.len()),
            ("particles.det_f", p.det_f.len()),
            ("particles.dev_stress", p.dev_stress.len()),
            ("particles.pressure", p.pressure.len()),
            ("particles.pk1", p.pk1.len()),
            ("particles.pk1_kinv_t", p.pk1_kinv_t.len()),
            ("particles.eroded", p.eroded.len()),
            ("radii", self.radii.len()),
            ("f_int", self.f_int.len()),
            ("f_other", self.f_other.len()),
            ("f_int_prev", self.f_int_prev.len()),
            ("f_other_prev", self.f_other_prev.len()),
        ];
        // (the neighbour table's per-particle arrays: `check_table` below)
        crate::sph::neighbors::check_lengths(&per_particle, n, "particles")?;
        let k = &self.kernel;
        if !p.effects.matches(n, k.plasticity, k.thermal, k.damage) {
            return Err("the effect state arrays do not match the particles and effects".into());
        }
        if let Some(r) = &p.reference {
            r.check(n)?;
        }
        if !(self.radius_rate.is_empty() || self.radius_rate.len() == n) {
            return Err(format!(
                "radius_rate has {} entries",
                self.radius_rate.len()
            ));
        }
        self.neighbors.check_table(n)?;
        if p.body.iter().any(|&b| b as usize >= self.bodies.len()) {
            return Err("a particle's body id is out of range".into());
        }
        let surface: &[u32] = match &self.substrate {
            Substrate::Sph { surface } => surface,
            Substrate::Wall => &[],
        };
        let nodes_ok = self
            .projectile_surface
            .iter()
            .chain(surface)
            .chain(self.dashpots.iter().map(|d| &d.0))
            .all(|&i| (i as usize) < n);
        let links_ok = self.links.as_ref().is_none_or(|l| {
            l.links()
                .iter()
                .all(|l| (l.a as usize) < n && (l.b as usize) < n)
        });
        if !nodes_ok || !links_ok || self.n_projectile > n {
            return Err("a surface, link or dashpot node index is out of range".into());
        }
        Ok(())
    }

    /// The adhesion links of the run (None without adhesion, on a rigid substrate or with
    /// `adhesion.energy` = 0).
    pub fn adhesion_links(&self) -> Option<&crate::adhesion::Links> {
        self.links.as_ref()
    }

    /// Energy the unbroken adhesion links can still dissipate, J (0 without adhesion): per
    /// link the smaller of G_adh·S − dissipated and σ_adh·S·(u_c − opening), S from the
    /// current pinball radii ([`crate::adhesion::Links::remaining_capacity`]).
    pub fn link_capacity(&self) -> f64 {
        self.links
            .as_ref()
            .map_or(0.0, |l| l.remaining_capacity(&self.law, &self.radii))
    }

    /// Unbroken adhesion links.
    pub fn alive_links(&self) -> usize {
        self.links.as_ref().map_or(0, |l| l.alive())
    }

    /// What holds the nodes that `mask` marks (indexed by global node; a fragment of the
    /// projectile) after the last step: (contact rows touching them, their smallest pinball
    /// gap in m (∞ when none is near), whether the last multiplier solve pushed one of them,
    /// unbroken links on them) — as `contact.active`, [`Solver::min_gap`],
    /// `last_contact_force > 0` and [`Solver::alive_links`] are for the whole projectile.
    pub fn hold_on(&self, mask: &[bool]) -> (usize, f64, bool, usize) {
        let on = |a: u32, b: Option<u32>| mask[a as usize] || b.is_some_and(|b| mask[b as usize]);
        let near = self.rows.iter().filter(|r| on(r.a, r.b));
        let active = near
            .clone()
            .filter(|r| r.gap <= 1e-3 * self.particles.spacing)
            .count();
        let min_gap = near.map(|r| r.gap).fold(f64::INFINITY, f64::min);
        let pushed = self
            .contact_rows()
            .any(|(r, impulse)| impulse > 0.0 && on(r.a, r.b));
        let alive = self.links.as_ref().map_or(0, |links| {
            links
                .links()
                .iter()
                .filter(|l| !l.broken && on(l.a, Some(l.b)))
                .count()
        });
        (active, min_gap, pushed, alive)
    }

    /// [`Solver::link_capacity`] of the unbroken links on a node that `mask` marks, J.
    pub fn link_capacity_on(&self, mask: &[bool]) -> f64 {
        self.links.as_ref().map_or(0.0, |links| {
            links.remaining_capacity_of(&self.law, &self.radii, |l| {
                mask[l.a as usize] || mask[l.b as usize]
            })
        })
    }

    /// The multiplier contact's rows of the last step with their impulses (N·s, positive:
    /// pushing the pair apart along the row's normal, negative: an implicit adhesion link's
    /// pull; empty with penalty contact): which nodes the contact held and how hard, for
    /// probes. The rows are those of the solve: gaps predicted at xₙ + Δt v½ before the
    /// impulses, with the implicit links' extra rows (a link whose pair left the search
    /// margin, and the plain contact row beside a link that only pulls).
    pub fn contact_rows(&self) -> impl Iterator<Item = (&ContactRow, f64)> {
        self.solved_rows.iter().zip(self.impulses.iter().copied())
    }

    /// Smallest pinball gap after the last step, m (∞ when no pair is near).
    pub fn min_gap(&self) -> f64 {
        self.contact.min_gap
    }

    /// Advances one time step.
    pub fn advance(&mut self) -> Result<(), Error> {
        let dt = self.dt;
        let n = self.len();
        let mut t = std::time::Instant::now();
        // 1. kick
        {
            let p = &mut self.particles;
            p.v.par_iter_mut()
                .zip(self.f_int.par_iter())
                .zip(self.f_other.par_iter())
                .zip(p.inv_mass.par_iter())
                .with_min_len(LIGHT_LOOP_MIN_LEN)
                .for_each(|(((v, fi), fo), im)| *v += 0.5 * dt * ((fi + fo) * *im));
        }
        std::mem::swap(&mut self.f_int, &mut self.f_int_prev);
        std::mem::swap(&mut self.f_other, &mut self.f_other_prev);
        self.stage_times.integrate += lap(&mut t);
        // 2. contact constraints (Lagrange multipliers)
        self.last_contact_force = 0.0;
        if self.method == ContactMethod::Lagrange {
            // (a failed solve leaves no rows for `contact_rows`)
            self.solved_rows.clear();
            self.rows.clear();
            self.current_rows(true);
            self.row_bounds.clear();
            if let Some(links) = self.links.as_mut().filter(|l| l.implicit) {
                links.match_rows(&self.rows, &mut self.row_link, &mut self.missing_links);
                // a link whose pair has left the search margin keeps its row
                for k in 0..self.missing_links.len() {
                    let (a, b, li) = self.missing_links[k];
                    if let Some(row) = self.row_between(a, b, dt) {
                        self.rows.push(row);
                        self.row_link.push(li);
                    }
                }
                let links = self.links.as_ref().expect("implicit links, checked above");
                let p = &self.particles;
                let (f_int, f_other) = (&self.f_int_prev, &self.f_other_prev);
                // the full-step velocities: before this step's first half kick (the forces it
                // used are the previous pass's, swapped into the `_prev` arrays)
                let full = |i: usize| full_step_velocity(p, f_int, f_other, dt, i);
                self.row_motion.clear();
                self.row_motion.extend(
                    self.rows
                        .iter()
                        .map(|r| crate::adhesion::RowMotion::of(r, full, &p.inv_mass)),
                );
                self.row_bounds.extend(
                    self.row_link
                        .iter()
                        .zip(&self.row_motion)
                        .map(|(&li, &m)| links.bound(&self.law, li, &self.radii, dt, m)),
                );
                // a link that has opened only pulls: its pair's contact is a plain row beside it
                for k in 0..self.rows.len() {
                    if self.row_bounds[k].pull_only {
                        self.rows.push(self.rows[k]);
                        self.row_link.push(crate::adhesion::NO_LINK);
                        self.row_bounds
                            .push(crate::contact::lagrange::RowBound::default());
                        self.row_motion.push(self.row_motion[k]);
                    }
                }
            }
            if !self.rows.is_empty() {
                let now = self.time;
                self.lagrange
                    .solve_bounded(
                        &self.rows,
                        &self.row_bounds,
                        &self.particles.inv_mass,
                        dt,
                        &mut self.impulses,
                    )
                    .map_err(|e| match e {
                        // the contact solver does not know the time: name it here
                        Error::Numerical {
                            time,
                            particle,
                            reason,
                        } if time.is_nan() => Error::Numerical {
                            time: now,
                            particle,
                            reason,
                        },
                        // the rows are the solver's own: a row the contact solver refuses (a
                        // NaN normal or gap) is a state gone bad, not an argument of the user
                        Error::InvalidArgument { name, reason } => {
                            let row = name
                                .strip_prefix("rows[")
                                .and_then(|r| r.split(']').next())
                                .and_then(|k| k.parse::<usize>().ok())
                                .and_then(|k| self.rows.get(k));
                            Error::Numerical {
                                time: now,
                                particle: row.map_or(0, |r| r.a as usize),
                                reason: format!("contact {name}: {reason}"),
                            }
                        }
                        e => e,
                    })?;
                let p = &mut self.particles;
                let mut w = 0.0;
                let mut total = 0.0;
                let (mut j_out, mut j_in, mut j_pull) = (0.0, 0.0, 0.0);
                for (r, &imp) in self.rows.iter().zip(&self.impulses) {
                    if imp == 0.0 {
                        continue;
                    }
                    // (negative: the pull of an implicit adhesion link)
                    total += imp.max(0.0) / dt;
                    // a is the projectile node (the rows run from its surface to the
                    // substrate's), the normal points from b to a
                    let jz = imp.max(0.0) * r.normal.z;
                    j_pull += imp.min(0.0) * r.normal.z;
                    if jz >= 0.0 {
                        j_out += jz;
                    } else {
                        j_in -= jz;
                    }
                    let a = r.a as usize;
                    let dva = r.normal * (imp * p.inv_mass[a]);
                    let vn_a = full_step_velocity(p, &self.f_int_prev, &self.f_other_prev, dt, a);
                    w += p.mass[a] * dva.dot(&(vn_a + 0.5 * dva));
                    p.v[a] += dva;
                    if let Some(b) = r.b {
                        let b = b as usize;
                        let dvb = -r.normal * (imp * p.inv_mass[b]);
                        let vn_b =
                            full_step_velocity(p, &self.f_int_prev, &self.f_other_prev, dt, b);
                        w += p.mass[b] * dvb.dot(&(vn_b + 0.5 * dvb));
                        p.v[b] += dvb;
                        if let Some(links) = self.links.as_mut().filter(|_| imp > 0.0) {
                            links.touch(r.a, r.b.unwrap_or_default());
                        }
                    }
                }
                self.ledger.contact_work += w;
                if let Some(links) = self.links.as_mut().filter(|l| l.implicit) {
                    self.ledger.adhesion_dissipated += links.book_implicit(
                        &self.law,
                        &self.rows,
                        &self.row_link,
                        &self.row_bounds,
                        &self.row_motion,
                        &self.impulses,
                        self.lagrange.last_gaps(),
                        &self.radii,
                        dt,
                    );
                }
                self.last_contact_force = total;
                self.contact.impulse_out += j_out;
                self.contact.impulse_in += j_in;
                self.contact.impulse_pull += j_pull;
            } else {
                self.impulses.clear();
            }
            // kept with their impulses for `contact_rows` (the statistics rebuild `rows`)
            std::mem::swap(&mut self.rows, &mut self.solved_rows);
        }
        self.stage_times.contact += lap(&mut t);
        // 3. drift
        {
            let p = &mut self.particles;
            p.x.par_iter_mut()
                .zip(p.v.par_iter())
                .with_min_len(LIGHT_LOOP_MIN_LEN)
                .for_each(|(x, v)| *x += dt * v);
        }
        // 4. forces at the new positions
        self.time += dt;
        self.stage_times.integrate += lap(&mut t);
        self.compute_forces(dt)?;
        t = std::time::Instant::now();
        // 5. kick, work of the forces over the step (trapezoid with the mid-step velocities)
        // (partial sums over fixed chunks, added in chunk order: independent of the threads)
        let (w_other, kinetic) = {
            let p = &mut self.particles;
            let (f_int, f_other, f_prev) = (&self.f_int, &self.f_other, &self.f_other_prev);
            let (inv_mass, mass) = (&p.inv_mass, &p.mass);
            let parts: Vec<(f64, f64)> =
                p.v.par_chunks_mut(tlsph::CHUNK)
                    .enumerate()
                    .with_min_len(LIGHT_LOOP_MIN_LEN / tlsph::CHUNK)
                    .map(|(c, vs)| {
                        let (mut w, mut ke) = (0.0, 0.0);
                        for (k, v) in vs.iter_mut().enumerate() {
                            let i = c * tlsph::CHUNK + k;
                            w += 0.5 * dt * (f_prev[i] + f_other[i]).dot(v);
                            *v += 0.5 * dt * ((f_int[i] + f_other[i]) * inv_mass[i]);
                            ke += 0.5 * mass[i] * v.norm_squared();
                        }
                        (w, ke)
                    })
                    .collect();
            parts
                .iter()
                .fold((0.0, 0.0), |(w, ke), &(a, b)| (w + a, ke + b))
        };
        self.ledger.other_work += w_other;
        self.ledger.kinetic = kinetic;
        let err = self.ledger.error();
        if err.is_nan() || err > MAX_ENERGY_ERROR {
            let i = (0..n)
                .max_by(|&a, &b| {
                    let (va, vb) = (self.particles.v[a].norm(), self.particles.v[b].norm());
                    va.partial_cmp(&vb).unwrap_or(std::cmp::Ordering::Greater)
                })
                .unwrap_or(0);
            return Err(Error::Numerical {
                time: self.time,
                particle: i,
                reason: format!(
                    "energy balance lost (error {:.3e} of the initial energy; the fastest particle is named)",
                    self.ledger.error()
                ),
            });
        }
        self.steps += 1;
        self.stage_times.integrate += lap(&mut t);
        self.update_contact_stats();
        self.stage_times.stats += lap(&mut t);
        if self.reference_update > 0.0 {
            if self.least_stretch >= self.reference_update {
                // (unloaded since a refusal: the next compression below the threshold tries
                // again)
                self.reference_retry = f64::INFINITY;
            } else if self.least_stretch < self.reference_retry {
                // refused: try again once the pairs have shrunk by another 10 %
                self.reference_retry = if self.update_reference() {
                    f64::INFINITY
                } else {
                    0.9 * self.least_stretch
                };
                // (the stress pass's data: booked with it)
                self.stage_times.stress += lap(&mut t);
            }
        }
        Ok(())
    }

    /// Reference configuration updates so far (`numerics.reference_update`).
    pub fn reference_updates(&self) -> u32 {
        self.particles.reference.as_ref().map_or(0, |r| r.updates)
    }

    /// Moves the reference configuration to the current one (`numerics.reference_update`), at
    /// the end of a step, where F maps the reference to the current positions: X ← x, F_ref ←
    /// F F_ref, F ← I, P ← P Fᵀ (the same Cauchy stress: P = J σ F⁻ᵀ with F = I and the total
    /// J), the neighbours searched again within the support and their kernels and
    /// corrections rebuilt ([`Neighbors::rebuild`]); the surface normals and area stretch
    /// follow F (Nanson). Nothing else changes: positions, velocities, stresses, plastic
    /// strain, temperature, contact and adhesion state. The hourglass control's pair errors
    /// restart from zero (the energy it held stays booked as its work).
    ///
    /// Refused (returns false, nothing changes) when some particle's new neighbourhood would
    /// not define a 3D deformation gradient — fewer than [`MIN_INTACT_PAIRS`] neighbours, or K
    /// conditioned worse than [`MIN_K_CONDITION`] (a sheet a few particles thick: total-
    /// Lagrangian SPH keeps its original neighbours, a new search would not find them).
    pub fn update_reference(&mut self) -> bool {
        let n = self.particles.len();
        let p = &self.particles;
        let (mut normal, mut area) = (
            self.neighbors.normal.clone(),
            p.reference
                .as_ref()
                .map_or_else(|| vec![1.0; n], |r| r.area.clone()),
        );
        for i in 0..n {
            let nrm = normal[i];
            if p.eroded[i] || !self.neighbors.surface[i] || nrm.norm_squared() <= 0.5 {
                continue;
            }
            let f = p.def_grad[i];
            if let Some(f_inv) = f.try_inverse() {
                // Nanson: da = J F⁻ᵀ N dA
                let m = f_inv.transpose() * nrm;
                let len = m.norm();
                if len > 0.0 && len.is_finite() {
                    area[i] *= f.determinant() * len;
                    normal[i] = m / len;
                }
            }
        }
        let kernel = Wendland::new(SUPPORT_FACTOR * p.spacing);
        let (nb, k_ratio) = self.neighbors.rebuild(
            &p.x, &p.vol0, &p.body, &p.eroded, normal, p.spacing, &kernel,
        );
        let ill = (0..n).any(|i| {
            !p.eroded[i]
                && (nb.range(i).len() < MIN_INTACT_PAIRS
                    || k_ratio[i].is_nan()
                    || k_ratio[i] < MIN_K_CONDITION)
        });
        if ill {
            return false;
        }
        let p = &mut self.particles;
        let r = p
            .reference
            .get_or_insert_with(|| crate::sph::particles::Reference {
                x_init: p.x0.clone(),
                def_grad: vec![M3::identity(); n],
                det_f: vec![1.0; n],
                area: vec![1.0; n],
                updates: 0,
            });
        r.area = area;
        for i in 0..n {
            if p.eroded[i] {
                continue;
            }
            let f = p.def_grad[i];
            r.def_grad[i] = f * r.def_grad[i];
            r.det_f[i] = p.det_f[i];
            p.pk1[i] *= f.transpose();
            p.def_grad[i] = M3::identity();
            p.x0[i] = p.x[i];
            p.pk1_kinv_t[i] = crate::sph::particles::round_cols(&(p.pk1[i] * nb.kinv_t[i]));
        }
        r.updates += 1;
        // the last hourglass forces s (x_j − x_i) do not depend on the reference: carried to
        // the pairs kept, so the next step's trapezoid has the forces the kick applied
        self.hourglass_scalar = carry_pair_values(&self.neighbors, &nb, &self.hourglass_scalar);
        self.neighbors = nb;
        self.table_checked = None;
        true
    }

    fn update_contact_stats(&mut self) {
        // Penalty: `external_forces` already built the rows at these positions. Lagrange on an
        // SPH substrate: the pairs of this step's search (its margin covers the step's motion)
        // give the rows at the new positions without a second grid search.
        match (self.method, &self.substrate) {
            (ContactMethod::Penalty, _) => {}
            (ContactMethod::Lagrange, Substrate::Sph { .. }) => {
                self.rows.clear();
                self.rows_from_pairs(0.0);
            }
            (ContactMethod::Lagrange, Substrate::Wall) => {
                self.rows.clear();
                self.current_rows(false);
            }
        }
        let mut active = 0;
        let mut pen: f64 = 0.0;
        for r in &self.rows {
            if r.gap <= 1e-3 * self.particles.spacing {
                active += 1;
            }
            pen = pen.max(-r.gap);
        }
        self.contact.active = active;
        self.contact.min_gap = self
            .rows
            .iter()
            .map(|r| r.gap)
            .fold(f64::INFINITY, f64::min);
        self.contact.max_penetration = self.contact.max_penetration.max(pen);
        // The multiplier impulses arrive in spikes as single nodes touch down; the reported
        // peak force is that of the force averaged over the last FORCE_WINDOW steps.
        let k = (self.steps as usize) % FORCE_WINDOW;
        self.force_window[k] = self.last_contact_force;
        let mean = self.force_window.iter().sum::<f64>() / FORCE_WINDOW as f64;
        self.contact.max_force = self.contact.max_force.max(mean);
        if active > 0 || self.last_contact_force > 0.0 {
            self.contact.first.get_or_insert(self.time);
            self.contact.last = Some(self.time);
        }
    }
}

/// Particle i's stress power P : Ḟ (W/m³, per unit reference volume) as the kick does it:
/// the force pass contracts the single-precision P K⁻ᵀ ([`crate::sph::particles::round_cols`])
/// with the uncorrected velocity gradient `raw` = Σ_j (v_j − v_i) ⊗ V0_j g_ij, and
/// P : (raw K⁻¹) = (P K⁻ᵀ) : raw. (`kinv_t` is K⁻ᵀ.)
fn kick_power(pk1: &M3, kinv_t: &M3, raw: &M3) -> f64 {
    let b = crate::sph::particles::round_cols(&(pk1 * kinv_t));
    let mut s = 0.0;
    for (c, col) in b.iter().enumerate() {
        for (r, &v) in col.iter().take(3).enumerate() {
            s += v as f64 * raw[(r, c)];
        }
    }
    s
}

/// Runs `f`, one step, where the solver's parallel passes run best.
///
/// - Called from a thread outside any rayon pool (the CLI, the FMU, the C API), `f` runs on a
///   worker of the global pool, the calling thread waiting. From an outside thread each pass
///   and parallel loop of the step would be queued to the pool and its end signalled back:
///   two thread wake-ups each, 30–50 µs apiece on this VM; now one hand-off per step.
/// - Called from a pool's worker (a parallel sweep's impact, the bench's pool), `f` runs in
///   place: the pool's other workers may be busy with other impacts.
///
/// One step, not a stretch of them: a worker waiting inside one caller's pass takes queued
/// jobs meanwhile, so with several impacts stepped from several threads at once (C API
/// handles, FMU instances) another caller's whole queued stretch would run on top of this
/// one's pass and hold it for as long (with stretches, a read-only review measured
/// `cs_impact_step` calls of 1e-10 s taking 2.3–3.3 s, the length of another handle's long
/// call); one step bounds that to one step.
///
/// The results do not depend on where `f` runs (every reduction adds fixed chunks in order):
/// the default impact is bit-identical.
pub fn stepping<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        f()
    } else {
        rayon::scope(|_| f())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::HourglassForm;

    /// The default sphere on a rigid wall at resolution `res`, adhesion off: the small scene
    /// the pass-level tests below take apart.
    fn small_rigid_scene(res: u32) -> Scene {
        let mut s = Scene::default_scene();
        s.substrate.kind = SubstrateKind::Rigid;
        s.numerics.resolution = res;
        s.effects.adhesion = false;
        s
    }

    /// The stable step against physics.md §1's Courant rule dt = C_cfl dx / (c + |v|), with
    /// c = √((K + 4G/3)/ρ0), K = ρ0 c0² the Mie-Grüneisen bulk modulus and G = E/(2(1 + ν)):
    /// on the undeformed lattice in uniform translation (no stretch, J = 1), hourglass
    /// springs off (their stiffness adds c_hg² = ½ α (E/ρ0) Σ_j V0_j W_ij/r0² dx², the
    /// documented bound of `with_hourglass_springs`, checked with the default α after), to
    /// the single-precision pair stretch (1e-6).
    #[test]
    fn stable_step_is_the_courant_rule() {
        let mut s = small_rigid_scene(6);
        s.numerics.cfl = 0.4;
        let mut solver = Solver::new(&s).unwrap();
        let u = V3::new(30.0, -40.0, -120.0); // |u| = 130 m/s
        for v in solver.particles.v.iter_mut() {
            *v = u;
        }
        let m = solver.bodies[0].material.clone();
        let k = m.density * m.eos.c0 * m.eos.c0;
        let g = m.youngs_modulus / (2.0 * (1.0 + m.poisson_ratio));
        let c = ((k + 4.0 / 3.0 * g) / m.density).sqrt();
        let dx = solver.particles.spacing;
        let alpha = solver.pass.hourglass;
        solver.pass.hourglass = 0.0;
        let fs = solver.force_pass();
        let expected = 0.4 * dx / (c + u.norm());
        assert!(
            (fs.dt_limit / expected - 1.0).abs() < 1e-6,
            "step {:e} s, Courant rule {expected:e} s",
            fs.dt_limit
        );
        // with the springs: the particle with the largest hourglass weight sets the step
        solver.pass.hourglass = alpha;
        let fs = solver.force_pass();
        let w_max = solver
            .neighbors
            .hg_weight
            .iter()
            .copied()
            .fold(0.0, f64::max);
        let c_hg_sq = 0.5 * alpha * m.youngs_modulus / m.density * w_max * dx * dx;
        let expected = 0.4 * dx / ((c * c + c_hg_sq).sqrt() + u.norm());
        assert!(
            (fs.dt_limit / expected - 1.0).abs() < 1e-6,
            "step {:e} s, with the springs {expected:e} s",
            fs.dt_limit
        );
    }

    /// Ganzenmüller's hourglass error γ_ij = ½(F_i + F_j)(X_j − X_i) − (x_j − x_i) vanishes
    /// for an affine deformation x = A X + b, where the corrected gradient gives F = A at
    /// every particle, surface included (physics.md §1's patch condition): no hourglass force
    /// then, whatever the velocities; the same deformation with a lattice-scale perturbation
    /// of 1 % of the spacing does get one (the comparison: 1e-9 of it).
    #[test]
    fn affine_deformation_has_no_hourglass_force() {
        let s = small_rigid_scene(6);
        let mut solver = Solver::new(&s).unwrap();
        let a = M3::new(1.02, 0.01, -0.03, 0.0, 0.97, 0.02, 0.015, 0.0, 1.01);
        let b = V3::new(1e-7, -2e-7, 3e-7);
        let n = solver.particles.len();
        let dx = solver.particles.spacing;
        let power = |solver: &mut Solver, wiggle: f64| {
            let p = &mut solver.particles;
            for i in 0..n {
                let odd = if i % 2 == 0 { 1.0 } else { -1.0 };
                p.x[i] = a * p.x0[i] + b + V3::new(0.0, 0.0, odd * wiggle * dx);
                p.v[i] = V3::new(
                    (i % 7) as f64 - 3.0,
                    (i % 5) as f64 - 2.0,
                    (i % 3) as f64 - 1.0,
                );
            }
            solver.compute_forces(1e-12).unwrap();
            let fs = solver.force_pass();
            fs.hourglass_power.abs()
        };
        let perturbed = power(&mut solver, 0.01);
        assert!(perturbed > 0.0);
        let affine = power(&mut solver, 0.0);
        assert!(
            affine <= 1e-9 * perturbed,
            "hourglass power {affine:e} W on an affine field ({perturbed:e} W perturbed)"
        );
    }

    /// Hourglass control at coefficient 0 costs nothing: no per-pair scalars, no viscous-form
    /// dampers, no hourglass power (with either form); the same odd–even wiggle, moving,
    /// has hourglass power at the default coefficient 3, where the control acts.
    #[test]
    fn hourglass_control_off_has_no_state_and_no_force() {
        for form in [HourglassForm::Stiffness, HourglassForm::Viscous] {
            let mut s = small_rigid_scene(6);
            s.numerics.hourglass_plastic = form;
            let pass = |coef: f64| {
                let mut s = s.clone();
                s.numerics.hourglass = coef;
                let mut solver = Solver::new(&s).unwrap();
                let n = solver.particles.len();
                let dx = solver.particles.spacing;
                let p = &mut solver.particles;
                for i in 0..n {
                    let odd = if i % 2 == 0 { 1.0 } else { -1.0 };
                    p.x[i] = p.x0[i] + V3::new(0.0, 0.0, odd * 0.01 * dx);
                    p.v[i] = V3::new(0.0, 0.0, -odd);
                }
                solver.compute_forces(1e-12).unwrap();
                let fs = solver.force_pass();
                (solver, fs)
            };
            let (on, fs_on) = pass(3.0);
            assert!(!on.hourglass_scalar.is_empty());
            let viscous = matches!(form, HourglassForm::Viscous);
            assert_eq!(on.pair_damping.is_empty(), !viscous, "{form:?}");
            let (off, fs_off) = pass(0.0);
            assert!(off.hourglass_scalar.is_empty(), "{form:?}");
            assert!(off.pair_damping.is_empty(), "{form:?}");
            assert_eq!(fs_off.hourglass_power, 0.0);
            assert_eq!(fs_off.hourglass_prev_power, (0.0, 0.0));
            // the wiggle's hourglass force is there at 3 (it works on the velocities)
            assert!(fs_on.hourglass_power.abs() > 0.0, "{form:?}");
            assert!(off.f_int.iter().all(|f| f.iter().all(|c| c.is_finite())));
        }
    }

    /// The artificial viscosity's power against physics.md §1's Monaghan form, summed here
    /// pair by pair: Π_ij = (−Q1 c0 μ_ij + Q2 μ_ij²)/ρ0, μ_ij = h v_ij·x_ij/(r² + 0.01 h²) on
    /// approaching pairs (none on separating ones), the pair force m_i m_j Π_ij (−W′) x_ij/r.
    /// On the undeformed lattice (F = I: no stress, no hourglass error) with a uniform
    /// compression v = −ε̇ (x − x_c), the viscosity is the only pair force, so the pass's
    /// viscous power must be Σ m_i m_j Π_ij (−W′(r0)) v_r / r (to the single-precision pair
    /// data, 1e-6); a uniform expansion gives none. (A mutation review found that doubling
    /// the viscosity passed every integration test: this fails it by 100 %.)
    #[test]
    fn viscous_power_is_the_monaghan_form() {
        let mut s = small_rigid_scene(6);
        s.numerics.viscosity_linear = 0.3;
        s.numerics.viscosity_quadratic = 0.8;
        let mut solver = Solver::new(&s).unwrap();
        let n = solver.particles.len();
        let centre = solver.particles.x.iter().sum::<V3>() / n as f64;
        let dx = solver.particles.spacing;
        let kernel = crate::sph::kernel::Wendland::new(SUPPORT_FACTOR * dx);
        let h = 0.5 * SUPPORT_FACTOR * dx;
        for rate in [-2e7, 2e7] {
            let p = &mut solver.particles;
            for i in 0..n {
                p.v[i] = rate * (p.x[i] - centre);
            }
            let fs = solver.force_pass();
            let p = &solver.particles;
            let nb = &solver.neighbors;
            let mut expected = 0.0;
            for i in 0..n {
                let bp = &solver.bodies[p.body[i] as usize];
                let (rho0, c0) = (bp.material.density, bp.wave_speed);
                for q in nb.start[i] as usize..nb.start[i + 1] as usize {
                    let j = nb.index[q] as usize;
                    if j <= i {
                        continue;
                    }
                    let xij = p.x[j] - p.x[i];
                    let r = xij.norm();
                    let vr = (p.v[j] - p.v[i]).dot(&xij);
                    if vr >= 0.0 {
                        continue;
                    }
                    let mu = h * vr / (r * r + 0.01 * h * h);
                    let pi = (-s.numerics.viscosity_linear * c0 * mu
                        + s.numerics.viscosity_quadratic * mu * mu)
                        / rho0;
                    let r0 = (p.x0[j] - p.x0[i]).norm();
                    expected += p.mass[i] * p.mass[j] * pi * (-kernel.derivative(r0)) * vr / r;
                }
            }
            if rate > 0.0 {
                assert_eq!(fs.viscous_power, 0.0, "viscosity on separating pairs");
            } else {
                assert!(expected < 0.0);
                let rel = (fs.viscous_power - expected).abs() / expected.abs();
                assert!(
                    rel < 1e-6,
                    "viscous power {:e} W, Monaghan form {expected:e} W",
                    fs.viscous_power
                );
            }
        }
    }

    /// A node an erosion exposes gets its area radius in the next stress pass, a jump from the
    /// interior radius that is not a rate: its rate of that pass is zero, so the contact's
    /// prediction R + Δt·Ṙ does not extrapolate the jump once more (a read-only review found
    /// rates of ±600–1900 m/s there, ≈ 0.1 of the radius per step). The 1000 m/s damage
    /// impact at resolution 8 exposes nodes from its first erosions on.
    #[test]
    fn an_exposed_node_jumps_to_its_surface_radius_without_a_rate() {
        let mut scene = Scene::default_scene();
        scene.effects.damage = true;
        scene.particle.velocity = 1000.0;
        scene.numerics.resolution = 8;
        let mut s = Solver::new(&scene).unwrap();
        assert!(!s.radius_rate.is_empty(), "area radii track their rate");
        let mut checked = 0;
        while checked < 10 && s.time < 1e-7 {
            let exposed: Vec<u32> = s.exposed.iter().map(|&(j, _)| j).collect();
            let before: Vec<f64> = exposed.iter().map(|&j| s.radii[j as usize]).collect();
            s.advance().unwrap();
            for (&j, &r0) in exposed.iter().zip(&before) {
                let j = j as usize;
                if s.particles.eroded[j] {
                    continue;
                }
                assert_ne!(s.radii[j], r0, "node {j}: no surface radius");
                assert_eq!(s.radius_rate[j], 0.0, "node {j}: the jump taken as a rate");
                checked += 1;
            }
        }
        assert!(checked >= 10, "{checked} exposed nodes checked");
    }

    /// [`stepping`] from a thread outside any pool runs its closure on a worker of the global
    /// pool and hands back its result; a panic inside comes back to the caller as a panic
    /// (which the C API's and the FMU's `catch_unwind` turn into an error status), and the
    /// pool takes the next call as before. From a worker it runs in place.
    #[test]
    fn stepping_runs_on_a_pool_worker_and_passes_panics_back() {
        std::thread::spawn(|| {
            assert!(rayon::current_thread_index().is_none());
            assert!(stepping(|| rayon::current_thread_index().is_some()));
            let r = std::panic::catch_unwind(|| stepping(|| panic!("inside the steps")));
            let msg = r.unwrap_err();
            assert_eq!(msg.downcast_ref::<&str>(), Some(&"inside the steps"));
            assert_eq!(stepping(|| 6 * 7), 42);
        })
        .join()
        .unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let (outer, inner) = pool.install(|| {
            let outer = std::thread::current().id();
            (outer, stepping(|| std::thread::current().id()))
        });
        assert_eq!(outer, inner, "in place on the caller's worker");
    }

    /// The smallest contact gap is ∞ when no pair is a candidate; JSON has no ∞ (serde_json
    /// writes null), and a state holding it must still restore (FMU state serialization).
    #[test]
    fn infinite_min_gap_round_trips_through_json() {
        for g in [f64::INFINITY, 1.5e-7, 0.0, -2e-9] {
            let c = ContactStats {
                min_gap: g,
                ..Default::default()
            };
            let text = serde_json::to_string(&c).unwrap();
            let back: ContactStats = serde_json::from_str(&text).unwrap();
            assert_eq!(back.min_gap, g, "{text}");
        }
    }

    /// `contact_rows` pairs each impulse of the last multiplier solve with the row it was
    /// solved for: the rows of the solve (with the adhesion links' extra rows) are kept apart
    /// from the ones the statistics rebuild at the end of the step, which it used to return
    /// (another count and order: the sum below missed by up to the whole force). Through
    /// contact, the returned pushes sum to the step's contact force (same order: 1e-12
    /// relative), one impulse per row.
    #[test]
    fn contact_rows_carry_the_impulses_of_their_own_solve() {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 6;
        let mut sv = Solver::new(&s).unwrap();
        let mut checked = 0;
        for _ in 0..400 {
            let dt = sv.dt;
            sv.advance().unwrap();
            let rows: Vec<(ContactRow, f64)> = sv.contact_rows().map(|(r, j)| (*r, j)).collect();
            if rows.is_empty() {
                continue;
            }
            assert_eq!(rows.len(), sv.impulses.len());
            let push: f64 = rows.iter().map(|(_, j)| j.max(0.0) / dt).sum();
            let f = sv.last_contact_force;
            assert!(
                (push - f).abs() <= 1e-12 * f.abs().max(1e-300),
                "step {}: rows give {push} N, the solve {f} N",
                sv.steps
            );
            if sv.solved_rows.len() != sv.rows.len() {
                checked += 1;
            }
        }
        // steps where the statistics' rows differ from the solve's happen
        assert!(checked > 0);
    }

    /// The absorbing block's dashpots are Lysmer & Kuhlemeyer's per face ("Finite dynamic
    /// model for infinite media", J. Eng. Mech. Div. ASCE 95:859, 1969: σ_n = −ρ c_p v_n,
    /// τ = −ρ c_s v_t over the node's area A = dx²), summed over the faces a node lies on: a
    /// face node damps its normal velocity by ρ c_p A and the other two by ρ c_s A, an edge node
    /// each of its two normals by ρ (c_p + c_s) A and the edge's direction by 2 ρ c_s A, a corner
    /// node every axis by ρ (c_p + 2 c_s) A (they were lumped along the diagonal, 3 ρ c_p A
    /// there). Each kind occurs; the force is −C v for each (1e-12 relative).
    #[test]
    fn absorbing_dashpots_sum_the_faces_of_each_node() {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 6;
        let mut sv = Solver::new(&s).unwrap();
        let mat = sv.bodies[1].material.clone();
        let (rho, a) = (mat.density, sv.particles.spacing.powi(2));
        let cp = mat.wave_speed();
        let cs = (mat.shear_modulus() / mat.density).sqrt();
        let mut kinds = [0usize; 4];
        for &(i, c) in &sv.dashpots {
            let mut sorted = [c.x, c.y, c.z];
            sorted.sort_by(f64::total_cmp);
            // each face adds ρ A (c_p + 2 c_s) to the trace
            let faces = (c.sum() / (rho * a * (cp + 2.0 * cs))).round() as usize;
            let expect = match faces {
                // one face: c_s, c_s, c_p
                1 => [cs, cs, cp],
                // an edge: 2 c_s along it, c_p + c_s along both normals
                2 => [2.0 * cs, cp + cs, cp + cs],
                _ => [cp + 2.0 * cs; 3],
            };
            for (got, want) in sorted.iter().zip(expect) {
                assert!(
                    (got / (rho * a * want) - 1.0).abs() < 1e-12,
                    "node {i}: {c:?} against {expect:?} × ρA"
                );
            }
            kinds[faces] += 1;
        }
        assert!(kinds[1] > 0 && kinds[2] > 0 && kinds[3] > 0, "{kinds:?}");
        // the force: −C v
        let (i, c) = sv.dashpots[0];
        let v = V3::new(1.0, -2.0, 3.0);
        sv.particles.v[i as usize] = v;
        sv.f_other[i as usize] = V3::zeros();
        sv.external_forces(1e-9);
        let f = sv.f_other[i as usize];
        assert!(
            (f + c.component_mul(&v)).norm() <= 1e-12 * f.norm(),
            "{f:?}"
        );
    }

    /// A free damage-enabled sphere at resolution 8 (rigid wall, no adhesion), compressed by
    /// 3 % with its positions perturbed by ±1 % of the spacing at random (xorshift from
    /// `seed`), and with random velocities of up to `speed` m/s per component when > 0.
    fn perturbed_sphere(seed: u64, speed: f64) -> Solver {
        perturbed_sphere_with(seed, speed, true)
    }

    /// [`perturbed_sphere`] with damage on or off.
    fn perturbed_sphere_with(seed: u64, speed: f64, damage: bool) -> Solver {
        let mut s = small_rigid_scene(8);
        s.effects.damage = damage;
        let mut solver = Solver::new(&s).unwrap();
        let dx = solver.particles.spacing;
        let mut seed = seed;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let p = &mut solver.particles;
        for i in 0..p.len() {
            let d = V3::new(rnd(), rnd(), rnd()) * 0.02 * dx;
            p.x[i] = 0.97 * p.x0[i] + d;
        }
        if speed > 0.0 {
            for v in p.v.iter_mut() {
                *v = V3::new(rnd(), rnd(), rnd()) * (2.0 * speed);
            }
        }
        solver
    }

    /// An interior particle with a full list: all its neighbours keep enough pairs when it
    /// is eroded.
    fn interior_particle(solver: &Solver) -> usize {
        (0..solver.len())
            .find(|&i| !solver.neighbors.surface[i] && solver.neighbors.range(i).len() > 30)
            .unwrap()
    }

    /// Eroding a particle leaves its neighbours' J as it was: in a non-affine field (the
    /// positions of a free sphere perturbed by 1 % of the spacing at random) the re-corrected
    /// F of a neighbour has another determinant, and without the reference's J factor its
    /// pressure would jump (it did: by up to 1.3 in J in a damaged impact). Tolerance 1e-12
    /// relative (one product).
    #[test]
    fn erosion_keeps_the_neighbours_volume() {
        let mut solver = perturbed_sphere(99, 0.0);
        solver.compute_forces(1e-12).unwrap();
        let i = interior_particle(&solver);
        let before = solver.particles.det_f.clone();
        let nbrs: Vec<usize> = solver
            .neighbors
            .range(i)
            .map(|q| solver.neighbors.index[q] as usize)
            .collect();
        solver.erode(i, tlsph::Erosion::Damage, 0.0);
        let p = &solver.particles;
        let mut moved = 0;
        for &j in &nbrs {
            assert!(!p.eroded[j]);
            let rel = (p.det_f[j] / before[j] - 1.0).abs();
            assert!(
                rel < 1e-12,
                "neighbour {j}: J {} → {}",
                before[j],
                p.det_f[j]
            );
            let r = p.reference.as_ref().expect("a J factor was needed");
            if r.det_f[j] != 1.0 {
                moved += 1;
            }
        }
        // the field is non-affine: the re-corrected F changed the determinant somewhere
        assert!(moved > 0);
        assert_eq!(solver.reference_updates(), 0);
    }

    /// An erosion between the stress pass and the closing kick corrects the ledger's stress
    /// work by exactly the change of the internal forces' second-half work: the pass booked
    /// ½ Σ V0 Pₙ₊₁:ΔF = −½ Δt Σ f_before·v½ (TLSPH's force is the stress work's gradient), the
    /// kick does −½ Δt Σ f_after·v½ with the eroded particle's stress gone and its neighbours'
    /// re-corrected gradients. A free sphere compressed by 3 % with positions and velocities
    /// perturbed at random (a non-affine field, so the re-correction matters), an interior
    /// particle eroded: the booked change equals −½ Δt Σ (f_after − f_before)·v½ to 1e-7 of
    /// the second-half work. Without the correction the change was zero (2.4 % of that work).
    /// The booking contracts the single-precision P K⁻ᵀ the force pass uses (`kick_power`):
    /// with P itself it differed from the kick by that rounding, 1.2e-8 of the step's work
    /// (measured with damage on; 7.6e-11 without, where the roundings before and after the
    /// detach happened to cancel). Now both match to the double-precision sums' round-off
    /// (measured 1.0e-12 with damage, 0.9e-12 without): asserted to 1e-10, with damage on and
    /// off, so the rounding of the old booking (1.2e-8) would fail it.
    #[test]
    fn erosion_corrects_the_stress_work_to_what_the_kick_does() {
        for damage in [true, false] {
            erosion_booking_matches_the_kick(damage);
        }
    }

    fn erosion_booking_matches_the_kick(damage: bool) {
        let mut solver = perturbed_sphere_with(7, 20.0, damage);
        let dt = 1e-11;
        solver.compute_forces(dt).unwrap();
        let i = interior_particle(&solver);
        let second_half = |f: &[V3], v: &[V3]| -> f64 {
            -0.5 * dt * f.iter().zip(v).map(|(f, v)| f.dot(v)).sum::<f64>()
        };
        let v = solver.particles.v.clone();
        let w_before = second_half(&solver.f_int, &v);
        let e_before = solver.ledger.stress_energy;
        solver.erode(i, tlsph::Erosion::Cascade, dt);
        let _ = solver.force_pass();
        let w_after = second_half(&solver.f_int, &v);
        let booked = solver.ledger.stress_energy - e_before;
        let expected = w_after - w_before;
        assert!(
            expected.abs() > 1e-3 * w_before.abs(),
            "{expected:e} of {w_before:e}"
        );
        assert!(
            (booked - expected).abs() <= 1e-10 * w_before.abs(),
            "damage {damage}: booked {booked:e} J, the kick's change {expected:e} J (second half {w_before:e} J)"
        );
    }

    /// Per-pair values follow their pair (i, j) into a rebuilt table: a block's lattice
    /// rebuilt after one particle is eroded (its pairs leave the lists, the others shift to
    /// new slots) keeps every other pair's value, and a table of another particle count or
    /// values of another length give none.
    #[test]
    fn pair_values_follow_their_pairs_into_a_rebuilt_table() {
        let dx = 1e-6;
        let x0 = lattice::block(6e-6, 4e-6, dx);
        let n = x0.len();
        let vol0 = vec![dx * dx * dx; n];
        let body = vec![1u8; n];
        let kernel = Wendland::new(SUPPORT_FACTOR * dx);
        let old = Neighbors::build(&x0, &vol0, &body, dx, &kernel);
        let mut gone = vec![false; n];
        gone[7] = true;
        let (new, _) = old.rebuild(&x0, &vol0, &body, &gone, old.normal.clone(), dx, &kernel);
        assert!(new.index.len() < old.index.len());
        // value of pair (i, j): a function of both indices
        let key = |i: usize, j: u32| (i * 1000 + j as usize) as f32;
        let mut values = vec![0.0; old.index.len()];
        for i in 0..n {
            for q in old.range(i) {
                values[q] = key(i, old.index[q]);
            }
        }
        let carried = carry_pair_values(&old, &new, &values);
        assert_eq!(carried.len(), new.index.len());
        for i in 0..n {
            for q in new.range(i) {
                assert_eq!(
                    carried[q],
                    key(i, new.index[q]),
                    "pair ({i}, {})",
                    new.index[q]
                );
            }
        }
        assert!(carry_pair_values(&old, &new, &values[1..]).is_empty());
    }
}
