//! A co-simulation master that loads an FMI 2.0 FMU with libloading.
//!
//! [`run_cosim`] unpacks the FMU, parses its `modelDescription.xml`, loads
//! `binaries/linux64/<modelIdentifier>.so`, instantiates it for co-simulation with a logger
//! (C-variadic, so written in C: `logger.c`), feeds inputs from a CSV and steps it with a fixed
//! communication step, recording every output. [`cli`] is the `coldspray cosim` command.

pub mod archive;
pub mod cli;
pub mod cosim;
pub mod fmi2;
pub mod fmi2_types;
pub mod model_description;
pub mod table;

pub use cli::{run as cli_run, CosimArgs};
pub use cosim::{run_cosim, CosimOptions, CosimReport, MAX_STEPS};
pub use model_description::ModelDescription;
