//! The 34 exported FMI 2.0 functions (25 common + 9 Co-Simulation), plain names.
//!
//! Every function body runs inside [`guard`]: NULL instance check, the call-sequence prologue
//! ([`Instance::check_state`], "Illegal call sequence"), `catch_unwind` (a panic becomes
//! fmi2Error, or NULL for fmi2Instantiate; a panic must never cross the C boundary), and on any
//! failure one place that logs the reason and enters the error state.
//!
//! # Safety
//! All functions are called by an FMI master under the FMI 2.0 contract: `c` is NULL or a pointer
//! returned by `fmi2Instantiate` and not yet freed; array arguments point to at least `n`
//! elements; strings are NUL-terminated. NULL arrays with `n > 0` are reported as errors.
#![allow(non_snake_case, clippy::missing_safety_doc)]

use crate::fmi2::*;
use crate::instance::{load_default_scene, mask, CallResult, Instance, LogSink, StateBox};
use crate::variables::GUID;
use std::ffi::{c_char, c_int, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr::null_mut;

/// Text of a panic payload.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

/// Runs `f` on the instance behind `c` if `func` is allowed in its state; fmi2OK becomes
/// fmi2Warning when `f` warned ([`Instance::warn`]).
unsafe fn guard(
    c: Fmi2Component,
    func: &str,
    allowed: u32,
    f: impl FnOnce(&mut Instance) -> CallResult,
) -> Fmi2Status {
    if c.is_null() {
        return FMI2_ERROR;
    }
    // SAFETY: `c` came from fmi2Instantiate (FMI contract).
    let inst = unsafe { &mut *(c as *mut Instance) };
    inst.take_warned();
    let r = catch_unwind(AssertUnwindSafe(|| {
        inst.check_state(func, allowed)?;
        f(inst)
    }));
    let warned = inst.take_warned();
    let msg = match r {
        // a call that warned returns fmi2Warning (FMI 2.0 §2.1.3), not fmi2OK
        Ok(Ok(FMI2_OK)) if warned => return FMI2_WARNING,
        Ok(Ok(status)) => return status,
        // every message names the call (a NULL out pointer's said only "value is NULL")
        Ok(Err(msg)) if msg.starts_with("fmi2") => msg,
        Ok(Err(msg)) => format!("{func}: {msg}"),
        Err(p) => format!("{func}: internal error (panic): {}", panic_text(&*p)),
    };
    let _ = catch_unwind(AssertUnwindSafe(|| inst.fail(&msg)));
    FMI2_ERROR
}

/// `n` elements at `p` as a slice (empty for n = 0; an error for NULL with n > 0).
unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], String> {
    if n == 0 {
        Ok(&[])
    } else if p.is_null() {
        Err(format!("{what} is NULL"))
    } else {
        // SAFETY: the master passes `n` valid elements (FMI contract).
        Ok(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], String> {
    if n == 0 {
        Ok(&mut [])
    } else if p.is_null() {
        Err(format!("{what} is NULL"))
    } else {
        // SAFETY: as for `slice`.
        Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// Writes through an out pointer (an error for NULL).
unsafe fn put<T>(p: *mut T, v: T, what: &str) -> Result<(), String> {
    if p.is_null() {
        return Err(format!("{what} is NULL"));
    }
    // SAFETY: non-NULL out pointer from the master.
    unsafe { p.write(v) };
    Ok(())
}

unsafe fn opt_cstr<'a>(p: *const c_char) -> Option<&'a CStr> {
    // SAFETY: NUL-terminated string from the master, or NULL.
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) })
}

// ------------------------------------------------------------------------------------------
// Inquire version numbers, logging
// ------------------------------------------------------------------------------------------

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: Fmi2Boolean,
    n_categories: usize,
    categories: *const Fmi2String,
) -> Fmi2Status {
    guard(c, "fmi2SetDebugLogging", mask::SET_DEBUG_LOGGING, |i| {
        let f = "fmi2SetDebugLogging";
        let cats =
            slice(categories, n_categories, "categories[]").map_err(|e| format!("{f}: {e}"))?;
        let mut names = Vec::with_capacity(cats.len());
        for p in cats {
            let s = opt_cstr(*p).ok_or_else(|| format!("{f}: a category is NULL"))?;
            names.push(s.to_string_lossy().into_owned());
        }
        i.log
            .set(logging_on != FMI2_FALSE, &names)
            .map_err(|e| format!("{f}: {e}"))?;
        Ok(FMI2_OK)
    })
}

// ------------------------------------------------------------------------------------------
// Creation and destruction
// ------------------------------------------------------------------------------------------

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: Fmi2String,
    fmu_type: c_int,
    fmu_guid: Fmi2String,
    fmu_resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    if functions.is_null() {
        return null_mut();
    }
    // The callbacks struct is valid only during this call: copy its fields.
    // SAFETY: non-NULL, points to an fmi2CallbackFunctions (FMI contract).
    let (logger, env) = unsafe { ((*functions).logger, (*functions).component_environment) };
    let name = opt_cstr(instance_name).map(|s| s.to_string_lossy().into_owned());
    let display = name.clone().unwrap_or_else(|| "ColdSprayImpact".into());
    let on = logging_on != FMI2_FALSE;
    let r = catch_unwind(AssertUnwindSafe(|| -> Result<Box<Instance>, String> {
        let f = "fmi2Instantiate";
        let name = name.ok_or_else(|| format!("{f}: instanceName is NULL"))?;
        if fmu_type != FMI2_CO_SIMULATION {
            return Err(format!(
                "{f}: fmuType {fmu_type} is not supported: this FMU is Co-Simulation only (fmi2CoSimulation = 1)"
            ));
        }
        let guid = opt_cstr(fmu_guid).map(|s| s.to_string_lossy().into_owned());
        if guid.as_deref() != Some(GUID) {
            return Err(format!(
                "{f}: GUID {} does not match this binary's {GUID}",
                guid.as_deref().unwrap_or("NULL")
            ));
        }
        let loc = match opt_cstr(fmu_resource_location) {
            Some(s) => Some(
                s.to_str()
                    .map_err(|_| format!("{f}: fmuResourceLocation is not UTF-8"))?
                    .to_string(),
            ),
            None => None,
        };
        let (scene, _dir) = load_default_scene(loc.as_deref()).map_err(|e| format!("{f}: {e}"))?;
        let inst = Instance::new(LogSink::new(&name, logger, env, on), scene);
        if loc.as_deref().is_none_or(str::is_empty) {
            inst.warn(&format!(
                "{f}: no fmuResourceLocation: using the default scene built into the binary"
            ));
        }
        Ok(Box::new(inst))
    }));
    let msg = match r {
        Ok(Ok(inst)) => return Box::into_raw(inst) as Fmi2Component,
        Ok(Err(msg)) => msg,
        Err(p) => format!(
            "fmi2Instantiate: internal error (panic): {}",
            panic_text(&*p)
        ),
    };
    let _ = catch_unwind(AssertUnwindSafe(|| {
        LogSink::new(&display, logger, env, on).log(
            FMI2_ERROR,
            crate::instance::category::ERROR,
            &msg,
        )
    }));
    null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if c.is_null() {
        return;
    }
    // SAFETY: `c` came from fmi2Instantiate and is freed once (FMI contract).
    let _ = catch_unwind(AssertUnwindSafe(|| {
        drop(unsafe { Box::from_raw(c as *mut Instance) })
    }));
}

// ------------------------------------------------------------------------------------------
// Initialization, termination, reset
// ------------------------------------------------------------------------------------------

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: Fmi2Real,
    start_time: Fmi2Real,
    stop_time_defined: Fmi2Boolean,
    stop_time: Fmi2Real,
) -> Fmi2Status {
    guard(c, "fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |i| {
        i.setup_experiment(
            start_time,
            (stop_time_defined != FMI2_FALSE).then_some(stop_time),
        )
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    guard(
        c,
        "fmi2EnterInitializationMode",
        mask::ENTER_INITIALIZATION_MODE,
        |i| i.enter_initialization_mode(),
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    guard(
        c,
        "fmi2ExitInitializationMode",
        mask::EXIT_INITIALIZATION_MODE,
        |i| i.exit_initialization_mode(),
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    guard(c, "fmi2Terminate", mask::TERMINATE, |i| i.terminate())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    guard(c, "fmi2Reset", mask::RESET, |i| i.reset())
}

// ------------------------------------------------------------------------------------------
// Getters and setters
// ------------------------------------------------------------------------------------------

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    guard(c, "fmi2GetReal", mask::GET, |i| {
        let vrs = slice(vr, nvr, "fmi2GetReal: vr[]")?;
        let out = slice_mut(value, nvr, "fmi2GetReal: value[]")?;
        i.get_real(vrs, out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Integer,
) -> Fmi2Status {
    guard(c, "fmi2GetInteger", mask::GET, |i| {
        let vrs = slice(vr, nvr, "fmi2GetInteger: vr[]")?;
        let out = slice_mut(value, nvr, "fmi2GetInteger: value[]")?;
        i.get_integer(vrs, out)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    guard(c, "fmi2GetBoolean", mask::GET, |i| {
        let vrs = slice(vr, nvr, "fmi2GetBoolean: vr[]")?;
        let out = slice_mut(value, nvr, "fmi2GetBoolean: value[]")?;
        i.get_boolean(vrs, out)
    })
}

/// The returned strings stay valid until the next fmi2GetString on this instance.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *mut Fmi2String,
) -> Fmi2Status {
    guard(c, "fmi2GetString", mask::GET, |i| {
        let vrs = slice(vr, nvr, "fmi2GetString: vr[]")?;
        let out = slice_mut(value, nvr, "fmi2GetString: value[]")?;
        let status = i.get_string(vrs)?;
        for (o, s) in out.iter_mut().zip(&i.strings) {
            *o = s.as_ptr();
        }
        Ok(status)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Real,
) -> Fmi2Status {
    guard(c, "fmi2SetReal", mask::SET, |i| {
        let vrs = slice(vr, nvr, "fmi2SetReal: vr[]")?;
        let vals = slice(value, nvr, "fmi2SetReal: value[]")?;
        i.set_real(vrs, vals)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Integer,
) -> Fmi2Status {
    guard(c, "fmi2SetInteger", mask::SET, |i| {
        let vrs = slice(vr, nvr, "fmi2SetInteger: vr[]")?;
        let vals = slice(value, nvr, "fmi2SetInteger: value[]")?;
        i.set_integer(vrs, vals)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2Boolean,
) -> Fmi2Status {
    guard(c, "fmi2SetBoolean", mask::SET, |i| {
        let vrs = slice(vr, nvr, "fmi2SetBoolean: vr[]")?;
        let vals = slice(value, nvr, "fmi2SetBoolean: value[]")?;
        i.set_boolean(vrs, vals)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Fmi2Component,
    vr: *const Fmi2ValueReference,
    nvr: usize,
    value: *const Fmi2String,
) -> Fmi2Status {
    guard(c, "fmi2SetString", mask::SET, |i| {
        let vrs = slice(vr, nvr, "fmi2SetString: vr[]")?;
        let ptrs = slice(value, nvr, "fmi2SetString: value[]")?;
        let vals: Vec<Option<&CStr>> = ptrs.iter().map(|p| opt_cstr(*p)).collect();
        i.set_string(vrs, &vals)
    })
}

// ------------------------------------------------------------------------------------------
// FMU state
// ------------------------------------------------------------------------------------------

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    guard(c, "fmi2GetFMUstate", mask::GET_FMU_STATE, |i| {
        if state.is_null() {
            return Err("fmi2GetFMUstate: FMUstate is NULL".into());
        }
        let snapshot = i.snapshot();
        // SAFETY: `state` is a valid out pointer; a non-NULL *state was returned by us before.
        unsafe {
            if (*state).is_null() {
                *state = Box::into_raw(Box::new(StateBox {
                    snapshot,
                    bytes: None,
                })) as Fmi2FmuState;
            } else {
                let b = &mut *(*state as *mut StateBox);
                b.snapshot = snapshot;
                b.bytes = None;
            }
        }
        Ok(FMI2_OK)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Fmi2Component, state: Fmi2FmuState) -> Fmi2Status {
    guard(c, "fmi2SetFMUstate", mask::SET_FMU_STATE, |i| {
        if state.is_null() {
            return Err("fmi2SetFMUstate: FMUstate is NULL".into());
        }
        // SAFETY: a state returned by fmi2GetFMUstate / fmi2DeSerializeFMUstate.
        let b = unsafe { &*(state as *const StateBox) };
        i.restore(&b.snapshot)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: Fmi2Component,
    state: *mut Fmi2FmuState,
) -> Fmi2Status {
    guard(c, "fmi2FreeFMUstate", mask::FREE_FMU_STATE, |_| {
        // FMI 2.0 §2.1.8: "If a null pointer is provided, the call is ignored."
        if state.is_null() {
            return Ok(FMI2_OK);
        }
        // SAFETY: *state is NULL or a state we returned; it is freed once and NULLed.
        unsafe {
            if !(*state).is_null() {
                drop(Box::from_raw(*state as *mut StateBox));
                *state = null_mut();
            }
        }
        Ok(FMI2_OK)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Fmi2Component,
    state: Fmi2FmuState,
    size: *mut usize,
) -> Fmi2Status {
    guard(c, "fmi2SerializedFMUstateSize", mask::SERIALIZE, |_| {
        let f = "fmi2SerializedFMUstateSize";
        if state.is_null() {
            return Err(format!("{f}: FMUstate is NULL"));
        }
        // SAFETY: a state we returned.
        let b = unsafe { &mut *(state as *mut StateBox) };
        let n = b.bytes().map_err(|e| format!("{f}: {e}"))?.len();
        put(size, n, "size")?;
        Ok(FMI2_OK)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Fmi2Component,
    state: Fmi2FmuState,
    serialized: *mut Fmi2Byte,
    size: usize,
) -> Fmi2Status {
    guard(c, "fmi2SerializeFMUstate", mask::SERIALIZE, |_| {
        let f = "fmi2SerializeFMUstate";
        if state.is_null() {
            return Err(format!("{f}: FMUstate is NULL"));
        }
        // SAFETY: a state we returned.
        let b = unsafe { &mut *(state as *mut StateBox) };
        let bytes = b.bytes().map_err(|e| format!("{f}: {e}"))?;
        if size < bytes.len() {
            return Err(format!(
                "{f}: buffer of {size} bytes is too small, fmi2SerializedFMUstateSize says {}",
                bytes.len()
            ));
        }
        let out = slice_mut(serialized as *mut u8, bytes.len(), "serializedState[]")
            .map_err(|e| format!("{f}: {e}"))?;
        out.copy_from_slice(bytes);
        Ok(FMI2_OK)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Fmi2Component,
    serialized: *const Fmi2Byte,
    size: usize,
    state: *mut Fmi2FmuState,
) -> Fmi2Status {
    guard(c, "fmi2DeSerializeFMUstate", mask::SERIALIZE, |_| {
        let f = "fmi2DeSerializeFMUstate";
        let bytes = slice(serialized as *const u8, size, "serializedState[]")
            .map_err(|e| format!("{f}: {e}"))?;
        let new = StateBox::from_bytes(bytes).map_err(|e| format!("{f}: {e}"))?;
        if state.is_null() {
            return Err(format!("{f}: FMUstate is NULL"));
        }
        // SAFETY: valid out pointer; a non-NULL *state is one we returned before.
        unsafe {
            if (*state).is_null() {
                *state = Box::into_raw(Box::new(new)) as Fmi2FmuState;
            } else {
                *(*state as *mut StateBox) = new;
            }
        }
        Ok(FMI2_OK)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Fmi2Component,
    _v_unknown_ref: *const Fmi2ValueReference,
    _n_unknown: usize,
    _v_known_ref: *const Fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const Fmi2Real,
    _dv_unknown: *mut Fmi2Real,
) -> Fmi2Status {
    guard(
        c,
        "fmi2GetDirectionalDerivative",
        mask::GET_DIRECTIONAL_DERIVATIVE,
        |_| {
            Err("fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative = false)".into())
        },
    )
}

// ------------------------------------------------------------------------------------------
// Co-Simulation
// ------------------------------------------------------------------------------------------

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    _nvr: usize,
    _order: *const Fmi2Integer,
    _value: *const Fmi2Real,
) -> Fmi2Status {
    guard(
        c,
        "fmi2SetRealInputDerivatives",
        mask::SET_REAL_INPUT_DERIVATIVES,
        |_| Err("fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false)".into()),
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Fmi2Component,
    _vr: *const Fmi2ValueReference,
    _nvr: usize,
    _order: *const Fmi2Integer,
    _value: *mut Fmi2Real,
) -> Fmi2Status {
    guard(
        c,
        "fmi2GetRealOutputDerivatives",
        mask::GET_REAL_OUTPUT_DERIVATIVES,
        |_| {
            Err("fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)".into())
        },
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: Fmi2Real,
    communication_step_size: Fmi2Real,
    _no_set_fmu_state_prior_to_current_point: Fmi2Boolean,
) -> Fmi2Status {
    guard(c, "fmi2DoStep", mask::DO_STEP, |i| {
        i.do_step(current_communication_point, communication_step_size)
    })
}

/// fmi2DoStep is synchronous: there is never a step to cancel.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    guard(c, "fmi2CancelStep", mask::CANCEL_STEP, |_| Ok(FMI2_OK))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2Status,
) -> Fmi2Status {
    guard(c, "fmi2GetStatus", mask::GET_STATUS, |i| {
        let f = "fmi2GetStatus";
        match kind {
            FMI2_DO_STEP_STATUS => put(value, FMI2_OK, "value").map(|_| FMI2_OK),
            FMI2_PENDING_STATUS => i.discard(&format!("{f}: no asynchronous step is pending")),
            _ => i.discard(&format!(
                "{f}: status kind {kind} is not defined for fmi2GetStatus"
            )),
        }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2Real,
) -> Fmi2Status {
    guard(c, "fmi2GetRealStatus", mask::GET_STATUS, |i| match kind {
        FMI2_LAST_SUCCESSFUL_TIME => put(value, i.time, "value").map(|_| FMI2_OK),
        _ => i.discard(&format!(
            "fmi2GetRealStatus: status kind {kind} is not defined (only fmi2LastSuccessfulTime = 2)"
        )),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: Fmi2Component,
    kind: c_int,
    _value: *mut Fmi2Integer,
) -> Fmi2Status {
    guard(c, "fmi2GetIntegerStatus", mask::GET_STATUS, |i| {
        i.discard(&format!(
            "fmi2GetIntegerStatus: FMI 2.0 defines no integer status (kind {kind})"
        ))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    guard(
        c,
        "fmi2GetBooleanStatus",
        mask::GET_STATUS,
        |i| match kind {
            FMI2_TERMINATED => {
                let t = if i.is_terminated() {
                    FMI2_TRUE
                } else {
                    FMI2_FALSE
                };
                put(value, t, "value").map(|_| FMI2_OK)
            }
            _ => i.discard(&format!(
                "fmi2GetBooleanStatus: status kind {kind} is not defined (only fmi2Terminated = 3)"
            )),
        },
    )
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Fmi2Component,
    kind: c_int,
    _value: *mut Fmi2String,
) -> Fmi2Status {
    guard(c, "fmi2GetStringStatus", mask::GET_STATUS, |i| {
        i.discard(&format!(
            "fmi2GetStringStatus: no asynchronous step is pending (status kind {kind})"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::state;
    use crate::model::parse_scene;

    /// A panic inside an entry point becomes fmi2Error and the error state, never an abort.
    #[test]
    fn panic_becomes_error() {
        let scene = parse_scene(coldspray::scene::DEFAULT_SCENE).unwrap();
        let inst = Box::new(Instance::new(
            LogSink::new("t", None, null_mut(), false),
            scene,
        ));
        let c = Box::into_raw(inst) as Fmi2Component;
        let s = unsafe { guard(c, "fmi2Test", mask::ANY, |_| panic!("boom")) };
        assert_eq!(s, FMI2_ERROR);
        assert_eq!(unsafe { (*(c as *const Instance)).state }, state::ERROR);
        assert_eq!(unsafe { fmi2Reset(c) }, FMI2_OK);
        unsafe { fmi2FreeInstance(c) };
    }
}
