//! The FMI layer through its C entry points (without a logger: a stable-Rust master cannot
//! define the C-variadic logger; the Python tests check the log messages).

use coldspray_fmu::exports::*;
use coldspray_fmu::fmi2::*;
use coldspray_fmu::instance::{resource_dir, state, Instance};
use coldspray_fmu::variables::GUID;
use std::ffi::{CStr, CString};
use std::path::PathBuf;
use std::ptr::{null, null_mut};

fn callbacks() -> Fmi2CallbackFunctions {
    Fmi2CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: null_mut(),
    }
}

fn instantiate_at(location: Option<&str>, guid: &str, kind: i32) -> Fmi2Component {
    let cb = callbacks();
    let name = CString::new("test").unwrap();
    let guid = CString::new(guid).unwrap();
    let loc = location.map(|l| CString::new(l).unwrap());
    unsafe {
        fmi2Instantiate(
            name.as_ptr(),
            kind,
            guid.as_ptr(),
            loc.as_ref().map_or(null(), |l| l.as_ptr()),
            &cb,
            FMI2_FALSE,
            FMI2_FALSE,
        )
    }
}

fn instantiate() -> Fmi2Component {
    instantiate_at(None, GUID, FMI2_CO_SIMULATION)
}

fn state_of(c: Fmi2Component) -> u32 {
    unsafe { (*(c as *const Instance)).state }
}

fn get_int(c: Fmi2Component, vr: u32) -> (Fmi2Status, i32) {
    let mut v = 0;
    let s = unsafe { fmi2GetInteger(c, &vr, 1, &mut v) };
    (s, v)
}

fn get_str(c: Fmi2Component, vr: u32) -> String {
    let mut p: Fmi2String = null();
    assert_eq!(unsafe { fmi2GetString(c, &vr, 1, &mut p) }, FMI2_OK);
    unsafe { CStr::from_ptr(p) }.to_str().unwrap().to_string()
}

/// An instance of a tiny rigid-wall scene (resolution 6, 100 ns), initialized at t = 0 and
/// stepped once by 1 ns. (Initialization returns fmi2Warning: adhesion, on by default, has no
/// effect on a rigid wall.)
fn stepped_tiny_instance() -> Fmi2Component {
    let text = "[substrate]\nkind = \"rigid\"\n[numerics]\nresolution = 6\nend_time = 1e-7\n";
    let t = CString::new(text).unwrap();
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2SetString(c, &114, 1, &t.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_WARNING);
        assert_eq!(fmi2DoStep(c, 0.0, 1e-9, FMI2_TRUE), FMI2_OK);
    }
    c
}

/// A temporary resources/ folder holding `default.toml` with `text`.
fn resources_with(tag: &str, text: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("coldspray-fmu-test-{tag}-{}", std::process::id()));
    let r = d.join("res dir");
    std::fs::create_dir_all(&r).unwrap();
    std::fs::write(r.join("default.toml"), text).unwrap();
    r
}

#[test]
fn version_and_platform() {
    assert_eq!(unsafe { CStr::from_ptr(fmi2GetVersion()) }, c"2.0");
    assert_eq!(
        unsafe { CStr::from_ptr(fmi2GetTypesPlatform()) },
        c"default"
    );
}

/// A wrong GUID, Model Exchange or a missing resources file make fmi2Instantiate return NULL.
#[test]
fn instantiate_rejects_bad_arguments() {
    assert!(instantiate_at(
        None,
        "{00000000-0000-0000-0000-000000000000}",
        FMI2_CO_SIMULATION
    )
    .is_null());
    assert!(instantiate_at(None, GUID, FMI2_MODEL_EXCHANGE).is_null());
    assert!(instantiate_at(
        Some("file:///nonexistent/coldspray/resources"),
        GUID,
        FMI2_CO_SIMULATION
    )
    .is_null());
    assert!(instantiate_at(Some("http://example.org/r"), GUID, FMI2_CO_SIMULATION).is_null());
    let c = instantiate();
    assert!(!c.is_null());
    unsafe { fmi2FreeInstance(c) };
    unsafe { fmi2FreeInstance(null_mut()) };
}

/// Resource locations decode with and without authority, percent-encoded.
#[test]
fn resource_locations_decode() {
    assert_eq!(
        resource_dir("file:///tmp/a%20b/resources").unwrap(),
        PathBuf::from("/tmp/a b/resources")
    );
    assert_eq!(
        resource_dir("file:/tmp/x").unwrap(),
        PathBuf::from("/tmp/x")
    );
    assert_eq!(
        resource_dir("file://localhost/tmp/y").unwrap(),
        PathBuf::from("/tmp/y")
    );
    assert_eq!(
        resource_dir("/plain/path").unwrap(),
        PathBuf::from("/plain/path")
    );
    assert!(resource_dir("file://otherhost/tmp").is_err());
    assert!(resource_dir("ftp://h/x").is_err());
}

/// The default scene comes from resources/default.toml via the resource URI (here with a
/// space, percent-encoded), in both URI spellings.
#[test]
fn default_scene_is_read_from_resources() {
    let r = resources_with(
        "res",
        "[numerics]\nresolution = 7\n[substrate]\nkind = \"rigid\"\n",
    );
    let path = r.to_str().unwrap().replace(' ', "%20");
    for uri in [format!("file://{path}"), format!("file:{path}")] {
        let c = instantiate_at(Some(&uri), GUID, FMI2_CO_SIMULATION);
        assert!(!c.is_null(), "{uri}");
        unsafe {
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
            assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        }
        assert_eq!(get_int(c, 104), (FMI2_OK, 7));
        assert_eq!(get_str(c, 102), "rigid");
        unsafe { fmi2FreeInstance(c) };
    }
}

/// Calls out of sequence give fmi2Error and the error state; fmi2Reset recovers.
#[test]
fn illegal_call_sequence_is_an_error_and_reset_recovers() {
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2DoStep(c, 0.0, 1e-9, FMI2_TRUE), FMI2_ERROR);
        assert_eq!(state_of(c), state::ERROR);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(state_of(c), state::INSTANTIATED);
        // Getters are not allowed before initialization mode.
        assert_eq!(get_int(c, 104).0, FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2Terminate(c), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2CancelStep(c), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_ERROR);
        fmi2FreeInstance(c);
    }
}

/// Unknown value references, wrong base types, outputs and NULL arrays are errors.
#[test]
fn bad_value_access_is_an_error() {
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        let mut x = 0.0;
        assert_eq!(fmi2GetReal(c, &999, 1, &mut x), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(
            fmi2GetReal(c, &104, 1, &mut x),
            FMI2_ERROR,
            "vr 104 is an Integer"
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(
            fmi2SetReal(c, &11, 1, &1.0),
            FMI2_ERROR,
            "rebound_velocity is an output"
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetReal(c, &1, 1, null()), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(
            fmi2SetReal(c, null(), 0, null()),
            FMI2_OK,
            "n = 0 needs no arrays"
        );
        fmi2FreeInstance(c);
    }
}

/// Bad inputs are rejected by fmi2SetReal with fmi2Error: NaN or negative diameter, zero
/// velocity, non-positive temperature.
#[test]
fn bad_inputs_are_rejected() {
    let c = instantiate();
    for (vr, v) in [
        (2u32, -1e-6),
        (2, f64::NAN),
        (1, 0.0),
        (3, -5.0),
        (1, f64::INFINITY),
        // outside the declared min/max, refused before initialization as after it
        (1, 5000.0),
        (1, 1e-4),
        (2, 1.0),
    ] {
        unsafe {
            assert_eq!(fmi2SetReal(c, &vr, 1, &v), FMI2_ERROR, "vr {vr} = {v}");
            assert_eq!(state_of(c), state::ERROR);
            assert_eq!(fmi2Reset(c), FMI2_OK);
        }
    }
    unsafe {
        assert_eq!(
            fmi2SetReal(c, [1, 2, 3].as_ptr(), 3, [600.0, 25e-6, 300.0].as_ptr()),
            FMI2_OK
        );
        fmi2FreeInstance(c);
    }
}

/// Parameter setters check their values (kind and contact method names, signs).
#[test]
fn parameter_setters_validate() {
    let c = instantiate();
    let bad = CString::new("granite").unwrap();
    let rigid = CString::new("rigid").unwrap();
    unsafe {
        assert_eq!(fmi2SetString(c, &102, 1, &bad.as_ptr()), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetString(c, &112, 1, &bad.as_ptr()), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetInteger(c, &104, 1, &-3), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetReal(c, &113, 1, &-1e-9), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetString(c, &102, 1, &rigid.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetInteger(c, &104, 1, &6), FMI2_OK);
        assert_eq!(fmi2SetBoolean(c, &111, 1, &FMI2_FALSE), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(get_str(c, 102), "rigid");
        assert_eq!(get_int(c, 104), (FMI2_OK, 6));
        let mut b = FMI2_TRUE;
        assert_eq!(fmi2GetBoolean(c, &111, 1, &mut b), FMI2_OK);
        assert_eq!(b, FMI2_FALSE);
        // fmi2Reset restores the start values.
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(get_str(c, 102), "sph");
        assert_eq!(get_int(c, 104), (FMI2_OK, 12));
        fmi2FreeInstance(c);
    }
}

/// FMU state get/set/serialize/deserialize round-trips the parameters and the call state.
#[test]
fn fmu_state_round_trip_before_initialization() {
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2SetInteger(c, &104, 1, &9), FMI2_OK);
        let mut s: Fmi2FmuState = null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut s), FMI2_OK);
        assert!(!s.is_null());
        let mut n = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(c, s, &mut n), FMI2_OK);
        let mut buf = vec![0 as Fmi2Byte; n];
        assert_eq!(fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), n), FMI2_OK);
        assert_eq!(
            fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), n - 1),
            FMI2_ERROR
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);

        assert_eq!(fmi2SetInteger(c, &104, 1, &20), FMI2_OK);
        assert_eq!(fmi2SetFMUstate(c, s), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(get_int(c, 104), (FMI2_OK, 9));

        // Reuse of an existing state object, then deserialize into a fresh one.
        assert_eq!(fmi2SetInteger(c, &104, 1, &11), FMI2_OK);
        assert_eq!(fmi2GetFMUstate(c, &mut s), FMI2_OK);
        let mut d: Fmi2FmuState = null_mut();
        assert_eq!(fmi2DeSerializeFMUstate(c, buf.as_ptr(), n, &mut d), FMI2_OK);
        assert_eq!(fmi2SetFMUstate(c, d), FMI2_OK);
        assert_eq!(
            state_of(c),
            state::INSTANTIATED,
            "the serialized state was instantiated"
        );
        assert_eq!(fmi2SetFMUstate(c, s), FMI2_OK);
        assert_eq!(state_of(c), state::INITIALIZATION_MODE);
        assert_eq!(get_int(c, 104), (FMI2_OK, 11));

        assert_eq!(fmi2FreeFMUstate(c, &mut s), FMI2_OK);
        assert!(s.is_null());
        assert_eq!(fmi2FreeFMUstate(c, &mut d), FMI2_OK);
        // FMI 2.0 §2.1.8: a null pointer is ignored (and the instance keeps its state)
        assert_eq!(fmi2FreeFMUstate(c, null_mut()), FMI2_OK);
        assert_eq!(state_of(c), state::INITIALIZATION_MODE);
        let junk = b"{\"format\":\"x\"}";
        assert_eq!(
            fmi2DeSerializeFMUstate(c, junk.as_ptr() as *const Fmi2Byte, junk.len(), &mut d),
            FMI2_ERROR
        );
        fmi2FreeInstance(c);
    }
}

/// Unsupported functions return fmi2Error.
#[test]
fn unsupported_functions_are_errors() {
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        let mut x = 0.0;
        assert_eq!(
            fmi2GetDirectionalDerivative(c, &11, 1, &1, 1, &1.0, &mut x),
            FMI2_ERROR
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(fmi2SetRealInputDerivatives(c, &1, 1, &1, &1.0), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        let names = [c"logEvents".as_ptr(), c"noSuchCategory".as_ptr()];
        assert_eq!(
            fmi2SetDebugLogging(c, FMI2_TRUE, 1, names.as_ptr()),
            FMI2_OK
        );
        assert_eq!(
            fmi2SetDebugLogging(c, FMI2_TRUE, 2, names.as_ptr()),
            FMI2_ERROR
        );
        fmi2FreeInstance(c);
    }
}

/// A status the FMU cannot give is fmi2Discard (FMI 2.0 §2.1.3: "fmi2Discard is returned also
/// if the slave is not able to return the required status information"), and the instance
/// stays usable: the next step goes on from where it was.
#[test]
fn unavailable_status_is_discard_and_keeps_the_instance() {
    let c = stepped_tiny_instance();
    unsafe {
        let mut st = FMI2_ERROR;
        assert_eq!(fmi2GetStatus(c, FMI2_PENDING_STATUS, &mut st), FMI2_DISCARD);
        assert_eq!(fmi2GetStatus(c, FMI2_DO_STEP_STATUS, &mut st), FMI2_OK);
        assert_eq!(st, FMI2_OK);
        let mut s: Fmi2String = null();
        assert_eq!(
            fmi2GetStringStatus(c, FMI2_PENDING_STATUS, &mut s),
            FMI2_DISCARD
        );
        let (mut x, mut i, mut b) = (0.0, 0, FMI2_TRUE);
        assert_eq!(
            fmi2GetRealStatus(c, FMI2_PENDING_STATUS, &mut x),
            FMI2_DISCARD
        );
        assert_eq!(
            fmi2GetIntegerStatus(c, FMI2_PENDING_STATUS, &mut i),
            FMI2_DISCARD
        );
        assert_eq!(
            fmi2GetBooleanStatus(c, FMI2_DO_STEP_STATUS, &mut b),
            FMI2_DISCARD
        );
        assert_eq!(state_of(c), state::STEP_COMPLETE);
        assert_eq!(
            fmi2GetRealStatus(c, FMI2_LAST_SUCCESSFUL_TIME, &mut x),
            FMI2_OK
        );
        assert_eq!(x, 1e-9);
        assert_eq!(fmi2DoStep(c, 1e-9, 1e-9, FMI2_TRUE), FMI2_OK);
        fmi2FreeInstance(c);
    }
}

/// Two instances keep separate data.
#[test]
fn instances_are_independent() {
    let a = instantiate();
    let b = instantiate();
    unsafe {
        assert_eq!(fmi2SetInteger(a, &104, 1, &5), FMI2_OK);
        assert_eq!(fmi2SetInteger(b, &104, 1, &8), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(a), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(b), FMI2_OK);
        assert_eq!(get_int(a, 104), (FMI2_OK, 5));
        assert_eq!(get_int(b, 104), (FMI2_OK, 8));
        fmi2FreeInstance(a);
        assert_eq!(get_int(b, 104), (FMI2_OK, 8));
        fmi2FreeInstance(b);
    }
}

/// Runs the FMU through the C ABI to `end` on a tiny rigid scene with end_time = `end` and
/// checks it against Impact::run for two communication steps (the component keeps its own
/// time grid, so the results are bit-identical).
fn tiny_run_matches_impact_run(end: f64, outcome: coldspray::Outcome) {
    let text =
        format!("[substrate]\nkind = \"rigid\"\n[numerics]\nresolution = 6\nend_time = {end:e}\n");
    let (scene, _) = coldspray_fmu::model::overlay_scene(
        &coldspray_fmu::model::parse_scene(coldspray::scene::DEFAULT_SCENE).unwrap(),
        &text,
        &Default::default(),
    )
    .unwrap();
    let reference = coldspray::Impact::new(&scene).unwrap().run().unwrap();
    // the case this run is meant to exercise (decided or not by `end`)
    assert_eq!(reference.outcome, outcome, "at {end:e} s");
    for h in [1e-9, 2.5e-9] {
        let c = instantiate();
        let t = CString::new(text.as_str()).unwrap();
        unsafe {
            assert_eq!(fmi2SetString(c, &114, 1, &t.as_ptr()), FMI2_OK);
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
            assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
            assert_eq!(fmi2ExitInitializationMode(c), FMI2_WARNING);
            let mut time = 0.0;
            while time < end * (1.0 - 1e-9) {
                assert_eq!(fmi2DoStep(c, time, h, FMI2_TRUE), FMI2_OK);
                time += h;
            }
            let mut out = [0.0; 7];
            let vrs = [11, 12, 13, 14, 15, 16, 17];
            assert_eq!(fmi2GetReal(c, vrs.as_ptr(), 7, out.as_mut_ptr()), FMI2_OK);
            let r = &reference;
            let expected = [
                r.rebound_velocity,
                r.adhesion_energy,
                r.plastic_work,
                r.max_temperature,
                r.energy_error,
                r.restitution,
                r.contact_time,
            ];
            assert_eq!(out, expected, "h = {h}");
            assert_eq!(get_int(c, 10), (FMI2_OK, reference.outcome.code()));
            assert_eq!(get_int(c, 18), (FMI2_OK, 1));
            fmi2FreeInstance(c);
        }
    }
}

/// The tiny impact decides (rebounds) well before 150 ns.
#[test]
fn decided_run_matches_impact_run() {
    tiny_run_matches_impact_run(150e-9, coldspray::Outcome::Rebounded);
}

/// At 60 ns the tiny impact is still undecided: the FMU stepped to end_time must have taken
/// exactly the internal steps of Impact::run (needs run() to stop at the last internal step
/// ending at or before end_time, as step() does).
#[test]
fn undecided_run_matches_impact_run() {
    tiny_run_matches_impact_run(60e-9, coldspray::Outcome::Undecided);
}

/// The communication-point rules hold at any start time: with an experiment of nanoseconds
/// starting at 2 s, a first step that does not start at the start time, a skipped step and a
/// step past the stop time are errors, and fmi2Terminated turns true at the stop time, not
/// before (the tolerance was 1e-9 of the absolute time, 2 ns there: two steps).
#[test]
fn time_rules_hold_at_a_late_start_time() {
    let text = "[substrate]\nkind = \"rigid\"\n[numerics]\nresolution = 6\nend_time = 1e-7\n";
    let t = CString::new(text).unwrap();
    let (t0, h) = (2.0, 1e-9);
    let stop = t0 + 5.0 * h;
    let start = |c: Fmi2Component| unsafe {
        assert_eq!(fmi2SetString(c, &114, 1, &t.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, t0, FMI2_TRUE, stop), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_WARNING);
    };
    let terminated = |c: Fmi2Component| {
        let mut v = FMI2_FALSE;
        assert_eq!(
            unsafe { fmi2GetBooleanStatus(c, FMI2_TERMINATED, &mut v) },
            FMI2_OK
        );
        v == FMI2_TRUE
    };
    let c = instantiate();
    unsafe {
        start(c);
        assert_eq!(
            fmi2DoStep(c, t0 + h, h, FMI2_TRUE),
            FMI2_ERROR,
            "late first step"
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);
        start(c);
        assert_eq!(fmi2DoStep(c, t0, h, FMI2_TRUE), FMI2_OK);
        assert_eq!(
            fmi2DoStep(c, t0 + 2.0 * h, h, FMI2_TRUE),
            FMI2_ERROR,
            "skipped step"
        );
        assert_eq!(fmi2Reset(c), FMI2_OK);
        start(c);
        for k in 0..5 {
            assert!(!terminated(c), "terminated before step {k}");
            // fmpy's points: start + n · interval
            let tk = t0 + k as f64 * h;
            let next = t0 + (k + 1) as f64 * h;
            assert_eq!(fmi2DoStep(c, tk, next - tk, FMI2_TRUE), FMI2_OK, "step {k}");
        }
        assert!(terminated(c));
        assert_eq!(
            fmi2DoStep(c, stop, h, FMI2_TRUE),
            FMI2_ERROR,
            "past the stop time"
        );
        fmi2FreeInstance(c);
    }
}

/// A refused fmi2SetReal leaves the input as it was: a particle temperature above the melting
/// point, refused once an impact exists, is not what fmi2GetReal reports afterwards.
#[test]
fn refused_input_is_not_stored() {
    let c = stepped_tiny_instance();
    unsafe {
        let mut before = 0.0;
        assert_eq!(fmi2GetReal(c, &3, 1, &mut before), FMI2_OK);
        assert_eq!(fmi2SetReal(c, &3, 1, &1500.0), FMI2_ERROR);
        let mut after = 0.0;
        assert_eq!(fmi2GetReal(c, &3, 1, &mut after), FMI2_OK);
        assert_eq!(after, before);
        fmi2FreeInstance(c);
    }
}

/// A step whose end is not a finite time (1e308 s twice: 2e308 overflows to inf) is refused
/// with fmi2Error before anything moves: the last successful time stays 1e308 s, and the
/// instance goes on from an FMU state taken before the refused step.
#[test]
fn step_to_a_non_finite_time_is_refused() {
    let c = stepped_tiny_instance();
    let time = |c: Fmi2Component| unsafe { (*(c as *const Instance)).time };
    unsafe {
        assert_eq!(fmi2DoStep(c, 1e-9, 1e308, FMI2_TRUE), FMI2_OK);
        assert_eq!(time(c), 1e-9 + 1e308);
        let mut saved: Fmi2FmuState = null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut saved), FMI2_OK);
        let t = time(c);
        assert_eq!(fmi2DoStep(c, t, 1e308, FMI2_TRUE), FMI2_ERROR);
        assert_eq!(state_of(c), state::ERROR);
        assert_eq!(time(c), t, "the refused step moved the time");
        assert_eq!(fmi2SetFMUstate(c, saved), FMI2_OK);
        assert_eq!(fmi2DoStep(c, t, 1e-9, FMI2_TRUE), FMI2_OK);
        let mut last = 0.0;
        assert_eq!(
            fmi2GetRealStatus(c, FMI2_LAST_SUCCESSFUL_TIME, &mut last),
            FMI2_OK
        );
        assert!(last.is_finite() && last == t + 1e-9, "{last}");
        assert_eq!(fmi2FreeFMUstate(c, &mut saved), FMI2_OK);
        fmi2FreeInstance(c);
    }
}

/// In the error state an FMU state can be taken and serialized (FMI 2.0 §2.1.8: for
/// debugging), but not restored: fmi2SetFMUstate of it is fmi2Error, the same after a
/// serialize / deserialize round trip, and fmi2Reset or a state taken before the error recovers.
#[test]
fn a_state_taken_in_the_error_state_is_kept_for_inspection_only() {
    let c = stepped_tiny_instance();
    let time = |c: Fmi2Component| unsafe { (*(c as *const Instance)).time };
    unsafe {
        let mut good: Fmi2FmuState = null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut good), FMI2_OK);
        let t = time(c);
        assert_eq!(fmi2DoStep(c, t + 1.0, 1e-9, FMI2_TRUE), FMI2_ERROR);
        assert_eq!(state_of(c), state::ERROR);
        let mut bad: Fmi2FmuState = null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut bad), FMI2_OK);
        let mut n = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(c, bad, &mut n), FMI2_OK);
        let mut buf = vec![0 as Fmi2Byte; n];
        assert_eq!(fmi2SerializeFMUstate(c, bad, buf.as_mut_ptr(), n), FMI2_OK);
        let text = String::from_utf8(buf.iter().map(|&b| b as u8).collect()).unwrap();
        assert!(text.contains("coldspray-fmu-state/"), "{}", &text[..80]);
        assert_eq!(fmi2SetFMUstate(c, bad), FMI2_ERROR);
        let mut copy: Fmi2FmuState = null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate(c, buf.as_ptr(), n, &mut copy),
            FMI2_OK
        );
        assert_eq!(fmi2SetFMUstate(c, copy), FMI2_ERROR);
        assert_eq!(state_of(c), state::ERROR);
        // A state taken before the error brings the instance back where it was.
        assert_eq!(fmi2SetFMUstate(c, good), FMI2_OK);
        assert_eq!(state_of(c), state::STEP_COMPLETE);
        assert_eq!(fmi2DoStep(c, t, 1e-9, FMI2_TRUE), FMI2_OK);
        // Restoring the error state from a working instance is refused too.
        assert_eq!(fmi2SetFMUstate(c, bad), FMI2_ERROR);
        assert_eq!(fmi2Reset(c), FMI2_OK);
        assert_eq!(state_of(c), state::INSTANTIATED);
        for s in [&mut good, &mut bad, &mut copy] {
            assert_eq!(fmi2FreeFMUstate(c, s), FMI2_OK);
        }
        fmi2FreeInstance(c);
    }
}

/// FMI gives the order of fmi2Set calls no meaning: `accuracy` = "draft" and `resolution` = 20
/// give the explicit resolution and the preset's Courant number in either order, read back in
/// initialization mode and run after fmi2ExitInitializationMode.
#[test]
fn accuracy_and_resolution_in_either_order() {
    let text =
        CString::new("[substrate]\nkind = \"rigid\"\n[numerics]\nend_time = 1e-7\n").unwrap();
    let draft = CString::new("draft").unwrap();
    let (_, draft_cfl) = coldspray::scene::Accuracy::Draft.numerics();
    for accuracy_first in [true, false] {
        let c = instantiate();
        unsafe {
            assert_eq!(fmi2SetString(c, &114, 1, &text.as_ptr()), FMI2_OK);
            if accuracy_first {
                assert_eq!(fmi2SetString(c, &115, 1, &draft.as_ptr()), FMI2_OK);
                assert_eq!(fmi2SetInteger(c, &104, 1, &20), FMI2_OK);
            } else {
                assert_eq!(fmi2SetInteger(c, &104, 1, &20), FMI2_OK);
                assert_eq!(fmi2SetString(c, &115, 1, &draft.as_ptr()), FMI2_OK);
            }
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
            assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
            let what = format!("accuracy first: {accuracy_first}");
            assert_eq!(get_str(c, 115), "draft", "{what}");
            assert_eq!(get_int(c, 104), (FMI2_OK, 20), "{what}");
            assert_ne!(fmi2ExitInitializationMode(c), FMI2_ERROR, "{what}");
            assert_eq!(get_str(c, 115), "draft", "{what}");
            assert_eq!(get_int(c, 104), (FMI2_OK, 20), "{what}");
            let n = (*(c as *const Instance)).data.scene.numerics;
            assert_eq!((n.resolution, n.cfl), (20, draft_cfl), "{what}");
            fmi2FreeInstance(c);
        }
    }
}

/// Parameters set explicitly win over the `scene` text, which supplies everything else:
/// resolution 20 and substrate_kind "rigid" stay against the text's 6 and "sph", the text's
/// end time is used. A parameter set to its own start value is not explicit.
#[test]
fn explicit_parameters_win_over_the_scene_text() {
    let text =
        CString::new("[numerics]\nresolution = 6\nend_time = 1e-7\n[substrate]\nkind = \"sph\"\n")
            .unwrap();
    let rigid = CString::new("rigid").unwrap();
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2SetInteger(c, &104, 1, &20), FMI2_OK);
        assert_eq!(fmi2SetString(c, &102, 1, &rigid.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetString(c, &114, 1, &text.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        // warns: the overridden keys (and adhesion on the rigid wall)
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_WARNING);
        assert_eq!(get_int(c, 104), (FMI2_OK, 20));
        assert_eq!(get_str(c, 102), "rigid");
        let mut end = 0.0;
        assert_eq!(fmi2GetReal(c, &113, 1, &mut end), FMI2_OK);
        assert_eq!(end, 1e-7);
        fmi2FreeInstance(c);
    }
    // A parameter set to its start value counts as not set (importers that apply every start
    // value must not cancel the text): resolution 12, its start, then the text's 6 is used.
    let c = instantiate();
    unsafe {
        assert_eq!(fmi2SetInteger(c, &104, 1, &12), FMI2_OK);
        assert_eq!(fmi2SetString(c, &102, 1, &rigid.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetString(c, &114, 1, &text.as_ptr()), FMI2_OK);
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
        assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
        assert_eq!(fmi2ExitInitializationMode(c), FMI2_WARNING);
        assert_eq!(get_int(c, 104), (FMI2_OK, 6));
        assert_eq!(get_str(c, 102), "rigid");
        fmi2FreeInstance(c);
    }
}

/// A call that warns returns fmi2Warning, not fmi2OK, whether or not logStatusWarning is
/// enabled (here debug logging is off): a rigid wall with adhesion on (the default) warns
/// that adhesion has no effect there; the next call, which does not warn, returns fmi2OK; with
/// adhesion off fmi2ExitInitializationMode returns fmi2OK.
#[test]
fn a_call_that_warns_returns_fmi2_warning() {
    let text = CString::new("[substrate]\nkind = \"rigid\"\n[numerics]\nresolution = 6\n").unwrap();
    for adhesion in [true, false] {
        let c = instantiate();
        let flag = if adhesion { FMI2_TRUE } else { FMI2_FALSE };
        unsafe {
            assert_eq!(fmi2SetString(c, &114, 1, &text.as_ptr()), FMI2_OK);
            assert_eq!(fmi2SetBoolean(c, &111, 1, &flag), FMI2_OK);
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), FMI2_OK);
            assert_eq!(fmi2EnterInitializationMode(c), FMI2_OK);
            let expected = if adhesion { FMI2_WARNING } else { FMI2_OK };
            assert_eq!(
                fmi2ExitInitializationMode(c),
                expected,
                "adhesion {adhesion}"
            );
            assert_eq!(fmi2DoStep(c, 0.0, 1e-9, FMI2_TRUE), FMI2_OK);
            fmi2FreeInstance(c);
        }
    }
}

/// fmi2Reset returns to the state after fmi2Instantiate, debug logging included: what
/// fmi2SetDebugLogging changed since is undone, in both directions.
#[test]
fn reset_restores_the_logging_of_instantiate() {
    use coldspray_fmu::instance::category;
    let enabled = |c: Fmi2Component| unsafe { (*(c as *const Instance)).log.enabled() };
    for logging_on in [false, true] {
        let cb = callbacks();
        let name = CString::new("logging").unwrap();
        let guid = CString::new(GUID).unwrap();
        let flag = if logging_on { FMI2_TRUE } else { FMI2_FALSE };
        let c = unsafe {
            fmi2Instantiate(
                name.as_ptr(),
                FMI2_CO_SIMULATION,
                guid.as_ptr(),
                null(),
                &cb,
                FMI2_FALSE,
                flag,
            )
        };
        assert!(!c.is_null());
        let initial = if logging_on {
            category::EVERY
        } else {
            category::ALWAYS
        };
        assert_eq!(enabled(c), initial);
        let other = if logging_on { FMI2_FALSE } else { FMI2_TRUE };
        unsafe {
            assert_eq!(fmi2SetDebugLogging(c, other, 0, null()), FMI2_OK);
            assert_ne!(enabled(c), initial);
            assert_eq!(fmi2Reset(c), FMI2_OK);
            assert_eq!(enabled(c), initial, "loggingOn {logging_on}");
            fmi2FreeInstance(c);
        }
    }
}
