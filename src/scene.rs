//! Scene files (TOML): what to simulate. Every field states its unit; unknown keys are rejected.
//!
//! The section and key names are a contract with users, the CLI `--set` flag and the FMU.

use crate::material::Material;
use crate::Error;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The embedded default scene: a 20 µm Cu-OFHC sphere at 500 m/s, 293 K, on an SPH copper
/// substrate, Lagrange-multiplier pinball contact, adhesion on.
pub const DEFAULT_SCENE: &str = include_str!("../examples/default.toml");

/// A whole scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Scene {
    /// `[particle]`: the projectile.
    pub particle: ParticleSpec,
    /// `[substrate]`: what it hits.
    pub substrate: SubstrateSpec,
    /// `[effects]`: physics switches.
    pub effects: Effects,
    /// `[damage]`: damage model.
    pub damage: DamageSpec,
    /// `[contact]`: pinball contact.
    pub contact: ContactSpec,
    /// `[adhesion]`: Dugdale adhesion.
    pub adhesion: AdhesionSpec,
    /// `[numerics]`: discretisation.
    pub numerics: Numerics,
    /// Custom materials by name, usable wherever a material name is expected.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub materials: BTreeMap<String, crate::material::MaterialSpec>,
}

/// Projectile shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A sphere of diameter `particle.diameter` (a cold-spray particle).
    Sphere,
    /// A cylinder of diameter `particle.diameter` and length `particle.length`, axis normal to
    /// the substrate (a Taylor bar).
    Cylinder,
}

/// `[particle]`: the projectile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParticleSpec {
    /// Material name (library or `[materials.NAME]`).
    pub material: String,
    /// Shape, "sphere" or "cylinder".
    pub shape: Shape,
    /// Diameter, m.
    pub diameter: f64,
    /// Length along the impact direction, m (cylinder only).
    pub length: Option<f64>,
    /// Impact speed, m/s, normal to the substrate, towards it (positive).
    pub velocity: f64,
    /// Initial temperature, K.
    pub temperature: f64,
}

impl Default for ParticleSpec {
    fn default() -> Self {
        ParticleSpec {
            material: "Cu-OFHC".into(),
            shape: Shape::Sphere,
            diameter: 20e-6,
            length: None,
            velocity: 500.0,
            temperature: 293.0,
        }
    }
}

/// Substrate kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SubstrateKind {
    /// A frictionless rigid wall at z = 0.
    Rigid,
    /// A deformable TLSPH block below z = 0, bottom held fixed.
    Sph,
}

/// `[substrate]`: what the particle hits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubstrateSpec {
    /// "rigid" or "sph".
    pub kind: SubstrateKind,
    /// Material name (for "sph").
    pub material: String,
    /// Initial temperature, K.
    pub temperature: f64,
    /// Block width (square, x and y), m; default 2 × particle diameter.
    pub width: Option<f64>,
    /// Block depth (z), m; default 1 × particle diameter.
    pub depth: Option<f64>,
    /// Non-reflecting (viscous dashpot) lateral and bottom faces.
    pub absorbing: bool,
}

impl Default for SubstrateSpec {
    fn default() -> Self {
        SubstrateSpec {
            kind: SubstrateKind::Sph,
            material: "Cu-OFHC".into(),
            temperature: 293.0,
            width: None,
            depth: None,
            absorbing: true,
        }
    }
}

/// `[effects]`: physics switches. An effect switched off allocates nothing and does no
/// per-particle work.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Effects {
    /// Johnson-Cook plasticity (off: elastic).
    pub plasticity: bool,
    /// Strain-rate hardening term of Johnson-Cook (off: also no D4 rate term in the
    /// Johnson-Cook damage).
    pub strain_rate: bool,
    /// Adiabatic heating and thermal softening (temperature state). Off, the temperature stays
    /// at the bodies' initial ones: the flow stress keeps the softening of that temperature
    /// (a constant factor 1 − T₀*^m, folded into A and B), the damage laws' D5 term uses it.
    pub thermal: bool,
    /// Damage (model in `[damage]`).
    pub damage: bool,
    /// Dugdale adhesion between the bodies.
    pub adhesion: bool,
}

impl Default for Effects {
    fn default() -> Self {
        Effects {
            plasticity: true,
            strain_rate: true,
            thermal: true,
            damage: false,
            adhesion: true,
        }
    }
}

/// Damage model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DamageModel {
    /// Johnson-Cook failure strain, D += Δε_p / ε_f (ductile).
    JohnsonCook,
    /// Lemaitre continuum damage (ductile).
    Lemaitre,
    /// Brittle: damage grows with the maximum principal tensile stress.
    Brittle,
}

/// `[damage]`: which damage model when `effects.damage` is on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DamageSpec {
    /// "johnson-cook", "lemaitre" or "brittle".
    pub model: DamageModel,
}

impl Default for DamageSpec {
    fn default() -> Self {
        DamageSpec {
            model: DamageModel::JohnsonCook,
        }
    }
}

/// Contact method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactMethod {
    /// All pinball pairs solved together with Lagrange multipliers (exact impenetrability).
    Lagrange,
    /// Penalty force from the pinball overlap.
    Penalty,
}

/// `[contact]`: pinball contact.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactSpec {
    /// "lagrange" or "penalty".
    pub method: ContactMethod,
    /// Penalty stiffness as a multiple of the reference stiffness E*·R (dimensionless).
    pub penalty_factor: f64,
    /// How the pinball radii follow the deformation: "auto" (default: "area" on an SPH
    /// substrate, "volume" against a rigid one), "area", "volume" or "ellipsoid" (the
    /// reference pinball mapped by F; gaps from its extent along each pair).
    pub pinball_radius: PinballRadius,
}

impl Default for ContactSpec {
    fn default() -> Self {
        ContactSpec {
            method: ContactMethod::Lagrange,
            penalty_factor: 1.0,
            pinball_radius: PinballRadius::default(),
        }
    }
}

/// How a surface node's pinball radius R follows the deformation (`contact.pinball_radius`);
/// both start at R = ½ dx and give the same radius without deformation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PinballRadius {
    /// R = ½ dx √(da/dA): the pinball's cross-section follows the current area of the surface
    /// patch its node stands for (Nanson: da/dA = J |F⁻ᵀ N|, N the reference outward normal),
    /// so the pinballs of a surface stretched in its plane keep covering it. The adhesion
    /// links' glued surface S = ½π(R₁² + R₂²) then follows the current surface area too.
    /// The radius breathes with the surface (Ṙ = R × the in-plane strain rate), and the contact
    /// force works through that motion: an error of first order in dx.
    Area,
    /// R = ½ dx J^{1/3} (the node's volume). A surface stretched at constant
    /// volume keeps pinballs of the same size while its nodes move apart: beyond an in-plane
    /// stretch of ≈ √2 the pinballs leave holes that the other body's pinballs nest in, and
    /// the two surfaces interlock (`ContactStats::impulse_in`); from resolution 28 on the
    /// default scene's particle is held in its crater without adhesion.
    Volume,
    /// The reference pinball (radius ½ dx) mapped by the node's deformation gradient F, an
    /// ellipsoid: a pair's gap is taken along the line of centres n with each ellipsoid's
    /// extent along it, ½ dx |Fᵀ n| (its support distance). A surface layer flattened to λ dx
    /// has pinballs ½ dx λ thick across it, so the two surfaces meet where the layers' material
    /// ends, and as wide along it as its nodes are apart, so the skin has no holes. The glued
    /// surface S of the adhesion links takes the area radii (the patch's current area).
    Ellipsoid,
    /// "area" where two pinball skins meet (SPH substrate: only there can one skin's holes
    /// let the other's pinballs through), "volume" against a rigid substrate (a plane cannot
    /// pass through holes, and J barely changes, so the radius does not breathe). The default.
    #[default]
    Auto,
}

/// `[adhesion]`: Dugdale cohesive links between pinball pairs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdhesionSpec {
    /// Effective adhesion (bonding) energy G_adh, J/m².
    pub energy: f64,
    /// Dugdale adhesion stress σ_adh, Pa (critical opening u_c = G_adh/σ_adh).
    pub stress: f64,
    /// Which openings count: "envelope" (default) or "cumulative".
    pub opening: AdhesionOpening,
    /// How a node's glued surface is counted when it has several partners: "pair" (default,
    /// seed eq. 1 per pair) or "shared".
    pub glued_surface: GluedSurface,
    /// How the links act: "implicit" (default; with multiplier contact and envelope opening)
    /// or "explicit".
    pub integration: AdhesionIntegration,
}

/// How the Dugdale links act (`adhesion.integration`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdhesionIntegration {
    /// Inside the multiplier solve: a linked pinball pair is a row that may pull as well as
    /// push, down to σ_adh·S, held at its opening envelope (no opening while the pull it needs
    /// is below σ_adh·S, opening under σ_adh·S beyond it): Dugdale's rigid-plastic law, solved
    /// with the contact in the same step. Applies with `contact.method = "lagrange"` and
    /// `adhesion.opening = "envelope"`; otherwise the links act explicitly. The default.
    #[default]
    Implicit,
    /// As forces of the next force pass: σ_adh·S on every linked pair whose gap opens
    /// (ġ > 0 at the end of the step), one step behind the contact impulses.
    Explicit,
}

/// Glued surface of a link when its nodes have several partners (`adhesion.glued_surface`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GluedSurface {
    /// Seed eq. 1 for every pair, S = ½ π (R₁² + R₂²): a node with k partners is glued over
    /// k discs, so the glued surface per contact area (and the Dugdale stress on it) grows
    /// with the number of partners, which grows with resolution.
    #[default]
    Pair,
    /// Each node's disc ½ π R² split among its k links, S = ½ π (R₁²/k₁ + R₂²/k₂), the
    /// broken ones included (a peeled share stays unglued; links broken by an erosion keep
    /// theirs too): the Dugdale stress over a contact patch is σ_adh however many pairs cover
    /// it, and the links a node has when they start to open together dissipate at most
    /// G_adh·½ π R².
    Shared,
}

/// Which openings of a pinball pair count against its Dugdale law (`adhesion.opening`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdhesionOpening {
    /// Every opening increment (ġ dt with ġ > 0 out of compression) counts and dissipates
    /// σ_adh·S·ġ·dt, wherever the gap is: a pair that vibrates spends its G_adh·S on the
    /// vibration.
    Cumulative,
    /// Only opening beyond the largest opening the link has reached counts (the cohesive
    /// law's irreversible envelope): re-opening after a closure carries no force. The default.
    #[default]
    Envelope,
}

impl Default for AdhesionSpec {
    fn default() -> Self {
        AdhesionSpec {
            energy: 20.0,
            stress: 200e6,
            opening: AdhesionOpening::default(),
            glued_surface: GluedSurface::default(),
            integration: AdhesionIntegration::default(),
        }
    }
}

/// Accuracy preset (`numerics.accuracy`): a named resolution and Courant number. The error
/// and the time each buys are measured by `coldspray study` (README, "What accuracy costs").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Accuracy {
    /// Coarse and fast: parameter sweeps that only need the outcome. Default scene: about
    /// 1 s per impact, rebound velocity without adhesion 42 % above resolution 28 and 79 %
    /// above resolution 40, critical diameter 11.86–12.07 µm at 500 m/s (README, "What
    /// accuracy costs").
    Draft,
    /// The default trade-off: design studies. Courant number 0.45: in the study's runs at
    /// 0.15, 0.3 and 0.45 (resolutions 12 and 16) the rebound velocity, flattening, plastic
    /// strain and contact time differ by < 0.25 % (the averaged peak contact force by 1–2 %
    /// from 0.3 to 0.45), so the larger step buys nearly the same answer in two thirds of the
    /// steps. Default scene: 10–19 s per impact, rebound velocity without adhesion within
    /// 1.6 % of resolution 28 but 24 % above resolution 40 (the rebound drops from 32 on:
    /// not converged), critical diameter 29.02–29.47 µm at 500 m/s (17 % below resolution
    /// 24's: not converged).
    Standard,
    /// Validation runs. Default scene: about 130 s per impact, rebound velocity within 1.0 %
    /// of resolution 28 and 25 % above resolution 40, critical diameter 34.90–35.89 µm at
    /// 500 m/s (resolution 24 at Courant number 0.45).
    Fine,
}

impl Accuracy {
    /// All presets, coarsest first.
    pub const ALL: [Accuracy; 3] = [Accuracy::Draft, Accuracy::Standard, Accuracy::Fine];

    /// (resolution in particles per diameter, Courant number) of the preset.
    pub fn numerics(self) -> (u32, f64) {
        match self {
            Accuracy::Draft => (8, 0.5),
            Accuracy::Standard => (16, 0.45),
            Accuracy::Fine => (24, 0.3),
        }
    }

    /// The preset's name as written in a scene.
    pub fn name(self) -> &'static str {
        match self {
            Accuracy::Draft => "draft",
            Accuracy::Standard => "standard",
            Accuracy::Fine => "fine",
        }
    }

    /// The preset called `name`.
    pub fn from_name(name: &str) -> Option<Accuracy> {
        Accuracy::ALL.into_iter().find(|a| a.name() == name)
    }
}

/// Hourglass control of plastically deforming pairs (`numerics.hourglass_plastic`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HourglassForm {
    /// Ganzenmüller's stiffness form (scaled with Young's modulus) on every pair.
    #[default]
    Stiffness,
    /// Viscous form on pairs with plastic strain above 1e-3 (as LAMMPS MACHDYN's smd/tlsph):
    /// no elastic stiffness against plastic flow. For large-strain flow (the Taylor bar).
    Viscous,
}

/// Which J the equation of state reads (`numerics.volumetric`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Volumetric {
    /// Each particle's own det F (default).
    #[default]
    Node,
    /// det F averaged over the particle's reference kernel (Shepard, this step's values;
    /// `tlsph::kernel_average`), the deviatoric stress from the particle's own F: a volumetric
    /// average in the spirit of F-bar, against the odd–even pressure pattern next to a
    /// plastic contact (README "Hard cases"). Opt-in, for experiments: one more pair loop per
    /// step, and the pressure is no longer the derivative of a stored energy of the lattice.
    Averaged,
}

/// `[numerics]`: discretisation.
///
/// `accuracy` is a shorthand for `resolution` and `cfl` ([`Accuracy::numerics`]): in a scene
/// file, `resolution` or `cfl` written beside it in `[numerics]` win over the preset; with
/// `--set` the later setting wins. The FMU follows the scene file's rule: an explicitly set
/// parameter `resolution` wins over the parameter `accuracy` whatever the order of the calls.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Numerics {
    /// Accuracy preset ("draft" | "standard" | "fine"); absent: resolution and cfl as given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accuracy: Option<Accuracy>,
    /// Particles across the projectile diameter (dimensionless), 4..=200.
    pub resolution: u32,
    /// Courant number (dimensionless), (0, 1].
    pub cfl: f64,
    /// Upper bound of the simulated time, s (the run stops earlier once the outcome is decided).
    pub end_time: f64,
    /// Hourglass-control coefficient (dimensionless, in [0, 1000]; default 3). 0 removes the
    /// control and its cost (no per-pair scalars, no pair work; it is numerics, not an
    /// effect: the lattice's zero-energy modes are then unresisted, for experiments only).
    pub hourglass: f64,
    /// Hourglass form on plastic pairs: "stiffness" (default) or "viscous".
    pub hourglass_plastic: HourglassForm,
    /// The J of the equation of state: "node" (default, each particle's own det F) or
    /// "averaged" (over the reference kernel, [`Volumetric::Averaged`]).
    pub volumetric: Volumetric,
    /// Linear artificial-viscosity coefficient Q1 (dimensionless, in [0, 1]: the stable step
    /// does not hold the viscosity's dampers beyond that, [`MAX_VISCOSITY_LINEAR`]).
    pub viscosity_linear: f64,
    /// Quadratic artificial-viscosity coefficient Q2 (dimensionless, in [0, 10],
    /// [`MAX_VISCOSITY_QUADRATIC`]).
    pub viscosity_quadratic: f64,
    /// Selective mass scaling (dimensionless, in [0, 1)): the stable time step is kept at or
    /// above this fraction of the initial one by adding mass to the particles that would set
    /// a smaller step (momentum kept, the kinetic energy removed is booked in the energy
    /// ledger, the added mass reported as `added_mass`). 0 = off.
    pub mass_scaling: f64,
    /// Reference-configuration update threshold (dimensionless, in [0, 1)): when a pair of
    /// some particle has shrunk below this fraction of its reference length (r/r0, the
    /// stretch that sets the stable step), the reference configuration of the SPH bodies is
    /// moved to the current one (neighbours searched again, kernels and their corrections
    /// rebuilt, F restarted from I; the deformation so far is kept per particle, so the
    /// equation of state, the pinball radii and the outputs see the total). Total-Lagrangian
    /// SPH's stable step shrinks with the smallest stretch; the update restores it. Not with
    /// `effects.damage` (pairs across a crack would bond again). 0 = off (default).
    pub reference_update: f64,
    /// Hold time of the "stuck" outcome, in acoustic transits d/c_L of the projectile
    /// (dimensionless), (0, 1000]: the projectile counts as stuck once, after the compression
    /// phase, it has stayed touching or linked with a normal speed below 1 % of the impact
    /// speed for this long (and, moving away, its links can still dissipate its kinetic
    /// energy); a projectile flying free (no contact, no link) for this long has rebounded.
    /// Default 6.
    pub stuck_hold: f64,
    /// Drift tolerance of the "stuck" outcome, as a fraction of the impact speed
    /// (dimensionless), [0, 0.01]: with it, the projectile's mean normal speed over the hold
    /// (centre-of-mass displacement / hold time) must also stay below this fraction, so that a
    /// particle creeping away while its last links let go is not called stuck; a window that
    /// fails starts a new one. 0 = off (default).
    pub stuck_drift: f64,
}

impl Default for Numerics {
    fn default() -> Self {
        Numerics {
            accuracy: None,
            resolution: 12,
            cfl: 0.3,
            end_time: 300e-9,
            hourglass: 3.0,
            hourglass_plastic: HourglassForm::Stiffness,
            volumetric: Volumetric::Node,
            viscosity_linear: 0.2,
            viscosity_quadratic: 0.5,
            mass_scaling: 0.0,
            reference_update: 0.0,
            stuck_hold: 6.0,
            stuck_drift: 0.0,
        }
    }
}

/// The largest Courant number `numerics.reference_update` allows (measured before the rule:
/// resolution 8 at 0.7 ended with an energy error of 4 %, resolution 6 at 0.8 lost the energy
/// balance, 0.6 is below 1e-3 in both; without updates 0.9 passes the hard cases).
pub const MAX_CFL_WITH_REFERENCE_UPDATES: f64 = 0.6;

/// The memory available to this process for a new run, bytes: the least of the machine's
/// `MemAvailable` (/proc/meminfo), what the process's cgroup still allows (v2 `memory.max`
/// − `memory.current`, or v1 `memory.limit_in_bytes` − `memory.usage_in_bytes`: a container's
/// limit) and what its address-space limit still allows (`ulimit -v`: "Max address space" of
/// /proc/self/limits − `VmSize` of /proc/self/status). `None` where none is readable. A
/// failed allocation aborts the process, so a run must be refused before it starts.
pub fn available_memory() -> Option<u64> {
    let read = |p: &str| std::fs::read_to_string(p).ok();
    let mem = read("/proc/meminfo").and_then(|t| {
        let kb: u64 = field_after(&t, "MemAvailable:")?.parse().ok()?;
        Some(kb.saturating_mul(1024))
    });
    let cgroup = read("/proc/self/cgroup").and_then(|t| cgroup_room(&t, |p| read(p)));
    let address_space = match (read("/proc/self/limits"), read("/proc/self/status")) {
        (Some(limits), Some(status)) => address_space_room(&limits, &status),
        _ => None,
    };
    [mem, cgroup, address_space].into_iter().flatten().min()
}

/// The first whitespace-separated word after the line that starts with `key`.
fn field_after<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    text.lines()
        .find_map(|l| l.strip_prefix(key))?
        .split_whitespace()
        .next()
}

/// Room left under the cgroup memory limit of the process (its /proc/self/cgroup text; `read`
/// reads a file), bytes; `None` without a limit.
fn cgroup_room(cgroup: &str, read: impl Fn(&str) -> Option<String>) -> Option<u64> {
    let num = |p: String| read(&p).and_then(|t| t.trim().parse::<u64>().ok());
    // v2: the line "0::/path"
    if let Some(path) = cgroup.lines().find_map(|l| l.strip_prefix("0::")) {
        let dir = format!("/sys/fs/cgroup{}", path.trim().trim_end_matches('/'));
        if let Some(max) = num(format!("{dir}/memory.max")) {
            let used = num(format!("{dir}/memory.current")).unwrap_or(0);
            return Some(max.saturating_sub(used));
        }
    }
    // v1: the memory controller's line "N:memory:/path" (an "unlimited" limit is ~2^63)
    let path = cgroup.lines().find_map(|l| {
        let mut parts = l.splitn(3, ':');
        let (_, ctrl, path) = (parts.next()?, parts.next()?, parts.next()?);
        ctrl.split(',').any(|c| c == "memory").then_some(path)
    })?;
    let dir = format!("/sys/fs/cgroup/memory{}", path.trim().trim_end_matches('/'));
    let limit = num(format!("{dir}/memory.limit_in_bytes"))
        .or_else(|| num("/sys/fs/cgroup/memory/memory.limit_in_bytes".into()))?;
    if limit >= 1 << 60 {
        return None;
    }
    let used = num(format!("{dir}/memory.usage_in_bytes")).unwrap_or(0);
    Some(limit.saturating_sub(used))
}

/// Room left under the address-space limit (`ulimit -v`), bytes, from the texts of
/// /proc/self/limits and /proc/self/status; `None` when unlimited.
fn address_space_room(limits: &str, status: &str) -> Option<u64> {
    let soft: u64 = field_after(limits, "Max address space")?.parse().ok()?;
    let size_kb: u64 = field_after(status, "VmSize:")?.parse().ok()?;
    Some(soft.saturating_sub(size_kb.saturating_mul(1024)))
}

/// Largest linear artificial-viscosity coefficient Q1 a scene may set (dimensionless): the
/// stable step holds the wave speed, the hourglass springs and the viscous hourglass form's
/// dampers, not the pair viscosity's, whose linear term acts like a damper of rate ∝ Q1 c0/dx.
/// Measured at resolution 6 and Courant number 1: Q1 = 2 loses 1.2 % of the energy at
/// 500 m/s and 3 fails (test `pair_viscosity_within_its_range_is_stable_at_courant_number_1`).
pub const MAX_VISCOSITY_LINEAR: f64 = 1.0;
/// Largest quadratic artificial-viscosity coefficient Q2 a scene may set (dimensionless); as
/// [`MAX_VISCOSITY_LINEAR`]: at 1000 m/s Q2 = 20 keeps an energy error of 1.8e-3, 50 fails.
pub const MAX_VISCOSITY_QUADRATIC: f64 = 10.0;

/// Smallest Courant number a scene may set (dimensionless). The step is cfl · dx / c: at
/// 1e-300 it underflows, and one nanosecond never ends (a review found a hang there).
pub const MIN_CFL: f64 = 0.01;
/// Shortest `numerics.end_time` a scene may set, s: below one SPH step of any lattice here
/// (≈ 1.5 ps at 200 particles across 5 µm), and the CLI's snapshot chunks (end time / frames)
/// then stay well above zero.
pub const MIN_END_TIME: f64 = 1e-12;

/// Particles that [`Scene::validate`] allows ([`Scene::check_size`]).
pub const MAX_PARTICLES: usize = 20_000_000;
/// Memory assumed per SPH particle for the size estimate, bytes.
pub const BYTES_PER_PARTICLE: usize = 2500;

/// Memory promised to impacts of this process whose bodies are being built, bytes. Their
/// allocation is not in `MemAvailable` until it is made, so two impacts checked at once (a
/// parallel sweep or deposition) would each see the whole free memory; each claims its estimate
/// here for the time it builds and is checked against the free memory less the claims of the
/// others. Measured: building allocates nearly all of an impact's memory (resolution 16, 18 560
/// particles: 40.4 MB peak after building, 41.8 MB after the whole impact), so a claim ends
/// once the bodies stand. No lock is held while building, which runs parallel loops.
#[derive(Debug, Default)]
pub struct MemoryLedger {
    pending: std::sync::Mutex<u64>,
}

/// The process's ledger, used by [`crate::impact::Impact::new`].
pub static BUILDS: MemoryLedger = MemoryLedger::new();

impl MemoryLedger {
    /// An empty ledger.
    pub const fn new() -> Self {
        MemoryLedger {
            pending: std::sync::Mutex::new(0),
        }
    }

    /// Bytes claimed now.
    pub fn pending(&self) -> u64 {
        *self.pending.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Checks `scene` against `available` bytes less the claims standing, and claims its
    /// estimate until the returned claim is dropped. `None` (not known) checks nothing and
    /// claims nothing.
    pub fn claim(&self, scene: &Scene, available: Option<u64>) -> Result<MemoryClaim<'_>, Error> {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        scene.check_memory_beside(available, *pending)?;
        let bytes = if available.is_some() {
            scene.memory_estimate().min(u64::MAX as f64) as u64
        } else {
            0
        };
        *pending = pending.saturating_add(bytes);
        Ok(MemoryClaim {
            ledger: self,
            bytes,
        })
    }
}

/// A claim on a [`MemoryLedger`], released when dropped.
#[derive(Debug)]
pub struct MemoryClaim<'a> {
    ledger: &'a MemoryLedger,
    bytes: u64,
}

impl Drop for MemoryClaim<'_> {
    fn drop(&mut self) {
        let mut pending = self
            .ledger
            .pending
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        *pending = pending.saturating_sub(self.bytes);
    }
}

/// A dotted key as [`Scene::set`] reads it: the segments trimmed (`particle. velocity` is
/// `particle.velocity`), so that two spellings of one key compare equal.
pub fn normalize_key(dotted_key: &str) -> String {
    dotted_key
        .split('.')
        .map(str::trim)
        .collect::<Vec<_>>()
        .join(".")
}

/// Whether the override `KEY=VALUE` sets the dotted key `target` (normalised, e.g.
/// `particle.velocity`): by that key, or by a section on its path with an inline table that
/// holds it (`particle={velocity=700}`, which [`Scene::set`] merges into the section).
pub fn override_sets(kv: &str, target: &str) -> bool {
    let Some((k, v)) = kv.split_once('=') else {
        return false;
    };
    let key = normalize_key(k);
    if key == target {
        return true;
    }
    let Some(rest) = target.strip_prefix(&key).and_then(|r| r.strip_prefix('.')) else {
        return false;
    };
    // the value as `Scene::set` reads it: a TOML value, here only an inline table matters
    let Ok(doc) = format!("v = {}", v.trim()).parse::<toml::Table>() else {
        return false;
    };
    let mut at = doc.get("v");
    for seg in rest.split('.') {
        at = at.and_then(|t| t.as_table()).and_then(|t| t.get(seg));
    }
    at.is_some()
}

/// Largest text file read as a scene or a CSV table, bytes (64 MiB): a scene is a few kB and
/// a table of a million rows fits, while a wrong path (`/dev/zero`, a disk image) is refused
/// instead of filling the memory of the process (a C ABI or FMU host's included).
pub const MAX_TEXT_FILE_BYTES: u64 = 64 << 20;

/// Reads a text file of at most [`MAX_TEXT_FILE_BYTES`] (UTF-8); the error names the path and
/// the reason.
pub fn read_text_file(path: &std::path::Path) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut bytes = Vec::new();
    file.take(MAX_TEXT_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if bytes.len() as u64 > MAX_TEXT_FILE_BYTES {
        return Err(format!(
            "{}: larger than {} MiB, not a scene or table file",
            path.display(),
            MAX_TEXT_FILE_BYTES >> 20
        ));
    }
    String::from_utf8(bytes).map_err(|e| format!("{}: not UTF-8 text: {e}", path.display()))
}

/// Unit of a numeric scene key (SI), `"-"` for a dimensionless one, `None` for a key that is
/// not numeric or not a scene key. Material keys are `materials.NAME.FIELD`. Every numeric
/// field of every section has an entry (test `every_numeric_scene_key_has_a_unit`).
pub fn unit_of(dotted_key: &str) -> Option<&'static str> {
    let key = normalize_key(dotted_key);
    let segs: Vec<&str> = key.split('.').collect();
    let unit = match segs.as_slice() {
        ["particle", f] => match *f {
            "diameter" | "length" => "m",
            "velocity" => "m/s",
            "temperature" => "K",
            _ => return None,
        },
        ["substrate", f] => match *f {
            "temperature" => "K",
            "width" | "depth" => "m",
            _ => return None,
        },
        ["contact", "penalty_factor"] => "-",
        ["adhesion", f] => match *f {
            "energy" => "J/m²",
            "stress" => "Pa",
            _ => return None,
        },
        ["numerics", f] => match *f {
            "end_time" => "s",
            "resolution"
            | "cfl"
            | "hourglass"
            | "viscosity_linear"
            | "viscosity_quadratic"
            | "mass_scaling"
            | "reference_update"
            | "stuck_hold"
            | "stuck_drift" => "-",
            _ => return None,
        },
        // the material table's own units, written as the scene keys' ("kg/m^3" → "kg/m³")
        ["materials", _, f] => match crate::material::library::key_unit(f)? {
            "" => "-",
            "kg/m^3" => "kg/m³",
            "J/(kg K)" => "J/(kg·K)",
            "J/m^2" => "J/m²",
            u => u,
        },
        _ => return None,
    };
    Some(unit)
}

/// A CSV column name for a numeric scene key: the key with its unit as a suffix in the style
/// of the other columns (`particle.velocity_m_s`, `materials.cu.density_kg_m3`); a
/// dimensionless or unknown key stays as it is.
pub fn column_name(dotted_key: &str) -> String {
    let key = normalize_key(dotted_key);
    match unit_of(&key) {
        None | Some("-") => key,
        Some(u) => {
            let suffix: String = u
                .replace("²", "2")
                .replace("³", "3")
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            let parts: Vec<&str> = suffix.split('_').filter(|p| !p.is_empty()).collect();
            format!("{key}_{}", parts.join("_"))
        }
    }
}

/// Refuses a `--set` override of a key that the command sets itself (it would be replaced
/// without a word): [`Error::InvalidArgument`] naming `--set KEY` and `by`, the flag(s) that
/// set it.
pub fn refuse_override(sets: &[String], key: &str, by: &str) -> Result<(), Error> {
    match sets.iter().find(|kv| override_sets(kv, key)) {
        Some(kv) => Err(Error::InvalidArgument {
            name: format!("--set {key}"),
            reason: format!("`{kv}` would be replaced: this command sets {key} from {by}"),
        }),
        None => Ok(()),
    }
}

/// Error for a value outside its range: names the field, the value with its unit, the range.
fn out_of_range(field: &str, value: impl std::fmt::Display, unit: &str, allowed: &str) -> Error {
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    Error::scene(field, format!("is {value}{unit}; allowed: {allowed}"))
}

/// Fewest lattice spacings a body may be thick (a cylinder's length, an SPH block's depth).
pub const MIN_LAYERS: u32 = 3;

/// Checks that `v` is finite and satisfies `ok`.
fn check(field: &str, v: f64, unit: &str, allowed: &str, ok: bool) -> Result<(), Error> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(out_of_range(field, crate::error::num(v), unit, allowed))
    }
}

/// Sets every key of `new` into `old`, section by section (a later scene text's keys over an
/// earlier one's, or an inline table of `--set`).
pub fn merge_tables(old: &mut toml::Table, new: toml::Table) {
    for (k, v) in new {
        match (old.get_mut(&k), v) {
            (Some(toml::Value::Table(o)), toml::Value::Table(n)) => merge_tables(o, n),
            (_, v) => {
                old.insert(k, v);
            }
        }
    }
}

/// Parses a `--set` value: a TOML value (number, bool, string, array, inline table), else a
/// plain number Rust understands (e.g. `.5`), else the text itself as a string.
fn parse_set_value(value: &str) -> toml::Value {
    let text = value.trim();
    if let Ok(mut t) = toml::from_str::<toml::Table>(&format!("v = {text}")) {
        if t.len() == 1 {
            if let Some(v) = t.remove("v") {
                return v;
            }
        }
    }
    if let Ok(x) = text.parse::<f64>() {
        return toml::Value::Float(x);
    }
    toml::Value::String(text.to_string())
}

/// toml's / serde's message in the scene's terms rather than Rust's: "expected u32" is
/// "expected a whole number ≥ 0", "expected struct ParticleSpec" "expected a table", and the
/// two ways an enum's field refuses a non-string say that it takes a name in quotes.
fn plain_types(msg: &str) -> String {
    let mut m = msg.to_string();
    let name = "expected one of its names, in quotes (a string)";
    m = m.replace("invalid type: unit variant, expected string only", name);
    m = m.replace("wanted string or table", name);
    for (rust, plain) in [
        ("f64", "a number"),
        ("f32", "a number"),
        ("u8", "a whole number ≥ 0"),
        ("u16", "a whole number ≥ 0"),
        ("u32", "a whole number ≥ 0"),
        ("u64", "a whole number ≥ 0"),
        ("usize", "a whole number ≥ 0"),
        ("i32", "a whole number"),
        ("i64", "a whole number"),
    ] {
        m = m.replace(&format!("expected {rust}"), &format!("expected {plain}"));
    }
    while let Some(at) = m.find("expected struct ") {
        let rest = &m[at + "expected struct ".len()..];
        let end = rest
            .find(|c: char| !c.is_alphanumeric() && c != '_')
            .unwrap_or(rest.len());
        let tail = rest[end..].to_string();
        m = format!(
            "{}expected a table ([section] or {{ key = value }}){tail}",
            &m[..at]
        );
    }
    m
}

impl Scene {
    /// Parses a scene from TOML text without validating it. Unknown keys and wrong types are
    /// rejected ([`Error::Parse`], toml's message, which names the key and the line).
    pub fn parse_toml_str(text: &str) -> Result<Scene, Error> {
        let mut scene: Scene = toml::from_str(text)
            .map_err(|e| Error::Parse(plain_types(e.to_string().trim_end())))?;
        if scene.numerics.accuracy.is_some() {
            let table: toml::Table = toml::from_str(text)
                .map_err(|e| Error::Parse(e.to_string().trim_end().to_string()))?;
            scene.fill_accuracy_preset(&table);
        }
        Ok(scene)
    }

    /// Applies the accuracy preset to what the `[numerics]` section of `table` (the TOML the
    /// scene was read from) does not say explicitly: `resolution` and `cfl` written beside
    /// `accuracy` win. Nothing happens without a preset.
    pub fn fill_accuracy_preset(&mut self, table: &toml::Table) {
        let Some(a) = self.numerics.accuracy else {
            return;
        };
        let numerics = table.get("numerics").and_then(|n| n.as_table());
        let given = |key: &str| numerics.is_some_and(|n| n.contains_key(key));
        let (res, cfl) = a.numerics();
        if !given("resolution") {
            self.numerics.resolution = res;
        }
        if !given("cfl") {
            self.numerics.cfl = cfl;
        }
    }

    /// Applies an accuracy preset: sets `numerics.accuracy`, `numerics.resolution` and
    /// `numerics.cfl`.
    pub fn apply_accuracy(&mut self, a: Accuracy) {
        let (res, cfl) = a.numerics();
        self.numerics.accuracy = Some(a);
        self.numerics.resolution = res;
        self.numerics.cfl = cfl;
    }

    /// Parses and validates a scene from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Scene, Error> {
        let scene = Scene::parse_toml_str(text)?;
        scene.validate()?;
        Ok(scene)
    }

    /// Reads, parses and validates a scene file.
    pub fn from_path(path: &std::path::Path) -> Result<Scene, Error> {
        let text = read_text_file(path).map_err(Error::Io)?;
        let scene = Scene::parse_toml_str(&text).map_err(|e| match e {
            Error::Parse(m) => Error::Parse(format!("{}: {m}", path.display())),
            other => other,
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// The embedded default scene ([`DEFAULT_SCENE`], `examples/default.toml`; a unit test
    /// checks that it parses and validates). Falls back to [`Scene::default`] instead of
    /// panicking should the embedded text ever not parse.
    pub fn default_scene() -> Scene {
        Scene::parse_toml_str(DEFAULT_SCENE).unwrap_or_default()
    }

    /// The scene as TOML text (parses back to an equal scene).
    pub fn to_toml_string(&self) -> Result<String, Error> {
        toml::to_string(self).map_err(|e| Error::Parse(format!("cannot write the scene: {e}")))
    }

    /// Overrides one key by its dotted name, e.g. `particle.velocity` = `700`,
    /// `effects.thermal` = `false`, `substrate.width` = `4e-5`, `particle.material` = `Ni`,
    /// `materials.X.density` = `1000`. The value is read as a TOML value; a bare word that is
    /// not a number or bool becomes a string. Tables on the path are created as needed (for
    /// `materials.X`). The scene is re-read from the modified table, so an unknown key or a
    /// wrong type gives [`Error::InvalidScene`] naming `dotted_key`; the scene is unchanged on
    /// error. Does not validate (several `set`s may be needed to reach a valid scene): call
    /// [`Scene::validate`] afterwards.
    pub fn set(&mut self, dotted_key: &str, value: &str) -> Result<(), Error> {
        let parts: Vec<&str> = dotted_key.split('.').map(str::trim).collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(Error::scene(
                dotted_key,
                "not a dotted key (expected e.g. `particle.velocity`)",
            ));
        }
        let mut root = toml::Table::try_from(&*self)
            .map_err(|e| Error::Parse(format!("cannot convert the scene: {e}")))?;
        let Some((last, path)) = parts.split_last() else {
            return Err(Error::scene(dotted_key, "empty key"));
        };
        let mut table = &mut root;
        for (i, seg) in path.iter().enumerate() {
            let entry = table
                .entry(seg.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                _ => {
                    return Err(Error::scene(
                        dotted_key,
                        format!("`{}` is a value, not a section", parts[..=i].join(".")),
                    ))
                }
            };
        }
        // an inline table sets its keys into an existing section (`--set
        // 'particle={velocity=700}'` keeps the particle's material and diameter), as a
        // scene file's later keys would; any other value replaces the entry
        let new_value = parse_set_value(value);
        // `--set 'numerics={accuracy="draft"}'` names the preset as a scene file's section
        // would: its resolution and cfl, unless the inline table gives them
        let inline_numerics = match (&parts[..], &new_value) {
            (["numerics"], toml::Value::Table(t)) if t.contains_key("accuracy") => Some(
                toml::Table::from_iter([("numerics".to_string(), toml::Value::Table(t.clone()))]),
            ),
            _ => None,
        };
        match (table.get_mut(*last), new_value) {
            (Some(toml::Value::Table(old)), toml::Value::Table(new)) => merge_tables(old, new),
            (_, v) => {
                table.insert(last.to_string(), v);
            }
        }
        let scene: Scene = toml::Value::Table(root)
            .try_into()
            .map_err(|e: toml::de::Error| {
                let mut why = plain_types(e.message().trim_end());
                // an enum's field given a number or a boolean: its names, as serde lists them
                // for an unknown name
                if why.contains("in quotes (a string)") && !value.starts_with('"') {
                    let mut quoted = self.clone();
                    if let Err(Error::InvalidScene { reason, .. }) =
                        quoted.set(dotted_key, &format!("\"{value}\""))
                    {
                        if let Some((_, names)) = reason.split_once("`, expected ") {
                            why = format!("expected {names}, in quotes");
                        }
                    }
                }
                Error::scene(dotted_key, format!("cannot set to `{value}`: {why}"))
            })?;
        *self = scene;
        if parts == ["numerics", "accuracy"] {
            if let Some(a) = self.numerics.accuracy {
                self.apply_accuracy(a);
            }
        } else if let Some(t) = inline_numerics {
            self.fill_accuracy_preset(&t);
        }
        Ok(())
    }

    /// Names of all materials the scene knows: the library, then its `[materials.*]`.
    pub fn known_materials(&self) -> Vec<String> {
        let mut names: Vec<String> = crate::material::library_names()
            .iter()
            .map(|s| s.to_string())
            .collect();
        for k in self.materials.keys() {
            if !names.contains(k) {
                names.push(k.clone());
            }
        }
        names
    }

    fn lookup_material(&self, field: &str, name: &str) -> Result<Material, Error> {
        if let Some(spec) = self.materials.get(name) {
            return spec.resolve(name);
        }
        crate::material::library_material(name).ok_or_else(|| {
            Error::scene(
                field,
                format!(
                    "unknown material `{name}`; known: {}",
                    self.known_materials().join(", ")
                ),
            )
        })
    }

    /// The material called `name`: a custom `[materials.NAME]` first, then the library.
    pub fn material(&self, name: &str) -> Result<Material, Error> {
        self.lookup_material("material", name)
    }

    /// The projectile's material (`particle.material`).
    pub fn particle_material(&self) -> Result<Material, Error> {
        self.lookup_material("particle.material", &self.particle.material)
    }

    /// The substrate's material (`substrate.material`).
    pub fn substrate_material(&self) -> Result<Material, Error> {
        self.lookup_material("substrate.material", &self.substrate.material)
    }

    /// Substrate block size (width in x and y, depth in z), m: `substrate.width` or
    /// 2 × particle diameter, `substrate.depth` or 1 × particle diameter.
    pub fn substrate_size(&self) -> (f64, f64) {
        let d = self.particle.diameter;
        (
            self.substrate.width.unwrap_or(2.0 * d),
            self.substrate.depth.unwrap_or(d),
        )
    }

    /// Particle spacing dx = diameter / resolution, m.
    pub fn particle_spacing(&self) -> f64 {
        self.particle.diameter / self.numerics.resolution.max(1) as f64
    }

    /// Estimated number of SPH particles: projectile (sphere ≈ π/6·res³, cylinder ≈
    /// π/4·res²·(L/d)·res) plus, for an SPH substrate, (width/dx)²·(depth/dx).
    pub fn estimate_particles(&self) -> usize {
        let (projectile, substrate) = self.estimate_bodies();
        let n = (projectile + substrate).round();
        if n.is_nan() || n == f64::INFINITY {
            // an overflowing size (e.g. a 1e148 m wide block) is too large, not empty
            usize::MAX
        } else if n > 0.0 {
            n as usize // saturating
        } else {
            0
        }
    }

    /// The particle estimates of the projectile and the substrate (0 for a rigid wall), not
    /// rounded ([`Self::estimate_particles`] is their sum).
    fn estimate_bodies(&self) -> (f64, f64) {
        let res = self.numerics.resolution as f64;
        let d = self.particle.diameter;
        let projectile = match self.particle.shape {
            Shape::Sphere => std::f64::consts::PI / 6.0 * res.powi(3),
            Shape::Cylinder => {
                let l = self.particle.length.unwrap_or(0.0);
                std::f64::consts::PI / 4.0 * res.powi(3) * (l / d)
            }
        };
        let substrate = match self.substrate.kind {
            SubstrateKind::Rigid => 0.0,
            SubstrateKind::Sph => {
                let dx = self.particle_spacing();
                let (w, depth) = self.substrate_size();
                (w / dx).powi(2) * (depth / dx)
            }
        };
        (projectile, substrate)
    }

    /// [`Error::TooLarge`] if [`Self::estimate_particles`] exceeds `max_particles`; the message
    /// gives the estimate and its memory (~2.5 kB per particle).
    pub fn check_size(&self, max_particles: usize) -> Result<(), Error> {
        let n = self.estimate_particles();
        if n <= max_particles {
            return Ok(());
        }
        let mem = n as f64 * BYTES_PER_PARTICLE as f64;
        let mem_text = if mem >= 1e12 {
            format!("{mem:.1e} B")
        } else if mem >= 1e9 {
            format!("{:.1} GB", mem / 1e9)
        } else {
            format!("{:.0} MB", mem / 1e6)
        };
        let count = if n == usize::MAX {
            "more than 1.8e19".to_string() // the estimate saturated
        } else {
            format!("about {}", crate::error::num(n as f64))
        };
        Err(Error::TooLarge(format!(
            "{count} SPH particles (~{mem_text} of memory at ~{} kB per particle) exceed \
             the limit of {max_particles}; {}",
            BYTES_PER_PARTICLE as f64 / 1e3,
            self.size_advice()
        )))
    }

    /// [`Error::TooLarge`] if the scene's memory estimate ([`BYTES_PER_PARTICLE`], 2.5 kB per
    /// particle; measured: 1.9 kB resident at 148 000 particles, 2.35 kB of address space at
    /// the peak at 524 000, a rigid sphere at resolution 100, when the pair table grows, which
    /// `ulimit -v` counts) exceeds `available` bytes, the memory this machine has free: an
    /// allocation that fails aborts the process (a Python master included), an error does not.
    /// `None` (not known) checks nothing. An impact counts the claims of others being built
    /// at the same time too ([`MemoryLedger`]).
    pub fn check_memory(&self, available: Option<u64>) -> Result<(), Error> {
        self.check_memory_beside(available, 0)
    }

    /// [`Self::check_memory`] with `pending` bytes already promised to other impacts whose
    /// bodies are being built (not yet in `available`).
    fn check_memory_beside(&self, available: Option<u64>, pending: u64) -> Result<(), Error> {
        let Some(avail) = available else {
            return Ok(());
        };
        let need = self.memory_estimate();
        if need + pending as f64 <= avail as f64 {
            return Ok(());
        }
        let beside = if pending > 0 {
            format!(
                " and ~{:.1} GB of them are promised to impacts being built at the same time \
                 (fewer threads: RAYON_NUM_THREADS)",
                pending as f64 / 1e9
            )
        } else {
            String::new()
        };
        Err(Error::TooLarge(format!(
            "about {} SPH particles need ~{:.1} GB of memory (~{} kB per particle), but {:.1} GB \
             are available{beside}; {}",
            crate::error::num(self.estimate_particles() as f64),
            need / 1e9,
            BYTES_PER_PARTICLE as f64 / 1e3,
            avail as f64 / 1e9,
            self.size_advice()
        )))
    }

    /// What sets the particle count, for a too-large scene's message: the resolution, a
    /// cylinder's length, an SPH substrate's size (a review found a 0.1 m cylinder told to
    /// shrink the substrate). The larger body is named first after the resolution.
    fn size_advice(&self) -> String {
        let mut knobs = vec![format!(
            "numerics.resolution (now {})",
            self.numerics.resolution
        )];
        let (projectile, substrate) = self.estimate_bodies();
        let mut bodies: Vec<(f64, String)> = Vec::new();
        if let (Shape::Cylinder, Some(l)) = (self.particle.shape, self.particle.length) {
            bodies.push((
                projectile,
                format!("particle.length (now {} m)", crate::error::num(l)),
            ));
        }
        if self.substrate.kind == SubstrateKind::Sph {
            bodies.push((
                substrate,
                "the substrate size (substrate.width/depth)".to_string(),
            ));
        }
        bodies.sort_by(|a, b| b.0.total_cmp(&a.0));
        knobs.extend(bodies.into_iter().map(|(_, k)| k));
        let last = knobs.pop().unwrap_or_default();
        if knobs.is_empty() {
            format!("lower {last}")
        } else {
            format!("lower {} or {last}", knobs.join(", "))
        }
    }

    /// Memory estimate of the scene's bodies, bytes ([`BYTES_PER_PARTICLE`] per particle).
    pub fn memory_estimate(&self) -> f64 {
        self.estimate_particles() as f64 * BYTES_PER_PARTICLE as f64
    }

    /// What a user should hear about this scene before it runs, one sentence each (the CLI
    /// prints them as warnings, the FMU logs them under logStatusWarning): the settings
    /// without effect ([`Scene::inactive_settings`]), then settings that run but will likely
    /// not give what they seem to ask for: an adhesion law whose critical opening
    /// u_c = G_adh/σ_adh exceeds a tenth of the particle diameter (the links then barely slow
    /// the particle and almost never break by opening, so the impact tends to end undecided).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = self.inactive_settings();
        let a = &self.adhesion;
        let u_c = a.energy / a.stress;
        let d = self.particle.diameter;
        if self.effects.adhesion && self.substrate.kind != SubstrateKind::Rigid && u_c > 0.1 * d {
            out.push(format!(
                "adhesion.energy / adhesion.stress: the critical opening u_c = G/σ = {} m is {:.3} \
                 of the particle diameter {} m (over 0.1): the links pull with σ over an opening \
                 that large, slow the particle little and rarely break by opening, so the impact \
                 tends to run to numerics.end_time undecided",
                crate::error::num(u_c),
                u_c / d,
                crate::error::num(d)
            ));
        }
        for name in self.materials.keys() {
            if crate::material::library_material(name).is_some() {
                out.push(format!(
                    "materials.{name}: replaces the library's {name} wherever the scene names it \
                     (a [materials.NAME] table wins over the library; another name keeps both)"
                ));
            }
        }
        out
    }

    /// Settings that parse and validate but have no effect in this configuration, each as a
    /// sentence naming the key and why (the CLI prints them as warnings, the FMU logs them
    /// under logStatusWarning): adhesion on a rigid substrate (links form only between two
    /// SPH bodies), a substrate size, material, temperature or absorbing faces on a rigid wall,
    /// a length on a sphere, adhesion settings with adhesion off, a penalty factor with
    /// multiplier contact, a damage model with damage off. Only values that differ from the defaults are
    /// reported, so the default scene with one switch flipped stays quiet about the rest.
    pub fn inactive_settings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let rigid = self.substrate.kind == SubstrateKind::Rigid;
        if rigid && self.effects.adhesion {
            out.push(
                "effects.adhesion = true has no effect on a rigid substrate: adhesion links \
                 form only between two SPH bodies (substrate.kind = \"sph\")"
                    .to_string(),
            );
        }
        if !rigid && self.effects.adhesion && self.adhesion.energy == 0.0 {
            out.push(
                "effects.adhesion = true has no effect with adhesion.energy = 0 J/m²: a link \
                 with no energy to dissipate holds nothing, so none is made"
                    .to_string(),
            );
        }
        if rigid && (self.substrate.width.is_some() || self.substrate.depth.is_some()) {
            out.push(
                "substrate.width / substrate.depth have no effect on a rigid substrate".into(),
            );
        }
        let sub_default = SubstrateSpec::default();
        if rigid && self.substrate.material != sub_default.material {
            out.push(format!(
                "substrate.material = \"{}\" has no effect on a rigid substrate: the wall is \
                 rigid whatever its material (substrate.kind = \"sph\" to deform it)",
                self.substrate.material
            ));
        }
        if rigid && self.substrate.temperature != sub_default.temperature {
            out.push(
                "substrate.temperature has no effect on a rigid substrate (the heating is \
                 adiabatic and a rigid wall has no material state)"
                    .into(),
            );
        }
        if rigid && self.substrate.absorbing != sub_default.absorbing {
            out.push(
                "substrate.absorbing has no effect on a rigid substrate: it sets the dashpots \
                 of an SPH block's faces"
                    .into(),
            );
        }
        if self.particle.shape == Shape::Sphere && self.particle.length.is_some() {
            out.push(
                "particle.length has no effect with particle.shape = \"sphere\" (it is the \
                 cylinder's length along the impact axis)"
                    .into(),
            );
        }
        if !self.effects.adhesion && self.adhesion != AdhesionSpec::default() {
            out.push("adhesion.* settings have no effect with effects.adhesion = false".into());
        }
        if self.contact.method == ContactMethod::Lagrange
            && self.contact.penalty_factor != ContactSpec::default().penalty_factor
        {
            out.push(
                "contact.penalty_factor has no effect with contact.method = \"lagrange\"".into(),
            );
        }
        if !self.effects.plasticity {
            if self.effects.thermal {
                out.push(
                    "effects.thermal = true has no effect with effects.plasticity = false: \
                     the heating is that of the plastic work"
                        .into(),
                );
            }
            if self.effects.strain_rate {
                out.push(
                    "effects.strain_rate = true has no effect with effects.plasticity = false: \
                     the rate term scales the flow stress"
                        .into(),
                );
            }
        }
        if !self.effects.damage && self.damage.model != DamageSpec::default().model {
            out.push("damage.model has no effect with effects.damage = false".into());
        }
        out
    }

    /// Checks every field against its allowed range (and that every `[materials.*]` table
    /// resolves, used or not). Errors ([`Error::InvalidScene`]) name the
    /// field, its value and the allowed range; a scene over [`MAX_PARTICLES`] gives
    /// [`Error::TooLarge`].
    pub fn validate(&self) -> Result<(), Error> {
        for (name, spec) in &self.materials {
            spec.resolve(name)?;
        }
        let p = &self.particle;
        check(
            "particle.diameter",
            p.diameter,
            "m",
            "finite, in [1e-7, 0.1] m (below 0.1 µm neither the continuum model nor the \
             single-precision pair data of the passes hold)",
            (1e-7..=0.1).contains(&p.diameter),
        )?;
        check(
            "particle.velocity",
            p.velocity,
            "m/s",
            "finite, in [1e-3, 3000] m/s (below 1 mm/s the kinetic energy, the scale of the \
             energy error and the outputs' shares, is lost to round-off)",
            (1e-3..=3000.0).contains(&p.velocity),
        )?;
        let pmat = self.particle_material()?;
        check_temperature("particle.temperature", p.temperature, &pmat)?;
        if p.shape == Shape::Cylinder {
            match p.length {
                None => {
                    return Err(Error::scene(
                        "particle.length",
                        "missing; a cylinder needs its length in m (finite, > 0)",
                    ))
                }
                Some(l) => check("particle.length", l, "m", "finite, > 0 m", l > 0.0)?,
            }
        } else if let Some(l) = p.length {
            // unused by a sphere, but a NaN or negative number in a scene is still refused
            check("particle.length", l, "m", "finite, > 0 m", l > 0.0)?;
        }

        let s = &self.substrate;
        let smat = self.substrate_material()?;
        if s.kind == SubstrateKind::Sph {
            check_temperature("substrate.temperature", s.temperature, &smat)?;
        } else {
            check(
                "substrate.temperature",
                s.temperature,
                "K",
                "finite, > 0 K",
                s.temperature > 0.0,
            )?;
        }
        if let Some(w) = s.width {
            check("substrate.width", w, "m", "finite, > 0 m", w > 0.0)?;
        }
        if let Some(d) = s.depth {
            check("substrate.depth", d, "m", "finite, > 0 m", d > 0.0)?;
        }

        let c = &self.contact;
        // Below 0.01 the spring cannot stop a particle at cold-spray speeds: at 0.3 the
        // default 500 m/s particle already sinks into the substrate at resolution 6 (pinballs
        // interpenetrated by 1.8 radii, outcome undecided), at 1e-300 it passes through it.
        check(
            "contact.penalty_factor",
            c.penalty_factor,
            "",
            "finite, >= 0.01 (a softer spring cannot stop the particle)",
            c.penalty_factor >= 0.01,
        )?;
        // The penalty spring is stable at the SPH step only up to (4 / C)² (src/contact/penalty.rs;
        // less with several contacts per node); the step does not hold it beyond. A Courant
        // number out of range is the cfl check's to report, below.
        let cfl = self.numerics.cfl;
        if c.method == ContactMethod::Penalty && cfl > 0.0 && cfl <= 1.0 {
            let most = (4.0 / cfl).powi(2);
            check(
                "contact.penalty_factor",
                c.penalty_factor,
                "",
                &format!(
                    "at most (4 / numerics.cfl)² = {most:.1} at numerics.cfl = {cfl}: the penalty \
                     spring's stability limit at the SPH step, which the step does not follow"
                ),
                c.penalty_factor <= most,
            )?;
        }
        let a = &self.adhesion;
        // Surface energies of metals are 1–3 J/m², effective bonding energies with the
        // interface's plastic work tens; σ_adh is a cohesive strength, below a metal's ideal
        // strength ≈ E/10 (copper ≈ 13 GPa). Beyond these ranges a value is a unit slip: at
        // σ_adh = 1e-300 Pa the critical opening G/σ is 1e301 m and the outcome undecided.
        check(
            "adhesion.energy",
            a.energy,
            "J/m^2",
            "finite, in [0, 1e4] J/m^2",
            (0.0..=1e4).contains(&a.energy),
        )?;
        check(
            "adhesion.stress",
            a.stress,
            "Pa",
            "finite, in [1e5, 1e11] Pa",
            (1e5..=1e11).contains(&a.stress),
        )?;

        let n = &self.numerics;
        if !(4..=200).contains(&n.resolution) {
            return Err(out_of_range(
                "numerics.resolution",
                n.resolution,
                "",
                "an integer in [4, 200] (particles across the diameter)",
            ));
        }
        // a body thinner than a few lattice layers is no solid: its particles lack the kernel
        // support (2.2 spacings) and erode at once, and the projectile passes through
        let dx = self.particle.diameter / n.resolution as f64;
        let layers = |field: &str, v: f64| {
            check(
                field,
                v,
                "m",
                &format!(
                    "at least {MIN_LAYERS} lattice spacings, {:.4e} m (spacing \
                     particle.diameter / numerics.resolution = {dx:.4e} m)",
                    MIN_LAYERS as f64 * dx
                ),
                v >= MIN_LAYERS as f64 * dx * (1.0 - 1e-9),
            )
        };
        if let (Shape::Cylinder, Some(l)) = (self.particle.shape, self.particle.length) {
            layers("particle.length", l)?;
        }
        if self.substrate.kind == SubstrateKind::Sph {
            if let Some(d) = self.substrate.depth {
                layers("substrate.depth", d)?;
            }
            if let Some(w) = self.substrate.width {
                let d = self.particle.diameter;
                check(
                    "substrate.width",
                    w,
                    "m",
                    &format!("at least the particle's diameter, {d:e} m (the block must catch it)"),
                    w >= d * (1.0 - 1e-9),
                )?;
            }
        }
        check(
            "numerics.cfl",
            n.cfl,
            "",
            &format!("finite, in [{MIN_CFL}, 1] (a smaller one makes the step vanish)"),
            (MIN_CFL..=1.0).contains(&n.cfl),
        )?;
        check(
            "numerics.end_time",
            n.end_time,
            "s",
            &format!("finite, ≥ {MIN_END_TIME:e} s (a run shorter than that is no impact)"),
            n.end_time >= MIN_END_TIME,
        )?;
        // Dimensionless coefficients of order 1 (defaults 3, 0.2, 0.5). The stable step holds
        // the hourglass springs at any coefficient (beyond 1000 a value is a typo), not the
        // pair viscosity's dampers: its bounds are where the step holds (MAX_VISCOSITY_*).
        for (field, v, max) in [
            ("numerics.hourglass", n.hourglass, 1000.0),
            (
                "numerics.viscosity_linear",
                n.viscosity_linear,
                MAX_VISCOSITY_LINEAR,
            ),
            (
                "numerics.viscosity_quadratic",
                n.viscosity_quadratic,
                MAX_VISCOSITY_QUADRATIC,
            ),
        ] {
            check(
                field,
                v,
                "",
                &format!("finite, in [0, {max}]"),
                (0.0..=max).contains(&v),
            )?;
        }
        check(
            "numerics.mass_scaling",
            n.mass_scaling,
            "",
            "finite, in [0, 1) (0 = off)",
            (0.0..1.0).contains(&n.mass_scaling),
        )?;
        check(
            "numerics.reference_update",
            n.reference_update,
            "",
            "finite, in [0, 1) (0 = off)",
            (0.0..1.0).contains(&n.reference_update),
        )?;
        if n.reference_update > 0.0 && n.cfl > MAX_CFL_WITH_REFERENCE_UPDATES {
            return Err(Error::scene(
                "numerics.reference_update",
                format!(
                    "needs numerics.cfl <= {MAX_CFL_WITH_REFERENCE_UPDATES} (got {}): the step after an update is closer to the stability limit than the lattice's (resolution 8 at 0.7 loses 4 % of the energy)",
                    n.cfl
                ),
            ));
        }
        if n.reference_update > 0.0 && self.effects.damage {
            return Err(Error::scene(
                "numerics.reference_update",
                "needs effects.damage = false: after an update, particles facing each other across a crack would become neighbours and bond again",
            ));
        }
        check(
            "numerics.stuck_hold",
            n.stuck_hold,
            "",
            "finite, in (0, 1000] (acoustic transits d/c_L)",
            n.stuck_hold > 0.0 && n.stuck_hold <= 1000.0,
        )?;
        check(
            "numerics.stuck_drift",
            n.stuck_drift,
            "",
            "finite, in [0, 0.01] (fraction of the impact speed; 0 = off)",
            (0.0..=0.01).contains(&n.stuck_drift),
        )?;
        self.check_size(MAX_PARTICLES)
    }
}

/// A body temperature must be finite, > 0 and below the material's melting temperature.
fn check_temperature(field: &str, t: f64, mat: &Material) -> Result<(), Error> {
    let melt = mat.jc.t_melt;
    check(
        field,
        t,
        "K",
        &format!(
            "finite, > 0 K and below the melting temperature of {} ({melt} K)",
            mat.name
        ),
        t > 0.0 && t < melt,
    )
}

#[cfg(test)]
mod tests {
    /// The memory limits a process can be under: a cgroup v2 or v1 limit and `ulimit -v` give
    /// the room left under them; no limit gives none.
    #[test]
    fn memory_limits_of_the_process_are_read() {
        let files = |p: &str| -> Option<String> {
            match p {
                "/sys/fs/cgroup/user.slice/a/memory.max" => Some("1000000\n".into()),
                "/sys/fs/cgroup/user.slice/a/memory.current" => Some("250000\n".into()),
                "/sys/fs/cgroup/memory/b/memory.limit_in_bytes" => Some("4096\n".into()),
                "/sys/fs/cgroup/memory/b/memory.usage_in_bytes" => Some("1024\n".into()),
                "/sys/fs/cgroup/memory/c/memory.limit_in_bytes" => {
                    Some("9223372036854771712\n".into())
                }
                _ => None,
            }
        };
        assert_eq!(cgroup_room("0::/user.slice/a\n", files), Some(750_000));
        assert_eq!(cgroup_room("0::/unlimited\n", files), None);
        assert_eq!(
            cgroup_room("5:cpu,cpuacct:/x\n4:memory:/b\n", files),
            Some(3072)
        );
        assert_eq!(cgroup_room("4:memory:/c\n", files), None);
        let limits = "Limit                     Soft Limit           Hard Limit           Units\n\
                      Max address space         1536000000           unlimited            bytes\n";
        let status = "Name:\tcoldspray\nVmSize:\t  100000 kB\n";
        assert_eq!(
            address_space_room(limits, status),
            Some(1_536_000_000 - 102_400_000)
        );
        let free = "Max address space         unlimited            unlimited            bytes\n";
        assert_eq!(address_space_room(free, status), None);
    }

    /// Every field of every scene section (the field lists serde gives in its unknown-field
    /// error, so a new field is covered without editing this test) is either numeric with a
    /// unit or one of the named non-numeric fields, and a field the default scene holds has a
    /// unit exactly when its value is a number. Column names carry the unit's suffix.
    #[test]
    fn every_numeric_scene_key_has_a_unit() {
        let non_numeric = [
            "particle.material",
            "particle.shape",
            "substrate.kind",
            "substrate.material",
            "substrate.absorbing",
            "damage.model",
            "contact.method",
            "contact.pinball_radius",
            "adhesion.opening",
            "adhesion.glued_surface",
            "adhesion.integration",
            "numerics.accuracy",
            "numerics.hourglass_plastic",
            "numerics.volumetric",
            "materials.m.base",
        ];
        let defaults = toml::Table::try_from(Scene::default_scene()).unwrap();
        let mut seen = 0;
        for section in [
            "particle",
            "substrate",
            "effects",
            "damage",
            "contact",
            "adhesion",
            "numerics",
            "materials.m",
        ] {
            let text = format!("[{section}]\nnot_a_field = 1\n");
            let e = Scene::from_toml_str(&text).unwrap_err().to_string();
            let list = e
                .split("expected ")
                .nth(1)
                .and_then(|l| l.lines().next())
                .unwrap_or_else(|| panic!("{section}: {e}"));
            // the backticked names: `a`, `b` or `c`
            for field in list.split('`').skip(1).step_by(2) {
                let key = format!("{section}.{field}");
                seen += 1;
                if section == "effects" || non_numeric.contains(&key.as_str()) {
                    assert_eq!(unit_of(&key), None, "{key} is not numeric");
                    continue;
                }
                let unit = unit_of(&key).unwrap_or_else(|| panic!("{key} has no unit"));
                assert!(!unit.is_empty(), "{key}");
                let default = section
                    .split('.')
                    .next()
                    .and_then(|s| defaults.get(s))
                    .and_then(|t| t.get(field));
                if let Some(v) = default {
                    assert!(
                        v.is_float() || v.is_integer(),
                        "{key} = {v} has the unit {unit}"
                    );
                }
            }
        }
        assert!(seen > 60, "{seen} fields");
        assert_eq!(unit_of(" particle . velocity "), Some("m/s"));
        assert_eq!(unit_of("particle.nope"), None);
        assert_eq!(column_name("particle.velocity"), "particle.velocity_m_s");
        assert_eq!(
            column_name("materials.cu.density"),
            "materials.cu.density_kg_m3"
        );
        assert_eq!(
            column_name("materials.cu.specific_heat"),
            "materials.cu.specific_heat_J_kg_K"
        );
        assert_eq!(column_name("adhesion.energy"), "adhesion.energy_J_m2");
        assert_eq!(
            column_name("materials.cu.jc_eps_dot0"),
            "materials.cu.jc_eps_dot0_1_s"
        );
        assert_eq!(column_name("numerics.cfl"), "numerics.cfl");
    }

    /// An override sets a key by its name in any spacing, or by a section with an inline
    /// table holding it (as `Scene::set` merges it); other keys, a section's other keys and a
    /// text without `=` do not; the refusal names `--set KEY` and the flag.
    #[test]
    fn override_sets_matches_what_set_would_change() {
        assert_eq!(normalize_key(" particle . velocity "), "particle.velocity");
        assert!(override_sets("particle.velocity=300", "particle.velocity"));
        assert!(override_sets(
            "particle. velocity = 300",
            "particle.velocity"
        ));
        assert!(override_sets(
            "particle={velocity=300}",
            "particle.velocity"
        ));
        assert!(!override_sets(
            "particle={material=\"Ni\"}",
            "particle.velocity"
        ));
        assert!(!override_sets("particle.velocity_x=1", "particle.velocity"));
        assert!(!override_sets(
            "particle.diameter=1e-5",
            "particle.velocity"
        ));
        assert!(!override_sets("particle.velocity", "particle.velocity"));
        let sets = vec![
            "numerics.resolution=6".to_string(),
            "particle.velocity=1".into(),
        ];
        assert!(refuse_override(&sets, "particle.diameter", "--lo/--hi").is_ok());
        match refuse_override(&sets, "particle.velocity", "--v-ref") {
            Err(Error::InvalidArgument { name, reason }) => {
                assert_eq!(name, "--set particle.velocity");
                assert!(reason.contains("--v-ref"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }

    /// The contact and adhesion keys' ranges: their ends pass, values beyond them (a unit slip,
    /// 1e-300) are refused naming the key (a read-only review found the latter silently giving
    /// an undecided impact).
    #[test]
    fn contact_and_adhesion_keys_have_physical_ranges() {
        let with = |key: &str, value: &str| {
            let mut s = Scene::default_scene();
            s.set("contact.method", "\"penalty\"").unwrap();
            s.set(key, value).and_then(|()| s.validate())
        };
        for (key, ok, bad) in [
            (
                "contact.penalty_factor",
                ["0.01", "1"],
                ["0.0099", "1e-300"],
            ),
            ("adhesion.stress", ["1e5", "1e11"], ["99999", "1e-300"]),
            ("adhesion.energy", ["0", "1e4"], ["10001", "-1e-12"]),
        ] {
            for v in ok {
                assert!(with(key, v).is_ok(), "{key} = {v}: {:?}", with(key, v));
            }
            for v in bad {
                match with(key, v) {
                    Err(Error::InvalidScene { field, .. }) => assert_eq!(field, key),
                    other => panic!("{key} = {v}: {other:?}"),
                }
            }
        }
    }

    /// A preset sets resolution and cfl; keys written beside it win; a later --set wins; an
    /// unknown preset is refused naming the key and the allowed names; a scene round-trips.
    #[test]
    fn accuracy_presets() {
        let s = Scene::from_toml_str("[numerics]\naccuracy = \"draft\"\n").unwrap();
        assert_eq!(s.numerics.accuracy, Some(Accuracy::Draft));
        assert_eq!(
            (s.numerics.resolution, s.numerics.cfl),
            Accuracy::Draft.numerics()
        );
        let s = Scene::from_toml_str("[numerics]\naccuracy = \"fine\"\nresolution = 9\n").unwrap();
        assert_eq!(s.numerics.resolution, 9);
        assert_eq!(s.numerics.cfl, Accuracy::Fine.numerics().1);
        let back = Scene::parse_toml_str(&s.to_toml_string().unwrap()).unwrap();
        assert_eq!(back, s);
        let mut s = Scene::default_scene();
        s.set("numerics.accuracy", "fine").unwrap();
        assert_eq!(s.numerics.resolution, Accuracy::Fine.numerics().0);
        s.set("numerics.resolution", "10").unwrap();
        assert_eq!(s.numerics.resolution, 10);
        let before = s.clone();
        // an inline [numerics] table names the preset as a file's section does: its
        // resolution and cfl, unless the table gives them
        let mut t = Scene::default();
        t.set("numerics", "{accuracy = \"draft\"}").unwrap();
        assert_eq!(
            (t.numerics.resolution, t.numerics.cfl),
            Accuracy::Draft.numerics()
        );
        t.set("numerics", "{accuracy = \"fine\", cfl = 0.2}")
            .unwrap();
        assert_eq!(t.numerics.resolution, Accuracy::Fine.numerics().0);
        assert_eq!(t.numerics.cfl, 0.2);
        let e = s.set("numerics.accuracy", "ultra").unwrap_err().to_string();
        assert!(
            e.contains("numerics.accuracy") && e.contains("standard"),
            "{e}"
        );
        assert_eq!(s, before);
        for a in Accuracy::ALL {
            assert_eq!(Accuracy::from_name(a.name()), Some(a));
        }
    }

    use super::*;

    /// The field an [`Error::InvalidScene`] names (panics on any other error, in tests only).
    fn field_of(r: Result<(), Error>) -> String {
        match r {
            Err(Error::InvalidScene { field, reason }) => {
                assert!(
                    reason.contains("is ")
                        || reason.contains("missing")
                        || reason.contains("unknown"),
                    "{reason}"
                );
                field
            }
            other => panic!("expected InvalidScene, got {other:?}"),
        }
    }

    fn with(key: &str, value: &str) -> Scene {
        let mut s = Scene::default_scene();
        s.set(key, value).unwrap();
        s
    }

    #[test]
    fn default_and_example_scenes_parse_and_validate() {
        // The embedded default scene and every shipped example parse and pass validation; the
        // default is a 20 µm Cu sphere at 500 m/s (its documented content), the Taylor bar has
        // the physics.md §5 geometry.
        let s = Scene::from_toml_str(DEFAULT_SCENE).unwrap();
        assert_eq!(s, Scene::default_scene());
        assert_eq!(s.particle.diameter, 20e-6);
        assert_eq!(s.particle.velocity, 500.0);
        assert_eq!(s.particle.material, "Cu-OFHC");
        for text in [
            include_str!("../examples/hertz.toml"),
            include_str!("../examples/taylor_bar.toml"),
            include_str!("../examples/rigid_wall.toml"),
        ] {
            Scene::from_toml_str(text).unwrap();
        }
        let tb = Scene::from_toml_str(include_str!("../examples/taylor_bar.toml")).unwrap();
        assert_eq!(tb.particle.shape, Shape::Cylinder);
        assert_eq!(tb.particle.length, Some(32.4e-3));
        assert_eq!(tb.particle_material().unwrap().jc.a, 806e6);
        let hz = Scene::from_toml_str(include_str!("../examples/hertz.toml")).unwrap();
        assert!(!hz.effects.plasticity && !hz.effects.thermal && !hz.effects.adhesion);
        assert_eq!(hz.substrate.kind, SubstrateKind::Rigid);
    }

    #[test]
    fn unknown_key_and_wrong_type_rejected_naming_the_key() {
        // Scene files are strict: a misspelt key or a value of the wrong type is an error whose
        // message names the key (users must not get a silently ignored setting).
        let err = Scene::from_toml_str("[particle]\ndiamter = 1e-5\n").unwrap_err();
        assert!(
            matches!(&err, Error::Parse(m) if m.contains("diamter")),
            "{err}"
        );
        let err = Scene::from_toml_str("[particle]\nvelocity = \"fast\"\n").unwrap_err();
        assert!(
            matches!(&err, Error::Parse(m) if m.contains("velocity")),
            "{err}"
        );
        let err = Scene::from_toml_str("[nonsense]\nx = 1\n").unwrap_err();
        assert!(
            matches!(&err, Error::Parse(m) if m.contains("nonsense")),
            "{err}"
        );
        let err = Scene::from_toml_str("[materials.x]\nbase = \"Ni\"\ndensty = 1.0\n").unwrap_err();
        assert!(
            matches!(&err, Error::Parse(m) if m.contains("densty")),
            "{err}"
        );
        let err = Scene::from_path(std::path::Path::new("/nonexistent/scene.toml")).unwrap_err();
        assert!(matches!(&err, Error::Io(m) if m.contains("/nonexistent/scene.toml")));
    }

    #[test]
    fn each_validation_rule_rejects_bad_values() {
        // Every range rule of the scene schema rejects out-of-range input with an
        // InvalidScene naming the offending field (and the reason stating value and range).
        let cases: &[(&str, &str, &str)] = &[
            ("particle.diameter", "-1e-5", "particle.diameter"),
            ("particle.diameter", "0", "particle.diameter"),
            ("particle.diameter", "nan", "particle.diameter"),
            ("particle.diameter", "inf", "particle.diameter"),
            ("particle.diameter", "0.2", "particle.diameter"),
            ("particle.velocity", "0", "particle.velocity"),
            ("particle.velocity", "1e-200", "particle.velocity"),
            ("particle.velocity", "3500", "particle.velocity"),
            ("particle.velocity", "-500", "particle.velocity"),
            ("particle.temperature", "0", "particle.temperature"),
            ("particle.temperature", "1356", "particle.temperature"),
            ("particle.temperature", "2000", "particle.temperature"),
            ("substrate.temperature", "0", "substrate.temperature"),
            ("substrate.temperature", "1400", "substrate.temperature"),
            ("particle.material", "unobtainium", "particle.material"),
            ("substrate.material", "cheese", "substrate.material"),
            ("particle.shape", "cylinder", "particle.length"),
            ("substrate.width", "0", "substrate.width"),
            ("substrate.depth", "-1", "substrate.depth"),
            ("particle.diameter", "5e-8", "particle.diameter"),
            ("numerics.resolution", "3", "numerics.resolution"),
            ("numerics.resolution", "201", "numerics.resolution"),
            ("numerics.cfl", "0", "numerics.cfl"),
            ("numerics.cfl", "1.5", "numerics.cfl"),
            // a step that underflows: one nanosecond never ended
            ("numerics.cfl", "1e-300", "numerics.cfl"),
            ("numerics.end_time", "0", "numerics.end_time"),
            // the CLI's snapshot chunk end/frames rounded to 0 s
            ("numerics.end_time", "5e-324", "numerics.end_time"),
            ("numerics.stuck_hold", "0", "numerics.stuck_hold"),
            ("numerics.stuck_hold", "nan", "numerics.stuck_hold"),
            ("numerics.stuck_drift", "-1e-3", "numerics.stuck_drift"),
            ("numerics.stuck_drift", "0.5", "numerics.stuck_drift"),
            ("numerics.end_time", "inf", "numerics.end_time"),
            ("numerics.hourglass", "-0.1", "numerics.hourglass"),
            (
                "numerics.viscosity_linear",
                "-1",
                "numerics.viscosity_linear",
            ),
            (
                "numerics.viscosity_quadratic",
                "nan",
                "numerics.viscosity_quadratic",
            ),
            ("numerics.mass_scaling", "1", "numerics.mass_scaling"),
            ("numerics.mass_scaling", "-0.1", "numerics.mass_scaling"),
            (
                "numerics.reference_update",
                "1",
                "numerics.reference_update",
            ),
            (
                "numerics.reference_update",
                "-0.5",
                "numerics.reference_update",
            ),
            ("adhesion.energy", "-1", "adhesion.energy"),
            ("adhesion.stress", "0", "adhesion.stress"),
            ("contact.penalty_factor", "0", "contact.penalty_factor"),
        ];
        for (key, value, field) in cases {
            let s = with(key, value);
            assert_eq!(field_of(s.validate()), *field, "{key} = {value}");
        }
        // a penalty spring stiffer than (4 / cfl)² is refused with penalty contact; with the
        // multiplier contact the factor has no effect (a warning, not a refusal)
        let mut p = with("contact.method", "penalty");
        p.set("contact.penalty_factor", "1e5").unwrap();
        assert_eq!(field_of(p.validate()), "contact.penalty_factor");
        p.set("contact.penalty_factor", "100").unwrap();
        assert!(p.validate().is_ok());
        assert!(with("contact.penalty_factor", "1e5").validate().is_ok());
        // The reason states the value and the range; unknown materials list the known names.
        match with("particle.velocity", "3500").validate() {
            Err(Error::InvalidScene { reason, .. }) => {
                assert!(
                    reason.contains("3500") && reason.contains("[1e-3, 3000]"),
                    "{reason}"
                )
            }
            other => panic!("{other:?}"),
        }
        match with("particle.material", "unobtainium").validate() {
            Err(Error::InvalidScene { reason, .. }) => {
                for n in crate::material::library_names() {
                    assert!(reason.contains(n), "{reason}");
                }
            }
            other => panic!("{other:?}"),
        }
        // A melting-point check against the right material: Ni melts at 1726 K.
        let mut s = with("particle.material", "Ni");
        s.set("particle.temperature", "1500").unwrap();
        s.validate().unwrap();
        // A cylinder with a length is fine; a rigid wall ignores the substrate melt limit.
        let mut s = with("particle.shape", "cylinder");
        s.set("particle.length", "4e-5").unwrap();
        s.validate().unwrap();
        let mut s = with("substrate.kind", "rigid");
        s.set("substrate.temperature", "1400").unwrap();
        s.validate().unwrap();
        // Reference updates: not with damage, not above the Courant number they allow; fine
        // at the presets' (0.3–0.5).
        for (key, value) in [("effects.damage", "true"), ("numerics.cfl", "0.7")] {
            let mut s = with("numerics.reference_update", "0.7");
            s.set(key, value).unwrap();
            match s.validate() {
                Err(Error::InvalidScene { field, reason }) => {
                    assert_eq!(field, "numerics.reference_update");
                    assert!(reason.contains(key.split('.').nth(1).unwrap()), "{reason}");
                }
                other => panic!("{key} = {value}: {other:?}"),
            }
        }
        for preset in ["draft", "standard", "fine"] {
            let mut s = with("numerics.reference_update", "0.7");
            s.set("numerics.accuracy", preset).unwrap();
            s.validate().unwrap();
        }
    }

    #[test]
    fn set_overrides_nested_keys_and_rejects_unknown() {
        // `--set key=value` semantics: dotted keys reach nested fields, values are typed by TOML
        // (bare words become strings), and an unknown or malformed key is an InvalidScene
        // naming the key, leaving the scene unchanged.
        let mut s = Scene::default_scene();
        s.set("particle.velocity", "700").unwrap();
        s.set("effects.thermal", "false").unwrap();
        s.set("substrate.width", "4e-5").unwrap();
        s.set("particle.material", "Ni").unwrap();
        s.set("particle.shape", "cylinder").unwrap();
        s.set("particle.length", ".5e-4").unwrap();
        s.set("damage.model", "lemaitre").unwrap();
        s.set("numerics.resolution", "8").unwrap();
        s.set("materials.X.base", "Cu-OFHC").unwrap();
        s.set("materials.X.density", "1000").unwrap();
        assert_eq!(s.particle.velocity, 700.0);
        assert!(!s.effects.thermal);
        assert_eq!(s.substrate.width, Some(4e-5));
        assert_eq!(s.particle.material, "Ni");
        assert_eq!(s.particle.shape, Shape::Cylinder);
        assert_eq!(s.particle.length, Some(0.5e-4));
        assert_eq!(s.damage.model, DamageModel::Lemaitre);
        assert_eq!(s.numerics.resolution, 8);
        assert_eq!(s.materials["X"].density, Some(1000.0));
        assert_eq!(s.material("X").unwrap().density, 1000.0);
        s.validate().unwrap();
        // an inline table sets its keys into the section, keeping the others
        s.set("particle", "{velocity = 650, temperature = 400}")
            .unwrap();
        assert_eq!(
            (s.particle.velocity, s.particle.temperature),
            (650.0, 400.0)
        );
        assert_eq!(s.particle.material, "Ni");
        assert_eq!(s.particle.length, Some(0.5e-4));

        let before = s.clone();
        for (key, value) in [
            ("particle.veloctiy", "1"),
            ("nosuch.key", "1"),
            ("particle.velocity.x", "1"),
            ("particle.velocity", "fast"),
            ("numerics.resolution", "12.5"),
            ("materials.X.densty", "1"),
            ("particle..velocity", "1"),
        ] {
            match s.set(key, value) {
                Err(Error::InvalidScene { field, .. }) => assert_eq!(field, key),
                other => panic!("{key}: {other:?}"),
            }
            assert_eq!(s, before, "{key} changed the scene");
        }
    }

    #[test]
    fn custom_materials_with_base_and_missing_keys() {
        // `[materials.NAME]` tables: a `base` plus overrides gives a usable material (custom
        // names shadow the library); without `base` a missing required key is an error naming
        // `materials.NAME.key`; a bad value names the key too.
        let text = r#"
            [particle]
            material = "hot-cu"
            [materials.hot-cu]
            base = "Cu-OFHC"
            jc_t_melt = 2000.0
            density = 9000.0
        "#;
        let s = Scene::from_toml_str(text).unwrap();
        let m = s.particle_material().unwrap();
        assert_eq!(m.name, "hot-cu");
        assert_eq!((m.jc.t_melt, m.density, m.jc.a), (2000.0, 9000.0, 90e6));
        // 1500 K is above copper's melt but below the custom one.
        let mut s2 = s.clone();
        s2.set("particle.temperature", "1500").unwrap();
        s2.validate().unwrap();

        let mut s3 = Scene::default_scene();
        s3.set("materials.bad.density", "1000").unwrap();
        assert_eq!(field_of(s3.validate()), "materials.bad.youngs_modulus");

        let mut s4 = Scene::default_scene();
        s4.set("materials.neg.base", "Ni").unwrap();
        s4.set("materials.neg.youngs_modulus", "-5").unwrap();
        assert_eq!(field_of(s4.validate()), "materials.neg.youngs_modulus");
    }

    #[test]
    fn toml_round_trip_is_exact() {
        // Writing a scene and reading it back gives the same scene (floats round-trip exactly,
        // optional keys and custom materials survive).
        let mut s = Scene::default_scene();
        s.set("particle.velocity", "612.345678901234").unwrap();
        s.set("substrate.depth", "1.23456789e-5").unwrap();
        s.set("particle.diameter", "2.2e-5").unwrap();
        s.set("contact.method", "penalty").unwrap();
        s.set("materials.my-ni.base", "Ni").unwrap();
        s.set("materials.my-ni.jc_c", "0.01").unwrap();
        s.set("particle.material", "my-ni").unwrap();
        let text = s.to_toml_string().unwrap();
        let back = Scene::from_toml_str(&text).unwrap();
        assert_eq!(back, s, "{text}");
        let d = Scene::default_scene();
        assert_eq!(
            Scene::from_toml_str(&d.to_toml_string().unwrap()).unwrap(),
            d
        );
    }

    #[test]
    fn particle_estimate_and_size_limit() {
        // Size estimate: sphere π/6·res³ plus the SPH block (w/dx)²(depth/dx), dx = d/res, with
        // the default block 2d × 2d × 1d; cylinder π/4·res³·L/d. Default scene (res 12):
        // 904.8 + 24·24·12 = 7816.8 → 7817. Resolution 200 with an SPH substrate is over the
        // 2e7 limit: TooLarge with a memory estimate.
        let s = Scene::default_scene();
        assert_eq!(s.substrate_size(), (40e-6, 20e-6));
        assert_eq!(s.estimate_particles(), 7817);
        let mut c = with("substrate.kind", "rigid");
        c.set("particle.shape", "cylinder").unwrap();
        c.set("particle.length", "100e-6").unwrap();
        c.set("numerics.resolution", "10").unwrap();
        // π/4 · 1000 · 5 = 3926.99
        assert_eq!(c.estimate_particles(), 3927);
        assert!(s
            .check_memory(Some(7817 * BYTES_PER_PARTICLE as u64))
            .is_ok());
        match s.check_memory(Some(1_000_000)) {
            Err(Error::TooLarge(m)) => assert!(m.contains("available"), "{m}"),
            other => panic!("{other:?}"),
        }
        assert!(s.check_memory(None).is_ok());
        // two impacts built at once: the second counts the first's claim (7817 particles,
        // 15.6 MB each, 25 MB free: either fits alone, both do not)
        let ledger = MemoryLedger::new();
        let free = Some(25_000_000);
        let first = ledger.claim(&s, free).unwrap();
        assert_eq!(ledger.pending(), 7817 * BYTES_PER_PARTICLE as u64);
        match ledger.claim(&s, free) {
            Err(Error::TooLarge(m)) => {
                assert!(
                    m.contains("being built") && m.contains("RAYON_NUM_THREADS"),
                    "{m}"
                )
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(ledger.pending(), 7817 * BYTES_PER_PARTICLE as u64);
        drop(first);
        assert_eq!(ledger.pending(), 0);
        let again = ledger.claim(&s, free).unwrap();
        // unknown free memory claims nothing
        let unknown = ledger.claim(&s, None).unwrap();
        assert_eq!(ledger.pending(), 7817 * BYTES_PER_PARTICLE as u64);
        drop((again, unknown));
        assert_eq!(ledger.pending(), 0);
        assert!(s.check_size(7817).is_ok());
        match s.check_size(1000) {
            Err(Error::TooLarge(m)) => assert!(m.contains("7817") && m.contains("MB"), "{m}"),
            other => panic!("{other:?}"),
        }
        let big = with("numerics.resolution", "200");
        match big.validate() {
            Err(Error::TooLarge(m)) => assert!(m.contains("GB"), "{m}"),
            other => panic!("{other:?}"),
        }
        let mut ok = big.clone();
        ok.set("substrate.kind", "rigid").unwrap();
        ok.validate().unwrap();
        // A size whose particle count overflows f64 is too large (it used to count as 0 and
        // pass, and the lattice loop then ran out of memory).
        for (key, value) in [("substrate.width", "1e148"), ("substrate.depth", "1e305")] {
            let huge = with(key, value);
            assert_eq!(huge.estimate_particles(), usize::MAX, "{key}");
            assert!(matches!(huge.validate(), Err(Error::TooLarge(_))), "{key}");
        }
        // Settings without effect are named (and only those).
        assert!(Scene::default_scene().inactive_settings().is_empty());
        let mut quiet = with("substrate.kind", "rigid");
        quiet.set("effects.adhesion", "false").unwrap();
        assert!(quiet.inactive_settings().is_empty());
        let mut loud = with("substrate.kind", "rigid");
        loud.set("substrate.width", "50e-6").unwrap();
        loud.set("contact.penalty_factor", "2").unwrap();
        loud.set("damage.model", "brittle").unwrap();
        let notes = loud.inactive_settings().join("\n");
        for key in [
            "effects.adhesion",
            "substrate.width",
            "contact.penalty_factor",
            "damage.model",
        ] {
            assert!(notes.contains(key), "{key} missing from:\n{notes}");
        }
        let mut more = with("substrate.kind", "rigid");
        for (k, v) in [
            ("substrate.material", "Ni"),
            ("substrate.temperature", "400"),
            ("substrate.absorbing", "false"),
            ("particle.length", "30e-6"),
            ("effects.adhesion", "false"),
            ("adhesion.stress", "1e8"),
        ] {
            more.set(k, v).unwrap();
        }
        let notes = more.inactive_settings().join("\n");
        for key in [
            "substrate.material",
            "substrate.temperature",
            "substrate.absorbing",
            "particle.length",
            "adhesion.*",
        ] {
            assert!(notes.contains(key), "{key} missing from:\n{notes}");
        }
        let no_energy = with("adhesion.energy", "0").inactive_settings().join("\n");
        assert!(no_energy.contains("adhesion.energy = 0"), "{no_energy}");
        let mut long = with("particle.shape", "cylinder");
        long.set("particle.length", "1e301").unwrap();
        assert!(matches!(long.validate(), Err(Error::TooLarge(_))));
    }

    /// A wrong type is told in the scene's terms, not Rust's (a review found "expected u32",
    /// "expected struct ParticleSpec" and, for a number given to a name-valued key, "invalid
    /// type: unit variant, expected string only"); `--set` lists the names.
    #[test]
    fn type_errors_speak_of_numbers_tables_and_names() {
        let file = |text: &str| match Scene::parse_toml_str(text) {
            Err(Error::Parse(m)) => m,
            other => panic!("{text}: {other:?}"),
        };
        let m = file("[numerics]\nresolution = -5\n");
        assert!(
            m.contains("expected a whole number ≥ 0") && !m.contains("u32"),
            "{m}"
        );
        let m = file("particle = 5\n");
        assert!(
            m.contains("expected a table") && !m.contains("ParticleSpec"),
            "{m}"
        );
        let m = file("[numerics]\ncfl = \"x\"\n");
        assert!(m.contains("expected a number") && !m.contains("f64"), "{m}");
        let m = file("[contact]\npinball_radius = 3\n");
        assert!(m.contains("in quotes"), "{m}");
        let set = |key: &str, value: &str| match Scene::default_scene().set(key, value) {
            Err(Error::InvalidScene { reason, .. }) => reason,
            other => panic!("{key}={value}: {other:?}"),
        };
        let m = set("contact.pinball_radius", "3");
        assert!(
            m.contains("`area`, `volume`, `ellipsoid`, `auto`, in quotes")
                && !m.contains("variant"),
            "{m}"
        );
        let m = set("contact.method", "true");
        assert!(m.contains("`lagrange` or `penalty`, in quotes"), "{m}");
        let m = set("numerics.resolution", "-5");
        assert!(m.contains("expected a whole number ≥ 0"), "{m}");
    }

    /// A too-large scene names what makes it large: a long cylinder on a rigid wall is told
    /// of its length, not of a substrate it does not have; a large block of the substrate.
    #[test]
    fn too_large_names_the_body_that_makes_it_large() {
        let too_large = |s: &Scene| match s.check_size(MAX_PARTICLES) {
            Err(Error::TooLarge(m)) => m,
            other => panic!("{other:?}"),
        };
        let mut bar = Scene::default_scene();
        for (k, v) in [
            ("particle.shape", "cylinder"),
            ("particle.length", "0.1"),
            ("particle.diameter", "1e-6"),
            ("substrate.kind", "rigid"),
            ("effects.adhesion", "false"),
        ] {
            bar.set(k, v).unwrap();
        }
        let m = too_large(&bar);
        assert!(
            m.contains("particle.length (now 0.1 m)") && !m.contains("substrate"),
            "{m}"
        );
        let mut block = Scene::default_scene();
        block.set("substrate.width", "5e-3").unwrap();
        let m = too_large(&block);
        assert!(
            m.contains("or the substrate size") && !m.contains("particle.length"),
            "{m}"
        );
    }

    /// A `[materials.NAME]` table with a library material's name replaces it: a warning says
    /// so (a review found density 100 for Cu-OFHC taken silently); another name is quiet.
    #[test]
    fn a_custom_material_shadowing_the_library_is_warned_of() {
        let warned = |name: &str| {
            let s = Scene::from_toml_str(&format!(
                "[materials.{name}]\nbase = \"Cu-OFHC\"\ndensity = 8000.0\n"
            ))
            .unwrap();
            s.warnings()
                .iter()
                .any(|w| w.starts_with(&format!("materials.{name}: replaces the library's")))
        };
        assert!(warned("Cu-OFHC"));
        assert!(!warned("MyCopper"));
    }
}
