//! `coldspray cosim`: the command-line face of [`run_cosim`].

use super::cosim::{run_cosim, CosimOptions};
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Run an FMI 2.0 co-simulation FMU with the built-in master.
#[derive(Clone, Debug, clap::Args)]
pub struct CosimArgs {
    /// The FMU file (.fmu), e.g. target/fmu/ColdSprayImpact.fmu.
    pub fmu: PathBuf,
    /// Input CSV: `time` (s) then FMU input columns, e.g. particle_velocity (m/s),
    /// particle_diameter (m), particle_temperature (K); the latest row with time ≤ t applies.
    #[arg(long, value_name = "CSV")]
    pub input: Option<PathBuf>,
    /// Result CSV: `time` (s) and every output, one row per communication step; the columns
    /// are the FMU's variable names (so the file can feed another FMU's inputs), in the units
    /// of its modelDescription.xml, which the summary prints.
    #[arg(long, value_name = "CSV")]
    pub output: Option<PathBuf>,
    /// Communication step, s [default: the FMU's DefaultExperiment stepSize; 1e-9 for the
    /// impact FMU].
    // `allow_hyphen_values`, not `allow_negative_numbers`: clap's number test rejects a
    // negative exponent (`-1e-9` would be flags `-1`, `-e`, ...), and a negative step must
    // reach the range check that says it must be > 0
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub step: Option<f64>,
    /// Stop time, s [default: the FMU's DefaultExperiment stopTime; 3e-7 for the impact FMU].
    /// The run starts at its startTime (0 if none).
    #[arg(long, value_name = "T", allow_hyphen_values = true)]
    pub stop_time: Option<f64>,
    /// Start value of an FMU parameter or input, NAME=VALUE in the variable's unit
    /// (repeatable).
    #[arg(long = "start", value_name = "NAME=VALUE", value_parser = parse_start)]
    pub start: Vec<(String, f64)>,
    /// Start value of a String parameter, NAME=TEXT (repeatable), e.g.
    /// `--start-string substrate_kind=rigid`.
    #[arg(long = "start-string", value_name = "NAME=TEXT", value_parser = parse_start_string)]
    pub start_string: Vec<(String, String)>,
}

fn parse_start_string(s: &str) -> std::result::Result<(String, String), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected NAME=TEXT"))?;
    Ok((name.trim().to_string(), value.to_string()))
}

fn parse_start(s: &str) -> std::result::Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected NAME=VALUE"))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|e| format!("`{s}`: value is not a number ({e})"))?;
    if !value.is_finite() {
        return Err(format!("`{s}`: {value} is not a finite number"));
    }
    Ok((name.trim().to_string(), value))
}

/// Runs the co-simulation and prints a short summary (final outputs, steps, warnings).
pub fn run(args: &CosimArgs) -> Result<()> {
    if let Some(out) = &args.output {
        let mut inputs = vec![("FMU", args.fmu.as_path())];
        if let Some(i) = &args.input {
            inputs.push(("--input", i.as_path()));
        }
        crate::vtk::check_not_inputs(&[("--output", out.as_path())], &inputs)?;
    }
    let opts = CosimOptions {
        step: args.step,
        stop_time: args.stop_time,
        start_values: args.start.clone(),
        start_strings: args.start_string.clone(),
    };
    let report = run_cosim(
        &args.fmu,
        args.input.as_deref(),
        args.output.as_deref(),
        opts,
    )
    .with_context(|| format!("co-simulating {}", args.fmu.display()))?;
    println!(
        "{} (guid {}): {} steps to t = {:e} s{}",
        report.model_name,
        report.guid,
        report.steps,
        report.time,
        if report.terminated_early {
            " (the FMU ended the run early)"
        } else {
            ""
        }
    );
    for (name, unit) in report.output_names.iter().zip(&report.output_units) {
        let unit = match unit.as_deref() {
            None | Some("1") => String::new(),
            Some(u) => format!(" {u}"),
        };
        println!("  {name} = {}{unit}", number(report.outputs[name]));
    }
    for m in report
        .log
        .iter()
        .filter(|m| m.status != super::fmi2::FMI2_OK)
    {
        println!("  log: {m}");
    }
    if let Some(out) = &args.output {
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// `v` in plain decimals between 1e-3 and 1e6 (and 0), in exponent form otherwise.
fn number(v: f64) -> String {
    if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    enum Cli {
        Cosim(CosimArgs),
    }

    /// The arguments parse as `coldspray cosim FMU [flags]`, with the documented defaults.
    #[test]
    fn parses_as_a_subcommand() {
        let Cli::Cosim(a) = Cli::try_parse_from([
            "coldspray",
            "cosim",
            "x.fmu",
            "--input",
            "p.csv",
            "--stop-time",
            "1e-7",
            "--start",
            "resolution=6",
            "--start-string",
            "substrate_kind=rigid",
        ])
        .unwrap();
        assert_eq!(a.fmu, PathBuf::from("x.fmu"));
        assert_eq!(a.input, Some(PathBuf::from("p.csv")));
        assert_eq!(a.output, None);
        assert_eq!((a.step, a.stop_time), (None, Some(1e-7)));
        assert_eq!(a.start, vec![("resolution".to_string(), 6.0)]);
        assert_eq!(
            a.start_string,
            vec![("substrate_kind".to_string(), "rigid".to_string())]
        );
    }

    /// A negative step or stop time with a negative exponent reaches the range check as a
    /// number (clap's negative-number test took `-1e-9` for short flags); a flag given as
    /// `--step`'s value is no number and is refused by the value parser, naming `--step`.
    #[test]
    fn negative_values_with_exponents_parse() {
        let parse =
            |args: &[&str]| Cli::try_parse_from(["coldspray", "cosim", "x.fmu"].iter().chain(args));
        let Cli::Cosim(a) = parse(&["--step", "-1e-9", "--stop-time", "-3E-7"]).unwrap();
        assert_eq!((a.step, a.stop_time), (Some(-1e-9), Some(-3e-7)));
        let e = parse(&["--step", "--stop-time"]).err().unwrap().to_string();
        assert!(e.contains("--step"), "{e}");
    }

    /// `--start NAME=VALUE` parses name and number and rejects malformed pairs.
    #[test]
    fn parses_start_values() {
        assert_eq!(
            parse_start("particle_velocity=650").unwrap(),
            ("particle_velocity".into(), 650.0)
        );
        assert!(parse_start("particle_velocity").is_err());
        assert!(parse_start("x=abc").is_err());
        for bad in ["u=NaN", "u=inf", "u=-inf"] {
            assert!(parse_start(bad).unwrap_err().contains("finite"), "{bad}");
        }
        assert_eq!(number(1.1326686089212953e-25), "1.1326686089212953e-25");
        assert_eq!(number(16.76), "16.76");
        assert_eq!(
            parse_start_string("scene=[numerics]\nresolution = 6").unwrap(),
            ("scene".into(), "[numerics]\nresolution = 6".into())
        );
        assert!(parse_start_string("scene").is_err());
    }
}
