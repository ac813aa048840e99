//! # coldspray-fmu: the impact component as an FMI 2.0 Co-Simulation FMU
//!
//! `ColdSprayImpact.fmu` (built and packaged by `fmu/build.sh`) wraps [`coldspray::Impact`]
//! through its public API only. Layout of this crate:
//! - [`variables`]: the one variable table (value reference, name, causality, variability,
//!   initial, unit, start, description, getter/setter). It serves fmi2Get*/fmi2Set* and writes
//!   modelDescription.xml ([`xml`], binary `gen_model_description`).
//! - [`model`]: the model, FMI-free: a stream of impacts ([`model::ImpactStream`]) and the data
//!   behind the variables.
//! - [`instance`]: the generic FMI layer of one instance (state machine as bit masks, one
//!   prologue, logging by category, time, FMU state).
//! - [`exports`]: the 34 C entry points, each behind one guard (`catch_unwind`).
//!
//! ## Semantics
//!
//! - **Time.** FMU time is physical impact time in seconds. `fmi2SetupExperiment` sets the
//!   start time (default 0) and an optional stop time. The first `fmi2DoStep(t, h)` must have
//!   t = start time and each next one t = previous t + h (relative tolerance 1e-9), h > 0 and
//!   finite, and t + h must not pass a defined stop time; otherwise fmi2Error with a logged
//!   reason. `canHandleVariableCommunicationStepSize = true`: h may change from step to step.
//! - **One impact.** An impact starts from the inputs `particle_velocity` [m/s],
//!   `particle_diameter` [m], `particle_temperature` [K] latched at
//!   `fmi2ExitInitializationMode` (which builds it, so scene errors surface there); inputs set
//!   after that, before the first `fmi2DoStep`, rebuild it at that step (the inputs of a
//!   communication step hold from its beginning; logged as an event). Its own clock
//!   starts at 0 at that communication point. `fmi2DoStep(t, h)` advances it by exactly h:
//!   the component integrates on its own CFL time-step grid, independent of the communication
//!   step, performing every internal step that ends at or before its time + h, so the results
//!   are bit-identical to `coldspray impact` for any sequence of communication steps. The
//!   outputs are those of the latest internal step.
//! - **End of an impact.** An impact ends once decided (`sticking_state` 1 stuck or 2
//!   rebounded) or after running `end_time` seconds (then it stays 0, undecided). Its outputs
//!   then hold; the FMU keeps accepting steps.
//! - **A particle stream.** When an impact has ended and any input differs from the values it
//!   was latched with by more than 1e-9 relative, the next `fmi2DoStep` first starts a new
//!   impact from the current inputs at its communication point (`impact_count` increments;
//!   outputs restart). Inputs changed while an impact is still running do not affect it: the
//!   values present when it ends are latched for the next one; values replaced by others
//!   before then are never simulated, and a warning says so (once per impact). A master feeds a stream through
//!   a step-wise input table (fmpy: repeat the time of a row to make a jump). The 1e-9
//!   tolerance absorbs interpolation round-off (fmpy interpolating between two equal rows gives
//!   499.99999999999994); two consecutive identical particles therefore need input values
//!   that differ by more than that, since only a change starts an impact.
//! - **Scene.** Lowest to highest precedence: the default scene `resources/default.toml` (read
//!   through `fmuResourceLocation`; the built-in copy only when the master gives no location),
//!   then the parameters set by the master, then every key set by the `scene` parameter
//!   (TOML text, merged table by table; empty = none). The inputs always replace
//!   `particle.velocity`, `.diameter`, `.temperature` (a warning is logged if the scene text
//!   sets them). Parameters are `fixed`: settable before `fmi2ExitInitializationMode` only.
//!   After initialization the parameter getters return the effective scene's values.
//! - **Bad inputs.** NaN, infinite or ≤ 0 velocity, diameter or temperature is rejected by
//!   `fmi2SetReal`; a temperature at or above the particle material's melting point is rejected
//!   when it can be checked (fmi2SetReal after initialization, else when the impact starts).
//!   Both give fmi2Error with a logged message naming the variable and its range. Every
//!   fmi2Error (bad input, illegal call sequence "Illegal call sequence", solver failure, an
//!   internal panic) puts the instance into the error state; `fmi2Reset` (or `fmi2SetFMUstate`)
//!   makes it usable again.
//! - **Reset.** `fmi2Reset` returns to the instantiated state with every start value, time 0 and
//!   no stop time (logging settings are kept).
//! - **FMU state.** `fmi2GetFMUstate`/`SetFMUstate`/`FreeFMUstate` copy the whole instance
//!   data (call state, time, parameters, inputs, the running impact); serialization is JSON
//!   (serde_json, exact f64 round trip) tagged with the GUID. A state can also be taken and
//!   serialized in the error state, to inspect what failed; restoring such a state is
//!   refused with fmi2Error.
//! - **Status.** `fmi2GetBooleanStatus(fmi2Terminated)` is true after `fmi2Terminate` or once
//!   the stop time is reached; `fmi2GetRealStatus(fmi2LastSuccessfulTime)` is the current
//!   time; `fmi2GetStatus(fmi2DoStepStatus)` is fmi2OK. A status the FMU cannot give (a
//!   pending step's, any other kind) is fmi2Discard, as FMI 2.0 §2.1.3 has it, with the
//!   reason logged under `logStatusDiscard` when that is enabled, and the instance keeps its
//!   state. No other call returns fmi2Discard; none returns fmi2Pending.
//! - **Logging.** Categories `logEvents` (impacts started/ended), `logStatusWarning`,
//!   `logStatusDiscard`, `logStatusError`, `logStatusFatal`, `logAll` (also one line per
//!   doStep). `loggingOn` or
//!   `fmi2SetDebugLogging(fmi2True, 0, NULL)` enables all; with names only those.
//!   `logStatusError`/`logStatusFatal` are always on, so a failing call always says why.
//! - **Unsupported** (fmi2Error with a logged reason): directional derivatives, input/output
//!   derivatives, `fmi2CancelStep`, Model Exchange.

pub mod exports;
pub mod fmi2;
pub mod instance;
pub mod model;
pub mod variables;
pub mod xml;
