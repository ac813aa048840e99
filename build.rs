//! Build script: compiles the master's C-variadic FMI logger (src/master/logger.c).
//!
//! FMI 2.0's `fmi2CallbackLogger` is a C-variadic function; stable Rust can call such a
//! function pointer but cannot define one, so the few lines that `vsnprintf` the message live
//! in C and hand the formatted text to the Rust record function whose pointer heads the
//! `componentEnvironment` (`LogSink`, src/master/fmi2.rs).

fn main() {
    println!("cargo:rerun-if-changed=src/master/logger.c");
    cc::Build::new()
        .file("src/master/logger.c")
        .warnings(true)
        .compile("coldspray_master_logger");
}
