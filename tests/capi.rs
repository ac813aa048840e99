//! The C ABI (src/capi.rs): the generated header is current, the C example builds and runs
//! against libcoldspray.so, and the ABI's contract (status codes, messages, NULL handling,
//! panics, lazy inputs, reset) holds when called directly from Rust.
//!
//! Regenerate the header: `COLDSPRAY_BLESS_HEADER=1 cargo test --release --test capi header`.

use coldspray::capi::*;
use std::ffi::{c_char, CStr, CString};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::ptr;

/// A small, fast scene (about 0.7 s): 6 particles across a 20 µm copper sphere at 500 m/s on
/// the default SPH copper substrate. (A rigid wall would be cheaper still, but the solver
/// currently fails on it with an inverted deformation gradient at ~29 ns.)
const SMALL_SCENE: &str = r#"
[particle]
material = "Cu-OFHC"
shape = "sphere"
diameter = 20e-6
velocity = 500.0
temperature = 293.0

[substrate]
kind = "sph"

[numerics]
resolution = 6
"#;

const CHUNK: f64 = 1e-9;

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn last_error() -> String {
    // SAFETY: the library returns a valid NUL-terminated string, never NULL.
    unsafe { CStr::from_ptr(cs_last_error_message()) }
        .to_str()
        .unwrap()
        .to_string()
}

/// Creates a handle from TOML text, panicking with the library's message on failure.
fn new_handle(toml: Option<&str>) -> *mut CsImpact {
    let text = toml.map(|t| CString::new(t).unwrap());
    let mut h: *mut CsImpact = ptr::null_mut();
    let ptr_text = text.as_ref().map_or(ptr::null(), |t| t.as_ptr());
    // SAFETY: valid string or NULL, valid out pointer.
    let st = unsafe { cs_impact_new(ptr_text, &mut h) };
    assert_eq!(st, CS_OK, "{}", last_error());
    assert!(!h.is_null());
    h
}

/// What examples/c/impact.c does, from Rust: 1 ns chunks until decided or the end time.
fn run_in_chunks(h: *mut CsImpact) -> CsOutputs {
    // SAFETY: live handle.
    unsafe {
        let end = cs_impact_end_time(h);
        loop {
            let outcome = cs_impact_outcome(h);
            assert!(outcome >= 0, "{}", last_error());
            let now = cs_impact_time(h);
            if outcome != CS_OUTCOME_UNDECIDED || now >= end * (1.0 - 1e-12) {
                break;
            }
            let dt = (end - now).min(CHUNK);
            assert_eq!(cs_impact_step(h, dt), CS_OK, "{}", last_error());
        }
        let mut out = CsOutputs::default();
        assert_eq!(
            cs_impact_get_outputs(h, &mut out),
            CS_OK,
            "{}",
            last_error()
        );
        out
    }
}

fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

// ---------------------------------------------------------------------------------------------
// Header

/// The committed src/coldspray.h equals what cbindgen generates from src/capi.rs with
/// cbindgen.toml (a stale header would silently mismatch the library's ABI).
#[test]
fn header_is_up_to_date() {
    let root = manifest_dir();
    let config = cbindgen::Config::from_file(root.join("cbindgen.toml")).expect("cbindgen.toml");
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(root.join("src/capi.rs"))
        .generate()
        .expect("cbindgen failed on src/capi.rs");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let generated = String::from_utf8(generated).unwrap();
    let path = root.join("src/coldspray.h");
    if std::env::var_os("COLDSPRAY_BLESS_HEADER").is_some() {
        // Regenerating is not checking: the run that blesses fails, the next one checks.
        std::fs::write(&path, &generated).unwrap();
        panic!(
            "src/coldspray.h regenerated; run the test again without COLDSPRAY_BLESS_HEADER \
             to check it"
        );
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "src/coldspray.h is stale or missing (it must equal cbindgen's output for src/capi.rs).\n\
         Regenerate it with:\n    COLDSPRAY_BLESS_HEADER=1 cargo test --release --test capi header\n\
         and commit the result."
    );
    for f in [
        "cs_impact_new",
        "cs_impact_new_from_path",
        "cs_impact_set_inputs",
        "cs_impact_step",
        "cs_impact_get_outputs",
        "cs_impact_outcome",
        "cs_impact_time",
        "cs_impact_reset",
        "cs_impact_free",
        "cs_last_error_message",
        "cs_version",
        "cs_abi_version",
    ] {
        assert!(committed.contains(&format!("{f}(")), "header lacks {f}");
    }
    assert!(!committed.contains("cs_debug_panic_in_guard"));
    assert!(committed.contains("#define CS_ERR_PANIC 6"));
}

// ---------------------------------------------------------------------------------------------
// Status codes, messages, NULL, panics: no solver needed.

/// The numeric status codes are a fixed contract with C callers.
#[test]
fn status_codes_are_fixed() {
    assert_eq!(
        [
            CS_OK,
            CS_ERR_NULL,
            CS_ERR_INVALID_ARGUMENT,
            CS_ERR_SCENE,
            CS_ERR_NUMERICAL,
            CS_ERR_IO,
            CS_ERR_PANIC,
            CS_ERR_TOO_LARGE
        ],
        [0, 1, 2, 3, 4, 5, 6, 7]
    );
    assert_eq!(
        [
            CS_OUTCOME_UNDECIDED,
            CS_OUTCOME_STUCK,
            CS_OUTCOME_REBOUNDED,
            CS_OUTCOME_FRAGMENTED
        ],
        [0, 1, 2, 3]
    );
}

/// cs_version is the crate version; cs_abi_version the header's CS_ABI_VERSION (3 since
/// `CsOutputs` gained `contact_work`), and `CsOutputs` has the layout of that version.
#[test]
fn version_is_the_crate_version() {
    // SAFETY: static NUL-terminated string.
    let v = unsafe { CStr::from_ptr(cs_version()) }.to_str().unwrap();
    assert_eq!(v, env!("CARGO_PKG_VERSION"));
    assert_eq!(cs_abi_version(), CS_ABI_VERSION);
    assert_eq!(CS_ABI_VERSION, 3);
    assert_eq!(std::mem::size_of::<CsOutputs>(), 27 * 8);
}

/// Every function given a NULL handle returns CS_ERR_NULL (or its failure value) and a
/// message naming the argument; cs_impact_free(NULL) is a no-op.
#[test]
fn null_handle_is_reported() {
    // SAFETY: NULL is what is being tested; every other pointer is valid.
    unsafe {
        let mut out = CsOutputs::default();
        assert_eq!(cs_impact_step(ptr::null_mut(), 1e-9), CS_ERR_NULL);
        assert!(last_error().contains("`h` is NULL"), "{}", last_error());
        assert_eq!(
            cs_impact_set_inputs(ptr::null_mut(), 500.0, 20e-6, 293.0),
            CS_ERR_NULL
        );
        assert!(
            last_error().contains("cs_impact_set_inputs"),
            "{}",
            last_error()
        );
        assert_eq!(
            cs_impact_get_outputs(ptr::null_mut(), &mut out),
            CS_ERR_NULL
        );
        assert_eq!(cs_impact_reset(ptr::null_mut()), CS_ERR_NULL);
        assert_eq!(cs_impact_outcome(ptr::null_mut()), -1);
        assert!(cs_impact_time(ptr::null()).is_nan());
        assert!(cs_impact_end_time(ptr::null()).is_nan());
        assert!(
            last_error().contains("cs_impact_end_time"),
            "{}",
            last_error()
        );
        cs_impact_free(ptr::null_mut());

        assert_eq!(cs_impact_new(ptr::null(), ptr::null_mut()), CS_ERR_NULL);
        assert!(last_error().contains("`out` is NULL"), "{}", last_error());
        let mut h: *mut CsImpact = ptr::null_mut();
        assert_eq!(cs_impact_new_from_path(ptr::null(), &mut h), CS_ERR_NULL);
        assert!(last_error().contains("`path` is NULL"), "{}", last_error());
        assert!(h.is_null());

        let h = new_handle(Some(SMALL_SCENE));
        assert_eq!(cs_impact_get_outputs(h, ptr::null_mut()), CS_ERR_NULL);
        assert!(last_error().contains("`out` is NULL"), "{}", last_error());
        cs_impact_free(h);
    }
}

/// Particle inputs that are NaN, infinite, zero or negative are refused with
/// CS_ERR_INVALID_ARGUMENT and a message naming the field; the handle keeps its inputs.
#[test]
fn bad_inputs_are_rejected_naming_the_field() {
    let h = new_handle(Some(SMALL_SCENE));
    let cases = [
        ((f64::NAN, 20e-6, 293.0), "particle.velocity"),
        ((0.0, 20e-6, 293.0), "particle.velocity"),
        ((-500.0, 20e-6, 293.0), "particle.velocity"),
        ((f64::INFINITY, 20e-6, 293.0), "particle.velocity"),
        ((500.0, -20e-6, 293.0), "particle.diameter"),
        ((500.0, f64::NAN, 293.0), "particle.diameter"),
        ((500.0, 0.0, 293.0), "particle.diameter"),
        ((500.0, 20e-6, f64::NAN), "particle.temperature"),
        ((500.0, 20e-6, -1.0), "particle.temperature"),
        // Finite and positive, but outside the scene's ranges (Scene::validate).
        ((5000.0, 20e-6, 293.0), "particle.velocity"),
        ((500.0, 1.0, 293.0), "particle.diameter"),
    ];
    for ((v, d, t), field) in cases {
        // SAFETY: live handle.
        let st = unsafe { cs_impact_set_inputs(h, v, d, t) };
        assert_eq!(st, CS_ERR_INVALID_ARGUMENT, "({v}, {d}, {t})");
        let msg = last_error();
        assert!(
            msg.contains(field),
            "({v}, {d}, {t}): message `{msg}` does not name {field}"
        );
    }
    // SAFETY: live handle.
    unsafe {
        assert_eq!(
            cs_impact_set_inputs(h, 600.0, 25e-6, 300.0),
            CS_OK,
            "{}",
            last_error()
        );
        assert_eq!(cs_impact_step(h, -1e-9), CS_ERR_INVALID_ARGUMENT);
        assert!(last_error().contains("dt_s"), "{}", last_error());
        assert_eq!(cs_impact_step(h, f64::NAN), CS_ERR_INVALID_ARGUMENT);
        cs_impact_free(h);
    }
}

/// A step whose end is not a finite time (1e308 s twice: 2e308 overflows to inf) is refused
/// with CS_ERR_INVALID_ARGUMENT naming dt_s; the time stays 1e308 s and the handle steps on
/// (the refusal is not a failed step).
#[test]
fn step_to_a_non_finite_time_is_refused() {
    let h = new_handle(Some(SMALL_SCENE));
    // SAFETY: live handle.
    unsafe {
        assert_eq!(cs_impact_step(h, 1e308), CS_OK, "{}", last_error());
        assert_eq!(cs_impact_time(h), 1e308);
        assert_eq!(cs_impact_step(h, 1e308), CS_ERR_INVALID_ARGUMENT);
        let msg = last_error();
        assert!(msg.contains("dt_s") && msg.contains("not finite"), "{msg}");
        assert_eq!(cs_impact_time(h), 1e308);
        assert_eq!(cs_impact_step(h, 1e-9), CS_OK, "{}", last_error());
        assert_eq!(cs_impact_time(h), 1e308 + 1e-9);
        cs_impact_free(h);
    }
}

/// Scene errors: bad TOML and unknown keys → CS_ERR_SCENE, a missing file → CS_ERR_IO, each
/// with a message; "" selects the default scene; *out is NULL after a failure.
#[test]
fn scene_errors_are_reported() {
    let mut h: *mut CsImpact = ptr::null_mut();
    let bad = CString::new("[particle\nvelocity = ").unwrap();
    // SAFETY: valid strings and out pointers throughout.
    unsafe {
        assert_eq!(cs_impact_new(bad.as_ptr(), &mut h), CS_ERR_SCENE);
        assert!(h.is_null());
        assert!(
            last_error().starts_with("cs_impact_new: scene"),
            "{}",
            last_error()
        );
        let unknown = CString::new("[particle]\nspeed = 3.0\n").unwrap();
        assert_eq!(cs_impact_new(unknown.as_ptr(), &mut h), CS_ERR_SCENE);
        assert!(last_error().contains("speed"), "{}", last_error());
        let missing = CString::new("/nonexistent/coldspray/scene.toml").unwrap();
        assert_eq!(cs_impact_new_from_path(missing.as_ptr(), &mut h), CS_ERR_IO);
        assert!(
            last_error().contains("/nonexistent/coldspray/scene.toml"),
            "{}",
            last_error()
        );
        // an endless file is refused after 64 MiB, not read until the host runs out of memory
        let endless = CString::new("/dev/zero").unwrap();
        assert_eq!(cs_impact_new_from_path(endless.as_ptr(), &mut h), CS_ERR_IO);
        assert!(
            last_error().contains("larger than 64 MiB"),
            "{}",
            last_error()
        );
        let invalid_utf8 = [0xffu8, 0xfe, 0];
        assert_eq!(
            cs_impact_new(invalid_utf8.as_ptr() as *const c_char, &mut h),
            CS_ERR_INVALID_ARGUMENT
        );
        assert!(last_error().contains("UTF-8"), "{}", last_error());
        let empty = CString::new("").unwrap();
        assert_eq!(
            cs_impact_new(empty.as_ptr(), &mut h),
            CS_OK,
            "{}",
            last_error()
        );
        assert_eq!(cs_impact_end_time(h), 300e-9, "default scene end time");
        cs_impact_free(h);
    }
}

/// A panic inside an exported function is caught by the guard: CS_ERR_PANIC and a message,
/// not an abort of the process.
#[test]
fn panic_is_caught_by_the_guard() {
    assert_eq!(cs_debug_panic_in_guard(), CS_ERR_PANIC);
    let msg = last_error();
    assert!(msg.contains("panic") && msg.contains("deliberate"), "{msg}");
}

/// A step that panics midway poisons its handle: every call but reset and free answers
/// CS_ERR_PANIC with a message saying so (instead of stepping on from a half-updated state);
/// cs_impact_reset rebuilds the impact and the handle runs normally again.
#[test]
fn panic_mid_step_poisons_the_handle_until_reset() {
    let h = new_handle(Some(SMALL_SCENE));
    // SAFETY: live handle, valid out pointer.
    unsafe {
        assert_eq!(cs_debug_panic_mid_step(h), CS_ERR_PANIC);
        assert!(last_error().contains("deliberate"), "{}", last_error());
        assert_eq!(cs_impact_step(h, CHUNK), CS_ERR_PANIC);
        assert!(last_error().contains("cs_impact_reset"), "{}", last_error());
        let mut out = CsOutputs::default();
        assert_eq!(cs_impact_get_outputs(h, &mut out), CS_ERR_PANIC);
        assert_eq!(cs_impact_outcome(h), -1);
        assert!(cs_impact_time(h).is_nan() && cs_impact_end_time(h).is_nan());
        assert_eq!(
            cs_impact_set_inputs(h, 400.0, 10e-6, 293.0),
            CS_ERR_PANIC,
            "{}",
            last_error()
        );
        assert_eq!(cs_impact_reset(h), CS_OK);
        assert_eq!(cs_impact_step(h, CHUNK), CS_OK, "{}", last_error());
        assert_eq!(cs_impact_get_outputs(h, &mut out), CS_OK);
        assert!(cs_impact_time(h) > 0.0);
        cs_impact_free(h);
    }
}

/// The last error message is per thread: a failure on one thread is not seen on another.
#[test]
fn last_error_is_thread_local() {
    // SAFETY: NULL handle on purpose.
    assert_eq!(
        unsafe { cs_impact_step(ptr::null_mut(), 1e-9) },
        CS_ERR_NULL
    );
    let here = last_error();
    let there = std::thread::spawn(last_error).join().unwrap();
    assert!(here.contains("NULL"));
    assert_eq!(there, "");
}

// ---------------------------------------------------------------------------------------------
// Stepping: these need the solver (src/impact.rs).

/// create → step → outputs → free: time advances by exactly the steps taken, and the outputs
/// mirror the Rust `Impact` stepped the same way (same struct, every field; with reference
/// updates on, so that their count is not 0).
#[test]
fn create_step_free_matches_rust_impact() {
    let toml = format!("{SMALL_SCENE}reference_update = 0.9\n");
    let h = new_handle(Some(&toml));
    let scene = coldspray::Scene::from_toml_str(&toml).unwrap();
    let mut reference = coldspray::Impact::new(&scene).unwrap();
    // SAFETY: live handle.
    unsafe {
        assert_eq!(cs_impact_time(h), 0.0);
        for _ in 0..5 {
            assert_eq!(cs_impact_step(h, CHUNK), CS_OK, "{}", last_error());
            reference.step(CHUNK).unwrap();
        }
        assert!(
            (cs_impact_time(h) - 5.0 * CHUNK).abs() < 1e-6 * CHUNK,
            "{}",
            cs_impact_time(h)
        );
        let mut out = CsOutputs::default();
        assert_eq!(
            cs_impact_get_outputs(h, &mut out),
            CS_OK,
            "{}",
            last_error()
        );
        let r = reference.outputs();
        assert_eq!(out.outcome, r.outcome.code());
        assert_eq!(out.steps, r.steps);
        assert_eq!(out.particles, r.particles as u64);
        assert!(out.particles > 0);
        for (name, a, b) in [
            ("time", out.time, r.time),
            (
                "initial_kinetic_energy",
                out.initial_kinetic_energy,
                r.initial_kinetic_energy,
            ),
            ("max_temperature", out.max_temperature, r.max_temperature),
            (
                "max_contact_force",
                out.max_contact_force,
                r.max_contact_force,
            ),
            (
                "largest_fragment_mass",
                out.largest_fragment_mass,
                r.largest_fragment_mass,
            ),
            ("hourglass_energy", out.hourglass_energy, r.hourglass_energy),
            (
                "hourglass_energy_peak",
                out.hourglass_energy_peak,
                r.hourglass_energy_peak,
            ),
            ("contact_work", out.contact_work, r.contact_work),
        ] {
            assert!(rel_diff(a, b) <= 1e-12, "{name}: C ABI {a} vs Rust {b}");
        }
        assert!(out.largest_fragment_mass > 0.0 && out.hourglass_energy_peak > 0.0);
        assert_eq!(
            (out.fragments, out.eroded_particles, out.added_mass),
            (r.fragments as u64, r.eroded_particles as u64, r.added_mass)
        );
        assert_eq!(out.reference_updates, u64::from(r.reference_updates));
        assert!(out.reference_updates > 0, "no reference update in 5 ns");
        assert_eq!(cs_impact_outcome(h), out.outcome);
        cs_impact_free(h);
    }
}

/// Inputs set before the first step apply to this impact: the initial kinetic energy
/// ½ m v² scales with (v₂/v₁)² at fixed diameter (same discretised mass). Inputs set after
/// stepping wait for cs_impact_reset.
#[test]
fn inputs_apply_at_the_next_impact_start() {
    let h = new_handle(Some(SMALL_SCENE));
    let ke = |h: *mut CsImpact| {
        let mut out = CsOutputs::default();
        // SAFETY: live handle.
        assert_eq!(
            unsafe { cs_impact_get_outputs(h, &mut out) },
            CS_OK,
            "{}",
            last_error()
        );
        out.initial_kinetic_energy
    };
    // SAFETY: live handle.
    unsafe {
        let ke500 = ke(h);
        assert!(ke500 > 0.0);
        assert_eq!(
            cs_impact_set_inputs(h, 600.0, 20e-6, 293.0),
            CS_OK,
            "{}",
            last_error()
        );
        let ke600 = ke(h);
        let expected = (600.0f64 / 500.0).powi(2);
        assert!(
            rel_diff(ke600 / ke500, expected) < 1e-12,
            "{} vs {expected}",
            ke600 / ke500
        );

        assert_eq!(cs_impact_step(h, CHUNK), CS_OK, "{}", last_error());
        assert_eq!(
            cs_impact_set_inputs(h, 500.0, 20e-6, 293.0),
            CS_OK,
            "{}",
            last_error()
        );
        assert!(
            rel_diff(ke(h), ke600) < 1e-15,
            "inputs changed a started impact"
        );
        assert_eq!(cs_impact_reset(h), CS_OK);
        assert_eq!(cs_impact_time(h), 0.0);
        assert!(
            rel_diff(ke(h), ke500) < 1e-12,
            "reset did not apply the pending inputs"
        );
        cs_impact_free(h);
    }
}

/// Reset returns to the start: running again after a reset gives the same outputs as a
/// fresh handle (the run is deterministic), outcome and all.
#[test]
fn reset_then_rerun_equals_fresh_run() {
    let h = new_handle(Some(SMALL_SCENE));
    let first = run_in_chunks(h);
    // SAFETY: live handle.
    assert_eq!(unsafe { cs_impact_reset(h) }, CS_OK);
    assert_eq!(unsafe { cs_impact_time(h) }, 0.0);
    let again = run_in_chunks(h);
    let fresh_h = new_handle(Some(SMALL_SCENE));
    let fresh = run_in_chunks(fresh_h);
    for (name, other) in [("after reset", again), ("fresh", fresh)] {
        assert_eq!(first.outcome, other.outcome, "{name}");
        assert_eq!(first.steps, other.steps, "{name}");
        for (field, a, b) in [
            ("time", first.time, other.time),
            (
                "rebound_velocity",
                first.rebound_velocity,
                other.rebound_velocity,
            ),
            (
                "adhesion_energy",
                first.adhesion_energy,
                other.adhesion_energy,
            ),
            ("plastic_work", first.plastic_work, other.plastic_work),
            (
                "max_temperature",
                first.max_temperature,
                other.max_temperature,
            ),
        ] {
            assert!(rel_diff(a, b) <= 1e-12, "{name}: {field} {a} vs {b}");
        }
    }
    // SAFETY: live handles, freed once.
    unsafe {
        cs_impact_free(h);
        cs_impact_free(fresh_h);
    }
}

// ---------------------------------------------------------------------------------------------
// From C

/// The directory holding the libcoldspray.so to link: found from this test binary's location
/// (target/<profile>/deps/capi-HASH). Cargo builds the cdylib into deps/ together with the
/// rlib this test links, and copies it up to target/<profile>/ only on `cargo build`; the
/// newer of the two is the one matching this test binary.
fn lib_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    let profile = deps.parent().unwrap();
    let mtime = |d: &Path| {
        std::fs::metadata(d.join("libcoldspray.so"))
            .and_then(|m| m.modified())
            .ok()
    };
    match (mtime(profile), mtime(deps)) {
        (Some(a), Some(b)) if a >= b => profile.to_path_buf(),
        (_, Some(_)) => deps.to_path_buf(),
        (Some(_), None) => profile.to_path_buf(),
        (None, None) => panic!(
            "libcoldspray.so not found in {} or {} (build it: cargo build --release)",
            profile.display(),
            deps.display()
        ),
    }
}

fn parse_key_values(stdout: &str) -> std::collections::HashMap<String, String> {
    stdout
        .lines()
        .filter_map(|l| l.split_once(": "))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

/// examples/c/impact.c compiles with the system C compiler against the committed header
/// (-Wall -Wextra -Werror -pedantic, C99), links libcoldspray.so, runs the small scene and
/// prints the same outcome, rebound velocity and adhesion energy as the same 1 ns stepping
/// through the ABI from Rust; a missing scene file makes it exit non-zero with the message.
///
/// (`cargo test` puts target/<profile> and deps/ on LD_LIBRARY_PATH, which would override
/// the rpath and could pick a stale copy: the example runs without it.)
#[test]
fn c_example_builds_and_runs() {
    let root = manifest_dir();
    let lib = lib_dir();
    let work = Path::new(env!("CARGO_TARGET_TMPDIR")).join("capi-c-example");
    std::fs::create_dir_all(&work).unwrap();
    let exe = work.join("impact");
    let status = Command::new("cc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I"])
        .arg(root.join("src"))
        .arg(root.join("examples/c/impact.c"))
        .arg("-L")
        .arg(&lib)
        .arg("-lcoldspray")
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-o")
        .arg(&exe)
        .status()
        .expect("running the system C compiler `cc`");
    assert!(status.success(), "compiling examples/c/impact.c failed");

    let missing = Command::new(&exe)
        .env_remove("LD_LIBRARY_PATH")
        .arg(work.join("no-such-scene.toml"))
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(
        err.contains("status 5") && err.contains("no-such-scene.toml"),
        "{err}"
    );

    let scene_path = work.join("small.toml");
    std::fs::write(&scene_path, SMALL_SCENE).unwrap();
    let run = Command::new(&exe)
        .env_remove("LD_LIBRARY_PATH")
        .arg(&scene_path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "impact exited with {:?}\nstdout:\n{stdout}\nstderr:\n{}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    let kv = parse_key_values(&stdout);
    let num = |k: &str| -> f64 {
        kv.get(k)
            .unwrap_or_else(|| panic!("no `{k}` in output:\n{stdout}"))
            .parse()
            .unwrap()
    };
    assert_eq!(kv["coldspray"], env!("CARGO_PKG_VERSION"));

    let h = new_handle(Some(SMALL_SCENE));
    let expected = run_in_chunks(h);
    // SAFETY: live handle.
    unsafe { cs_impact_free(h) };
    let names = ["undecided", "stuck", "rebounded"];
    assert_eq!(kv["outcome"], names[expected.outcome as usize], "{stdout}");
    assert_eq!(num("outcome_code") as i32, expected.outcome);
    for (key, want) in [
        ("time_s", expected.time),
        ("rebound_velocity_m_s", expected.rebound_velocity),
        ("adhesion_energy_J", expected.adhesion_energy),
    ] {
        let got = num(key);
        assert!(rel_diff(got, want) <= 1e-9, "{key}: C {got} vs Rust {want}");
    }
    assert_eq!(num("particles") as u64, expected.particles);
}
