//! The component's C ABI: an opaque [`CsImpact`] handle over [`Impact`], not FMI.
//!
//! Conventions (after rustls-ffi and regex's C API):
//! - Every exported function body runs through one guard (`guard`) that catches panics
//!   (`catch_unwind`), maps [`Error`] variants to fixed status codes and records the last error
//!   message of the calling thread. NULL pointers are checked first, inside the guard.
//! - Status codes ([`CsStatus`]) are fixed numbers: new codes get new numbers, none is reused.
//! - Handles are created by `cs_impact_new*` and released by [`cs_impact_free`]; the library owns
//!   everything behind a handle, the caller owns the handle pointer until it frees it.
//! - A handle may move between threads but must not be used by two threads at once.
//!
//! SI units throughout: m, s, K, J, N.
//!
//! The header `src/coldspray.h` is generated from this file by cbindgen (`cbindgen.toml`) and
//! committed; `tests/capi.rs` fails when it is stale.

use crate::impact::{Impact, Outputs};
use crate::scene::Scene;
use crate::Error;
use std::cell::RefCell;
use std::ffi::{c_char, c_int, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Status code returned by the `cs_` functions. `CS_OK` (0) is success; every other value is
/// a failure whose message `cs_last_error_message` returns.
pub type CsStatus = c_int;

/// Success.
pub const CS_OK: CsStatus = 0;
/// A required pointer argument was NULL.
pub const CS_ERR_NULL: CsStatus = 1;
/// An argument is out of range, not finite or not valid UTF-8 (the message names it).
pub const CS_ERR_INVALID_ARGUMENT: CsStatus = 2;
/// The scene is not valid TOML, does not match the schema, or has a field out of range.
pub const CS_ERR_SCENE: CsStatus = 3;
/// The numerical solution failed (time-step collapse, inverted particle, NaN).
pub const CS_ERR_NUMERICAL: CsStatus = 4;
/// Reading a file failed.
pub const CS_ERR_IO: CsStatus = 5;
/// A bug: the library panicked. A handle whose step panicked answers `CS_ERR_PANIC` to every
/// call until `cs_impact_reset` (which rebuilds the impact from its scene) or `cs_impact_free`.
pub const CS_ERR_PANIC: CsStatus = 6;
/// The scene would need more particles or memory than allowed.
pub const CS_ERR_TOO_LARGE: CsStatus = 7;

/// Version of this header's structs and signatures: raised whenever a struct the caller
/// allocates (`CsOutputs`) or a signature changes, so a program can refuse a library it was
/// not built for: `cs_abi_version() == CS_ABI_VERSION` (2: `CsOutputs` gained
/// `reference_updates`; 3: `contact_work`).
pub const CS_ABI_VERSION: c_int = 3;

/// Outcome code: not decided yet (or the end time was reached first).
pub const CS_OUTCOME_UNDECIDED: c_int = 0;
/// Outcome code: the particle stays on the substrate.
pub const CS_OUTCOME_STUCK: c_int = 1;
/// Outcome code: the particle separated and flies away.
pub const CS_OUTCOME_REBOUNDED: c_int = 2;
/// Outcome code: the particle broke up (largest intact fragment below half of its mass).
pub const CS_OUTCOME_FRAGMENTED: c_int = 3;

/// Opaque impact handle: the base scene, the particle inputs and the impact being stepped.
///
/// Created by `cs_impact_new` or `cs_impact_new_from_path`, released by `cs_impact_free`.
pub struct CsImpact {
    /// The scene with the current particle inputs applied; what the next impact starts from.
    scene: Scene,
    /// The impact in progress, built lazily from `scene` on the first step or output query.
    impact: Option<Impact>,
    /// True once the impact has been stepped (inputs set after that wait for a reset).
    started: bool,
    /// Set when a step failed: the impact's state is then unusable until a reset.
    failed: Option<Error>,
    /// Set while a step runs: still set afterwards only if the step panicked, leaving the
    /// impact half-updated; every call but reset and free then answers `CS_ERR_PANIC` (after
    /// its own arguments' checks: a bad `dt_s` is still `CS_ERR_INVALID_ARGUMENT`).
    poisoned: bool,
}

// "A handle may move between threads" (module docs): a compile-time check that it can.
const _: () = {
    const fn assert_send<T: Send>() {}
    assert_send::<CsImpact>();
};

impl CsImpact {
    fn new(scene: Scene) -> Result<CsImpact, Error> {
        validate_scene(&scene)?;
        Ok(CsImpact {
            scene,
            impact: None,
            started: false,
            failed: None,
            poisoned: false,
        })
    }

    /// `CS_ERR_PANIC` if an earlier step panicked midway.
    fn check_poisoned(&self) -> Result<(), Fault> {
        if self.poisoned {
            return Err(Fault {
                status: CS_ERR_PANIC,
                message: "an earlier step panicked midway and left the impact half-updated; \
                          call cs_impact_reset (rebuilds it from the scene) or cs_impact_free"
                    .into(),
            });
        }
        Ok(())
    }

    /// Builds the impact if needed, then runs `step` on it with the handle marked as poisoned
    /// for the duration (a panic inside leaves the mark). Build errors return as they are; a
    /// step error is recorded in `failed`.
    fn step_with(
        &mut self,
        step: impl FnOnce(&mut Impact) -> Result<(), Error>,
    ) -> Result<(), Fault> {
        self.impact()?;
        let impact = self.impact.as_mut().ok_or_else(|| Fault {
            status: CS_ERR_PANIC,
            message: "no impact after building it".into(),
        })?;
        self.poisoned = true;
        let result = step(impact);
        self.poisoned = false;
        self.started = true;
        if let Err(e) = result {
            self.failed = Some(e.clone());
            return Err(e.into());
        }
        Ok(())
    }

    /// The impact in progress, built from the scene if there is none yet.
    fn impact(&mut self) -> Result<&mut Impact, Error> {
        let impact = match self.impact.take() {
            Some(impact) => impact,
            None => Impact::new(&self.scene)?,
        };
        Ok(self.impact.insert(impact))
    }
}

/// The outputs of an impact (SI units), mirroring every field of the Rust `Outputs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CsOutputs {
    /// `CS_OUTCOME_UNDECIDED` (0), `CS_OUTCOME_STUCK` (1), `CS_OUTCOME_REBOUNDED` (2) or
    /// `CS_OUTCOME_FRAGMENTED` (3).
    pub outcome: c_int,
    /// Projectile centre-of-mass velocity normal to the substrate after separation, m/s,
    /// positive away from the substrate (0 while not rebounded).
    pub rebound_velocity: f64,
    /// Coefficient of restitution rebound_velocity / impact velocity (dimensionless).
    pub restitution: f64,
    /// Energy dissipated by the adhesion links, J.
    pub adhesion_energy: f64,
    /// Plastic work, J.
    pub plastic_work: f64,
    /// Kinetic energy at the start, J.
    pub initial_kinetic_energy: f64,
    /// |E_now − E_initial| / E_initial of the energy ledger (dimensionless).
    pub energy_error: f64,
    /// Highest particle temperature reached, K.
    pub max_temperature: f64,
    /// Highest equivalent plastic strain (dimensionless).
    pub max_plastic_strain: f64,
    /// Time from first to last contact, s.
    pub contact_time: f64,
    /// Largest contact force, N: the sum of the contact pairs' force magnitudes, averaged over
    /// the last 8 steps (on an SPH substrate more than the net normal force).
    pub max_contact_force: f64,
    /// Largest pinball interpenetration, m.
    pub max_penetration: f64,
    /// Final projectile length along the impact axis, m.
    pub final_length: f64,
    /// Diameter of the projectile's impact face, m.
    pub face_diameter: f64,
    /// Simulated time, s.
    pub time: f64,
    /// Time steps taken.
    pub steps: u64,
    /// Number of SPH particles.
    pub particles: u64,
    /// Mean number of reference neighbours per particle.
    pub neighbors_per_particle: f64,
    /// Wall-clock time spent stepping, s.
    pub wall_time: f64,
    /// Fragments of the projectile (connected components of ≥ 2 particles of its intact bond
    /// graph): 1 while it is whole.
    pub fragments: u64,
    /// Free projectile particles (eroded, or left with no intact bond).
    pub eroded_particles: u64,
    /// Mass of the largest fragment, kg (the particle's mass while it is intact); the outcome
    /// is `CS_OUTCOME_FRAGMENTED` once it falls below half the particle's mass.
    pub largest_fragment_mass: f64,
    /// Mass added by selective mass scaling (`numerics.mass_scaling`), kg (0 when off).
    pub added_mass: f64,
    /// Energy held by the hourglass control at the end, J.
    pub hourglass_energy: f64,
    /// Largest value `hourglass_energy` reached, J (peak − final: what it gave back).
    pub hourglass_energy_peak: f64,
    /// Reference-configuration updates so far (`numerics.reference_update`; 0 when off).
    pub reference_updates: u64,
    /// Net work of the multiplier contact's impulses on the nodes, J (0 with penalty
    /// contact); next to the rebound energy a gauge of the rebound velocity's numerical
    /// uncertainty, like the hourglass energy given back.
    pub contact_work: f64,
}

impl From<&Outputs> for CsOutputs {
    fn from(o: &Outputs) -> Self {
        CsOutputs {
            outcome: o.outcome.code(),
            rebound_velocity: o.rebound_velocity,
            restitution: o.restitution,
            adhesion_energy: o.adhesion_energy,
            plastic_work: o.plastic_work,
            initial_kinetic_energy: o.initial_kinetic_energy,
            energy_error: o.energy_error,
            max_temperature: o.max_temperature,
            max_plastic_strain: o.max_plastic_strain,
            contact_time: o.contact_time,
            max_contact_force: o.max_contact_force,
            max_penetration: o.max_penetration,
            final_length: o.final_length,
            face_diameter: o.face_diameter,
            time: o.time,
            steps: o.steps,
            particles: o.particles as u64,
            neighbors_per_particle: o.neighbors_per_particle,
            wall_time: o.wall_time,
            fragments: o.fragments as u64,
            eroded_particles: o.eroded_particles as u64,
            largest_fragment_mass: o.largest_fragment_mass,
            added_mass: o.added_mass,
            hourglass_energy: o.hourglass_energy,
            hourglass_energy_peak: o.hourglass_energy_peak,
            reference_updates: u64::from(o.reference_updates),
            contact_work: o.contact_work,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The guard: the one boundary every exported function goes through.

/// A failure on its way out of the C ABI: status code and message.
struct Fault {
    status: CsStatus,
    message: String,
}

impl From<Error> for Fault {
    fn from(e: Error) -> Self {
        let status = match &e {
            Error::InvalidScene { .. } | Error::Parse(_) => CS_ERR_SCENE,
            Error::TooLarge(_) => CS_ERR_TOO_LARGE,
            Error::Numerical { .. } => CS_ERR_NUMERICAL,
            Error::InvalidArgument { .. } => CS_ERR_INVALID_ARGUMENT,
            Error::Io(_) => CS_ERR_IO,
        };
        Fault {
            status,
            message: e.to_string(),
        }
    }
}

/// What an exported function returns when its body failed.
trait FfiReturn {
    fn on_fault(status: CsStatus) -> Self;
}

impl FfiReturn for CsStatus {
    /// Status-returning functions return the status itself.
    fn on_fault(status: CsStatus) -> Self {
        status
    }
}

impl FfiReturn for f64 {
    /// Value-returning `double` functions return NaN.
    fn on_fault(_: CsStatus) -> Self {
        f64::NAN
    }
}

impl FfiReturn for *const c_char {
    /// String-returning functions return a static empty string, never NULL.
    fn on_fault(_: CsStatus) -> Self {
        c"".as_ptr()
    }
}

thread_local! {
    /// The message of the last failed call on this thread (empty: none yet).
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    // An interior NUL cannot be represented in a C string: replace it.
    let c = CString::new(message.replace('\0', "\u{FFFD}")).unwrap_or_default();
    // `try_with`: during thread teardown the storage may be gone; the message is then dropped
    // (a panic here would be outside the guard's catch_unwind)
    let _ = LAST_ERROR.try_with(|e| *e.borrow_mut() = c);
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".into()
    }
}

/// Runs the body of exported function `name`: catches a panic (→ `CS_ERR_PANIC`), turns a
/// [`Fault`] into its status (or the return type's failure value) and records its message as
/// the thread's last error. On success the last error is left as it was (errno-style).
fn guard<R: FfiReturn>(name: &str, body: impl FnOnce() -> Result<R, Fault>) -> R {
    // The body only touches memory reachable from its arguments; after a panic the handle
    // involved may be inconsistent, which CS_ERR_PANIC documents (free it, do not reuse it).
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(r)) => r,
        Ok(Err(fault)) => {
            set_last_error(&format!("{name}: {}", fault.message));
            R::on_fault(fault.status)
        }
        Err(payload) => {
            set_last_error(&format!(
                "{name}: internal error (panic): {}",
                panic_message(payload.as_ref())
            ));
            R::on_fault(CS_ERR_PANIC)
        }
    }
}

fn null(arg: &str) -> Fault {
    Fault {
        status: CS_ERR_NULL,
        message: format!("argument `{arg}` is NULL"),
    }
}

/// `&T` from a pointer argument, or a NULL fault naming it.
///
/// # Safety
/// `p` is NULL or valid for reads as a `T` for the duration of the call.
unsafe fn arg_ref<'a, T>(p: *const T, arg: &str) -> Result<&'a T, Fault> {
    unsafe { p.as_ref() }.ok_or_else(|| null(arg))
}

/// `&mut T` from a pointer argument, or a NULL fault naming it.
///
/// # Safety
/// `p` is NULL or valid for reads and writes as a `T` for the duration of the call, unaliased.
unsafe fn arg_mut<'a, T>(p: *mut T, arg: &str) -> Result<&'a mut T, Fault> {
    unsafe { p.as_mut() }.ok_or_else(|| null(arg))
}

/// A UTF-8 string argument; `Ok(None)` for NULL.
///
/// # Safety
/// `p` is NULL or a NUL-terminated string valid for the duration of the call.
unsafe fn arg_str<'a>(p: *const c_char, arg: &str) -> Result<Option<&'a str>, Fault> {
    if p.is_null() {
        return Ok(None);
    }
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map(Some)
        .map_err(|e| Error::InvalidArgument {
            name: arg.into(),
            reason: format!("not valid UTF-8: {e}"),
        })
        .map_err(Fault::from)
}

// ---------------------------------------------------------------------------------------------
// Scene helpers.

/// The embedded default scene (examples/default.toml).
fn default_scene() -> Scene {
    Scene::default_scene()
}

/// Parses and validates scene TOML text.
fn parse_scene(text: &str) -> Result<Scene, Error> {
    Scene::from_toml_str(text)
}

/// Reads, parses and validates a scene file.
fn scene_from_path(path: &std::path::Path) -> Result<Scene, Error> {
    Scene::from_path(path)
}

fn validate_scene(scene: &Scene) -> Result<(), Error> {
    scene.validate()
}

/// Checks one particle input: finite and strictly positive.
fn check_input(value: f64, arg: &str, field: &str, unit: &str) -> Result<(), Error> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidArgument {
            name: arg.into(),
            reason: format!("{field} must be finite and > 0 {unit}, got {value}"),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Exported functions.

/// Creates an impact handle from a scene given as TOML text.
///
/// `scene_toml`: NUL-terminated UTF-8 TOML (borrowed for the call only); NULL or "" selects the
/// embedded default scene (a 20 µm copper particle at 500 m/s on copper).
/// `out`: receives the new handle, owned by the caller and released with `cs_impact_free`;
/// set to NULL on failure. The impact itself is built on the first step or output query.
/// Returns `CS_OK`, `CS_ERR_NULL` (out is NULL), `CS_ERR_INVALID_ARGUMENT` (not UTF-8),
/// `CS_ERR_SCENE` or `CS_ERR_TOO_LARGE` (the scene's particle estimate exceeds the limit).
///
/// The library steps on a pool of worker threads, started on first use; they do not survive
/// `fork()`, so a child forked after the parent stepped an impact must not step one (its first
/// step would wait for threads that are not there): start workers with spawn (Python
/// multiprocessing "spawn" or "forkserver"), or fork before the first step.
///
/// # Safety
/// `scene_toml` is NULL or a valid NUL-terminated string; `out` is NULL or valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_new(
    scene_toml: *const c_char,
    out: *mut *mut CsImpact,
) -> CsStatus {
    guard("cs_impact_new", || {
        let out = unsafe { arg_mut(out, "out") }?;
        *out = std::ptr::null_mut();
        let scene = match unsafe { arg_str(scene_toml, "scene_toml") }? {
            None | Some("") => default_scene(),
            Some(text) => parse_scene(text)?,
        };
        *out = Box::into_raw(Box::new(CsImpact::new(scene)?));
        Ok(CS_OK)
    })
}

/// Creates an impact handle from a scene file (TOML).
///
/// `path`: NUL-terminated UTF-8 path (borrowed for the call only), must not be NULL.
/// `out`: receives the new handle, owned by the caller and released with `cs_impact_free`;
/// set to NULL on failure.
/// Returns `CS_OK`, `CS_ERR_NULL`, `CS_ERR_INVALID_ARGUMENT`, `CS_ERR_IO`, `CS_ERR_SCENE` or
/// `CS_ERR_TOO_LARGE`.
///
/// # Safety
/// `path` is NULL or a valid NUL-terminated string; `out` is NULL or valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_new_from_path(
    path: *const c_char,
    out: *mut *mut CsImpact,
) -> CsStatus {
    guard("cs_impact_new_from_path", || {
        let out = unsafe { arg_mut(out, "out") }?;
        *out = std::ptr::null_mut();
        let path = unsafe { arg_str(path, "path") }?.ok_or_else(|| null("path"))?;
        let scene = scene_from_path(std::path::Path::new(path))?;
        *out = Box::into_raw(Box::new(CsImpact::new(scene)?));
        Ok(CS_OK)
    })
}

/// Sets the particle inputs: impact speed `velocity_m_s` (m/s, towards the substrate),
/// `diameter_m` (m) and `temperature_k` (K). Each must be finite and > 0 (else the message
/// names the argument, e.g. `velocity_m_s`) and within the scene's range: velocity
/// [1e-3, 3000] m/s, diameter [1e-7, 0.1] m, temperature below the particle material's melting
/// temperature, and the scene with them must validate (else the message names the scene field,
/// e.g. `particle.velocity`). On failure nothing changes.
///
/// They take effect at the next impact start: immediately if the impact has not been stepped
/// yet (since creation or the last `cs_impact_reset`), otherwise at the next `cs_impact_reset`.
/// Returns `CS_OK`, `CS_ERR_NULL`, `CS_ERR_INVALID_ARGUMENT` or `CS_ERR_TOO_LARGE` (a larger
/// diameter makes the scene's particle estimate exceed the limit), or `CS_ERR_PANIC` (a
/// handle poisoned by a panic).
///
/// # Safety
/// `h` is NULL or a live handle from `cs_impact_new*`, not used concurrently.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_set_inputs(
    h: *mut CsImpact,
    velocity_m_s: f64,
    diameter_m: f64,
    temperature_k: f64,
) -> CsStatus {
    guard("cs_impact_set_inputs", || {
        let h = unsafe { arg_mut(h, "h") }?;
        h.check_poisoned()?;
        check_input(velocity_m_s, "velocity_m_s", "particle.velocity", "m/s")?;
        check_input(diameter_m, "diameter_m", "particle.diameter", "m")?;
        check_input(temperature_k, "temperature_k", "particle.temperature", "K")?;
        let mut scene = h.scene.clone();
        scene.particle.velocity = velocity_m_s;
        scene.particle.diameter = diameter_m;
        scene.particle.temperature = temperature_k;
        // A valid number can still be out of the scene's range (e.g. above the melting point):
        // that is the caller's argument, not the scene file, hence INVALID_ARGUMENT.
        validate_scene(&scene).map_err(|e| match e {
            Error::InvalidScene { field, reason } => Error::InvalidArgument {
                name: field,
                reason,
            },
            other => other,
        })?;
        h.scene = scene;
        if !h.started {
            h.impact = None;
        }
        Ok(CS_OK)
    })
}

/// Advances the impact by exactly `dt_s` seconds of physical time (> 0, finite, and the new
/// time `cs_impact_time` + `dt_s` finite: else `CS_ERR_INVALID_ARGUMENT`, the handle unchanged
/// and still usable). Once the outcome is decided, time still advances and the outputs hold.
/// Returns `CS_OK`, `CS_ERR_NULL`, `CS_ERR_INVALID_ARGUMENT`, `CS_ERR_SCENE`, `CS_ERR_TOO_LARGE`
/// (building the impact on the first step), `CS_ERR_NUMERICAL` or `CS_ERR_PANIC` (a bug caught
/// at the boundary; the handle is then poisoned and `cs_impact_reset` rebuilds it). After a
/// failed step every further step fails with the same status until `cs_impact_reset`; the
/// outputs stay readable.
///
/// # Safety
/// `h` is NULL or a live handle from `cs_impact_new*`, not used concurrently.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_step(h: *mut CsImpact, dt_s: f64) -> CsStatus {
    guard("cs_impact_step", || {
        let h = unsafe { arg_mut(h, "h") }?;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(Error::InvalidArgument {
                name: "dt_s".into(),
                reason: format!(
                    "time step must be finite and > 0 s, got {}",
                    crate::error::num(dt_s)
                ),
            }
            .into());
        }
        // checked here, not only by Impact::step, so that the refusal does not count as a
        // failed step: the handle keeps its time and steps on
        let now = h.impact.as_ref().map_or(0.0, Impact::time);
        if !(now + dt_s).is_finite() {
            return Err(Error::InvalidArgument {
                name: "dt_s".into(),
                reason: format!(
                    "the impact time {} s + dt_s {} s is not finite (beyond the largest double)",
                    crate::error::num(now),
                    crate::error::num(dt_s)
                ),
            }
            .into());
        }
        h.check_poisoned()?;
        if let Some(e) = &h.failed {
            return Err(Fault {
                status: Fault::from(e.clone()).status,
                message: format!("an earlier step failed ({e}); call cs_impact_reset first"),
            });
        }
        h.step_with(|impact| impact.step(dt_s))?;
        Ok(CS_OK)
    })
}

/// Writes the outputs at the current time into `*out` (caller-owned storage).
/// Returns `CS_OK`, `CS_ERR_NULL`, an error from building the impact (see `cs_impact_step`),
/// or `CS_ERR_PANIC` (a handle poisoned by a panic).
///
/// # Safety
/// `h` is NULL or a live handle, not used concurrently; `out` is NULL or valid for a write.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_get_outputs(h: *mut CsImpact, out: *mut CsOutputs) -> CsStatus {
    guard("cs_impact_get_outputs", || {
        let h = unsafe { arg_mut(h, "h") }?;
        let out = unsafe { arg_mut(out, "out") }?;
        h.check_poisoned()?;
        *out = CsOutputs::from(&h.impact()?.outputs());
        Ok(CS_OK)
    })
}

/// The current outcome: `CS_OUTCOME_UNDECIDED` (0), `CS_OUTCOME_STUCK` (1),
/// `CS_OUTCOME_REBOUNDED` (2) or `CS_OUTCOME_FRAGMENTED` (3); -1 on failure (NULL handle, impact could not be built; see
/// `cs_last_error_message`).
///
/// # Safety
/// `h` is NULL or a live handle, not used concurrently.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_outcome(h: *mut CsImpact) -> c_int {
    let mut outcome: c_int = -1;
    let status = guard("cs_impact_outcome", || {
        let h = unsafe { arg_mut(h, "h") }?;
        h.check_poisoned()?;
        outcome = h.impact()?.outputs().outcome.code();
        Ok(CS_OK)
    });
    if status == CS_OK {
        outcome
    } else {
        -1
    }
}

/// The current physical time of the impact, s (0 before the first step); NaN if `h` is NULL
/// or poisoned by a panic (see `CS_ERR_PANIC`).
///
/// # Safety
/// `h` is NULL or a live handle, not used concurrently.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_time(h: *const CsImpact) -> f64 {
    guard("cs_impact_time", || {
        let h = unsafe { arg_ref(h, "h") }?;
        h.check_poisoned()?;
        Ok(h.impact.as_ref().map_or(0.0, Impact::time))
    })
}

/// The scene's upper bound of the simulated time `numerics.end_time`, s; NaN if `h` is NULL
/// or poisoned by a panic (see `CS_ERR_PANIC`).
///
/// # Safety
/// `h` is NULL or a live handle, not used concurrently.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_end_time(h: *const CsImpact) -> f64 {
    guard("cs_impact_end_time", || {
        let h = unsafe { arg_ref(h, "h") }?;
        h.check_poisoned()?;
        Ok(h.scene.numerics.end_time)
    })
}

/// Returns the impact to its start (time 0) with the same scene and the current inputs
/// (including inputs set while the previous impact ran). Returns `CS_OK` or `CS_ERR_NULL`.
///
/// # Safety
/// `h` is NULL or a live handle, not used concurrently.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_reset(h: *mut CsImpact) -> CsStatus {
    guard("cs_impact_reset", || {
        let h = unsafe { arg_mut(h, "h") }?;
        h.impact = None;
        h.started = false;
        h.failed = None;
        h.poisoned = false;
        Ok(CS_OK)
    })
}

/// Releases a handle and everything it owns. NULL is accepted and ignored. The handle must not
/// be used afterwards.
///
/// # Safety
/// `h` is NULL or a live handle from `cs_impact_new*` not freed before.
#[no_mangle]
pub unsafe extern "C" fn cs_impact_free(h: *mut CsImpact) {
    guard("cs_impact_free", || {
        if !h.is_null() {
            drop(unsafe { Box::from_raw(h) });
        }
        Ok(CS_OK)
    });
}

/// The message of the last failed `cs_` call on the calling thread ("" if none failed yet),
/// NUL-terminated UTF-8. Owned by the library: do not free it; it stays valid until the next
/// `cs_` call on the same thread (other than this one) and is never NULL.
#[no_mangle]
pub extern "C" fn cs_last_error_message() -> *const c_char {
    // Through the guard like every export; a failure here would return "" (static).
    guard("cs_last_error_message", || {
        Ok(LAST_ERROR
            .try_with(|e| e.borrow().as_ptr())
            .unwrap_or(c"".as_ptr()))
    })
}

/// The `CS_ABI_VERSION` the library was built with: a program compares it with the header's
/// before it hands the library any struct (`CsOutputs` grows when outputs are added).
#[no_mangle]
pub extern "C" fn cs_abi_version() -> c_int {
    CS_ABI_VERSION
}

/// The library version ("MAJOR.MINOR.PATCH"), NUL-terminated, static: never free it.
#[no_mangle]
pub extern "C" fn cs_version() -> *const c_char {
    guard("cs_version", || {
        Ok(concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast())
    })
}

/// Test hook: a step of `h` that panics midway (through the same path as `cs_impact_step`),
/// to check that the handle is poisoned until `cs_impact_reset`. Not exported from the shared
/// library and not in the header.
///
/// # Safety
/// As `cs_impact_step`.
#[doc(hidden)]
pub unsafe extern "C" fn cs_debug_panic_mid_step(h: *mut CsImpact) -> CsStatus {
    guard("cs_debug_panic_mid_step", || {
        let h = unsafe { arg_mut(h, "h") }?;
        h.step_with(|impact| {
            impact.step(1e-10)?;
            panic!("deliberate panic in the middle of a step")
        })?;
        Ok(CS_OK)
    })
}

/// Test hook: panics inside the guard, to check that a panic becomes `CS_ERR_PANIC` instead
/// of aborting the process. Not exported from the shared library and not in the header.
#[doc(hidden)]
pub extern "C" fn cs_debug_panic_in_guard() -> CsStatus {
    guard("cs_debug_panic_in_guard", || -> Result<CsStatus, Fault> {
        panic!("deliberate panic from the test hook")
    })
}
