//! The two passes of a TLSPH step (physics.md §1), both gathers: particle i writes only its own
//! slots, reading its neighbours. Serial and parallel runs take the same code path (rayon over
//! fixed chunks, partial sums combined in chunk order), so results are bit-identical for any
//! thread count.
//!
//! 1. [`stress_pass`]: deformation gradient F from the current positions, objective stress update
//!    (Hughes-Winget incremental rotation of the Jaumann rate), Johnson-Cook radial return,
//!    adiabatic heating, damage, Mie-Grüneisen pressure, first Piola-Kirchhoff stress.
//! 2. [`force_pass`]: internal forces f_i = Σ_j V_i V_j (P_i K_i⁻ᵀ + P_j K_j⁻ᵀ) g_ij (antisymmetric in
//!    i, j: linear momentum is conserved to round-off), hourglass control (Ganzenmüller 2015) and
//!    Monaghan artificial viscosity.
//!
//! The effect switches are const generics: a kernel compiled for `PLAST = false` contains no
//! plasticity code at all, so an effect the scene turns off costs nothing in the loop.

use super::lanes::{Scalar, F4, LANES};
use super::particles::round_cols;
use super::{Neighbors, Particles, M3, V3};
use crate::material::Material;
use crate::scene::DamageModel;
use rayon::prelude::*;

/// Admissible range of det F; a particle leaving it is eroded (LAMMPS MACHDYN deletes
/// particles outside [0.2, 2]; this solver keeps them as stress-free point masses).
pub const J_MIN: f64 = 0.2;
/// Upper end of the admissible det F range.
pub const J_MAX: f64 = 5.0;

/// Wave speed of the stable-step limit, m/s, for a particle of body `bp` at volume ratio
/// `det_f` (J, clamped at [`J_MIN`]); the step adds |v| to it. The larger of
/// - the body's longitudinal wave speed c0 (from E and ν) × max(1, 1/J), and
/// - the equation of state's tangent longitudinal speed, c² = J (J K0 k(η) + 4G/3)/ρ0 with
///   K0 = ρ0 c0,eos² and the Hugoniot's stiffening k = (1 + s η)/(1 − s η)³ in compression
///   (η = 1 − J; `MieGruneisen::stiffening`), 1 in tension.
///
/// For copper the second is 1.03 × c0 at J = 1 (the EOS's K0 139 GPa against E/(3(1 − 2ν)) =
/// 129 GPa), 1.11 × c0 at η = 0.06 (a 500 m/s impact's peak; c0/J is 1.064 × c0 there),
/// 1.27 × c0/J at η = 0.3: it sets the step wherever the material is compressed.
#[inline]
pub fn signal_speed(bp: &BodyParams, det_f: f64) -> f64 {
    let j = det_f.max(J_MIN);
    let geometric = bp.wave_speed * (1.0f64).max(1.0 / j);
    let k = bp.material.eos.stiffening(1.0 - j);
    let tangent = (j * (j * bp.eos_bulk * k + 4.0 / 3.0 * bp.shear) / bp.material.density).sqrt();
    geometric.max(tangent)
}

/// The lanes of the wide kernels' pair loop: AVX registers on x86-64 (the wide kernels run
/// only where the CPU has AVX2), arrays elsewhere.
#[cfg(target_arch = "x86_64")]
type WideLanes = super::lanes::Avx;
#[cfg(not(target_arch = "x86_64"))]
type WideLanes = Scalar;

/// Particles per parallel work item. Each chunk is a work item of its own
/// (`with_max_len(1)`), so an idle thread can take any chunk not yet started: at 256
/// particles, split by rayon's adaptive splitter, one of 2 threads finished its last chunk
/// 150–300 µs before the other per stress pass of 7824 particles (a pass ≈ 1.3 ms on 2
/// threads); at 64, one at a time, 20–40 µs, and the threads are busy 92–94 % of the stress
/// pass instead of 79–86 %, 97–98 % of the force pass (a throwaway probe timing every chunk,
/// not kept; the rest is mostly the other worker waking at the pass's start).
pub const CHUNK: usize = 64;

/// Per-body constants the passes need.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BodyParams {
    /// The material.
    pub material: Material,
    /// Shear modulus, Pa.
    pub shear: f64,
    /// Longitudinal wave speed, m/s.
    pub wave_speed: f64,
    /// The equation of state's bulk modulus at J = 1, ρ0 c0², Pa.
    pub eos_bulk: f64,
    /// Initial temperature, K (reference of the thermal energy in the equation of state).
    pub initial_temperature: f64,
}

impl BodyParams {
    /// Constants of `material` at `initial_temperature` (K).
    pub fn new(material: Material, initial_temperature: f64) -> Self {
        BodyParams {
            shear: material.shear_modulus(),
            wave_speed: material.wave_speed(),
            eos_bulk: material.eos.bulk_modulus(material.density),
            material,
            initial_temperature,
        }
    }

    /// Without the temperature state (`effects.thermal = false`) the temperature stays the
    /// initial one, so the Johnson-Cook softening 1 − T₀*^m is a constant of the body: folded
    /// into A and B once, the return map (compiled without its thermal term) costs nothing
    /// more, and a preheated body is as soft as its temperature makes it (a review found an
    /// 800 K and a 1300 K particle flowing like a 293 K one).
    pub fn soften_at_initial_temperature(&mut self) {
        let theta = self.material.jc.softening(self.initial_temperature);
        self.material.jc.a *= theta;
        self.material.jc.b *= theta;
    }
}

/// Numerical parameters of the passes.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
pub struct PassParams {
    /// Hourglass coefficient (dimensionless).
    pub hourglass: f64,
    /// Linear artificial-viscosity coefficient Q1.
    pub q1: f64,
    /// Quadratic artificial-viscosity coefficient Q2.
    pub q2: f64,
    /// Smoothing length for the viscosity, m.
    pub h: f64,
    /// Courant number.
    pub cfl: f64,
    /// Damage model (used only when damage is compiled in).
    pub damage_model: DamageModel,
    /// Viscous hourglass form on plastic pairs (`numerics.hourglass_plastic = "viscous"`).
    pub hourglass_viscous_plastic: bool,
    /// Floor of the stable step kept by selective mass scaling, s (0 = off).
    pub dt_floor: f64,
    /// Pinball radii from the surface's area stretch (true) or the node's volume (false).
    #[serde(default)]
    pub pinball_area: bool,
    /// The equation of state reads det F averaged over the reference kernel
    /// (`numerics.volumetric = "averaged"`; the stress pass's `j_avg`).
    #[serde(default)]
    pub volumetric_average: bool,
}

/// Sums of a stress pass.
#[derive(Clone, Debug, Default)]
pub struct StressSums {
    /// Stress work of this step Σ V0 ½(P_n + P_n+1) : (F_n+1 − F_n), J.
    pub stress_work: f64,
    /// Plastic work of this step, J.
    pub plastic_work: f64,
    /// First failing particle and why (non-finite F: a real numerical failure).
    pub failure: Option<(usize, &'static str)>,
    /// Particles to erode after this step, with the cause.
    pub erode: Vec<(usize, Erosion)>,
}

/// Why a particle was eroded (detached as a stress-free point mass).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Erosion {
    /// det F left [`J_MIN`, `J_MAX`] or F became singular.
    Distortion,
    /// The damage model reached failure (D = 1).
    Damage,
    /// Hydrostatic tension beyond the spall strength.
    Spall,
    /// Damaged and crushed beyond the range of the equation of state.
    Crushed,
    /// Alone it would have forced the time step below 1 % of the initial one.
    TimeStep,
    /// Left with too few intact bonds after a neighbour eroded.
    Cascade,
}

impl Erosion {
    /// All causes, in the order of [`Erosion::index`].
    pub const ALL: [Erosion; 6] = [
        Erosion::Distortion,
        Erosion::Damage,
        Erosion::Spall,
        Erosion::Crushed,
        Erosion::TimeStep,
        Erosion::Cascade,
    ];
    /// Position in [`Erosion::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Largest factor selective mass scaling applies to a particle's mass (a 2× longer step at
/// most): beyond it the step is left to fall, so that the scaling cannot silently replace
/// the particle's inertia.
pub const MAX_MASS_SCALE: f64 = 4.0;

/// What a pair leaves for its other particle in the force pass, in single precision: the
/// scratch between the pair loop and the summing loop is the pass's largest memory stream
/// (one slot per pair, written by one loop and read back by the next long after it left the
/// cache), and halving it is worth more than the digits it drops. The force is rounded once,
/// to a relative 6e-8 of a correction term (hourglass + viscosity), and both particles apply
/// the same rounded value with opposite signs, so linear momentum stays exact; the stretch
/// only picks the time step.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub struct PairSlot {
    /// Hourglass + viscous force of the pair on its owner (the other particle: the
    /// negative), N.
    pub force: [f32; 3],
    /// (r/r0)² of the pair (∞: the pair does not limit the step).
    pub stretch_sq: f32,
}

impl PairSlot {
    /// The layout `as_array` relies on, checked at compile time.
    const LAYOUT: () =
        assert!(std::mem::size_of::<PairSlot>() == 16 && std::mem::align_of::<PairSlot>() == 4);

    /// The slot as four values: force (N), then the squared stretch.
    #[inline(always)]
    fn as_array(&self) -> &[f32; 4] {
        #[allow(clippy::let_unit_value)]
        let () = Self::LAYOUT;
        // SAFETY: `repr(C)` of [f32; 3] then f32: 16 bytes, no padding, the alignment of f32
        // (LAYOUT).
        unsafe { &*(self as *const PairSlot as *const [f32; 4]) }
    }

    /// The slot of four values: force (N), then the squared stretch.
    #[inline(always)]
    fn from_array(a: [f32; 4]) -> PairSlot {
        PairSlot {
            force: [a[0], a[1], a[2]],
            stretch_sq: a[3],
        }
    }
}

impl Default for PairSlot {
    fn default() -> Self {
        PairSlot {
            force: [0.0; 3],
            stretch_sq: f32::INFINITY,
        }
    }
}

/// Sums of a force pass.
#[derive(Clone, Debug, Default)]
pub struct ForceSums {
    /// Power of this pass's hourglass forces with the mid-step velocities, Σ f_hg · v, W.
    pub hourglass_power: f64,
    /// The same for the previous pass's hourglass forces (the scalars the pass reads), W, split
    /// into Σ s_prev v_r and Σ s_prev |v_j − v_i|² (W/s; both negated like the power): the
    /// previous pair vector is x_j − x_i − Δt (v_j − v_i), so that power is the first minus Δt
    /// times the second ([`ForceSums::hourglass_work`]).
    pub hourglass_prev_power: (f64, f64),
    /// Power of the artificial-viscosity forces, W.
    pub viscous_power: f64,
    /// Stable time step for the next step, s: Courant number × dx × the smallest stretch r/r0
    /// over the particle's pairs (on the initial lattice, the smallest current pair distance
    /// in units of the reference one) over the signal
    /// speed c_L·max(1, 1/J) + |v|. In total-Lagrangian SPH the critical step shrinks with the
    /// current spacing, which in jetting zones falls far below the reference spacing.
    pub dt_limit: f64,
    /// The particle that sets `dt_limit`.
    pub dt_particle: usize,
    /// With mass scaling: the particles whose step would fall below the floor, with the mass
    /// (kg) that brings it back to the floor (their step counts as the floor in `dt_limit`).
    pub rescale: Vec<(u32, f64)>,
    /// The smallest pair stretch r/r0 of any particle not eroded (dimensionless; infinite
    /// without pairs): `numerics.reference_update` compares it with its threshold.
    pub least_stretch: f64,
}

impl ForceSums {
    /// Work of the hourglass forces over the step Δt that ended at this pass (J), by the
    /// trapezoid rule of the leapfrog: ½ (f_n + f_n+1) · v_n+½ Δt, the rule of the ledger's
    /// work of the other forces (`Ledger::other_work`; the viscous share, `viscous_power`, is
    /// still booked with this pass's forces alone). (This pass's power alone, f_n+1 · v_n+½ Δt, is first order:
    /// for a spring it over-counts ½ k |Δx|² a step, which summed to +7 / +21 / +43 % on the
    /// default scene's hourglass energy peak at resolution 12 and Courant numbers 0.15 / 0.45 / 0.9.)
    pub fn hourglass_work(&self, dt: f64) -> f64 {
        let (a, b) = self.hourglass_prev_power;
        0.5 * (self.hourglass_power + a - dt * b) * dt
    }
}

/// Raw pointer allowing disjoint writes from parallel chunks: chunk c writes only the slots of its
/// own index range, which is what makes this sound.
#[derive(Clone, Copy)]
struct Slots<T>(*mut T);
unsafe impl<T> Send for Slots<T> {}
unsafe impl<T> Sync for Slots<T> {}
impl<T> Slots<T> {
    fn new(v: &mut [T]) -> Self {
        Slots(v.as_mut_ptr())
    }
    fn opt(v: &mut Option<Vec<T>>) -> Self {
        match v {
            Some(v) => Slots(v.as_mut_ptr()),
            None => Slots(std::ptr::null_mut()),
        }
    }
    /// # Safety
    /// `i` in bounds and written by one chunk only.
    #[allow(clippy::mut_from_ref)]
    #[inline(always)]
    unsafe fn at(&self, i: usize) -> &mut T {
        &mut *self.0.add(i)
    }
}

/// `s[i]` without the bounds check, for the passes' pair loops (bounds checks on the half-dozen
/// neighbour arrays read per pair cost ≈ 10 % of a step).
///
/// # Safety
/// `i < s.len()`. The passes' precondition is a checked neighbour table
/// ([`Neighbors::check_table`]: every pair slot below the pair count, every neighbour index below
/// the particle count, every pair's kernel entry in the kernel table; [`crate::solver::Solver`]
/// checks it once), and the passes check that every
/// per-particle array read this way has the particle count.
#[inline(always)]
unsafe fn get<T: Copy>(s: &[T], i: usize) -> T {
    debug_assert!(i < s.len());
    // SAFETY: the caller's.
    unsafe { *s.get_unchecked(i) }
}

/// `&s[i]` without the bounds check, as [`get`].
///
/// # Safety
/// `i < s.len()` (as [`get`]).
#[inline(always)]
unsafe fn get_ref<T>(s: &[T], i: usize) -> &T {
    debug_assert!(i < s.len());
    // SAFETY: the caller's.
    unsafe { s.get_unchecked(i) }
}

/// Whether the passes run their AVX2 + FMA builds (`*_wide`): on x86-64 CPUs that have both
/// (detected at run time, so one binary runs everywhere), unless the environment variable
/// `COLDSPRAY_KERNELS=generic` asks for the baseline x86-64 build. Both builds do the same IEEE
/// operations in the same order — the wide one in AVX registers (`sph::lanes`), four pairs
/// or the three components of a vector at once, the baseline one lane by lane — and give
/// bit-identical results (test `wide_and_generic_kernels_agree_to_the_bit`); the wide one needs
/// ≈ 37 % fewer instructions per step.
pub fn wide_kernels() -> bool {
    static WIDE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *WIDE.get_or_init(|| {
        let asked = std::env::var_os("COLDSPRAY_KERNELS").is_none_or(|v| v != "generic");
        #[cfg(target_arch = "x86_64")]
        let has = is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
        #[cfg(not(target_arch = "x86_64"))]
        let has = false;
        asked && has
    })
}

/// Name of the kernel build the passes run (`bench` prints it).
pub fn kernel_build() -> &'static str {
    if wide_kernels() {
        "x86-64 AVX2+FMA"
    } else {
        "baseline"
    }
}

fn chunks(n: usize) -> impl IndexedParallelIterator<Item = std::ops::Range<usize>> {
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .with_max_len(1)
        .map(move |c| c * CHUNK..((c + 1) * CHUNK).min(n))
}

/// The Shepard average of `a` over each particle's reference kernel, into `out`:
/// out_i = (W(0) V0_i a_i + Σ_j W_ij V0_j a_j) / (W(0) V0_i + Σ_j W_ij V0_j), over the
/// attached pairs (`nb.w`, zero for a detached pair) of particles not eroded; an eroded
/// particle keeps its own value. `w_self` is W(0), 1/m³, of the kernel the lists were built
/// with. Applied once, it damps a lattice-scale odd–even pattern along a lattice axis to
/// ≈ 0.4 of its amplitude (the Wendland weights at 2.2 dx: 1 for the particle, 0.25 for each
/// face neighbour, 0.058 for each edge neighbour); twice, to ≈ 0.16, and a smooth field
/// is kept to second order in the spacing over the kernel's width. Gathers only: the result
/// does not depend on the thread count.
///
/// # Panics
/// If `a`, `out`, `vol0` or `eroded` is not of the particle count of `nb`.
pub fn kernel_average(
    nb: &Neighbors,
    vol0: &[f64],
    eroded: &[bool],
    w_self: f64,
    a: &[f64],
    out: &mut [f64],
) {
    let n = nb.start.len().saturating_sub(1);
    assert!(
        a.len() == n && out.len() == n && vol0.len() == n && eroded.len() == n,
        "kernel_average: arrays of {} / {} / {} / {} entries for {n} particles",
        a.len(),
        out.len(),
        vol0.len(),
        eroded.len()
    );
    out.par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, slots)| {
            for (k, o) in slots.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                if eroded[i] {
                    *o = a[i];
                    continue;
                }
                let mut num = w_self * vol0[i] * a[i];
                let mut den = w_self * vol0[i];
                for q in nb.range(i) {
                    let j = nb.index[q] as usize;
                    if eroded[j] {
                        continue;
                    }
                    let w = nb.w[q] * vol0[j];
                    num += w * a[j];
                    den += w;
                }
                *o = num / den;
            }
        });
}

/// Effects compiled into a pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Kernel {
    pub plasticity: bool,
    pub strain_rate: bool,
    pub thermal: bool,
    pub damage: bool,
}

/// Runs the stress pass with the kernel variant compiled for `k`'s effects. `j_avg`, when not
/// empty, is per particle the J the equation of state reads (`numerics.volumetric =
/// "averaged"`); empty, each particle's own.
///
/// # Safety
/// `nb.check_table(p.len())` holds: the pair loop indexes without bounds checks. (The
/// per-particle array lengths are checked here.)
#[allow(clippy::too_many_arguments)]
pub unsafe fn stress_pass(
    k: Kernel,
    p: &mut Particles,
    nb: &Neighbors,
    bodies: &[BodyParams],
    pp: &PassParams,
    radii: &mut [f64],
    j_avg: &[f64],
    dt: f64,
) -> StressSums {
    let n = p.len();
    let ref_ok = p.reference.as_ref().is_none_or(|r| r.check(n).is_ok());
    if !p.effects.matches(n, k.plasticity, k.thermal, k.damage)
        || !ref_ok
        || [
            p.x.len(),
            p.def_grad.len(),
            p.det_f.len(),
            p.dev_stress.len(),
            p.pressure.len(),
            p.pk1.len(),
            p.pk1_kinv_t.len(),
            radii.len(),
        ]
        .iter()
        .any(|&l| l != n)
        || !(j_avg.is_empty() || j_avg.len() == n)
    {
        return StressSums {
            failure: Some((
                0,
                "particle state arrays do not match the particle count or the scene's effects",
            )),
            ..Default::default()
        };
    }
    macro_rules! go {
        ($a:literal, $b:literal, $c:literal, $d:literal) => {
            stress_pass_impl::<$a, $b, $c, $d>(p, nb, bodies, pp, radii, j_avg, dt)
        };
    }
    match (
        k.plasticity,
        k.plasticity && k.strain_rate,
        k.thermal,
        k.damage,
    ) {
        (false, _, false, false) => go!(false, false, false, false),
        (false, _, false, true) => go!(false, false, false, true),
        (false, _, true, false) => go!(false, false, true, false),
        (false, _, true, true) => go!(false, false, true, true),
        (true, false, false, false) => go!(true, false, false, false),
        (true, false, false, true) => go!(true, false, false, true),
        (true, false, true, false) => go!(true, false, true, false),
        (true, false, true, true) => go!(true, false, true, true),
        (true, true, false, false) => go!(true, true, false, false),
        (true, true, false, true) => go!(true, true, false, true),
        (true, true, true, false) => go!(true, true, true, false),
        (true, true, true, true) => go!(true, true, true, true),
    }
}

#[inline(always)]
fn ddot(a: &M3, b: &M3) -> f64 {
    a.component_mul(b).sum()
}

/// What a chunk of the stress pass reads and writes (each chunk writes only its particles'
/// slots).
#[derive(Clone, Copy)]
struct StressCtx<'a> {
    dx: f64,
    x: &'a [V3],
    vol0: &'a [f64],
    body: &'a [u8],
    p_eroded: &'a [bool],
    f_s: Slots<M3>,
    j_s: Slots<f64>,
    s_s: Slots<M3>,
    pr_s: Slots<f64>,
    pk_s: Slots<M3>,
    b_s: Slots<super::particles::Cols32>,
    r_s: Slots<f64>,
    ep_s: Slots<f64>,
    er_s: Slots<f64>,
    t_s: Slots<f64>,
    d_s: Slots<f64>,
    /// The damage criteria's averaged pressure (read) and each particle's own pressure
    /// (written), with damage ([`super::particles::EffectState::damage_pressure`]).
    dp_s: Slots<f64>,
    pl_s: Slots<f64>,
    /// det F_ref and the reference's surface area stretch, once the reference is moved
    /// ([`super::particles::Reference`]).
    ref_j: Option<&'a [f64]>,
    ref_area: Option<&'a [f64]>,
    /// The total J averaged over the reference kernel, per particle, for the equation of
    /// state (`numerics.volumetric = "averaged"`); empty: each particle's own J.
    j_avg: &'a [f64],
    nb: &'a Neighbors,
    bodies: &'a [BodyParams],
    pp: &'a PassParams,
    dt: f64,
}

/// [`stress_chunk`] compiled for AVX2 + FMA (same arithmetic, bit-identical results: Rust
/// never contracts a · b + c into an FMA on its own).
///
/// # Safety
/// The CPU supports AVX2 and FMA ([`wide_kernels`]), and [`stress_chunk`]'s conditions.
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "avx2,fma"))]
unsafe fn stress_chunk_wide<
    const PLAST: bool,
    const RATE: bool,
    const THERM: bool,
    const DMG: bool,
>(
    ctx: &StressCtx,
    range: std::ops::Range<usize>,
) -> StressSums {
    // SAFETY: the caller's.
    unsafe { stress_chunk::<WideLanes, PLAST, RATE, THERM, DMG>(ctx, range) }
}

/// The stress pass over one chunk of particles.
///
/// # Safety
/// The stress pass's: a checked neighbour table, particle arrays of the particle count (checked
/// by [`stress_pass`]), the effect state of every effect compiled in; `range` is one chunk's,
/// and no other chunk runs over it at the same time (the slots of `ctx` are written for the
/// particles of `range` only).
#[inline(always)]
unsafe fn stress_chunk<
    T: F4,
    const PLAST: bool,
    const RATE: bool,
    const THERM: bool,
    const DMG: bool,
>(
    ctx: &StressCtx,
    range: std::ops::Range<usize>,
) -> StressSums {
    let StressCtx {
        dx,
        x,
        vol0,
        body,
        p_eroded,
        f_s,
        j_s,
        s_s,
        pr_s,
        pk_s,
        b_s,
        r_s,
        ep_s,
        er_s,
        t_s,
        d_s,
        dp_s,
        pl_s,
        ref_j,
        ref_area,
        j_avg,
        nb,
        bodies,
        pp,
        dt,
    } = *ctx;
    let eye = M3::identity();
    let mut out = StressSums::default();
    for i in range {
        let bp = &bodies[body[i] as usize];
        let mat = &bp.material;
        let xi = x[i];
        // Σ (x_j − x_i) ⊗ g_ij, one column per g component, the rows in the lanes of T
        let xi4 = T::load3(xi.as_ref());
        let mut cols = [T::splat(0.0); 3];
        for q in nb.range(i) {
            // SAFETY: q is a pair slot, j a particle and its kernel entry in the table (the
            // checked table by the precondition, the length of x above).
            let (xj, g) = unsafe {
                (
                    get(x, get(&nb.index, q) as usize),
                    get_ref(&nb.kernels, get(&nb.pair_kernel, q) as usize).grad,
                )
            };
            let d = T::load3(xj.as_ref()) - xi4;
            for c in 0..3 {
                cols[c] = cols[c] + d * T::splat(g[c] as f64);
            }
        }
        let cols = cols.map(T::to_array);
        let f_sum = M3::from_fn(|r, c| cols[c][r]);
        // as Neighbors::def_grad
        let f_new = f_sum * nb.kinv_t[i].transpose();
        // SAFETY: slot i belongs to this chunk only.
        let (f_old_ref, j_ref, s_ref, pr_ref, pk_ref, b_ref, r_ref) = unsafe {
            (
                f_s.at(i),
                j_s.at(i),
                s_s.at(i),
                pr_s.at(i),
                pk_s.at(i),
                b_s.at(i),
                r_s.at(i),
            )
        };
        if p_eroded[i] {
            continue;
        }
        let f_old = *f_old_ref;
        // J of F (since the reference) and the total J (since the initial configuration):
        // the equation of state, the admissible range and P = J σ F⁻ᵀ take the total
        // (`vol0` stays the initial volume)
        let j_inc = f_new.determinant();
        // SAFETY (get): i is a particle, the reference arrays are of the particle count
        // (checked by `stress_pass`).
        let j_det = match ref_j {
            Some(r) => j_inc * unsafe { get(r, i) },
            None => j_inc,
        };
        if !j_det.is_finite() {
            if out.failure.is_none() {
                out.failure = Some((i, "deformation gradient is not finite"));
            }
            continue;
        }
        let df = f_new - f_old;
        if !(J_MIN..=J_MAX).contains(&j_det) {
            // the first half of the step's work (the kick with Pₙ) stands; erosion zeroes
            // the second
            out.stress_work += vol0[i] * 0.5 * ddot(pk_ref, &df);
            out.erode.push((i, Erosion::Distortion));
            continue;
        }
        let f_mid = 0.5 * (f_new + f_old);
        let (Some(f_mid_inv), Some(f_inv)) = (f_mid.try_inverse(), f_new.try_inverse()) else {
            out.stress_work += vol0[i] * 0.5 * ddot(pk_ref, &df);
            out.erode.push((i, Erosion::Distortion));
            continue;
        };
        let l_dt = df * f_mid_inv;
        let d_dt = 0.5 * (l_dt + l_dt.transpose());
        let w_dt = 0.5 * (l_dt - l_dt.transpose());
        // Hughes-Winget: Q = (I − A)⁻¹ (I + A), A = ½WΔt skew, orthogonal; in closed
        // form (Cayley) Q = I + 2 (A + A²) / (1 + |a|²), a the axial vector of A.
        let a_skew = 0.5 * w_dt;
        let a_sq = a_skew[(2, 1)].powi(2) + a_skew[(0, 2)].powi(2) + a_skew[(1, 0)].powi(2);
        let q_rot = eye + (2.0 / (1.0 + a_sq)) * (a_skew + a_skew * a_skew);
        let tr = d_dt.trace();
        let dev_d = d_dt - eye * (tr / 3.0);
        let mut s = q_rot * *s_ref * q_rot.transpose() + 2.0 * bp.shear * dev_d;
        let rho = mat.density / j_det;
        let mut temp = bp.initial_temperature;
        if THERM {
            // SAFETY: the thermal state exists when THERM is compiled in.
            temp = unsafe { *t_s.at(i) };
            if !temp.is_finite() {
                if out.failure.is_none() {
                    out.failure = Some((i, "temperature is not finite"));
                }
                continue;
            }
        }
        let mut dep = 0.0;
        let mut ep_now = 0.0;
        if PLAST {
            // SAFETY: the plastic state exists when PLAST is compiled in.
            let (ep, rate) = unsafe { (ep_s.at(i), er_s.at(i)) };
            let q_trial = (1.5 * ddot(&s, &s)).sqrt();
            let rr = mat.jc.radial_return_warm::<RATE, THERM>(
                q_trial,
                bp.shear,
                *ep,
                dt,
                temp,
                *rate * dt,
            );
            *rate = if dt > 0.0 { rr.delta_eps_p / dt } else { 0.0 };
            if rr.delta_eps_p > 0.0 {
                s *= rr.flow_stress / q_trial;
                *ep += rr.delta_eps_p;
                dep = rr.delta_eps_p;
                // J/m³ (current volume): the work of the stress the particle carries, the
                // effective one scaled by its damage 1 − D (at most what it can do: a damaged
                // particle does not heat by the undamaged flow stress)
                let keep = if DMG {
                    // SAFETY: the damage state exists when DMG is compiled in.
                    (1.0 - unsafe { *d_s.at(i) }).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                let w_p = keep * rr.flow_stress * rr.delta_eps_p;
                out.plastic_work += w_p * j_det * vol0[i];
                if THERM {
                    temp += mat.taylor_quinney * w_p / (rho * mat.specific_heat);
                    // SAFETY: as above.
                    unsafe { *t_s.at(i) = temp };
                }
            }
            ep_now = *ep;
        }
        let e_th = if THERM {
            mat.density * mat.specific_heat * (temp - bp.initial_temperature)
        } else {
            0.0
        };
        let j_eos = if j_avg.is_empty() {
            j_det
        } else {
            // SAFETY: i is a particle; `stress_pass` checked the length.
            unsafe { get(j_avg, i) }
        };
        let mut pres = mat.eos.pressure(mat.density, j_eos, e_th);
        let mut s_eff = s;
        if DMG {
            // SAFETY: the damage state exists when DMG is compiled in.
            let d = unsafe { d_s.at(i) };
            // the criteria read the averaged pressure of the previous pass (one step behind:
            // Δt is a few ps against the nanoseconds of a damage process); this pass's own
            // pressure is the next average's input
            // SAFETY: as above (both arrays exist with damage; slot i is this chunk's).
            let p_damage = unsafe {
                *pl_s.at(i) = pres;
                *dp_s.at(i)
            };
            let q = (1.5 * ddot(&s, &s)).sqrt();
            // without the temperature state T is the initial temperature: the D5 term sees it
            // (the flow stress has no temperature term then: docs on `effects.thermal`)
            let t_star = mat.jc.homologous_temperature(temp);
            *d = update_damage(
                *d,
                pp.damage_model,
                mat,
                DamageInput {
                    q,
                    pressure: p_damage,
                    eps_p: ep_now,
                    delta_eps_p: dep,
                    // without the strain-rate term in the flow stress none in the damage
                    // either (ε̇* = 1: ln 1 = 0, the D4 factor is 1)
                    rate_star: if !RATE {
                        1.0
                    } else if dt > 0.0 {
                        dep / dt / mat.jc.eps_dot0
                    } else {
                        0.0
                    },
                    t_star,
                    dev: &s,
                    dx,
                },
            );
            let mut cause = Erosion::Damage;
            if *d > 0.0 && j_det < 1.0 - mat.eos.compression_cap() {
                // a damaged particle crushed beyond the range of its equation of state
                // (the Hugoniot is only extrapolated there) has failed
                *d = 1.0;
                cause = Erosion::Crushed;
            }
            if -p_damage > mat.brittle.tensile_strength {
                // spall: hydrostatic tension beyond the tensile strength fails the
                // particle whatever the damage model (plastic-strain driven models
                // would never fail a purely dilated particle)
                *d = 1.0;
                cause = Erosion::Spall;
            }
            if *d >= 1.0 {
                // Failed (D = 1): the particle's bonds break. Work of this step with
                // P_n+1 = 0 (trapezoid, as the kick uses), then erosion detaches it.
                out.stress_work += vol0[i] * 0.5 * ddot(pk_ref, &df);
                *f_old_ref = f_new;
                *j_ref = j_det;
                out.erode.push((i, cause));
                continue;
            }
            let keep = 1.0 - *d;
            s_eff = s * keep;
            if pres < 0.0 {
                pres *= keep;
            }
        }
        *s_ref = s;
        *pr_ref = pres;
        let sigma = s_eff - eye * pres;
        let pk1 = j_det * sigma * f_inv.transpose();
        out.stress_work += vol0[i] * 0.5 * ddot(&(*pk_ref + pk1), &df);
        *pk_ref = pk1;
        *b_ref = round_cols(&(pk1 * nb.kinv_t[i]));
        *f_old_ref = f_new;
        *j_ref = j_det;
        if nb.surface[i] {
            // only surface nodes carry pinballs (the contact node sets are drawn from
            // them): the cube root is not spent on the interior
            let nrm = nb.normal[i];
            *r_ref = if pp.pinball_area && nrm.norm_squared() > 0.5 {
                // the patch's area stretch (Nanson): da/dA = J |F⁻ᵀ N| (times the
                // reference's own, once it is moved)
                let a0 = match ref_area {
                    // SAFETY: as for ref_j.
                    Some(a) => unsafe { get(a, i) },
                    None => 1.0,
                };
                0.5 * dx * (a0 * j_inc * (f_inv.transpose() * nrm).norm()).sqrt()
            } else {
                0.5 * dx * j_det.cbrt()
            };
        }
    }
    out
}

fn stress_pass_impl<const PLAST: bool, const RATE: bool, const THERM: bool, const DMG: bool>(
    p: &mut Particles,
    nb: &Neighbors,
    bodies: &[BodyParams],
    pp: &PassParams,
    radii: &mut [f64],
    j_avg: &'_ [f64],
    dt: f64,
) -> StressSums {
    let n = p.len();
    let ctx = StressCtx {
        j_avg,
        dx: p.spacing,
        x: &p.x,
        vol0: &p.vol0,
        body: &p.body,
        p_eroded: &p.eroded,
        f_s: Slots::new(&mut p.def_grad),
        j_s: Slots::new(&mut p.det_f),
        s_s: Slots::new(&mut p.dev_stress),
        pr_s: Slots::new(&mut p.pressure),
        pk_s: Slots::new(&mut p.pk1),
        b_s: Slots::new(&mut p.pk1_kinv_t),
        r_s: Slots::new(radii),
        ep_s: Slots::opt(&mut p.effects.plastic_strain),
        er_s: Slots::opt(&mut p.effects.plastic_rate),
        t_s: Slots::opt(&mut p.effects.temperature),
        d_s: Slots::opt(&mut p.effects.damage),
        dp_s: Slots::opt(&mut p.effects.damage_pressure),
        pl_s: Slots::opt(&mut p.effects.local_pressure),
        ref_j: p.reference.as_ref().map(|r| &r.det_f[..]),
        ref_area: p.reference.as_ref().map(|r| &r.area[..]),
        nb,
        bodies,
        pp,
        dt,
    };
    let wide = wide_kernels();
    let parts: Vec<StressSums> = chunks(n)
        .map(|range| {
            if wide {
                // SAFETY: the CPU has the features (`wide_kernels`); the chunk's own
                // preconditions are the pass's.
                unsafe { stress_chunk_wide::<PLAST, RATE, THERM, DMG>(&ctx, range) }
            } else {
                // SAFETY: the pass's preconditions; the chunks' ranges are disjoint.
                unsafe { stress_chunk::<Scalar, PLAST, RATE, THERM, DMG>(&ctx, range) }
            }
        })
        .collect();
    let mut total = StressSums::default();
    for s in parts {
        total.stress_work += s.stress_work;
        total.plastic_work += s.plastic_work;
        if total.failure.is_none() {
            total.failure = s.failure;
        }
        total.erode.extend(s.erode);
    }
    total
}

/// What the damage models read of a particle's state.
struct DamageInput<'a> {
    /// Von Mises stress (effective), Pa.
    q: f64,
    /// Pressure, Pa (compression positive).
    pressure: f64,
    /// Accumulated plastic strain.
    eps_p: f64,
    /// Plastic strain increment of this step.
    delta_eps_p: f64,
    /// Plastic strain rate over the JC reference rate.
    rate_star: f64,
    /// Homologous temperature.
    t_star: f64,
    /// Deviatoric Cauchy stress of the undamaged material (after the return map), Pa.
    dev: &'a M3,
    /// Lattice spacing (crack-band width), m.
    dx: f64,
}

/// Stress triaxiality of a state without shear (q = 0) at `pressure` (Pa, compression
/// positive): ∓∞ (as the clamp of the failure strain's law reads it), 0 with no pressure.
#[inline]
fn triaxiality_without_shear(pressure: f64) -> f64 {
    if pressure > 0.0 {
        f64::NEG_INFINITY
    } else if pressure < 0.0 {
        f64::INFINITY
    } else {
        0.0
    }
}

/// Damage after this step (it never decreases; 1 = failed: the particle is then eroded).
#[inline]
fn update_damage(d: f64, model: DamageModel, mat: &Material, s: DamageInput) -> f64 {
    let next = match model {
        DamageModel::JohnsonCook => {
            if s.delta_eps_p > 0.0 {
                // triaxiality σ* = σ_mean/σ_eq with tension positive; a hydrostatic state
                // (q = 0, e.g. at the melting point) is σ* = ±∞, clamped by the law
                let triax = if s.q > 0.0 {
                    -s.pressure / s.q
                } else {
                    triaxiality_without_shear(s.pressure)
                };
                d + mat
                    .jc_damage
                    .increment(s.delta_eps_p, triax, s.rate_star, s.t_star)
            } else {
                d
            }
        }
        DamageModel::Lemaitre => {
            let next = if s.delta_eps_p > 0.0 {
                d + mat.lemaitre.increment(
                    mat.youngs_modulus,
                    mat.poisson_ratio,
                    s.q,
                    -s.pressure,
                    s.eps_p,
                    s.delta_eps_p,
                    d,
                )
            } else {
                d
            };
            // crack initiation at D_c: the material point has failed
            if mat.lemaitre.has_failed(next) {
                1.0
            } else {
                next
            }
        }
        DamageModel::Brittle => {
            // Rankine: the largest principal value σ̄1 of the undamaged Cauchy stress drives
            // the crack band through the equivalent strain ε̃ = ⟨σ̄1⟩/E. A strain measure
            // would crack a particle that flows plastically under compression (its lateral
            // strain is large while every principal stress is compressive).
            let sigma = s.dev - M3::identity() * s.pressure;
            let sigma_1 = sigma.symmetric_eigenvalues().max();
            let equivalent = sigma_1.max(0.0) / mat.youngs_modulus;
            d.max(mat.brittle.damage(equivalent, mat.youngs_modulus, s.dx))
        }
    };
    if next.is_finite() {
        next.clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// Runs the force pass: writes internal (stress) forces into `f_int` and hourglass + viscous
/// forces into `f_other` (N). `pair_f` is scratch (one slot per pair, resized here). `hg`
/// holds the hourglass force scalar s of each pair slot (N/m: the force on the owner is
/// s (x_j − x_i)): the previous pass's on entry (read for the trapezoid rule of
/// [`ForceSums::hourglass_work`]; of the wrong length it is reset to zeros, no forces), this
/// pass's on return.
///
/// # Safety
/// `nb.check_table(p.len())` holds: the pair loops index without bounds checks and write the
/// pair slots through raw pointers. (The per-particle array lengths are checked here.)
#[allow(clippy::too_many_arguments)]
pub unsafe fn force_pass(
    k: Kernel,
    p: &Particles,
    nb: &Neighbors,
    bodies: &[BodyParams],
    pp: &PassParams,
    f_int: &mut [V3],
    f_other: &mut [V3],
    pair_f: &mut Vec<PairSlot>,
    hg: &mut Vec<f32>,
    damp: &mut Vec<f32>,
) -> ForceSums {
    let a = (p, nb, bodies, pp);
    let s = (pair_f, hg, damp);
    match (k.plasticity, k.damage) {
        (false, false) => force_pass_impl::<false, false>(a, f_int, f_other, s),
        (false, true) => force_pass_impl::<false, true>(a, f_int, f_other, s),
        (true, false) => force_pass_impl::<true, false>(a, f_int, f_other, s),
        (true, true) => force_pass_impl::<true, true>(a, f_int, f_other, s),
    }
}

/// What a chunk of the force pass's first loop reads and writes.
#[derive(Clone, Copy)]
struct ForceCtx<'a> {
    p: &'a Particles,
    nb: &'a Neighbors,
    bodies: &'a [BodyParams],
    pp: &'a PassParams,
    fi_s: Slots<V3>,
    pf_s: Slots<PairSlot>,
    /// The hourglass scalars per pair slot: the previous pass's, replaced by this pass's.
    hg_s: Slots<f32>,
    /// The viscous hourglass form's damping coefficient per owned pair slot (kg/s), for the
    /// step limit; null when the form is off (no array).
    damp_s: Slots<f32>,
}

/// [`force_chunk`] compiled for AVX2 + FMA (bit-identical results, see [`wide_kernels`]).
///
/// # Safety
/// The CPU supports AVX2 and FMA, and [`force_chunk`]'s conditions.
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "avx2,fma"))]
unsafe fn force_chunk_wide<const PLAST: bool, const DMG: bool>(
    ctx: &ForceCtx,
    range: std::ops::Range<usize>,
) -> ForceSums {
    // SAFETY: the caller's.
    unsafe { force_chunk::<WideLanes, PLAST, DMG>(ctx, range) }
}

/// The force pass's first loop over one chunk of particles: their internal forces and the
/// pair terms of the pairs they own.
///
/// # Safety
/// The force pass's: a checked neighbour table and particle arrays of the particle count;
/// `range` is one chunk's, and no other chunk runs over it at the same time.
#[inline(always)]
unsafe fn force_chunk<T: F4, const PLAST: bool, const DMG: bool>(
    ctx: &ForceCtx,
    range: std::ops::Range<usize>,
) -> ForceSums {
    let ForceCtx {
        p,
        nb,
        bodies,
        pp,
        fi_s,
        pf_s,
        hg_s,
        damp_s,
    } = *ctx;
    let dmg = p.effects.damage.as_deref();
    // the owner's plastic strain is read by the viscous hourglass form only
    let eps_p = p
        .effects
        .plastic_strain
        .as_deref()
        .filter(|_| viscous_form::<PLAST>(p, pp));
    let h = pp.h;
    let h2 = 0.01 * h * h;
    let mut out = ForceSums::default();
    for i in range {
        let list = nb.range(i);
        // acc = (P_i K_i⁻ᵀ) Σ_j g_ij + Σ_j (P_j K_j⁻ᵀ) g_ij (g_ij = V0_j ∇W_ij), the rows in
        // the lanes of T, both terms with the same single-precision P K⁻ᵀ
        // (`Particles::pk1_kinv_t`), so the pair sums cancel to round-off as in double
        // precision (uniform volumes: V0_i g_ij = −V0_j g_ji)
        let ai = &p.pk1_kinv_t[i];
        let si = nb.sum_grad[i];
        let mut acc = T::widen4(&ai[0]) * T::splat(si[0])
            + T::widen4(&ai[1]) * T::splat(si[1])
            + T::widen4(&ai[2]) * T::splat(si[2]);
        for q in list.clone() {
            // a detached pair has a zero gradient: nothing to skip
            // SAFETY: q is a pair slot, its index a particle and its kernel entry in the
            // table (the checked table: the precondition; the array lengths are checked above).
            let (a, g) = unsafe {
                (
                    get_ref(&p.pk1_kinv_t, get(&nb.index, q) as usize),
                    get_ref(&nb.kernels, get(&nb.pair_kernel, q) as usize).grad,
                )
            };
            let ag = T::widen4(&a[0]) * T::splat(g[0] as f64)
                + T::widen4(&a[1]) * T::splat(g[1] as f64)
                + T::widen4(&a[2]) * T::splat(g[2] as f64);
            acc = acc + ag;
        }
        let acc = acc.to_array();
        let acc = V3::new(acc[0], acc[1], acc[2]);
        // SAFETY: slot i belongs to this chunk only.
        unsafe { *fi_s.at(i) = p.vol0[i] * acc };
        let own = nb.owned_start(i);
        if own == list.end {
            continue;
        }
        let bp = &bodies[p.body[i] as usize];
        let rho0 = bp.material.density;
        let c0 = bp.wave_speed;
        let owner = PairOwner {
            xi: p.x[i],
            vi: p.v[i],
            x0i: p.x0[i],
            fi: p.def_grad[i],
            mi: p.mass[i],
            di: if DMG { dmg.map_or(0.0, |d| d[i]) } else { 0.0 },
            eps_i: if PLAST {
                eps_p.map_or(0.0, |e| e[i])
            } else {
                0.0
            },
            hg_i: pp.hourglass * bp.material.youngs_modulus * p.vol0[i],
            inv_rho0: 1.0 / rho0,
            c0,
            q1c0: pp.q1 * c0,
            h,
            h2,
            near_sq: 1e-18 * p.spacing * p.spacing,
        };
        for q in (own..list.end).step_by(LANES) {
            let count = (list.end - q).min(LANES);
            // SAFETY: the pairs q..q + count are i's owned pairs (the caller's).
            unsafe {
                pair_block::<T, PLAST, DMG>(
                    p,
                    nb,
                    pp,
                    &owner,
                    q,
                    count,
                    (pf_s, hg_s, damp_s),
                    &mut out,
                )
            };
        }
    }
    out
}

/// What the pair terms read of the owner particle i.
struct PairOwner {
    /// Position, m.
    xi: V3,
    /// Velocity, m/s.
    vi: V3,
    /// Reference position, m.
    x0i: V3,
    /// Deformation gradient.
    fi: M3,
    /// Mass, kg.
    mi: f64,
    /// Damage (0 without the effect).
    di: f64,
    /// Plastic strain (0 without the effect).
    eps_i: f64,
    /// Hourglass stiffness scale: coefficient × Young's modulus × V0_i, N·m.
    hg_i: f64,
    /// 1 / ρ0, m³/kg.
    inv_rho0: f64,
    /// Wave speed, m/s.
    c0: f64,
    /// Q1 × c0, m/s.
    q1c0: f64,
    /// Smoothing length, m.
    h: f64,
    /// 0.01 h², m².
    h2: f64,
    /// Squared distance below which a pair has no direction (coincident particles), m².
    near_sq: f64,
}

/// The hourglass and viscous terms of `count` (1 to 4) owned pairs `q0..q0 + count` of one
/// particle, evaluated together in the lanes of `T`, written to their (owner) slots; their
/// powers are added to `out` in pair order. Lanes past `count` repeat pair `q0` and are
/// dropped, so every pair gets the same arithmetic wherever it sits in the list.
///
/// Hourglass (Ganzenmüller, CMAME 2015): the error γ = ½(F_i + F_j)(X_j − X_i) − (x_j − x_i)
/// of the pair vector against the mean of the two particles' affine maps, penalised along the
/// pair — an elastic stiffness, or on plastic pairs with `hourglass_viscous_plastic` a damping
/// of the relative motion that grows the error, in proportion to the error (≥ 5 %). Monaghan
/// artificial viscosity on approaching pairs. Damage degrades the hourglass term on pairs
/// longer than the affine map (elastic form) or separating (viscous form) only, as the
/// stress: compression kept. A pair detached by erosion, or of coincident particles (no
/// direction, only after failure), gets no force and no step limit; a fully damaged one no
/// step limit. Every lane computes every term and keeps what its pair needs (selects, not
/// branches).
///
/// # Safety
/// `q0..q0 + count` are owned pair slots of the checked neighbour table, written by this
/// chunk only, and the particle arrays have the particle count (the force pass's
/// conditions); `1 <= count <= LANES`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn pair_block<T: F4, const PLAST: bool, const DMG: bool>(
    p: &Particles,
    nb: &Neighbors,
    pp: &PassParams,
    o: &PairOwner,
    q0: usize,
    count: usize,
    (pf_s, hg_s, damp_s): (Slots<PairSlot>, Slots<f32>, Slots<f32>),
    out: &mut ForceSums,
) {
    debug_assert!((1..=LANES).contains(&count));
    let dmg = p.effects.damage.as_deref();
    let eps_p = p.effects.plastic_strain.as_deref();
    let viscous_form = viscous_form::<PLAST>(p, pp);
    let hg_on = hourglass_on(pp);
    let q = |l: usize| if l < count { q0 + l } else { q0 };
    // SAFETY (all gathers): q(l) is a pair slot, its index a particle and its kernel entry in
    // the table (the caller's: the checked table).
    let jl: [usize; LANES] = std::array::from_fn(|l| unsafe { get(&nb.index, q(l)) } as usize);
    let coef: [[f32; 3]; LANES] = std::array::from_fn(|l| unsafe {
        get_ref(&nb.kernels, get(&nb.pair_kernel, q(l)) as usize).coef
    });
    let xj: [V3; LANES] = std::array::from_fn(|l| unsafe { get(&p.x, jl[l]) });
    let vj: [V3; LANES] = std::array::from_fn(|l| unsafe { get(&p.v, jl[l]) });
    let w = T::new(|l| coef[l][0] as f64);
    let dw = T::new(|l| coef[l][1] as f64);
    let inv_r0sq = T::new(|l| coef[l][2] as f64);
    let dxc: [T; 3] = std::array::from_fn(|k| T::new(|l| xj[l][k]) - T::splat(o.xi[k]));
    let dv: [T; 3] = std::array::from_fn(|k| T::new(|l| vj[l][k]) - T::splat(o.vi[k]));
    let mj = T::new(|l| unsafe { get(&p.mass, jl[l]) });
    let dj: [f64; LANES] = if DMG {
        std::array::from_fn(|l| dmg.map_or(0.0, |d| unsafe { get(d, jl[l]) }))
    } else {
        [0.0; LANES]
    };
    let dot = |a: &[T; 3], b: &[T; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let r_sq = dot(&dxc, &dxc);
    let inv_r = T::splat(1.0) / r_sq.sqrt();
    let vr = dot(&dv, &dxc);
    // h v_r / (r² + 0.01 h²), shared by the viscous forms (one division; used only on
    // approaching pairs and by the viscous hourglass form)
    let mu = T::splat(o.h) * vr / (r_sq + T::splat(o.h2));
    let zero = T::splat(0.0);
    let one = T::splat(1.0);
    let scale_dmg = if DMG {
        T::splat(1.0 - o.di) * (one - T::new(|l| dj[l]))
    } else {
        one
    };
    // A pair detached by erosion (W = 0) or of coincident particles has no force and no
    // step limit; a fully damaged one no step limit.
    // (as `!(w == 0 || r² <= near²)`: W ≥ 0, and a NaN distance keeps its NaN force)
    let live = |x: T, dead: T| {
        T::select_gt(
            w,
            zero,
            T::select_le(r_sq, T::splat(o.near_sq), dead, x),
            dead,
        )
    };
    // hourglass control (none at coefficient 0: no F_j gathered, no error computed and no
    // scalars kept, `hourglass_on`)
    let s_hg = if hg_on {
        let x0j: [V3; LANES] = std::array::from_fn(|l| unsafe { get(&p.x0, jl[l]) });
        let dx0: [T; 3] = std::array::from_fn(|k| T::new(|l| x0j[l][k]) - T::splat(o.x0i[k]));
        let vol0j = T::new(|l| unsafe { get(&p.vol0, jl[l]) });
        // ½(F_i + F_j), column-major: entry (r, c) at r + 3c
        let fm: [T; 9] = std::array::from_fn(|k| {
            T::splat(0.5) * (T::splat(o.fi[k]) + T::new(|l| unsafe { get(&p.def_grad, jl[l]) }[k]))
        });
        // γ = ½(F_i + F_j) dx0 − dx
        let gamma: [T; 3] = std::array::from_fn(|r| {
            fm[r] * dx0[0] + fm[r + 3] * dx0[1] + fm[r + 6] * dx0[2] - dxc[r]
        });
        // γ · dx: the error projected on the pair
        let delta = dot(&gamma, &dxc);
        // hourglass, elastic form: the factor of dx in the pair force
        let sd = T::select_gt(delta, zero, one, scale_dmg);
        let khg = sd * T::splat(o.hg_i) * vol0j * w * inv_r0sq;
        let elastic = -(khg * delta * inv_r * inv_r);
        if viscous_form {
            let e_max = T::new(|l| o.eps_i.max(eps_p.map_or(0.0, |e| unsafe { get(e, jl[l]) })));
            let err = (dot(&gamma, &gamma) * inv_r0sq).sqrt().max(T::splat(0.05));
            let mag = T::splat(pp.hourglass) * err * T::splat(o.c0) * mu * T::splat(o.inv_rho0);
            let sd = T::select_lt(vr, zero, one, scale_dmg);
            let viscous = sd * T::splat(o.mi) * mj * mag * (-dw) * inv_r;
            let viscous = T::select_lt(vr * delta, zero, viscous, zero);
            // The damper's coefficient for the step limit (`step_chunk` sums it per particle):
            // η = ∂f/∂v_n along the pair (kg/s, v_n = v_r / r) where it acts in this pass (as the
            // stretch, the step reads the last pass), undamaged:
            // m_i m_j α err c0 h (−W') r / (ρ0 (r² + 0.01 h²)).
            let eta = T::splat(o.mi * pp.hourglass * o.c0 * o.h * o.inv_rho0)
                * mj
                * err
                * (-dw)
                * (r_sq * inv_r)
                / (r_sq + T::splat(o.h2));
            let eta = T::select_lt(vr * delta, zero, eta, zero);
            let eta = T::select_gt(e_max, T::splat(HG_PLASTIC_STRAIN), eta, zero);
            let eta = live(eta, zero).to_array();
            for (l, &e) in eta.iter().enumerate().take(count) {
                // SAFETY: the owner slot q0 + l is this chunk's (as the pair slot below); the
                // array has one entry per slot when the form is on (the pass sizes it).
                unsafe { *damp_s.at(q0 + l) = e as f32 };
            }
            T::select_gt(e_max, T::splat(HG_PLASTIC_STRAIN), viscous, elastic)
        } else {
            elastic
        }
    } else {
        zero
    };
    // Monaghan viscosity on approaching pairs: the factor of dx
    let pi = (T::splat(-o.q1c0) * mu + T::splat(pp.q2) * mu * mu) * T::splat(o.inv_rho0);
    let s_v = -(T::splat(o.mi) * mj * pi * (-dw) * inv_r);
    let s_v = T::select_lt(vr, zero, s_v, zero);
    // powers of the pair: f_ij · v_i + f_ji · v_j = f_ij · (v_i − v_j) = s v_r
    let p_hg = live(s_hg * vr, zero).to_array();
    let s_hg = live(s_hg, zero);
    // the previous pass's hourglass force of the pair, for the trapezoid rule
    // SAFETY: q(l) is a pair slot and the scalars have one entry per slot (the pass checks);
    // the owner slots q0.. are read and written by this chunk only (the caller's).
    let s_prev = if hg_on {
        T::new(|l| unsafe { *hg_s.at(q(l)) } as f64)
    } else {
        zero
    };
    let p_prev = (s_prev * vr).to_array();
    let p_prev_dv = (s_prev * dot(&dv, &dv)).to_array();
    let s_next = s_hg.to_array();
    let p_v = live(s_v * vr, zero).to_array();
    let s = s_hg + s_v;
    let inf = T::splat(f64::INFINITY);
    let stretch_sq = if DMG {
        let broken = T::new(|l| {
            if o.di >= 1.0 || dj[l] >= 1.0 {
                1.0
            } else {
                0.0
            }
        });
        T::select_gt(broken, zero, inf, r_sq * inv_r0sq)
    } else {
        r_sq * inv_r0sq
    };
    let slots = T::round4(
        live(s * dxc[0], zero),
        live(s * dxc[1], zero),
        live(s * dxc[2], zero),
        live(stretch_sq, inf),
    );
    for l in 0..count {
        out.hourglass_power -= p_hg[l];
        out.hourglass_prev_power.0 -= p_prev[l];
        out.hourglass_prev_power.1 -= p_prev_dv[l];
        out.viscous_power -= p_v[l];
        if hg_on {
            // SAFETY: as for the pair slot below (the scalars exist with the control).
            unsafe { *hg_s.at(q0 + l) = s_next[l] as f32 };
        }
        // SAFETY: the owner slot of pair (i, j), i < j, is written by i's chunk only (the
        // caller's).
        unsafe { *pf_s.at(q0 + l) = PairSlot::from_array(slots[l]) };
    }
}

/// A chunk's smallest step and its particle, the mass-scaling requests and the smallest
/// squared pair stretch of its (not eroded) particles.
type ChunkStep = ((f64, usize), Vec<(u32, f64)>, f32);

/// [`step_chunk`] compiled for AVX2 + FMA (bit-identical results, see [`wide_kernels`]).
///
/// # Safety
/// The CPU supports AVX2 and FMA.
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "avx2,fma"))]
unsafe fn step_chunk_wide(
    p: &Particles,
    nb: &Neighbors,
    bodies: &[BodyParams],
    pp: &PassParams,
    slots: (&[PairSlot], &[f32]),
    c: usize,
    out: &mut [V3],
) -> ChunkStep {
    step_chunk::<WideLanes>(p, nb, bodies, pp, slots, c, out)
}

/// The force pass's second loop over chunk `c` of the particles: the sum of each particle's
/// pair slots into `out`, the smallest stable step of the chunk and, with mass scaling, the
/// masses to raise.
///
/// The step is the Courant limit `cfl · dx · λ / (c + |v|)` over the smallest pair stretch λ,
/// with c the speed √(c_wave² + c_hg²) that adds the elastic hourglass springs' stiffness to
/// the wave speed (below; without it the default coefficient 3 lost the energy balance at
/// Courant number 1, test `hourglass_springs_at_any_coefficient_are_stable_at_courant_number_1`).
/// With the viscous hourglass form (`damp` not empty: each pair's damper coefficient η, kg/s,
/// where the damper acts) the particle's damping rate ζ = Σ_j η_ij / m_i (1/s) enters as a
/// third speed, `dx λ ζ`: where damping dominates, the step is `cfl / ζ`. Central differences
/// damp the lattice-scale mode (neighbours moving against each other, ζ_mode ≈ ζ_i + ζ_j ≈ 2ζ)
/// stably only for Δt ζ_mode ≤ 2, i.e. Δt ≤ 1/ζ; with the sum of the two speeds the
/// oscillator x″ + ζ_mode x′ + ω² x = 0 is stable at every damping ratio for CFL ≤ 1 (the
/// condition ω Δt ≤ 2(√(1 + ξ²) − ξ) against ω Δt = 2 cfl / (1 + 2ξ), ξ = ζ_mode / 2ω). That
/// form's coefficient grows with the pair error (α err, unbounded above): without this term a
/// 30 µm copper particle at 500 m/s onto a rigid wall lost its energy balance at resolution 16
/// and the default CFL 0.3 (test `hard_cases_with_the_viscous_hourglass_form`). The pair
/// viscosity's dampers, of bounded coefficient (Q1 = 0.2 of the wave speed by default, plus
/// Q2 |μ|), are left out in either form: a bound on them would shorten the default step by a
/// fifth while the runs are stable without it; instead the scene limits Q1 and Q2 to where
/// they are ([`crate::scene::MAX_VISCOSITY_LINEAR`]).
#[inline(always)]
fn step_chunk<T: F4>(
    p: &Particles,
    nb: &Neighbors,
    bodies: &[BodyParams],
    pp: &PassParams,
    (pair, damp): (&[PairSlot], &[f32]),
    c: usize,
    out: &mut [V3],
) -> ChunkStep {
    let floor = pp.dt_floor;
    let mut best = (f64::INFINITY, 0);
    let mut rescale = Vec::new();
    let mut least_sq = f32::INFINITY;
    for (k, f) in out.iter_mut().enumerate() {
        let i = c * CHUNK + k;
        if p.eroded[i] {
            // a free point mass (no pairs, no contact) neither limits the step with
            // its frozen det F nor gets scaled mass
            *f = V3::zeros();
            continue;
        }
        // lanes 0-2: the force sum, lane 3: the smallest squared stretch (the other lanes
        // of each are dropped)
        let mut sum = T::splat(0.0);
        let mut least = T::splat(f64::INFINITY);
        let list = nb.range(i);
        let own = nb.owned_start(i);
        // pairs with j < i: the owner j's slot holds f_ji = −f_ij (the reverse slot)
        for &back in &nb.rev[list.start..own] {
            let slot = T::widen4(pair[back as usize].as_array());
            sum = sum - slot;
            least = slot.min(least);
        }
        for slot in &pair[own..list.end] {
            let slot = T::widen4(slot.as_array());
            sum = sum + slot;
            least = slot.min(least);
        }
        let sum = sum.to_array();
        *f = V3::new(sum[0], sum[1], sum[2]);
        let stretch_sq = least.to_array()[3];
        least_sq = least_sq.min(stretch_sq as f32);
        let bp = &bodies[p.body[i] as usize];
        let c = signal_speed(bp, p.det_f[i]);
        let lam = if stretch_sq.is_finite() {
            stretch_sq.sqrt().min(1.0)
        } else {
            1.0
        };
        let reach = pp.cfl * p.spacing * lam;
        let c = with_hourglass_springs(c, pp.hourglass, bp, nb.hg_weight[i], p.spacing * lam);
        // the dampers' speed dx λ ζ (0 without the viscous hourglass form)
        let damping = if damp.is_empty() {
            0.0
        } else {
            let eta: f64 = nb.rev[list.start..own]
                .iter()
                .map(|&b| damp[b as usize] as f64)
                .chain(damp[own..list.end].iter().map(|&e| e as f64))
                .sum();
            p.spacing * lam * eta * p.inv_mass[i]
        };
        let speed = p.v[i].norm() + damping;
        let mut dt_i = reach / (c + speed);
        if floor > 0.0 && p.inv_mass[i] > 0.0 {
            // A mass m = s m0 lowers the wave speed to c/√s: the step of the
            // scaled particle is reach/(c/√s + |v|); below the floor, the mass that
            // restores it (impossible when advection alone exceeds the floor).
            let m0 = p.vol0[i] * bp.material.density;
            let s = p.mass[i] / m0;
            dt_i = reach / (c / s.sqrt() + speed);
            let room = reach / floor - speed;
            if dt_i < floor && room > 0.0 && s < MAX_MASS_SCALE {
                // at most MAX_MASS_SCALE × the particle's own mass (the step then
                // stays below the floor)
                let s_new = (c / room).powi(2).min(MAX_MASS_SCALE);
                rescale.push((i as u32, m0 * s_new));
                dt_i = reach / (c / s_new.sqrt() + speed);
            }
        }
        if dt_i < best.0 {
            best = (dt_i, i);
        }
    }
    (best, rescale, least_sq)
}

/// The speed that sets the stable step of a particle of body `bp` with wave speed `c` (m/s),
/// hourglass coefficient `alpha`, hourglass weight `hg_weight` ([`Neighbors::hg_weight`],
/// 1/m²) and stretched spacing `reach` = dx λ (m): √(c² + c_hg²). The elastic hourglass
/// springs stiffen the lattice beyond its wave speed: their stiffness on i is K = α E V0_i
/// Σ_j V0_j W_ij / r0² (N/m, undamaged), and since a spring k_ij between i and j has the
/// energy ½ k_ij (u_i − u_j)² ≤ k_ij (u_i² + u_j²), the springs' highest frequency is ω² ≤
/// 2 K / m0 (m0 = ρ0 V0_i; the block-diagonal bound, F̄ frozen). The material's own limit is
/// ω = 2c / (dx λ); the two stiffnesses add, so the step is that of the speed √(c² + c_hg²),
/// c_hg = ½ dx λ ω_hg, i.e. c_hg² = ½ α (E/ρ0) Σ_j V0_j W_ij / r0² (dx λ)².
#[inline(always)]
pub fn with_hourglass_springs(
    c: f64,
    alpha: f64,
    bp: &BodyParams,
    hg_weight: f64,
    reach: f64,
) -> f64 {
    if alpha > 0.0 {
        let e_rho = bp.material.youngs_modulus / bp.material.density;
        (c * c + 0.5 * alpha * e_rho * hg_weight * reach * reach).sqrt()
    } else {
        c
    }
}

/// Whether the viscous hourglass form acts in a pass compiled with plasticity `PLAST`: the
/// scene asks for it and the particles carry plastic strain. The force pass sizes the dampers'
/// array and the pair blocks write it under this one condition.
#[inline(always)]
fn viscous_form<const PLAST: bool>(p: &Particles, pp: &PassParams) -> bool {
    PLAST && hourglass_on(pp) && pp.hourglass_viscous_plastic && p.effects.plastic_strain.is_some()
}

/// Whether the pass has hourglass control: a coefficient of 0 (`numerics.hourglass = 0`)
/// costs nothing — no per-pair scalars, no F_j gathered, no error computed.
fn hourglass_on(pp: &PassParams) -> bool {
    pp.hourglass > 0.0
}

/// Plastic strain above which a pair's hourglass control switches from the elastic stiffness
/// form to the viscous form when the scene asks for it (`numerics.hourglass_plastic =
/// "viscous"`, as LAMMPS MACHDYN's smd/tlsph always does): a stiffness scaled with Young's
/// modulus resists plastic flow with an elastic stiffness the material no longer has, and
/// stiffens large-strain results (Taylor bar face diameter 10.0 mm instead of 10.7 mm at
/// resolution 14, reference 11.18 mm).
pub const HG_PLASTIC_STRAIN: f64 = 1e-3;

/// The pair terms (hourglass and viscosity) are antisymmetric, f_ji = −f_ij: pairs within one
/// body share the material, and every factor (masses, volumes, kernel values, the hourglass
/// error γ_ij = ½(F_i + F_j)(X_j − X_i) − (x_j − x_i) = −γ_ji, the damage scale) is symmetric.
/// So each pair is evaluated once, by its lower-index particle, which writes f_ij into its own
/// slot only (no other pair writes there); a second pass sums per particle its own slots and,
/// for the pairs it does not own, the negated slot of the owner (`Neighbors::rev`, in the
/// other particle's range) — in slot order, the sum the particle's range would give if the
/// reverse slots held −f_ij (which the pass wrote until it was found that the scattered
/// writes cost more than the reads through `rev`). The internal force and the time-step limit
/// stay per particle. Linear momentum of the pair forces is conserved exactly (the two
/// particles get one value and its negative).
fn force_pass_impl<const PLAST: bool, const DMG: bool>(
    (p, nb, bodies, pp): (&Particles, &Neighbors, &[BodyParams], &PassParams),
    f_int: &mut [V3],
    f_other: &mut [V3],
    (pair, hg, damp): (&mut Vec<PairSlot>, &mut Vec<f32>, &mut Vec<f32>),
) -> ForceSums {
    let n = p.len();
    let m = nb.index.len();
    let lens = [
        p.x.len(),
        p.v.len(),
        p.x0.len(),
        p.def_grad.len(),
        p.det_f.len(),
        p.mass.len(),
        p.vol0.len(),
        p.pk1.len(),
        p.pk1_kinv_t.len(),
        p.body.len(),
        p.inv_mass.len(),
        p.eroded.len(),
        f_int.len(),
        f_other.len(),
    ];
    assert!(
        lens.iter().all(|&l| l == n),
        "force pass: particle arrays of {lens:?} entries for {n} particles"
    );
    // the effect arrays the pair loop reads without bounds checks
    for (name, v, used) in [
        ("damage", &p.effects.damage, DMG),
        ("plastic_strain", &p.effects.plastic_strain, PLAST),
    ] {
        if let (Some(v), true) = (v, used) {
            assert!(
                v.len() == n,
                "force pass: {name} of {} entries for {n} particles",
                v.len()
            );
        }
    }
    if pair.len() != m {
        pair.clear();
        pair.resize(m, PairSlot::default());
    }
    if !hourglass_on(pp) {
        // no control: no scalars
        *hg = Vec::new();
    } else if hg.len() != m {
        // none yet, or of another table (a reference update; a restored state without them):
        // no previous forces
        hg.clear();
        hg.resize(m, 0.0);
    }
    // the viscous hourglass form's dampers (this pass's, for its step limit): an array only
    // when the form can act (the pair blocks write it under the same condition), zeroed each
    // pass so that a slot no pair block writes reads as no damper
    if viscous_form::<PLAST>(p, pp) {
        damp.clear();
        damp.resize(m, 0.0);
    } else if !damp.is_empty() {
        *damp = Vec::new();
    }
    // Pass 1: internal force of every particle (all its pairs) and the pair terms of the pairs
    // it owns (j > i: a suffix of its sorted list), written to the owner's slot.
    let ctx = ForceCtx {
        p,
        nb,
        bodies,
        pp,
        fi_s: Slots::new(f_int),
        pf_s: Slots::new(pair),
        hg_s: Slots::new(hg),
        damp_s: Slots::new(damp),
    };
    let wide = wide_kernels();
    let parts: Vec<ForceSums> = chunks(n)
        .map(|range| {
            if wide {
                // SAFETY: the CPU has the features (`wide_kernels`); the chunk's own
                // preconditions are the pass's.
                unsafe { force_chunk_wide::<PLAST, DMG>(&ctx, range) }
            } else {
                // SAFETY: the pass's preconditions.
                unsafe { force_chunk::<Scalar, PLAST, DMG>(&ctx, range) }
            }
        })
        .collect();
    let mut total = ForceSums::default();
    for s in parts {
        total.hourglass_power += s.hourglass_power;
        total.hourglass_prev_power.0 += s.hourglass_prev_power.0;
        total.hourglass_prev_power.1 += s.hourglass_prev_power.1;
        total.viscous_power += s.viscous_power;
    }
    // Pass 2: per particle, the sum of its pair slots and its stable step.
    let pair: &[PairSlot] = pair;
    let damp: &[f32] = damp;
    let steps: Vec<ChunkStep> = f_other
        .par_chunks_mut(CHUNK)
        .with_max_len(1)
        .enumerate()
        .map(|(c, out)| {
            if wide {
                // SAFETY: the CPU has the features (`wide_kernels`).
                unsafe { step_chunk_wide(p, nb, bodies, pp, (pair, damp), c, out) }
            } else {
                step_chunk::<Scalar>(p, nb, bodies, pp, (pair, damp), c, out)
            }
        })
        .collect();
    total.dt_limit = f64::INFINITY;
    let mut least_sq = f32::INFINITY;
    for ((dt, i), rescale, sq) in steps {
        if dt < total.dt_limit {
            total.dt_limit = dt;
            total.dt_particle = i;
        }
        total.rescale.extend(rescale);
        least_sq = least_sq.min(sq);
    }
    total.least_stretch = if least_sq.is_finite() {
        f64::from(least_sq).sqrt()
    } else {
        f64::INFINITY
    };
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sph::kernel::Wendland;

    /// Johnson-Cook damage of a state without shear (q = 0, as the return leaves a particle
    /// at its melting point): hydrostatic compression is σ* = −∞, clamped to −10, so
    /// ε_f = D1 + D2 e^(−10 D3) (physics.md §2, the law's clamp), not the pure-shear ε_f of
    /// σ* = 0 that the step used before; tension the other way; no pressure is σ* = 0.
    #[test]
    fn damage_of_a_state_without_shear_reads_the_pressure() {
        let mat = crate::material::library::library_material("Cu-OFHC").unwrap();
        let dev = M3::zeros();
        let step = |pressure: f64| {
            update_damage(
                0.0,
                DamageModel::JohnsonCook,
                &mat,
                DamageInput {
                    q: 0.0,
                    pressure,
                    eps_p: 0.5,
                    delta_eps_p: 1e-3,
                    rate_star: 1.0,
                    t_star: 0.5,
                    dev: &dev,
                    dx: 1e-6,
                },
            )
        };
        let jc = &mat.jc_damage;
        let expected = |triax: f64| 1e-3 / jc.failure_strain(triax, 1.0, 0.5);
        let limit = crate::material::damage::TRIAXIALITY_LIMIT;
        assert_eq!(step(1e9), expected(-limit));
        assert_eq!(step(-1e9), expected(limit));
        assert_eq!(step(0.0), expected(0.0));
        assert!(step(1e9) < step(0.0) && step(0.0) < step(-1e9));
    }

    /// [`kernel_average`] on a block of the cubic lattice: a constant field stays the same to
    /// rounding everywhere (the Shepard normalisation), a linear one in the interior (the
    /// kernel is symmetric there), and an odd–even pattern along z, (−1)^k, the shape of the
    /// pressure layers next to a plastic contact (README "Hard cases"), is damped in the
    /// interior to the factor the weights give: (2.23 − 0.96) / 3.19 ≈ 0.40 per average
    /// (the particle 1, its four neighbours in the layer 0.25 each and four edge
    /// neighbours 0.058 each of the same sign; two face and eight edge neighbours of the
    /// other; the doc of `kernel_average`), so twice ≈ 0.16; the bounds are those with a
    /// margin of 0.05.
    #[test]
    fn kernel_average_keeps_smooth_fields_and_damps_the_odd_even_pattern() {
        let dx = 1e-6;
        let x0 = super::super::lattice::block(14e-6, 14e-6, dx);
        let n = x0.len();
        let vol0 = vec![dx * dx * dx; n];
        let body = vec![1u8; n];
        let eroded = vec![false; n];
        let kernel = Wendland::new(crate::solver::SUPPORT_FACTOR * dx);
        let nb = Neighbors::build(&x0, &vol0, &body, dx, &kernel);
        let w_self = kernel.value(0.0);
        let lo = x0.iter().fold(V3::repeat(f64::INFINITY), |a, x| a.inf(x));
        let hi = x0
            .iter()
            .fold(V3::repeat(f64::NEG_INFINITY), |a, x| a.sup(x));
        let reach = crate::solver::SUPPORT_FACTOR * dx;
        // beyond one (two) kernel reaches of every face the average reads interior values
        // only (the second reads the first's)
        let interior =
            |x: &V3, k: f64| (0..3).all(|c| x[c] - lo[c] > k * reach && hi[c] - x[c] > k * reach);
        let average = |a: &[f64]| {
            let mut out = vec![0.0; n];
            kernel_average(&nb, &vol0, &eroded, w_self, a, &mut out);
            out
        };
        let constant = average(&vec![3.5e9; n]);
        assert!(constant.iter().all(|&v| (v / 3.5e9 - 1.0).abs() < 1e-12));
        let linear: Vec<f64> = x0
            .iter()
            .map(|x| 1e9 + 1e14 * (x[0] + 2.0 * x[2]))
            .collect();
        let out = average(&linear);
        let inner: Vec<usize> = (0..n).filter(|&i| interior(&x0[i], 1.0)).collect();
        assert!(inner.len() > 20, "{} interior particles", inner.len());
        for &i in &inner {
            assert!(
                (out[i] - linear[i]).abs() < 1e-9 * linear[i].abs(),
                "linear field at {i}: {} vs {}",
                out[i],
                linear[i]
            );
        }
        let layer = |x: &V3| ((x[2] - lo[2]) / dx).round() as i64;
        let odd_even: Vec<f64> = x0
            .iter()
            .map(|x| if layer(x) % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let once = average(&odd_even);
        let twice = average(&once);
        for &i in &inner {
            let a1 = (once[i] / odd_even[i]).abs();
            assert!(a1 < 0.45, "once: {a1} at {i}");
        }
        let inner2: Vec<usize> = (0..n).filter(|&i| interior(&x0[i], 2.0)).collect();
        assert!(!inner2.is_empty());
        for &i in &inner2 {
            let a2 = (twice[i] / odd_even[i]).abs();
            assert!(a2 < 0.21, "twice: {a2} at {i}");
        }
    }
}
