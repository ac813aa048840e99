//! The generic FMI 2.0 Co-Simulation layer of one instance: call-sequence state machine (bit
//! masks of the states each function is allowed in, checked in one prologue), logging by
//! category, communication time, value access through the variable table, FMU state snapshots.
//! The model (`model.rs`) never sees FMI types.

use crate::fmi2::*;
use crate::model::{parse_scene, particle_keys_in, scene_value_other_than, Data, ImpactStream};
use crate::variables::{
    lookup, Access, BaseType, Causality, Start, Variable, GUID, LOG_CATEGORIES, VARIABLES,
};
use crate::xml::real;
use coldspray::{Error, Scene};
use serde::{Deserialize, Serialize};
use std::cell::{Cell, OnceCell};
use std::ffi::{c_void, CStr, CString};
use std::path::PathBuf;

/// Instance states as bits (Reference-FMUs style).
pub mod state {
    pub const INSTANTIATED: u32 = 1 << 0;
    pub const INITIALIZATION_MODE: u32 = 1 << 1;
    pub const STEP_COMPLETE: u32 = 1 << 2;
    pub const TERMINATED: u32 = 1 << 3;
    pub const ERROR: u32 = 1 << 4;

    /// Human-readable name of a state bit.
    pub fn name(s: u32) -> &'static str {
        match s {
            INSTANTIATED => "instantiated",
            INITIALIZATION_MODE => "initializationMode",
            STEP_COMPLETE => "stepComplete",
            TERMINATED => "terminated",
            ERROR => "error",
            _ => "?",
        }
    }
}

/// The states each function may be called in. There is no stepInProgress (fmi2DoStep is
/// synchronous), so fmi2CancelStep is never legal.
pub mod mask {
    use super::state::*;
    pub const ANY: u32 = INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE | TERMINATED | ERROR;
    pub const SET_DEBUG_LOGGING: u32 = ANY;
    pub const SETUP_EXPERIMENT: u32 = INSTANTIATED;
    pub const ENTER_INITIALIZATION_MODE: u32 = INSTANTIATED;
    pub const EXIT_INITIALIZATION_MODE: u32 = INITIALIZATION_MODE;
    pub const TERMINATE: u32 = STEP_COMPLETE;
    pub const RESET: u32 = ANY;
    pub const GET: u32 = INITIALIZATION_MODE | STEP_COMPLETE | TERMINATED | ERROR;
    pub const SET: u32 = INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE;
    /// Also in the error state: FMI 2.0 §2.1.8 allows taking (and serializing) the state there
    /// for debugging; such a state cannot be restored (`Instance::restore`).
    pub const GET_FMU_STATE: u32 = ANY;
    pub const SET_FMU_STATE: u32 = ANY;
    pub const FREE_FMU_STATE: u32 = ANY;
    pub const SERIALIZE: u32 = ANY;
    pub const GET_DIRECTIONAL_DERIVATIVE: u32 =
        INITIALIZATION_MODE | STEP_COMPLETE | TERMINATED | ERROR;
    pub const SET_REAL_INPUT_DERIVATIVES: u32 = INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE;
    pub const GET_REAL_OUTPUT_DERIVATIVES: u32 = STEP_COMPLETE | TERMINATED | ERROR;
    pub const DO_STEP: u32 = STEP_COMPLETE;
    pub const CANCEL_STEP: u32 = 0;
    pub const GET_STATUS: u32 = STEP_COMPLETE | TERMINATED;
}

/// Log category bits, in the order of [`LOG_CATEGORIES`].
pub mod category {
    pub const EVENTS: u32 = 1 << 0;
    pub const WARNING: u32 = 1 << 1;
    pub const DISCARD: u32 = 1 << 2;
    pub const ERROR: u32 = 1 << 3;
    pub const FATAL: u32 = 1 << 4;
    pub const ALL: u32 = 1 << 5;
    /// Every category.
    pub const EVERY: u32 = EVENTS | WARNING | DISCARD | ERROR | FATAL | ALL;
    /// Always enabled: a failing call must say why, and a call that returns fmi2Warning must
    /// have called the logger with the reason (FMI 2.0 §2.1.3: "fmi2Warning: Function logger
    /// was called"), whatever `loggingOn` and fmi2SetDebugLogging say.
    pub const ALWAYS: u32 = WARNING | ERROR | FATAL;
}

/// Where log messages go: the master's logger, filtered by the enabled categories.
pub struct LogSink {
    name: CString,
    logger: Option<Fmi2CallbackLogger>,
    env: *mut c_void,
    enabled: u32,
    /// The categories `loggingOn` of fmi2Instantiate enabled, restored by fmi2Reset.
    initial: u32,
}

impl LogSink {
    pub fn new(name: &str, logger: Option<Fmi2CallbackLogger>, env: *mut c_void, on: bool) -> Self {
        let enabled = if on {
            category::EVERY
        } else {
            category::ALWAYS
        };
        LogSink {
            name: c_string(name),
            logger,
            env,
            enabled,
            initial: enabled,
        }
    }

    /// The enabled categories (bits of [`category`]).
    pub fn enabled(&self) -> u32 {
        self.enabled
    }

    /// Back to the categories of fmi2Instantiate's `loggingOn` (fmi2Reset: FMI 2.0 returns
    /// the instance to the state after fmi2Instantiate).
    pub fn restore(&mut self) {
        self.enabled = self.initial;
    }

    /// Logs `msg` if category `cat` (or logAll) is enabled. Always `"%s"` as the format, so a
    /// `%` in the text is harmless.
    pub fn log(&self, status: Fmi2Status, cat: u32, msg: &str) {
        let Some(logger) = self.logger else { return };
        if self.enabled & (cat | category::ALL) == 0 {
            return;
        }
        let idx = cat.trailing_zeros() as usize;
        let cat_name = c_string(LOG_CATEGORIES.get(idx).map(|c| c.0).unwrap_or("logAll"));
        let text = c_string(msg);
        // SAFETY: the logger is the master's fmi2CallbackLogger; all strings are NUL-terminated
        // and live until the call returns.
        unsafe {
            logger(
                self.env,
                self.name.as_ptr(),
                status,
                cat_name.as_ptr(),
                c"%s".as_ptr(),
                text.as_ptr(),
            )
        };
    }

    /// Enables categories (fmi2SetDebugLogging).
    ///
    /// FMI 2.0 §2.1.5: with no categories `on` applies to all of them; with a list, only the
    /// listed categories are switched on (or off) and the others keep their setting.
    /// Warnings, errors and fatal messages are always logged ([`category::ALWAYS`]).
    pub fn set(&mut self, on: bool, names: &[String]) -> Result<(), String> {
        if names.is_empty() {
            self.enabled = if on {
                category::EVERY
            } else {
                category::ALWAYS
            };
            return Ok(());
        }
        let mut m = 0;
        for n in names {
            let i = LOG_CATEGORIES
                .iter()
                .position(|c| c.0 == n)
                .ok_or_else(|| {
                    let known: Vec<&str> = LOG_CATEGORIES.iter().map(|c| c.0).collect();
                    format!("unknown log category \"{n}\" (known: {})", known.join(", "))
                })?;
            m |= 1 << i;
        }
        // "logAll" on stands for every category: spell it out, so that switching one
        // category off leaves the others on
        let mut cur = self.enabled;
        if cur & category::ALL != 0 {
            cur |= category::EVERY;
        }
        cur = if on {
            if m & category::ALL != 0 {
                category::EVERY
            } else {
                cur | m
            }
        } else if m & category::ALL != 0 {
            0
        } else {
            cur & !(m | category::ALL)
        };
        self.enabled = cur | category::ALWAYS;
        Ok(())
    }
}

/// A Rust string as a C string (interior NULs dropped).
pub fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "")).unwrap_or_default()
}

/// What an FMU state snapshot holds: the call-sequence state, the time and all data.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Snapshot {
    pub state: u32,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub time: f64,
    pub data: Data,
}

/// The serialized form of a [`Snapshot`] (JSON).
#[derive(Serialize, Deserialize)]
struct SerializedState {
    format: String,
    guid: String,
    snapshot: Snapshot,
}

/// [`SerializedState`] by reference, for writing: the same JSON, without cloning the snapshot
/// (a whole solver state) first.
#[derive(Serialize)]
struct SerializedStateRef<'a> {
    format: &'a str,
    guid: &'a str,
    snapshot: &'a Snapshot,
}

const STATE_FORMAT: &str = "coldspray-fmu-state/7";

/// An FMU state handed to the master (`fmi2FMUstate` points to one).
pub struct StateBox {
    pub snapshot: Snapshot,
    /// Serialized bytes, computed once for fmi2SerializedFMUstateSize + fmi2SerializeFMUstate.
    pub bytes: Option<Vec<u8>>,
}

impl StateBox {
    /// The serialized bytes (computed on first use).
    pub fn bytes(&mut self) -> Result<&[u8], String> {
        if self.bytes.is_none() {
            // borrowed: the same JSON as SerializedState, without a second copy of the state
            let s = SerializedStateRef {
                format: STATE_FORMAT,
                guid: GUID,
                snapshot: &self.snapshot,
            };
            let b = serde_json::to_vec(&s)
                .map_err(|e| format!("cannot serialize the FMU state: {e}"))?;
            self.bytes = Some(b);
        }
        Ok(self.bytes.as_deref().unwrap_or_default())
    }

    /// Parses serialized bytes.
    pub fn from_bytes(b: &[u8]) -> Result<StateBox, String> {
        let s: SerializedState = serde_json::from_slice(b)
            .map_err(|e| format!("not a serialized FMU state of this FMU: {e}"))?;
        if s.format != STATE_FORMAT || s.guid != GUID {
            return Err(format!(
                "serialized FMU state has format {} and GUID {}, expected {STATE_FORMAT} and {GUID}",
                s.format, s.guid
            ));
        }
        let mut snapshot = s.snapshot;
        if let Some(st) = snapshot.data.stream.as_mut() {
            st.check_layout()
                .map_err(|e| format!("serialized FMU state is inconsistent: {e}"))?;
            st.refresh();
        }
        Ok(StateBox {
            snapshot,
            bytes: None,
        })
    }
}

/// Reads the default scene from the resource location (a `file:` URI of the FMU's resources/
/// folder; with or without authority, percent-encoded). `None` location: the scene embedded in
/// the library.
pub fn load_default_scene(location: Option<&str>) -> Result<(Scene, Option<PathBuf>), String> {
    let Some(loc) = location.filter(|l| !l.is_empty()) else {
        return Ok((Scene::default_scene(), None));
    };
    let dir = resource_dir(loc)?;
    // Some masters pass the FMU's root folder instead of resources/.
    let candidates = [
        dir.join("default.toml"),
        dir.join("resources").join("default.toml"),
    ];
    let file = candidates.iter().find(|p| p.is_file()).ok_or_else(|| {
        format!(
            "default scene not found: {} (resource location {loc})",
            candidates[0].display()
        )
    })?;
    let text = coldspray::scene::read_text_file(file).map_err(|e| format!("cannot read {e}"))?;
    let scene = parse_scene(&text).map_err(|e| format!("{}: {e}", file.display()))?;
    Ok((scene, Some(dir)))
}

/// Decodes a resource location: `file:///abs/path`, `file:/abs/path`, `file://localhost/abs`
/// (percent-decoded), or, leniently, a plain absolute path.
pub fn resource_dir(loc: &str) -> Result<PathBuf, String> {
    match url::Url::parse(loc) {
        Ok(u) if u.scheme() == "file" => u
            .to_file_path()
            .map_err(|_| format!("resource location {loc} is not a local file URI")),
        Ok(u) => Err(format!(
            "resource location {loc}: scheme {} is not supported (only file:)",
            u.scheme()
        )),
        Err(_) if loc.starts_with('/') => Ok(PathBuf::from(loc)),
        Err(e) => Err(format!("resource location {loc} is not a file URI: {e}")),
    }
}

/// `(status, message)` of a failed call; the prologue's caller logs it and enters the error state.
pub type Failure = String;
pub type CallResult = Result<Fmi2Status, Failure>;

/// One FMU instance. Everything is per instance: two instances never share state.
pub struct Instance {
    pub log: LogSink,
    pub state: u32,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    /// Current communication point, s.
    pub time: f64,
    /// The default scene (from resources/default.toml), restored by fmi2Reset.
    pub default_scene: Scene,
    pub data: Data,
    /// Strings returned by the last fmi2GetString (valid until the next call).
    pub strings: Vec<CString>,
    /// Set by [`Instance::warn`]: the call in progress returns fmi2Warning instead of fmi2OK
    /// (cleared by [`Instance::take_warned`] when the call returns).
    warned: Cell<bool>,
    /// This instance's worker threads, started by its first impact and ended with it
    /// (fmi2FreeInstance drops them). rayon's global pool would outlive the instance: a
    /// master that loads the FMU afresh per run (fmpy's `simulate_fmu` extracts it anew each
    /// call) kept two more idle threads per run. `None` inside if the pool cannot be built:
    /// the solver then runs on the global pool.
    pool: OnceCell<Option<rayon::ThreadPool>>,
}

/// Runs the solver work `f` on the instance's worker threads (`pool`, built on first use:
/// RAYON_NUM_THREADS or one per core), the calling thread waiting.
fn on_pool<R: Send>(pool: &OnceCell<Option<rayon::ThreadPool>>, f: impl FnOnce() -> R + Send) -> R {
    let pool = pool.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("coldspray-fmu-{i}"))
            .build()
            .ok()
    });
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

/// Relative tolerance of communication-point comparisons, as a fraction of the step (the
/// continuity check) or of the experiment's length (the stop time).
const TIME_TOL: f64 = 1e-9;
/// Rounding slack of communication points, in ulps of the time.
const TIME_ULPS: f64 = 8.0;
/// fmpy's `math.isclose` default, relative to the larger time: how far past the stop time a
/// master's last step may end (it counts that point as the stop time).
const FMPY_REL_TOL: f64 = 1e-9;

/// Whether variable `v` holds its start value in `d` (a variable without one never does).
fn is_start_value(v: &Variable, d: &Data) -> bool {
    match (&v.access, &v.start) {
        (Access::Real { get, .. }, Some(Start::Real(x))) => get(d) == *x,
        (Access::Integer { get, .. }, Some(Start::Integer(x))) => get(d) == *x,
        (Access::Boolean { get, .. }, Some(Start::Boolean(x))) => get(d) == *x,
        (Access::Str { get, .. }, Some(Start::Str(x))) => get(d) == *x,
        _ => false,
    }
}

impl Instance {
    pub fn new(log: LogSink, default_scene: Scene) -> Self {
        Instance {
            log,
            state: state::INSTANTIATED,
            start_time: 0.0,
            stop_time: None,
            time: 0.0,
            data: Data::new(&default_scene),
            default_scene,
            strings: Vec::new(),
            warned: Cell::new(false),
            pool: OnceCell::new(),
        }
    }

    /// The prologue of every function: is `func` legal in the current state?
    pub fn check_state(&self, func: &str, allowed: u32) -> Result<(), Failure> {
        if self.state & allowed == 0 {
            return Err(format!(
                "{func}: Illegal call sequence (called in state {})",
                state::name(self.state)
            ));
        }
        Ok(())
    }

    /// Logs the failure of `func` and enters the error state (FMI 2.0: after fmi2Error only
    /// getters, fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance are allowed).
    pub fn fail(&mut self, msg: &str) {
        self.log.log(FMI2_ERROR, category::ERROR, msg);
        self.state = state::ERROR;
    }

    pub fn event(&self, msg: &str) {
        self.log.log(FMI2_OK, category::EVENTS, msg);
    }

    /// Logs a warning (category logStatusWarning, always enabled: [`category::ALWAYS`]) and
    /// makes the call in progress return fmi2Warning: what a call returns does not depend on
    /// the debug-logging settings, and a warning always says why.
    pub fn warn(&self, msg: &str) {
        self.warned.set(true);
        self.log.log(FMI2_WARNING, category::WARNING, msg);
    }

    /// Did the call in progress warn? Clears the mark.
    pub fn take_warned(&self) -> bool {
        self.warned.replace(false)
    }

    /// Logs why a status query gets fmi2Discard (category `logStatusDiscard`, when enabled:
    /// a discard is not an error) and returns it: FMI 2.0 §2.1.3, "fmi2Discard is returned
    /// also if the slave is not able to return the required status information"; the
    /// instance stays in its state.
    pub fn discard(&self, msg: &str) -> CallResult {
        self.log.log(FMI2_DISCARD, category::DISCARD, msg);
        Ok(FMI2_DISCARD)
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> CallResult {
        if !start.is_finite() {
            return Err(format!(
                "fmi2SetupExperiment: startTime must be finite, got {start} s"
            ));
        }
        if let Some(s) = stop {
            if s.is_nan() || s < start {
                return Err(format!(
                    "fmi2SetupExperiment: stopTime {s} s is before startTime {start} s"
                ));
            }
        }
        self.start_time = start;
        self.stop_time = stop;
        self.time = start;
        Ok(FMI2_OK)
    }

    pub fn enter_initialization_mode(&mut self) -> CallResult {
        self.state = state::INITIALIZATION_MODE;
        Ok(FMI2_OK)
    }

    pub fn exit_initialization_mode(&mut self) -> CallResult {
        let f = "fmi2ExitInitializationMode";
        let (scene, overridden) = self
            .data
            .effective_scene()
            .map_err(|e| format!("{f}: {}", describe(&e)))?;
        for o in &overridden {
            let name = VARIABLES
                .iter()
                .find(|v| v.scene_key == Some(o.key.as_str()))
                .map_or(o.key.as_str(), |v| v.name);
            self.warn(&format!(
                "{f}: parameter {name} = {} was set explicitly and wins over the scene text's {} = {}",
                o.value, o.key, o.text_value
            ));
        }
        // a parameter set to its start value counts as not set: say so where that changed it
        for k in &self.data.set_to_start {
            let Some(v) = VARIABLES.iter().find(|v| v.scene_key == Some(k.as_str())) else {
                continue;
            };
            let start = match v.start {
                Some(Start::Real(x)) => toml::Value::Float(x),
                Some(Start::Integer(i)) => toml::Value::Integer(i.into()),
                Some(Start::Boolean(b)) => toml::Value::Boolean(b),
                Some(Start::Str(t)) => toml::Value::String(t.into()),
                None => continue,
            };
            if let Some(used) = scene_value_other_than(&scene, k, &start) {
                self.warn(&format!(
                    "{f}: parameter {} was set to its start value {start}, which counts as not \
                     set: {k} = {used} (from the scene text or the accuracy preset) is used; \
                     set another value to make the parameter win",
                    v.name
                ));
            }
        }
        for k in particle_keys_in(&self.data.scene_text) {
            self.warn(&format!(
                "{f}: the scene text sets particle.{k}; the input particle_{k} drives every impact instead"
            ));
        }
        for note in scene.warnings() {
            self.warn(&format!("{f}: {note}"));
        }
        self.data.scene = scene.clone();
        let inputs = self.data.inputs;
        let stream = on_pool(&self.pool, || ImpactStream::start(scene, inputs))
            .map_err(|e| format!("{f}: {}", describe(&e)))?;
        self.data.stream = Some(stream);
        self.state = state::STEP_COMPLETE;
        self.event(&format!(
            "impact 1 starts at t = {} s: velocity {} m/s, diameter {} m, temperature {} K",
            real(self.time),
            inputs.velocity,
            real(inputs.diameter),
            inputs.temperature
        ));
        Ok(FMI2_OK)
    }

    pub fn terminate(&mut self) -> CallResult {
        self.state = state::TERMINATED;
        Ok(FMI2_OK)
    }

    /// Back to the state after fmi2Instantiate: start values, time 0, no stop time, the debug
    /// logging that `loggingOn` gave (not what fmi2SetDebugLogging set since).
    pub fn reset(&mut self) -> CallResult {
        self.state = state::INSTANTIATED;
        self.log.restore();
        self.start_time = 0.0;
        self.stop_time = None;
        self.time = 0.0;
        self.data = Data::new(&self.default_scene);
        self.strings.clear();
        Ok(FMI2_OK)
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> CallResult {
        let f = "fmi2DoStep";
        if !(h.is_finite() && h > 0.0) {
            return Err(format!(
                "{f}: communicationStepSize must be finite and > 0 s, got {h}"
            ));
        }
        let expected = self.time;
        // the master's rounding of t + h: a few ulps of the time, plus a sliver of the step
        // (not a fraction of the absolute time, which at t ≳ 1 s would pass a skipped step)
        let tol = TIME_ULPS * f64::EPSILON * t.abs().max(expected.abs()) + TIME_TOL * h;
        if !t.is_finite() || (t - expected).abs() > tol {
            return Err(format!(
                "{f}: currentCommunicationPoint {t} s must equal the previous point + step = {expected} s \
                 (the start time before the first step)"
            ));
        }
        if !(t + h).is_finite() {
            return Err(format!(
                "{f}: communicationStepSize {h} s from currentCommunicationPoint {t} s reaches a \
                 time that is not finite (beyond the largest double)"
            ));
        }
        let mut past_stop = None;
        if let Some(stop) = self.stop_time {
            let over = t + h - stop;
            if over > self.stop_slack(stop) {
                // fmpy takes a grid point within its `isclose` (relative 1e-9 of the time) of
                // the stop time for the stop time and steps to it unclipped: from a start time
                // far from 0 that lands past the stop by more than the slack. A step that starts
                // before the stop time and ends within that of it is the master's last step.
                let starts_before = t + self.stop_slack(stop) < stop;
                if !(starts_before && over <= FMPY_REL_TOL * (t + h).abs().max(stop.abs())) {
                    return Err(format!(
                        "{f}: step to {} s passes the stop time {stop} s",
                        t + h
                    ));
                }
                past_stop = Some((stop, over));
            }
        }
        let inputs = self.data.inputs;
        let stream =
            self.data.stream.as_mut().ok_or_else(|| {
                format!("{f}: no impact (internal: stepComplete without a stream)")
            })?;
        let report = if stream.needs_solver(h, &inputs) {
            on_pool(&self.pool, || stream.step(h, inputs))
        } else {
            stream.step(h, inputs) // bookkeeping only: no thread wake-up
        }
        .map_err(|e| format!("{f} at t = {t} s: {}", describe(&e)))?;
        self.time = t + h;
        if let Some((stop, over)) = past_stop {
            self.warn(&format!(
                "{f}: the step ends at {} s, {over:.3e} s past the stop time {stop} s (within \
                 1e-9 of the time, as fmpy's isclose: taken as the last step)",
                t + h
            ));
        }
        if report.relatched {
            self.event(&format!(
                "impact {} rebuilt at t = {} s before its first step, from the inputs set since \
                 it was built: velocity {} m/s, diameter {} m, temperature {} K",
                self.data.stream.as_ref().map_or(0, |s| s.count()),
                real(t),
                inputs.velocity,
                real(inputs.diameter),
                inputs.temperature
            ));
        }
        if let Some(p) = report.replaced {
            self.warn(&format!(
                "{f} at t = {} s: the inputs velocity {} m/s, diameter {} m, temperature {} K, set \
                 while impact {} ran, were replaced before it ended: that particle is not \
                 simulated (only the inputs present when an impact ends start the next one; \
                 hold each particle's inputs until sticking_state or impact_count says its impact \
                 ended)",
                real(t),
                p.velocity,
                real(p.diameter),
                p.temperature,
                self.data.stream.as_ref().map_or(0, |s| s.count())
            ));
        }
        if let Some(k) = report.started {
            self.event(&format!(
                "impact {k} starts at t = {} s: velocity {} m/s, diameter {} m, temperature {} K",
                real(t),
                inputs.velocity,
                real(inputs.diameter),
                inputs.temperature
            ));
        }
        if report.finished {
            let (k, o) = match self.data.stream.as_ref() {
                Some(s) => (
                    s.count(),
                    s.outputs().map(|o| o.outcome.as_str()).unwrap_or("?"),
                ),
                None => (0, "?"),
            };
            self.event(&format!(
                "impact {k} ends by t = {} s: {o}",
                real(self.time)
            ));
        }
        self.log.log(
            FMI2_OK,
            category::ALL,
            &format!("{f}: t = {} s, h = {} s", real(t), real(h)),
        );
        Ok(FMI2_OK)
    }

    /// True when the master should stop: terminated, or the stop time is reached.
    pub fn is_terminated(&self) -> bool {
        self.state == state::TERMINATED
            || self
                .stop_time
                .is_some_and(|s| self.time >= s - self.stop_slack(s))
    }

    /// How far a communication point may miss the stop time and still count as it: a few
    /// ulps of the time plus [`TIME_TOL`] of the experiment's length (fmpy's `isclose`, relative
    /// 1e-9, when the experiment starts at 0; not a fraction of the absolute time, which for
    /// an experiment of nanoseconds starting at 2 s would be several steps).
    fn stop_slack(&self, stop: f64) -> f64 {
        TIME_ULPS * f64::EPSILON * stop.abs() + TIME_TOL * (stop - self.start_time).abs()
    }

    fn variable(&self, func: &str, vr: u32, ty: BaseType) -> Result<&'static Variable, Failure> {
        lookup(vr, ty).ok_or_else(|| {
            format!(
                "{func}: unknown value reference {vr} for type {}",
                ty.xml_name()
            )
        })
    }

    /// Can `v` be set now? Outputs never; fixed parameters only before initialization ends.
    fn check_settable(&self, func: &str, v: &Variable) -> Result<(), Failure> {
        match v.causality {
            Causality::Output => Err(format!("{func}: {} is an output and cannot be set", v.name)),
            Causality::Parameter
                if self.state & (state::INSTANTIATED | state::INITIALIZATION_MODE) == 0 =>
            {
                Err(format!(
                    "{func}: {} is a fixed parameter: it can be set only before fmi2ExitInitializationMode",
                    v.name
                ))
            }
            _ => Ok(()),
        }
    }

    /// Records that the parameter `v` was set through fmi2Set* to a value other than its start
    /// value: that value wins over an accuracy preset (`resolution`) whatever the order of the
    /// calls, and over the `scene` text. Set to its start value, the parameter counts as not
    /// set (many importers set every parameter to its start value; that must not cancel the
    /// scene text).
    fn mark_explicit(&mut self, v: &Variable) {
        if let (Causality::Parameter, Some(k)) = (v.causality, v.scene_key) {
            if is_start_value(v, &self.data) {
                self.data.explicit.remove(k);
                self.data.set_to_start.insert(k.to_string());
                // not set, so the active preset (or the default numerics) gives the value,
                // as when the preset is set after it: the same in either order
                if k == "numerics.resolution" || k == "numerics.cfl" {
                    let a = self.data.scene.numerics.accuracy;
                    self.data.set_accuracy(a);
                }
            } else {
                self.data.explicit.insert(k.to_string());
                self.data.set_to_start.remove(k);
            }
        }
    }

    /// After an input changed in stepComplete: check it against the scene (melting point).
    fn check_inputs_now(&self, func: &str) -> Result<(), Failure> {
        if let Some(s) = self.data.stream.as_ref() {
            self.data
                .inputs
                .validate(s.scene())
                .map_err(|e| format!("{func}: {}", describe(&e)))?;
        }
        Ok(())
    }

    pub fn get_real(&self, vrs: &[u32], out: &mut [f64]) -> CallResult {
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let v = self.variable("fmi2GetReal", *vr, BaseType::Real)?;
            if let Access::Real { get, .. } = v.access {
                *o = get(&self.data);
            }
        }
        Ok(FMI2_OK)
    }

    pub fn get_integer(&self, vrs: &[u32], out: &mut [i32]) -> CallResult {
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let v = self.variable("fmi2GetInteger", *vr, BaseType::Integer)?;
            if let Access::Integer { get, .. } = v.access {
                *o = get(&self.data);
            }
        }
        Ok(FMI2_OK)
    }

    pub fn get_boolean(&self, vrs: &[u32], out: &mut [Fmi2Boolean]) -> CallResult {
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            let v = self.variable("fmi2GetBoolean", *vr, BaseType::Boolean)?;
            if let Access::Boolean { get, .. } = v.access {
                *o = if get(&self.data) {
                    FMI2_TRUE
                } else {
                    FMI2_FALSE
                };
            }
        }
        Ok(FMI2_OK)
    }

    /// Fills `self.strings`; the caller hands out the pointers.
    pub fn get_string(&mut self, vrs: &[u32]) -> CallResult {
        let mut strings = Vec::with_capacity(vrs.len());
        for vr in vrs {
            let v = self.variable("fmi2GetString", *vr, BaseType::String)?;
            if let Access::Str { get, .. } = v.access {
                strings.push(c_string(&get(&self.data)));
            }
        }
        self.strings = strings;
        Ok(FMI2_OK)
    }

    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> CallResult {
        let f = "fmi2SetReal";
        // a refused call leaves the inputs as they were (the getters then report those)
        let before = self.data.inputs;
        let result = (|| {
            let mut input_changed = false;
            for (vr, x) in vrs.iter().zip(vals) {
                let v = self.variable(f, *vr, BaseType::Real)?;
                self.check_settable(f, v)?;
                if let Access::Real { set: Some(set), .. } = v.access {
                    set(&mut self.data, *x).map_err(|r| format!("{f}: {} = {x}: {r}", v.name))?;
                }
                self.mark_explicit(v);
                input_changed |= v.causality == Causality::Input;
            }
            if input_changed {
                self.check_inputs_now(f)?;
            }
            Ok(FMI2_OK)
        })();
        if result.is_err() {
            self.data.inputs = before;
        }
        result
    }

    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> CallResult {
        let f = "fmi2SetInteger";
        for (vr, x) in vrs.iter().zip(vals) {
            let v = self.variable(f, *vr, BaseType::Integer)?;
            self.check_settable(f, v)?;
            if let Access::Integer { set: Some(set), .. } = v.access {
                set(&mut self.data, *x).map_err(|r| format!("{f}: {} = {x}: {r}", v.name))?;
            }
            self.mark_explicit(v);
        }
        Ok(FMI2_OK)
    }

    pub fn set_boolean(&mut self, vrs: &[u32], vals: &[Fmi2Boolean]) -> CallResult {
        let f = "fmi2SetBoolean";
        for (vr, x) in vrs.iter().zip(vals) {
            let v = self.variable(f, *vr, BaseType::Boolean)?;
            self.check_settable(f, v)?;
            if let Access::Boolean { set: Some(set), .. } = v.access {
                set(&mut self.data, *x != FMI2_FALSE)
                    .map_err(|r| format!("{f}: {}: {r}", v.name))?;
            }
            self.mark_explicit(v);
        }
        Ok(FMI2_OK)
    }

    pub fn set_string(&mut self, vrs: &[u32], vals: &[Option<&CStr>]) -> CallResult {
        let f = "fmi2SetString";
        for (vr, x) in vrs.iter().zip(vals) {
            let v = self.variable(f, *vr, BaseType::String)?;
            self.check_settable(f, v)?;
            let s = x
                .ok_or_else(|| format!("{f}: {}: value is NULL", v.name))?
                .to_str()
                .map_err(|_| format!("{f}: {}: value is not UTF-8", v.name))?;
            if let Access::Str { set: Some(set), .. } = v.access {
                set(&mut self.data, s).map_err(|r| format!("{f}: {}: {r}", v.name))?;
            }
            self.mark_explicit(v);
        }
        Ok(FMI2_OK)
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            state: self.state,
            start_time: self.start_time,
            stop_time: self.stop_time,
            time: self.time,
            data: self.data.clone(),
        }
    }

    /// Restores a snapshot (after checking it is consistent).
    pub fn restore(&mut self, s: &Snapshot) -> CallResult {
        if s.state == state::ERROR {
            return Err(
                "fmi2SetFMUstate: this FMU state was taken in the error state; it can be \
                        serialized for inspection but not restored (restore a state taken before \
                        the error, or call fmi2Reset)"
                    .into(),
            );
        }
        let ok_state = [
            state::INSTANTIATED,
            state::INITIALIZATION_MODE,
            state::STEP_COMPLETE,
            state::TERMINATED,
        ]
        .contains(&s.state);
        let needs_stream = s.state & (state::STEP_COMPLETE | state::TERMINATED) != 0;
        if !ok_state || needs_stream != s.data.stream.is_some() {
            return Err("fmi2SetFMUstate: inconsistent FMU state".into());
        }
        self.state = s.state;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.time = s.time;
        self.data = s.data.clone();
        Ok(FMI2_OK)
    }
}

/// An error message that also names the FMU variable behind a scene field.
pub fn describe(e: &Error) -> String {
    let base = e.to_string();
    if let Error::InvalidScene { field, .. } = e {
        let input = match field.as_str() {
            "particle.velocity" => Some("particle_velocity"),
            "particle.diameter" => Some("particle_diameter"),
            "particle.temperature" => Some("particle_temperature"),
            _ => None,
        };
        let name = input.or_else(|| {
            VARIABLES
                .iter()
                .find(|v| v.scene_key == Some(field.as_str()))
                .map(|v| v.name)
        });
        if let Some(n) = name {
            return format!("{base} (FMU variable {n})");
        }
    }
    base
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::parse_scene;

    /// The serialized state, written by reference (no clone of the snapshot), is the JSON of the
    /// owned form byte for byte, and reads back to the same snapshot.
    #[test]
    fn serialized_state_by_reference_is_the_owned_form() {
        let scene = parse_scene(coldspray::scene::DEFAULT_SCENE).unwrap();
        let inst = Instance::new(LogSink::new("t", None, std::ptr::null_mut(), false), scene);
        let snapshot = inst.snapshot();
        let owned = serde_json::to_vec(&SerializedState {
            format: STATE_FORMAT.into(),
            guid: GUID.into(),
            snapshot: snapshot.clone(),
        })
        .unwrap();
        let mut b = StateBox {
            snapshot,
            bytes: None,
        };
        let bytes = b.bytes().unwrap().to_vec();
        assert_eq!(bytes, owned);
        let back = StateBox::from_bytes(&bytes).unwrap();
        assert_eq!(
            serde_json::to_vec(&back.snapshot).unwrap(),
            serde_json::to_vec(&b.snapshot).unwrap()
        );
    }
}
