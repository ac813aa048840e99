//! FMI 2.0 co-simulation bindings loaded at run time with libloading, and an RAII instance.
//!
//! Types follow `fmi2TypesPlatform.h` / `fmi2FunctionTypes.h`: `fmi2Boolean` is C `int`,
//! `fmi2ValueReference` is `unsigned int`, statuses and enums travel as `int` and are never
//! transmuted into Rust enums.

use anyhow::{anyhow, bail, Context, Result};
use std::cell::Cell;
use std::ffi::{c_char, c_double, c_int, c_void, CStr, CString};
use std::mem::ManuallyDrop;
use std::path::Path;
use std::sync::Mutex;

pub use super::fmi2_types::{
    Fmi2Boolean, Fmi2Component, Fmi2Status, Fmi2ValueReference, FMI2_DISCARD, FMI2_ERROR,
    FMI2_FATAL, FMI2_OK, FMI2_PENDING, FMI2_WARNING,
};
use super::fmi2_types::{
    FMI2_CO_SIMULATION as FMI2_COSIMULATION, FMI2_DO_STEP_STATUS, FMI2_FALSE,
    FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED, FMI2_TRUE,
};

/// Name of an `fmi2Status` value.
pub fn status_name(s: Fmi2Status) -> &'static str {
    match s {
        FMI2_OK => "fmi2OK",
        FMI2_WARNING => "fmi2Warning",
        FMI2_DISCARD => "fmi2Discard",
        FMI2_ERROR => "fmi2Error",
        FMI2_FATAL => "fmi2Fatal",
        FMI2_PENDING => "fmi2Pending",
        _ => "unknown fmi2Status",
    }
}

/// `fmi2CallbackFunctions`.
#[repr(C)]
struct CallbackFunctions {
    logger: unsafe extern "C" fn(
        *mut c_void,
        *const c_char,
        Fmi2Status,
        *const c_char,
        *const c_char,
        ...
    ),
    allocate_memory: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    free_memory: unsafe extern "C" fn(*mut c_void),
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    component_environment: *mut c_void,
}

unsafe extern "C" {
    /// src/master/logger.c: formats the printf-style message, then hands the text to the
    /// record function at the start of `env` ([`LogSink`]).
    fn coldspray_master_logger(
        env: *mut c_void,
        instance: *const c_char,
        status: Fmi2Status,
        category: *const c_char,
        message: *const c_char,
        ...
    );
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

/// One message the FMU logged.
#[derive(Clone, Debug, PartialEq)]
pub struct LogMessage {
    pub instance: String,
    pub status: Fmi2Status,
    pub category: String,
    pub message: String,
}

impl std::fmt::Display for LogMessage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "[{}] {} {}: {}",
            status_name(self.status),
            self.instance,
            self.category,
            self.message
        )
    }
}

/// The record function logger.c calls with the formatted text: (env, instance, status,
/// category, message).
type RecordFn =
    unsafe extern "C" fn(*mut c_void, *const c_char, Fmi2Status, *const c_char, *const c_char);

/// Where the logger callback writes: the `componentEnvironment` of an instance. It starts
/// with the function that records a message (`repr(C)`, read by src/master/logger.c), so
/// that the C logger reaches the Rust code through the pointer it is given and no Rust
/// symbol needs exporting by name (a library linking this crate, the FMU, exports none).
#[repr(C)]
#[derive(Debug)]
pub struct LogSink {
    record: RecordFn,
    /// The last [`MAX_LOG_MESSAGES`] messages.
    messages: Mutex<std::collections::VecDeque<LogMessage>>,
    /// Also print each message to stderr as it arrives.
    echo: bool,
}

/// Most log messages a master keeps per instance (the latest: a failing call quotes the last
/// ones), so that an FMU logging every step of a long run does not fill the memory.
pub const MAX_LOG_MESSAGES: usize = 10_000;

impl LogSink {
    /// The messages so far (the latest [`MAX_LOG_MESSAGES`]), oldest first.
    pub fn messages(&self) -> Vec<LogMessage> {
        self.messages
            .lock()
            .map(|m| m.iter().cloned().collect())
            .unwrap_or_default()
    }
}

fn lossy(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: the caller (logger.c, from the FMU) passes NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// Called by src/master/logger.c, through [`LogSink`]'s first field, with the formatted
/// message. `env` is the `LogSink` the master passed as `componentEnvironment`; all strings
/// are borrowed for the call.
///
/// # Safety
/// `env` is NULL or points to a live [`LogSink`]; the strings are NULL or NUL-terminated.
unsafe extern "C" fn record_message(
    env: *mut c_void,
    instance: *const c_char,
    status: Fmi2Status,
    category: *const c_char,
    msg: *const c_char,
) {
    // Called from C: a panic must not unwind out of here.
    let _ = std::panic::catch_unwind(|| {
        let m = LogMessage {
            instance: lossy(instance),
            status,
            category: lossy(category),
            message: lossy(msg),
        };
        // SAFETY: the master passes a LogSink that outlives the instance.
        match unsafe { (env as *const LogSink).as_ref() } {
            Some(sink) => {
                if sink.echo {
                    eprintln!("{m}");
                } else if m.status == FMI2_WARNING {
                    // a warning is for the user to read (the FMU sends it only in the
                    // categories turned on: `cosim` turns on logStatusWarning)
                    eprintln!("warning: FMU {m}");
                }
                if let Ok(mut v) = sink.messages.lock() {
                    if v.len() >= MAX_LOG_MESSAGES {
                        v.pop_front();
                    }
                    v.push_back(m);
                }
            }
            None => eprintln!("{m}"),
        }
    });
}

type InstantiateFn = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const CallbackFunctions,
    Fmi2Boolean,
    Fmi2Boolean,
) -> Fmi2Component;
type FreeInstanceFn = unsafe extern "C" fn(Fmi2Component);
type GetVersionFn = unsafe extern "C" fn() -> *const c_char;
type SetupExperimentFn = unsafe extern "C" fn(
    Fmi2Component,
    Fmi2Boolean,
    c_double,
    c_double,
    Fmi2Boolean,
    c_double,
) -> Fmi2Status;
type ComponentFn = unsafe extern "C" fn(Fmi2Component) -> Fmi2Status;
type GetRealFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *mut c_double,
) -> Fmi2Status;
type GetIntFn =
    unsafe extern "C" fn(Fmi2Component, *const Fmi2ValueReference, usize, *mut c_int) -> Fmi2Status;
type SetRealFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *const c_double,
) -> Fmi2Status;
type SetIntFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *const c_int,
) -> Fmi2Status;
type SetStringFn = unsafe extern "C" fn(
    Fmi2Component,
    *const Fmi2ValueReference,
    usize,
    *const *const c_char,
) -> Fmi2Status;
type DoStepFn = unsafe extern "C" fn(Fmi2Component, c_double, c_double, Fmi2Boolean) -> Fmi2Status;
type GetBooleanStatusFn =
    unsafe extern "C" fn(Fmi2Component, c_int, *mut Fmi2Boolean) -> Fmi2Status;
type GetStatusFn = unsafe extern "C" fn(Fmi2Component, c_int, *mut Fmi2Status) -> Fmi2Status;
type GetRealStatusFn = unsafe extern "C" fn(Fmi2Component, c_int, *mut c_double) -> Fmi2Status;
type CancelStepFn = unsafe extern "C" fn(Fmi2Component) -> Fmi2Status;
type SetDebugLoggingFn =
    unsafe extern "C" fn(Fmi2Component, Fmi2Boolean, usize, *const *const c_char) -> Fmi2Status;

/// The FMI 2.0 functions the master calls, resolved from the FMU's shared library.
struct Api {
    instantiate: InstantiateFn,
    free_instance: FreeInstanceFn,
    setup_experiment: SetupExperimentFn,
    enter_initialization_mode: ComponentFn,
    exit_initialization_mode: ComponentFn,
    terminate: ComponentFn,
    get_real: GetRealFn,
    get_integer: GetIntFn,
    get_boolean: GetIntFn,
    set_real: SetRealFn,
    set_integer: SetIntFn,
    set_boolean: SetIntFn,
    set_string: SetStringFn,
    do_step: DoStepFn,
    get_boolean_status: GetBooleanStatusFn,
    /// `fmi2GetStatus` and `fmi2CancelStep`: needed only by an FMU that returns fmi2Pending
    /// from fmi2DoStep (the master passes no `stepFinished` callback, so it polls).
    get_status: Option<GetStatusFn>,
    cancel_step: Option<CancelStepFn>,
    /// `fmi2GetRealStatus`: asked for fmi2LastSuccessfulTime when the FMU ends the run
    /// within a step.
    get_real_status: Option<GetRealStatusFn>,
    /// `fmi2SetDebugLogging`: the master turns on the categories it shows (warnings).
    set_debug_logging: Option<SetDebugLoggingFn>,
}

/// Refuses a 64-bit little-endian ELF file whose program headers or loadable segments
/// reach past its end: `dlopen` maps such a segment and the process dies of SIGBUS on the
/// first page beyond the end of the file (a review's truncated FMU binary: exit 135, no
/// message), instead of failing. Other files are left to `dlopen`, which reports them.
pub fn check_elf_segments(path: &Path) -> Result<()> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    // e_ident: magic, class 2 (64-bit), data 1 (little-endian)
    if bytes.len() < 64 || &bytes[..4] != b"\x7fELF" || bytes[4] != 2 || bytes[5] != 1 {
        return Ok(());
    }
    let u16_at = |o: usize| u16::from_le_bytes([bytes[o], bytes[o + 1]]) as u64;
    let u64_at = |o: usize| -> Option<u64> {
        Some(u64::from_le_bytes(bytes.get(o..o + 8)?.try_into().ok()?))
    };
    let len = bytes.len() as u64;
    let short = |what: String| {
        anyhow::anyhow!(
            "FMU binary {} is truncated or corrupt: {what} lies beyond its {len} bytes",
            path.display()
        )
    };
    let (phoff, phentsize, phnum) = (u64_at(0x20).unwrap_or(u64::MAX), u16_at(0x36), u16_at(0x38));
    let table_end = phoff.saturating_add(phentsize.saturating_mul(phnum));
    if table_end > len || phentsize < 56 {
        return Err(short(format!(
            "the program header table (to byte {table_end})"
        )));
    }
    for k in 0..phnum {
        let h = (phoff + k * phentsize) as usize;
        let p_type = u32::from_le_bytes([bytes[h], bytes[h + 1], bytes[h + 2], bytes[h + 3]]);
        if p_type != 1 {
            continue; // only PT_LOAD segments are mapped from the file
        }
        let (off, filesz) = (
            u64_at(h + 8).unwrap_or(u64::MAX),
            u64_at(h + 32).unwrap_or(u64::MAX),
        );
        let end = off.saturating_add(filesz);
        if end > len {
            return Err(short(format!("loadable segment {k} (to byte {end})")));
        }
    }
    Ok(())
}

/// A loaded FMU library. Instances borrow it, so it is unloaded only after they are freed.
pub struct Fmi2Library {
    api: Api,
    version: String,
    // Kept last: dropped (unloaded) after everything above.
    _lib: libloading::Library,
}

impl Fmi2Library {
    /// Loads `path` and resolves the functions the master uses; checks `fmi2GetVersion`.
    pub fn load(path: &Path) -> Result<Fmi2Library> {
        check_elf_segments(path)?;
        // SAFETY: loading an FMU runs its initialisers; that is what running an FMU means.
        let lib = unsafe { libloading::Library::new(path) }
            .with_context(|| format!("loading FMU binary {}", path.display()))?;
        fn sym<T: Copy>(lib: &libloading::Library, name: &str) -> Result<T> {
            // SAFETY: the type T is the FMI 2.0 signature of `name`.
            let s = unsafe { lib.get::<T>(name) }
                .with_context(|| format!("FMU binary does not export `{name}`"))?;
            Ok(*s)
        }
        let get_version: GetVersionFn = sym(&lib, "fmi2GetVersion")?;
        let api = Api {
            instantiate: sym(&lib, "fmi2Instantiate")?,
            free_instance: sym(&lib, "fmi2FreeInstance")?,
            setup_experiment: sym(&lib, "fmi2SetupExperiment")?,
            enter_initialization_mode: sym(&lib, "fmi2EnterInitializationMode")?,
            exit_initialization_mode: sym(&lib, "fmi2ExitInitializationMode")?,
            terminate: sym(&lib, "fmi2Terminate")?,
            get_real: sym(&lib, "fmi2GetReal")?,
            get_integer: sym(&lib, "fmi2GetInteger")?,
            get_boolean: sym(&lib, "fmi2GetBoolean")?,
            set_real: sym(&lib, "fmi2SetReal")?,
            set_integer: sym(&lib, "fmi2SetInteger")?,
            set_boolean: sym(&lib, "fmi2SetBoolean")?,
            set_string: sym(&lib, "fmi2SetString")?,
            do_step: sym(&lib, "fmi2DoStep")?,
            get_boolean_status: sym(&lib, "fmi2GetBooleanStatus")?,
            get_status: sym(&lib, "fmi2GetStatus").ok(),
            cancel_step: sym(&lib, "fmi2CancelStep").ok(),
            get_real_status: sym(&lib, "fmi2GetRealStatus").ok(),
            set_debug_logging: sym(&lib, "fmi2SetDebugLogging").ok(),
        };
        // SAFETY: fmi2GetVersion takes nothing and returns a static string.
        let version = lossy(unsafe { get_version() });
        if version != "2.0" {
            bail!("fmi2GetVersion returned `{version}`, expected `2.0`");
        }
        Ok(Fmi2Library {
            api,
            version,
            _lib: lib,
        })
    }

    /// What `fmi2GetVersion` returned.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// `fmi2Instantiate` as co-simulation, with the C logger and calloc/free; NULL → error
    /// carrying what the FMU logged.
    pub fn instantiate(
        &self,
        instance_name: &str,
        guid: &str,
        resource_uri: &str,
        logging_on: bool,
        echo_log: bool,
    ) -> Result<Instance<'_>> {
        let sink = Box::new(LogSink {
            record: record_message,
            messages: Mutex::new(std::collections::VecDeque::new()),
            echo: echo_log,
        });
        // An FMU may keep the callbacks pointer (fmusdk-style `comp->functions = functions`)
        // and the strings: all of them live in the returned Instance, on the heap, until after
        // fmi2FreeInstance.
        let callbacks = Box::new(CallbackFunctions {
            logger: coldspray_master_logger,
            allocate_memory: calloc,
            free_memory: free,
            step_finished: None,
            component_environment: &*sink as *const LogSink as *mut c_void,
        });
        let strings = [
            CString::new(instance_name)?,
            CString::new(guid)?,
            CString::new(resource_uri)?,
        ];
        // SAFETY: FMI 2.0 signature; the strings, the callbacks and the sink
        // (componentEnvironment) live in the returned Instance until after fmi2FreeInstance.
        let c = unsafe {
            (self.api.instantiate)(
                strings[0].as_ptr(),
                FMI2_COSIMULATION,
                strings[1].as_ptr(),
                strings[2].as_ptr(),
                &*callbacks,
                FMI2_FALSE,
                if logging_on { FMI2_TRUE } else { FMI2_FALSE },
            )
        };
        if c.is_null() {
            let log: Vec<String> = sink.messages().iter().map(|m| m.to_string()).collect();
            bail!(
                "fmi2Instantiate returned NULL; FMU log:\n{}",
                log.join("\n")
            );
        }
        Ok(Instance {
            lib: self,
            c,
            sink: ManuallyDrop::new(sink),
            fatal: Cell::new(false),
            abandoned: Cell::new(false),
            _callbacks: ManuallyDrop::new(callbacks),
            _strings: ManuallyDrop::new(strings),
        })
    }
}

/// A live FMU instance; `fmi2FreeInstance` on drop, then the callbacks, strings and log sink it
/// was given; after fmi2Fatal none of them (the instance is leaked).
pub struct Instance<'a> {
    lib: &'a Fmi2Library,
    c: Fmi2Component,
    sink: ManuallyDrop<Box<LogSink>>,
    /// A call returned fmi2Fatal: FMI 2.0 §2.1.3 allows no further call into any instance of
    /// the FMU, fmi2FreeInstance included, so drop leaks the instance instead.
    fatal: Cell<bool>,
    /// An asynchronous step was left pending (it could not be cancelled): the FMU may still be
    /// computing and calling back, so the instance is never called again and drop leaks it.
    abandoned: Cell<bool>,
    /// The callbacks struct given to fmi2Instantiate (the FMU may keep its address).
    _callbacks: ManuallyDrop<Box<CallbackFunctions>>,
    /// Instance name, GUID and resource URI given to fmi2Instantiate.
    _strings: ManuallyDrop<[CString; 3]>,
}

impl Drop for Instance<'_> {
    fn drop(&mut self) {
        if self.fatal.get() || self.abandoned.get() {
            // leak the instance, and with it what it may still point to
            return;
        }
        // SAFETY: `c` came from fmi2Instantiate and is freed once.
        unsafe { (self.lib.api.free_instance)(self.c) };
        // SAFETY: each is dropped once, here, after fmi2FreeInstance.
        unsafe {
            ManuallyDrop::drop(&mut self._strings);
            ManuallyDrop::drop(&mut self._callbacks);
            ManuallyDrop::drop(&mut self.sink);
        }
    }
}

impl Instance<'_> {
    /// Everything the FMU has logged.
    pub fn log(&self) -> Vec<LogMessage> {
        self.sink.messages()
    }

    /// Whether a call returned fmi2Fatal (the instance is then never called again).
    pub fn is_fatal(&self) -> bool {
        self.fatal.get()
    }

    /// Whether an asynchronous step was left pending (it could neither be seen to its end nor
    /// cancelled): the FMU may still be computing, so the instance is leaked on drop, and its
    /// library and unpacked files must outlive the process's use of them.
    pub fn is_abandoned(&self) -> bool {
        self.abandoned.get()
    }

    /// Refuses any further call into the FMU after fmi2Fatal (FMI 2.0 §2.1.3).
    fn live(&self) -> Result<()> {
        if self.fatal.get() {
            bail!("the FMU returned fmi2Fatal before: no further call is allowed");
        }
        if self.abandoned.get() {
            bail!("an asynchronous fmi2DoStep was left pending: no further call is allowed");
        }
        Ok(())
    }

    /// The FMU's last ten log lines, one per line.
    fn log_tail(&self) -> String {
        let log = self.log();
        let tail: Vec<String> = log
            .iter()
            .rev()
            .take(10)
            .rev()
            .map(|m| m.to_string())
            .collect();
        tail.join("\n")
    }

    /// OK and Warning pass; anything else becomes an error naming the call and quoting the
    /// FMU's last log lines. Returns the status.
    fn check(&self, call: &str, status: Fmi2Status) -> Result<Fmi2Status> {
        match status {
            FMI2_OK | FMI2_WARNING => Ok(status),
            _ => {
                if status == FMI2_FATAL {
                    self.fatal.set(true);
                }
                Err(anyhow!(
                    "{call} returned {} ({status}); FMU log:\n{}",
                    status_name(status),
                    self.log_tail()
                ))
            }
        }
    }

    pub fn setup_experiment(&self, start: f64, stop: Option<f64>) -> Result<()> {
        self.live()?;
        // SAFETY: live component, FMI 2.0 signature.
        let s = unsafe {
            (self.lib.api.setup_experiment)(
                self.c,
                FMI2_FALSE,
                0.0,
                start,
                if stop.is_some() {
                    FMI2_TRUE
                } else {
                    FMI2_FALSE
                },
                stop.unwrap_or(0.0),
            )
        };
        self.check("fmi2SetupExperiment", s).map(drop)
    }

    pub fn enter_initialization_mode(&self) -> Result<()> {
        self.live()?;
        // SAFETY: live component.
        let s = unsafe { (self.lib.api.enter_initialization_mode)(self.c) };
        self.check("fmi2EnterInitializationMode", s).map(drop)
    }

    pub fn exit_initialization_mode(&self) -> Result<()> {
        self.live()?;
        // SAFETY: live component.
        let s = unsafe { (self.lib.api.exit_initialization_mode)(self.c) };
        self.check("fmi2ExitInitializationMode", s).map(drop)
    }

    pub fn terminate(&self) -> Result<()> {
        self.live()?;
        // SAFETY: live component.
        let s = unsafe { (self.lib.api.terminate)(self.c) };
        self.check("fmi2Terminate", s).map(drop)
    }

    pub fn get_real(&self, vr: &[u32]) -> Result<Vec<f64>> {
        self.live()?;
        let mut v = vec![0.0; vr.len()];
        // SAFETY: both buffers hold vr.len() elements.
        let s = unsafe { (self.lib.api.get_real)(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        self.check("fmi2GetReal", s)?;
        Ok(v)
    }

    pub fn get_integer(&self, vr: &[u32]) -> Result<Vec<i32>> {
        self.live()?;
        let mut v = vec![0; vr.len()];
        // SAFETY: both buffers hold vr.len() elements.
        let s =
            unsafe { (self.lib.api.get_integer)(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        self.check("fmi2GetInteger", s)?;
        Ok(v)
    }

    pub fn get_boolean(&self, vr: &[u32]) -> Result<Vec<bool>> {
        self.live()?;
        let mut v = vec![0; vr.len()];
        // SAFETY: both buffers hold vr.len() elements.
        let s =
            unsafe { (self.lib.api.get_boolean)(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        self.check("fmi2GetBoolean", s)?;
        Ok(v.into_iter().map(|b| b != FMI2_FALSE).collect())
    }

    pub fn set_real(&self, vr: &[u32], values: &[f64]) -> Result<()> {
        self.live()?;
        assert_eq!(vr.len(), values.len());
        // SAFETY: both buffers hold vr.len() elements.
        let s = unsafe { (self.lib.api.set_real)(self.c, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetReal", s).map(drop)
    }

    pub fn set_integer(&self, vr: &[u32], values: &[i32]) -> Result<()> {
        self.live()?;
        assert_eq!(vr.len(), values.len());
        // SAFETY: both buffers hold vr.len() elements.
        let s =
            unsafe { (self.lib.api.set_integer)(self.c, vr.as_ptr(), vr.len(), values.as_ptr()) };
        self.check("fmi2SetInteger", s).map(drop)
    }

    pub fn set_boolean(&self, vr: &[u32], values: &[bool]) -> Result<()> {
        self.live()?;
        assert_eq!(vr.len(), values.len());
        let v: Vec<Fmi2Boolean> = values.iter().map(|&b| b as Fmi2Boolean).collect();
        // SAFETY: both buffers hold vr.len() elements.
        let s = unsafe { (self.lib.api.set_boolean)(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) };
        self.check("fmi2SetBoolean", s).map(drop)
    }

    /// `fmi2SetDebugLogging(on, categories)`.
    pub fn set_debug_logging(&self, on: bool, categories: &[&str]) -> Result<()> {
        self.live()?;
        let f = self
            .lib
            .api
            .set_debug_logging
            .ok_or_else(|| anyhow!("the FMU does not export fmi2SetDebugLogging"))?;
        let owned: Vec<CString> = categories
            .iter()
            .map(|c| CString::new(*c))
            .collect::<std::result::Result<_, _>>()
            .context("a category name contains a NUL byte")?;
        let ptrs: Vec<*const c_char> = owned.iter().map(|c| c.as_ptr()).collect();
        let on = if on { FMI2_TRUE } else { FMI2_FALSE };
        // SAFETY: live component; `ptrs` holds categories.len() NUL-terminated strings that
        // live for the call.
        let s = unsafe { f(self.c, on, ptrs.len(), ptrs.as_ptr()) };
        self.check("fmi2SetDebugLogging", s).map(drop)
    }

    pub fn set_string(&self, vr: &[u32], values: &[&str]) -> Result<()> {
        self.live()?;
        assert_eq!(vr.len(), values.len());
        let owned: Vec<CString> = values
            .iter()
            .map(|v| CString::new(*v))
            .collect::<std::result::Result<_, _>>()
            .context("a String value contains a NUL byte")?;
        let ptrs: Vec<*const c_char> = owned.iter().map(|c| c.as_ptr()).collect();
        // SAFETY: both buffers hold vr.len() elements; the strings live for the call (the FMU
        // copies them, FMI 2.0 §2.1.7).
        let s = unsafe { (self.lib.api.set_string)(self.c, vr.as_ptr(), vr.len(), ptrs.as_ptr()) };
        self.check("fmi2SetString", s).map(drop)
    }

    /// `fmi2DoStep`. `Ok(true)`: step done; `Ok(false)`: fmi2Discard with
    /// `fmi2Terminated` true (the FMU ended the run); other failures are errors.
    pub fn do_step(&self, t: f64, h: f64) -> Result<bool> {
        self.live()?;
        // SAFETY: live component.
        let s = unsafe { (self.lib.api.do_step)(self.c, t, h, FMI2_TRUE) };
        let s = if s == FMI2_PENDING {
            self.wait_for_step(t, h)?
        } else {
            s
        };
        if s == FMI2_DISCARD {
            let mut terminated: Fmi2Boolean = FMI2_FALSE;
            // SAFETY: live component, one output value.
            let s2 = unsafe {
                (self.lib.api.get_boolean_status)(self.c, FMI2_TERMINATED, &mut terminated)
            };
            self.check("fmi2GetBooleanStatus(fmi2Terminated)", s2)?;
            if terminated != FMI2_FALSE {
                return Ok(false);
            }
            bail!(
                "fmi2DoStep(t = {t:e} s, h = {h:e} s) returned fmi2Discard without terminating; \
                 FMU log:\n{}",
                self.log_tail()
            );
        }
        self.check(&format!("fmi2DoStep(t = {t:e} s, h = {h:e} s)"), s)?;
        Ok(true)
    }

    /// `fmi2GetRealStatus(fmi2LastSuccessfulTime)`, s: after fmi2DoStep ended the run
    /// (fmi2Discard, terminated), the time up to which the FMU computed. `None` if the FMU
    /// does not export the function, does not answer with fmi2OK or gives a time that is not
    /// finite.
    pub fn last_successful_time(&self) -> Option<f64> {
        self.live().ok()?;
        let get = self.lib.api.get_real_status?;
        let mut t: c_double = f64::NAN;
        // SAFETY: live component, one output value.
        let s = unsafe { get(self.c, FMI2_LAST_SUCCESSFUL_TIME, &mut t) };
        (s == FMI2_OK && t.is_finite()).then_some(t)
    }

    /// After fmi2DoStep returned fmi2Pending (an asynchronous step): polls
    /// `fmi2GetStatus(fmi2DoStepStatus)` until the step is no longer pending and returns its
    /// result; after [`PENDING_TIMEOUT`] it cancels the step (`fmi2CancelStep`) and fails.
    /// A step it cannot see to its end (no fmi2GetStatus, a failing one, no or a failing
    /// fmi2CancelStep) leaves the instance abandoned: never called again, leaked on drop.
    fn wait_for_step(&self, t: f64, h: f64) -> Result<Fmi2Status> {
        let what = format!("fmi2DoStep(t = {t:e} s, h = {h:e} s)");
        let abandon = |e: anyhow::Error| {
            self.abandoned.set(true);
            e
        };
        let Some(get_status) = self.lib.api.get_status else {
            return Err(abandon(anyhow!(
                "{what} returned fmi2Pending, but the FMU does not export fmi2GetStatus"
            )));
        };
        let start = std::time::Instant::now();
        let mut pause = std::time::Duration::from_micros(100);
        loop {
            let mut result: Fmi2Status = FMI2_PENDING;
            // SAFETY: live component, one output value.
            let s = unsafe { get_status(self.c, FMI2_DO_STEP_STATUS, &mut result) };
            self.check(&format!("fmi2GetStatus(fmi2DoStepStatus) after {what}"), s)
                .map_err(abandon)?;
            if result != FMI2_PENDING {
                return Ok(result);
            }
            if start.elapsed() > PENDING_TIMEOUT {
                let Some(cancel) = self.lib.api.cancel_step else {
                    return Err(abandon(anyhow!(
                        "{what} still pending after {} s and the FMU does not export \
                         fmi2CancelStep",
                        PENDING_TIMEOUT.as_secs()
                    )));
                };
                // SAFETY: live component with a pending step.
                let s = unsafe { cancel(self.c) };
                self.check("fmi2CancelStep", s).map_err(abandon)?;
                bail!(
                    "{what} still pending after {} s: cancelled; FMU log:\n{}",
                    PENDING_TIMEOUT.as_secs(),
                    self.log_tail()
                );
            }
            std::thread::sleep(pause);
            pause = (pause * 2).min(std::time::Duration::from_millis(10));
        }
    }
}

/// How long [`Instance::do_step`] waits for an asynchronous (fmi2Pending) step.
pub const PENDING_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(600);

#[cfg(test)]
mod elf_tests {
    use super::check_elf_segments;

    /// This test binary passes whole, and a copy cut short of its loadable segments is
    /// refused with an error naming the segment (dlopen would map it and die of SIGBUS).
    #[test]
    fn a_truncated_elf_binary_is_refused_before_dlopen() {
        let exe = std::fs::read("/proc/self/exe").unwrap();
        let dir = std::env::temp_dir().join(format!("cs_elf_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let whole = dir.join("whole.so");
        std::fs::write(&whole, &exe).unwrap();
        assert!(check_elf_segments(&whole).is_ok());
        let cut = dir.join("cut.so");
        std::fs::write(&cut, &exe[..4096.min(exe.len() / 2)]).unwrap();
        let e = check_elf_segments(&cut).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let text = dir.join("text.so");
        std::fs::write(&text, "not an ELF file").unwrap();
        assert!(
            check_elf_segments(&text).is_ok(),
            "left to dlopen's own error"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
