//! `coldspray`: the command-line shell over the library.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use coldspray::{Error, Impact, Scene};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "coldspray",
    version,
    about = "Cold-spray particle impact solver (TLSPH, Johnson-Cook, pinball contact, Dugdale adhesion)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct SceneArgs {
    /// Scene file (TOML); the embedded default scene when omitted.
    scene: Option<PathBuf>,
    /// Override a scene key by its dotted name, e.g. `--set particle.velocity=700` (SI units).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one impact and report the outcome.
    Impact {
        #[command(flatten)]
        scene: SceneArgs,
        /// Print one JSON object with all outputs on stdout.
        #[arg(long)]
        json: bool,
        /// Write ParaView particle snapshots (legacy VTK, SI units) into this directory, with
        /// `particles.vtk.series` (each snapshot's simulated time, s); snapshots of an earlier,
        /// longer run there are removed.
        #[arg(long, value_name = "DIR")]
        vtk: Option<PathBuf>,
        /// Number of VTK snapshots over numerics.end_time, evenly spaced, after the one of the
        /// initial state (N + 1 files; needs --vtk), 1 to 10000.
        #[arg(long, default_value_t = 40, requires = "vtk")]
        vtk_frames: usize,
    },
    /// Run many impacts in parallel over a grid of scene keys: CSV, PNG sticking map and the
    /// critical diameter per condition (each combination of the other swept keys' values; at
    /// the scene's velocity when the diameter is swept alone).
    Sweep {
        #[command(flatten)]
        scene: SceneArgs,
        /// Impact speeds, m/s: START:END:COUNT or v1,v2,...
        #[arg(long)]
        velocity: Option<String>,
        /// Particle diameters, m: START:END:COUNT or d1,d2,...
        #[arg(long)]
        diameter: Option<String>,
        /// Any other scene key: KEY=START:END:COUNT or KEY=v1,v2 (SI units of the key).
        #[arg(long = "param", value_name = "KEY=VALUES")]
        params: Vec<String>,
        /// CSV output (SI units), written atomically at the end; while the sweep runs, the
        /// finished points (in grid order) go to STEM.partial.csv beside it, so a sweep cut
        /// short keeps what it ran and an earlier CSV stays as it was.
        #[arg(long, default_value = "sweep.csv")]
        output: PathBuf,
        /// PNG map of the first two swept keys [default: sweep.png]; a sweep of one key
        /// writes none (a warning says so when --png is given).
        #[arg(long, value_name = "PNG")]
        png: Option<PathBuf>,
    },
    /// Critical diameter at the scene's velocity and temperature: bisection in log d between
    /// a diameter that sticks and one that rebounds.
    Critical {
        #[command(flatten)]
        scene: SceneArgs,
        /// Diameter that sticks, m (a guess: see --expand).
        #[arg(long, default_value = "5e-6", allow_hyphen_values = true)]
        lo: f64,
        /// Diameter that rebounds, m (a guess: see --expand).
        #[arg(long, default_value = "50e-6", allow_hyphen_values = true)]
        hi: f64,
        /// Stop when the bracket's ratio is below 1 + TOL (dimensionless, ≥ 1e-9). A
        /// diameter that fragments (damage scenes) is an error: it neither sticks nor rebounds.
        #[arg(long, default_value_t = 0.02, allow_hyphen_values = true)]
        tol: f64,
        /// If an end has the other outcome (--lo rebounds, --hi sticks), slide the bracket
        /// away from it by its ratio hi/lo, at most this many times (0: an error at once).
        #[arg(long, default_value_t = 3)]
        expand: u32,
        /// A ladder of resolutions (particles per diameter, e.g. 8,12,16): one bisection per
        /// resolution, the first between --lo and --hi, each later one from a bracket of ratio
        /// 1.25 around the one before's estimate; prints a markdown table (bracket, d_c, its
        /// difference from the last rung, impacts, wall time).
        #[arg(long)]
        resolutions: Option<String>,
        /// With --resolutions: the table as CSV (SI units), written atomically.
        #[arg(long)]
        output: Option<PathBuf>,
        /// With --resolutions: a PNG of d_c (µm) against resolution, brackets as error bars.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Print one JSON object on stdout: stuck, rebounded, estimate (m) and runs (each
        /// impact's diameter m, outcome, rebound_velocity m/s, adhesion_energy J, wall_time s,
        /// particles, steps); with --resolutions an array of rungs (resolution, cfl, critical).
        #[arg(long)]
        json: bool,
    },
    /// Compare Lagrange-multiplier and penalty contact on a scene: a markdown table of max
    /// penetration, energy error, rebound velocity and time per step.
    CompareContact {
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// Overhead of the FMU path over a direct library call for one impact: runs the scene with
    /// `Impact::run`, then through the FMU with the built-in master (to the impact's end, and
    /// again with 100 000 extra steps holding the decided outputs), and reports the cost of the
    /// FMU calls per communication step relative to the impact's time.
    BenchFmu {
        /// The FMU (e.g. target/fmu/ColdSprayImpact.fmu).
        fmu: PathBuf,
        #[command(flatten)]
        scene: SceneArgs,
        /// Communication step, s.
        #[arg(long, default_value = "1e-9", allow_hyphen_values = true)]
        step: f64,
    },
    /// Run an FMI 2.0 co-simulation FMU with the built-in master (libloading).
    Cosim(coldspray::master::CosimArgs),
    /// Deposition efficiency of a powder: a size distribution (log-normal d50 m and σ_g, or a
    /// CSV), impact velocity and temperature vs diameter (power law or a CSV), one impact per
    /// size class; prints the DE, writes a CSV and a PNG.
    Deposition(coldspray::deposition::DepositionArgs),
    /// Time a fixed number of steps: µs per particle-step and the share of each stage (threads
    /// from RAYON_NUM_THREADS, or one run per count of --threads with the speed-up), and with
    /// --scaling the wall time of one full impact per resolution and its exponent in N (the
    /// particle count).
    Bench {
        #[command(flatten)]
        scene: SceneArgs,
        /// Steps to time (after 10 warm-up steps).
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Print one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Thread counts, e.g. `1,2`: the bench runs once per count in its own thread pool.
        #[arg(long, value_name = "N1,N2,...")]
        threads: Option<String>,
        /// `default` (the scene as given) or `lammps` (Cu sphere on a Cu plate, both TLSPH,
        /// penalty contact, no heating/damage/adhesion; ≈ 28 neighbours per particle).
        #[arg(long, default_value = "default")]
        case: String,
        /// Resolutions (particles per diameter, 4..=200), e.g. `8,12,16`: time one full impact
        /// at each and fit wall time ∝ N^k (N the particle count; particle-steps too); each
        /// impact's µs per particle-step and stage shares are printed beside it.
        #[arg(long, value_name = "R1,R2,...")]
        scaling: Option<String>,
        /// Times the same steps this often per thread count, in blocks of 20 steps, and
        /// reports the sum of each block's fastest timing (and the median): other load on the
        /// machine only ever slows a block down. With --threads the counts take turns within
        /// each block, so a burst of other load does not fall on one count only.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
    /// What accuracy costs: a ladder of resolutions × both contact methods × CFL numbers, the
    /// error of each run against Hertz, the Taylor bar or a Richardson extrapolation; writes
    /// study.csv, study.md and study_<case>.png (error vs wall time) into --output-dir.
    Study {
        #[command(flatten)]
        scene: SceneArgs,
        /// Short ladders (a few minutes for --case all).
        #[arg(long)]
        quick: bool,
        /// default (SCENE, adhesion off), hertz, taylor or all.
        #[arg(long, default_value = "default")]
        case: String,
        /// Output directory (created if missing).
        #[arg(long, default_value = "study", value_name = "DIR")]
        output_dir: PathBuf,
        /// Replace every case's ladder (particles per diameter), e.g. `8,12,16`.
        #[arg(long, value_name = "R1,R2,...")]
        resolutions: Option<String>,
    },
    /// What switching effects off saves: µs per particle-step with each effect flipped
    /// (substrate rigid/sph, thermal, damage, adhesion, plasticity, strain rate), as markdown.
    Effects {
        #[command(flatten)]
        scene: SceneArgs,
        /// Steps to time per row (after 10 warm-up steps).
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Also write the markdown table to this file.
        #[arg(long, value_name = "FILE")]
        output: Option<PathBuf>,
    },
}

/// A bad scene or argument: exit code 2.
struct Usage(String);

fn load_scene(args: &SceneArgs) -> Result<Scene, Usage> {
    let mut scene = match &args.scene {
        Some(p) => {
            let text = coldspray::scene::read_text_file(p).map_err(Usage)?;
            Scene::parse_toml_str(&text).map_err(|e| Usage(format!("{}: {e}", p.display())))?
        }
        None => Scene::default_scene(),
    };
    for kv in &args.set {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| Usage(format!("--set {kv}: expected KEY=VALUE")))?;
        scene
            .set(k.trim(), v.trim())
            .map_err(|e| Usage(format!("--set {kv}: {e}")))?;
    }
    scene.validate().map_err(|e| match &args.scene {
        // the file the refused value came from (or an override on top of it)
        Some(p) if args.set.is_empty() => Usage(format!("{}: {e}", p.display())),
        Some(p) => Usage(format!("{} with the --set overrides: {e}", p.display())),
        None => Usage(e.to_string()),
    })?;
    for note in scene.warnings() {
        eprintln!("warning: {note}");
    }
    Ok(scene)
}

fn main() -> ExitCode {
    // A closed pipe on stdout (`coldspray study | head`) ends the process quietly, as it
    // ends other Unix tools, rather than panicking in println! with exit code 101. The files
    // are written atomically, so none is left half-written.
    #[cfg(unix)]
    {
        extern "C" {
            fn signal(signum: i32, handler: usize) -> usize;
        }
        const SIGPIPE: i32 = 13;
        const SIG_DFL: usize = 0;
        // SAFETY: restores the default action of one signal before any thread starts.
        unsafe {
            signal(SIGPIPE, SIG_DFL);
        }
    }
    // stdout or stderr that cannot be written (`> /dev/full`, a full disk) is an I/O error, not
    // a bug: println! panics on it, and this says so in one line with exit code 1 instead of a
    // panic message (the files are written atomically, so none is left half-written).
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let p = info.payload();
        let msg = p
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| p.downcast_ref::<&str>().copied())
            .unwrap_or("");
        if let Some(what) = msg.strip_prefix("failed printing to ") {
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "error: cannot write to {what}");
            std::process::exit(1);
        }
        default_hook(info);
    }));
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Impact {
            scene,
            json,
            vtk,
            vtk_frames,
        } => match load_scene(&scene) {
            // more frames than that would split the run into chunks below one step, whose
            // sum no longer moves the clock
            Ok(_) if !(1..=MAX_VTK_FRAMES).contains(&vtk_frames) => {
                return usage(Usage(format!(
                    "--vtk-frames: must be in 1..={MAX_VTK_FRAMES} (snapshots over the run), \
                     got {vtk_frames}"
                )))
            }
            Ok(_) if vtk.as_ref().is_some_and(|d| d.exists() && !d.is_dir()) => {
                return usage(Usage(format!(
                    "--vtk: {} exists and is not a directory (the snapshots go into a directory)",
                    vtk.as_ref()
                        .map_or_else(String::new, |d| d.display().to_string())
                )))
            }
            Ok(s) => run_impact(&s, json, vtk, vtk_frames),
            Err(u) => return usage(u),
        },
        Command::Cosim(args) => coldspray::master::cli::run(&args),
        Command::Deposition(args) => {
            if let Err(e) = args.check_overrides() {
                return usage(Usage(e.to_string()));
            }
            let scene = SceneArgs {
                scene: args.scene.clone(),
                set: args.set.clone(),
            };
            match load_scene(&scene) {
                Ok(s) => coldspray::deposition::run_cli(&s, &args),
                Err(u) => return usage(u),
            }
        }
        Command::BenchFmu { fmu, scene, step } => match load_scene(&scene) {
            Ok(_) if !(step.is_finite() && step > 0.0) => {
                return usage(Usage(format!(
                    "--step: the communication step must be finite and > 0 s, got {step}"
                )))
            }
            Ok(_) if !fmu.is_file() => {
                return usage(Usage(format!(
                    "{}: no such FMU file (build it with `bash fmu/build.sh`)",
                    fmu.display()
                )))
            }
            Ok(s) => match coldspray::master::cosim::read_model_description(&fmu) {
                // before the direct run: a file that is no FMU must not cost an impact first
                Err(e) => return usage(Usage(format!("{e:#}"))),
                Ok(_) => bench_fmu(&fmu, &s, step),
            },
            Err(u) => return usage(u),
        },
        Command::CompareContact { scene } => match coldspray::scene::refuse_override(
            &scene.set,
            "contact.method",
            "its two runs (lagrange, then penalty)",
        )
        .map_err(|e| Usage(e.to_string()))
        .and_then(|()| load_scene(&scene))
        {
            Ok(s) => compare_contact(&s),
            Err(u) => return usage(u),
        },
        Command::Critical {
            scene,
            lo,
            hi,
            tol,
            expand,
            resolutions,
            output,
            png,
            json,
        } => match (
            // a --set of a key the command sets itself would be replaced without a word
            coldspray::scene::refuse_override(
                &scene.set,
                "particle.diameter",
                "its bisection (--lo/--hi)",
            )
            .and_then(|()| {
                if resolutions.is_some() {
                    coldspray::scene::refuse_override(
                        &scene.set,
                        "numerics.resolution",
                        "its ladder (--resolutions)",
                    )
                } else {
                    Ok(())
                }
            })
            .map_err(|e| Usage(e.to_string()))
            .and_then(|()| load_scene(&scene)),
            resolutions,
        ) {
            (_, None) if output.is_some() || png.is_some() => {
                return usage(Usage(
                    "--output and --png go with --resolutions (a ladder); one bisection prints \
                     its bracket"
                        .into(),
                ));
            }
            (Err(u), _) => return usage(u),
            (Ok(_), Some(_))
                if !writable(&[("--output", &output), ("--png", &png)])
                    || !not_inputs(&[("--output", &output), ("--png", &png)], &scene.scene) =>
            {
                return ExitCode::from(2);
            }
            (Ok(s), Some(ladder)) => match coldspray::study::parse_resolutions(&ladder) {
                Err(e) => return usage(Usage(e.to_string())),
                Ok(res) => {
                    let r = coldspray::ladder::critical_ladder(
                        &s,
                        &res,
                        lo,
                        hi,
                        tol,
                        expand,
                        &mut |r, run| {
                            eprintln!("  res {r}: {run}");
                        },
                        // the files after every rung: an interrupted ladder keeps the rungs done
                        &mut |rungs| {
                            write_ladder_files(rungs, &s, output.as_deref(), png.as_deref())
                                .map_err(|e| coldspray::Error::Io(format!("{e:#}")))
                        },
                    );
                    // (a bad argument exits 2 through the final match)
                    r.map_err(Into::into)
                        .and_then(|rungs| print_ladder(&rungs, &s, json))
                }
            },
            (Ok(s), None) => {
                let r = coldspray::sweep::critical_diameter(&s, lo, hi, tol, expand, &mut |run| {
                    eprintln!("  {run}");
                });
                match r {
                    Ok(c) if json => {
                        println!("{}", serde_json::to_string(&c).unwrap_or_default());
                        Ok(())
                    }
                    Ok(c) => {
                        println!(
                            "critical diameter at {} m/s: {:.4} µm (sticks at {:.4} µm, rebounds at {:.4} µm; {} impacts)",
                            s.particle.velocity,
                            c.estimate * 1e6,
                            c.stuck * 1e6,
                            c.rebounded * 1e6,
                            c.runs.len()
                        );
                        Ok(())
                    }
                    // (a bad argument exits 2 through the final match)
                    Err(e) => Err(e.into()),
                }
            }
        },
        Command::Sweep {
            scene,
            velocity,
            diameter,
            params,
            output,
            png,
        } => match (
            load_scene(&scene),
            sweep_axes(velocity, diameter, &params).and_then(|axes| {
                // a --set of a swept key would be replaced by the sweep without a word
                for ax in &axes {
                    coldspray::scene::refuse_override(&scene.set, &ax.key, "the sweep's axis")
                        .map_err(|e| Usage(e.to_string()))?;
                }
                Ok(axes)
            }),
        ) {
            (Ok(s), Ok(axes)) => {
                if let (Some(p), 1) = (&png, axes.len()) {
                    eprintln!(
                        "warning: --png {}: a sticking map needs two swept keys, this sweep has \
                         one ({}); no PNG is written",
                        p.display(),
                        axes[0].key
                    );
                }
                let png = png.unwrap_or_else(|| PathBuf::from("sweep.png"));
                if !not_inputs(
                    &[
                        ("--output", &Some(output.clone())),
                        ("--png", &Some(png.clone())),
                    ],
                    &scene.scene,
                ) {
                    return ExitCode::from(2);
                }
                run_sweep(&s, &axes, &output, &png)
            }
            (Err(u), _) | (_, Err(u)) => return usage(u),
        },
        Command::Bench {
            scene,
            steps,
            json,
            threads,
            case,
            scaling,
            repeat,
        } => coldspray::bench::bench_command(&coldspray::bench::BenchOptions {
            scene: scene.scene,
            sets: scene.set,
            steps,
            json,
            threads,
            case,
            scaling,
            repeat,
        })
        .map(|_| ())
        .map_err(anyhow::Error::from),
        Command::Study {
            scene,
            quick,
            case,
            output_dir,
            resolutions,
        } => coldspray::study::Case::parse_list(&case)
            .and_then(|cases| {
                let resolutions = resolutions
                    .as_deref()
                    .map(coldspray::study::parse_resolutions)
                    .transpose()?;
                coldspray::study::command(&coldspray::study::StudyOptions {
                    scene: scene.scene,
                    sets: scene.set,
                    quick,
                    cases,
                    output_dir,
                    resolutions,
                })
            })
            .map(|_| ())
            .map_err(anyhow::Error::from),
        Command::Effects {
            scene,
            steps,
            output,
        } => coldspray::bench::effects_command(scene.scene, &scene.set, steps, output)
            .map(|_| ())
            .map_err(anyhow::Error::from),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // a bad scene or argument of any command: exit code 2, as `critical`'s
            if let Some(
                Error::InvalidScene { .. }
                | Error::InvalidArgument { .. }
                | Error::Parse(_)
                | Error::TooLarge(_),
            ) = e.downcast_ref::<Error>()
            {
                // with its context: `cosim` wraps its errors in the FMU's name
                return usage(Usage(format!("{e:#}")));
            }
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Checks the optional output paths (`check_writable`) before any work; prints the first
/// refusal as a usage error.
fn writable(paths: &[(&str, &Option<PathBuf>)]) -> bool {
    for (what, p) in paths {
        if let Some(p) = p {
            if let Err(e) = coldspray::vtk::check_writable(what, p) {
                eprintln!("error: {e}");
                return false;
            }
        }
    }
    if let Err(e) = coldspray::vtk::check_distinct(&given(paths)) {
        eprintln!("error: {e}");
        return false;
    }
    true
}

/// The `(flag, path)` pairs of the flags given.
fn given<'a>(paths: &[(&'a str, &'a Option<PathBuf>)]) -> Vec<(&'a str, &'a std::path::Path)> {
    paths
        .iter()
        .filter_map(|(w, p)| p.as_deref().map(|p| (*w, p)))
        .collect()
}

/// False (with the error printed) if an output of `paths` is the scene file `scene`: writing
/// it would replace the command's own input.
fn not_inputs(paths: &[(&str, &Option<PathBuf>)], scene: &Option<PathBuf>) -> bool {
    let Some(scene) = scene else {
        return true;
    };
    match coldspray::vtk::check_not_inputs(&given(paths), &[("SCENE", scene)]) {
        Ok(()) => true,
        Err(e) => {
            eprintln!("error: {e}");
            false
        }
    }
}

/// A ratio as "2.4×", or in exponent form when it would print as 0.0× or as a long number.
fn times(ratio: f64) -> String {
    if (0.05..1e4).contains(&ratio.abs()) {
        format!("{ratio:.1}×")
    } else {
        format!("{ratio:.2e}×")
    }
}

/// A sweep of more points than this says how many impacts it is about to run.
const LARGE_SWEEP: usize = 10_000;

/// Most VTK snapshots one `impact --vtk` run writes.
const MAX_VTK_FRAMES: usize = 10_000;

fn usage(u: Usage) -> ExitCode {
    eprintln!("error: {}", u.0);
    ExitCode::from(2)
}

fn progress_bar(len: u64) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} simulated {msg} [{bar:30}] {percent}% ({elapsed} < {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb
}

fn run_impact(scene: &Scene, json: bool, vtk: Option<PathBuf>, frames: usize) -> Result<()> {
    let mut impact = Impact::new(scene)?;
    let end = scene.numerics.end_time;
    let dt0 = impact.solver().dt0;
    if dt0 > end {
        eprintln!(
            "warning: numerics.end_time = {end:e} s is shorter than one time step ({dt0:e} s at \
             this size and resolution): the run ends before its first step, undecided"
        );
    }
    let pb = progress_bar(1000);
    let series = vtk
        .as_ref()
        .map(|dir| dir.join(coldspray::vtk::SERIES_NAME));
    if let (Some(dir), Some(series)) = (&vtk, &series) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        // an earlier run's series would list this run's first frames with its own later ones
        // if this run stops early: it goes now, this run's is written at its end
        match std::fs::remove_file(series) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e).with_context(|| format!("removing {}", series.display()));
            }
            _ => {}
        }
    }
    // (file name, simulated time in s) of each snapshot written
    let mut written: Vec<(String, f64)> = Vec::new();
    let write_frame = |impact: &Impact, written: &mut Vec<(String, f64)>| -> Result<()> {
        let time = impact.solver().time;
        // a chunk shorter than a step moves nothing: no second snapshot of the same state
        let same = written.last().is_some_and(|(_, t)| *t == time);
        if let (Some(dir), false) = (&vtk, same) {
            let name = coldspray::vtk::frame_name(written.len());
            let path = dir.join(&name);
            let (bytes, nonfinite) = coldspray::vtk::snapshot(impact.solver());
            coldspray::vtk::write_atomic(&path, &bytes)
                .with_context(|| format!("writing {}", path.display()))?;
            if nonfinite > 0 {
                eprintln!(
                    "warning: {} holds non-finite values on {nonfinite} particle(s), written as 0 \
                     and marked by its field `nonfinite`",
                    path.display()
                );
            }
            written.push((name, time));
        }
        Ok(())
    };
    let chunk = end / frames as f64;
    // a failing step ends the loop; the snapshots so far (and one of the state at the
    // failure) still get their series and the stale ones of an earlier run still go; so do
    // they when a snapshot cannot be written (that error is returned after the series)
    let mut failed = None;
    // whether the state at the failure got a snapshot of its own (a step that fails before
    // its time advances leaves the time of the snapshot before it, which is not written twice)
    let mut failure_frame = false;
    let mut frame_error = write_frame(&impact, &mut written).err();
    while frame_error.is_none() && !impact.is_decided() && impact.time() < end * (1.0 - 1e-12) {
        let chunk = chunk.min(end - impact.time());
        if let Err(e) = impact.step(chunk) {
            failed = Some(e);
        }
        let before = written.len();
        frame_error = write_frame(&impact, &mut written).err();
        if failed.is_some() {
            failure_frame = written.len() > before;
            break;
        }
        pb.set_position((impact.solver().time / end * 1000.0) as u64);
        pb.set_message(format!("{:.1} ns", impact.solver().time * 1e9));
    }
    pb.finish_and_clear();
    if let (Some(dir), Some(series)) = (&vtk, &series) {
        coldspray::vtk::write_atomic(series, coldspray::vtk::series_json(&written).as_bytes())
            .with_context(|| format!("writing {}", series.display()))?;
        let stale = match coldspray::vtk::remove_stale_frames(dir, written.len())
            .with_context(|| format!("removing earlier frames from {}", dir.display()))
        {
            Ok(stale) => stale,
            // a snapshot that could not be written is the error to report; this one a warning
            Err(e) if frame_error.is_some() => {
                eprintln!("warning: {e:#}");
                0
            }
            Err(e) => return Err(e),
        };
        if stale > 0 {
            eprintln!(
                "removed {stale} snapshot(s) of an earlier, longer run from {}",
                dir.display()
            );
        }
        eprintln!(
            "{} snapshots → {} (open {} in ParaView){}",
            written.len(),
            dir.display(),
            series.display(),
            match (&failed, failure_frame) {
                (Some(_), true) => ", the last one at the failure",
                (Some(_), false) => {
                    ", the last one at the time the failing step started (no snapshot of its own)"
                }
                (None, _) => "",
            }
        );
    }
    if let Some(e) = frame_error {
        // the frames written so far have their series (above); the run stops here
        return Err(match failed {
            Some(f) => e.context(format!("after a numerical failure: {f}")),
            None => e,
        });
    }
    if let Some(e) = failed {
        return Err(e.into());
    }
    let out = impact.outputs();
    if json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!("outcome               {}", out.outcome.as_str());
        println!(
            "rebound velocity      {:.4} m/s (restitution {:.4})",
            out.rebound_velocity, out.restitution
        );
        println!("adhesion energy       {:.4e} J", out.adhesion_energy);
        println!(
            "plastic work          {:.4e} J of {:.4e} J initial kinetic energy",
            out.plastic_work, out.initial_kinetic_energy
        );
        println!("energy error          {:.3e}", out.energy_error);
        let mut hg_line = format!(
            "hourglass energy      {:.4e} J at the end, peak {:.4e} J ({:.1} % of the initial kinetic energy)",
            out.hourglass_energy,
            out.hourglass_energy_peak,
            100.0 * out.hourglass_energy_peak / out.initial_kinetic_energy
        );
        if let Some(ratio) = out.hourglass_back_over_rebound() {
            hg_line += &format!(
                "; gave back {:.4e} J = {} the rebound energy",
                out.hourglass_given_back(),
                times(ratio)
            );
        }
        println!("{hg_line}");
        let mut wc_line = format!("contact work          {:.4e} J", out.contact_work);
        if let Some(ratio) = out.contact_work_over_rebound() {
            wc_line += &format!(" = {} the rebound energy", times(ratio));
        }
        println!("{wc_line}");
        println!("max temperature       {:.1} K", out.max_temperature);
        println!("max plastic strain    {:.3}", out.max_plastic_strain);
        println!("contact time          {:.3} ns", out.contact_time * 1e9);
        println!("max contact force     {:.4e} N", out.max_contact_force);
        println!("max penetration       {:.3e} m", out.max_penetration);
        println!(
            "final length          {:.4e} m, face diameter {:.4e} m",
            out.final_length, out.face_diameter
        );
        println!("simulated             {:.3} ns in {} steps, {} particles, {:.1} neighbours each, {:.2} s wall", out.time * 1e9, out.steps, out.particles, out.neighbors_per_particle, out.wall_time);
        let sv = impact.solver();
        if sv.eroded_count > 0 {
            let causes: Vec<String> = coldspray::sph::tlsph::Erosion::ALL
                .iter()
                .zip(&sv.erosions)
                .filter(|(_, &k)| k > 0)
                .map(|(c, k)| {
                    format!(
                        "{k} {}",
                        serde_json::to_value(c).unwrap().as_str().unwrap_or("?")
                    )
                })
                .collect();
            println!(
                "eroded                {} particles ({}); particle: {} fragments, largest {:.4e} kg, {} free",
                sv.eroded_count,
                causes.join(", "),
                out.fragments,
                out.largest_fragment_mass,
                out.eroded_particles
            );
        }
        if out.reference_updates > 0 {
            println!(
                "reference updates     {} (numerics.reference_update)",
                out.reference_updates
            );
        }
        if out.added_mass > 0.0 {
            let total: f64 = sv.particles.mass.iter().sum::<f64>() - out.added_mass;
            println!(
                "mass scaling          {:.4e} kg added ({:.3} % of all particles' mass)",
                out.added_mass,
                100.0 * out.added_mass / total
            );
        }
    }
    Ok(())
}

fn sweep_axes(
    velocity: Option<String>,
    diameter: Option<String>,
    params: &[String],
) -> Result<Vec<coldspray::sweep::Axis>, Usage> {
    // (scene key, values, the flag that gave them: an error names the flag typed)
    let mut raw: Vec<(String, String, &str)> = Vec::new();
    if let Some(v) = velocity {
        raw.push(("particle.velocity".into(), v, "--velocity"));
    }
    if let Some(d) = diameter {
        raw.push(("particle.diameter".into(), d, "--diameter"));
    }
    for kv in params {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| Usage(format!("--param {kv}: expected KEY=VALUES")))?;
        // the key as `Scene::set` reads it, so that the CSV and the map name it so
        let key = coldspray::scene::normalize_key(k);
        raw.push((key, v.trim().to_string(), "--param"));
    }
    if raw.is_empty() {
        return Err(Usage(
            "sweep: give at least one of --velocity, --diameter, --param".into(),
        ));
    }
    raw.into_iter()
        .map(|(key, text, flag)| {
            coldspray::sweep::parse_values(&key, &text)
                .map(|values| coldspray::sweep::Axis { key, values })
                .map_err(|e| Usage(format!("{flag}: {e}")))
        })
        .collect()
}

/// Prints a critical-diameter ladder: markdown with its trend line, or JSON with `json`.
fn print_ladder(rungs: &[coldspray::ladder::Rung], scene: &Scene, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(rungs)?);
    } else {
        print!(
            "{}",
            coldspray::ladder::to_markdown(rungs, scene.particle.velocity)
        );
    }
    Ok(())
}

/// Writes the ladder's CSV and PNG where asked (called after each rung) and reports the rung
/// just finished on stderr.
fn write_ladder_files(
    rungs: &[coldspray::ladder::Rung],
    scene: &Scene,
    csv: Option<&std::path::Path>,
    png: Option<&std::path::Path>,
) -> Result<()> {
    use coldspray::ladder;
    if let Some(r) = rungs.last() {
        eprintln!(
            "res {}: d_c = {:.2} µm (stuck {:.2}, rebounded {:.2} µm), {} impacts, {:.1} s",
            r.resolution,
            r.critical.estimate * 1e6,
            r.critical.stuck * 1e6,
            r.critical.rebounded * 1e6,
            r.critical.runs.len(),
            r.wall_time()
        );
    }
    if let Some(csv) = csv {
        coldspray::vtk::write_atomic(csv, ladder::to_csv(rungs).as_bytes())
            .with_context(|| format!("writing {}", csv.display()))?;
        eprintln!("ladder → {}", csv.display());
    }
    if let Some(png) = png {
        // a plot that cannot be drawn does not end the ladder: the table and the CSV hold
        match ladder::write_png(png, rungs, scene.particle.velocity) {
            Ok(()) => eprintln!("plot → {}", png.display()),
            Err(e) => eprintln!("warning: no plot {}: {e}", png.display()),
        }
    }
    Ok(())
}

fn run_sweep(
    scene: &Scene,
    axes: &[coldspray::sweep::Axis],
    csv: &std::path::Path,
    png: &std::path::Path,
) -> Result<()> {
    // the outputs before the first impact (`sweep::run` checks the grid itself)
    coldspray::vtk::check_writable("--output", csv)?;
    if axes.len() >= 2 {
        coldspray::vtk::check_writable("--png", png)?;
        coldspray::vtk::check_distinct(&[("--output", csv), ("--png", png)])?;
    }
    let total: usize = axes.iter().map(|a| a.values.len()).product();
    if total > LARGE_SWEEP {
        eprintln!(
            "warning: {total} impacts, each a full simulation (`coldspray impact` times one); \
             the sweep writes the finished ones as it goes"
        );
    }
    let pb = indicatif::ProgressBar::new(total as u64);
    pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    let t0 = std::time::Instant::now();
    // the finished points go to STEM.partial.csv as they come (grid order, the others
    // absent), so a sweep cut short keeps what it ran without replacing an earlier, complete
    // CSV; the complete file goes to the CSV at the end and the partial one is removed
    let running = coldspray::vtk::RunningCsv::new(csv);
    let partial = running.partial();
    let points = coldspray::sweep::run(scene, axes, &|k, point| {
        if let Some(e) = running.add(k, point, |so_far| coldspray::sweep::to_csv(axes, so_far)) {
            pb.suspend(|| {
                eprintln!(
                    "warning: writing {} as points finish: {e}",
                    partial.display()
                )
            });
        }
        pb.inc(1);
        coldspray::vtk::progress_line(&pb, "points", t0);
    })?;
    pb.finish_and_clear();
    let text = coldspray::sweep::to_csv(axes, &points);
    let failed = points.iter().filter(|p| p.result.is_err()).count();
    if failed == points.len() {
        // every point failed: no map, no critical diameter; an error, not a summary, and an
        // earlier CSV stays where it is
        running
            .keep(&text)
            .with_context(|| format!("writing {}", partial.display()))?;
        let first = points
            .iter()
            .find_map(|p| p.result.as_ref().err())
            .map_or_else(String::new, |e| e.to_string());
        anyhow::bail!(
            "all {failed} points failed (see the error column of {}; {} is left as it was); \
             the first: {first}",
            partial.display(),
            csv.display()
        );
    }
    running
        .complete(&text)
        .with_context(|| format!("writing {}", csv.display()))?;
    println!(
        "{} impacts in {:.1} s → {}",
        points.len(),
        t0.elapsed().as_secs_f64(),
        csv.display()
    );
    if axes.len() >= 2 {
        match coldspray::sweep::write_png(png, axes, &points) {
            Ok(()) => println!("sticking map → {}", png.display()),
            Err(e) => eprintln!("warning: no PNG map: {e}"),
        }
    }
    for c in coldspray::sweep::critical_diameters(axes, &points) {
        // "at 500.0 m/s, 293.0 K": the condition's swept values with their units, the
        // scene's velocity first when it is not swept
        let swept_v = c.condition.iter().any(|(k, _)| k == "particle.velocity");
        let at = (!swept_v)
            .then(|| format!("{:.1} m/s (the scene's)", scene.particle.velocity))
            .into_iter()
            .chain(c.condition.iter().map(|(k, v)| {
                match (k.as_str(), coldspray::scene::unit_of(k)) {
                    ("particle.velocity", _) => format!("{v:.1} m/s"),
                    ("particle.temperature", _) => format!("{v:.1} K"),
                    (_, Some(u)) if u != "1" => format!("{k} = {} {u}", coldspray::error::num(*v)),
                    _ => format!("{k} = {}", coldspray::error::num(*v)),
                }
            }))
            .collect::<Vec<_>>()
            .join(", ");
        match c.bracket {
            Some((dc, ds, dr)) => {
                let mut caveats = String::new();
                if c.transitions > 1 {
                    caveats += &format!(
                        "; not monotone in the diameter: the outcome changes {} times between \
                         stuck and rebounded, this is one bracket of several",
                        c.transitions
                    );
                }
                if c.unsettled_inside > 0 {
                    caveats += &format!(
                        "; {} point(s) inside it without a stuck or rebounded outcome",
                        c.unsettled_inside
                    );
                }
                println!(
                    "critical diameter at {at}: {:.2} µm (sticks at {:.2} µm, rebounds at {:.2} \
                     µm{caveats})",
                    dc * 1e6,
                    ds * 1e6,
                    dr * 1e6
                )
            }
            // diameters that do not bracket the critical one say so, rather than nothing
            None => println!(
                "critical diameter at {at}: not bracketed by the swept diameters ({} stuck, {} \
                 rebounded, {} failed, of {})",
                c.stuck, c.rebounded, c.failed, c.points
            ),
        }
    }
    if failed > 0 {
        eprintln!("warning: {failed} points failed (see the error column)");
    }
    Ok(())
}

fn compare_contact(scene: &Scene) -> Result<()> {
    use coldspray::scene::ContactMethod;
    println!("| method | max penetration (m) | penetration / pinball radius | energy error | outcome | rebound velocity (m/s) | µs per step | steps | wall time (s) |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let pinball = 0.5 * scene.particle.diameter / scene.numerics.resolution as f64;
    for (name, m) in [
        ("lagrange", ContactMethod::Lagrange),
        ("penalty", ContactMethod::Penalty),
    ] {
        let mut s = scene.clone();
        s.contact.method = m;
        eprintln!("{name}: one impact …");
        let o = Impact::new(&s)?.run()?;
        println!(
            "| {name} | {:.3e} | {:.3} | {:.2e} | {} | {:.2} | {:.0} | {} | {:.2} |",
            o.max_penetration,
            o.max_penetration / pinball,
            o.energy_error,
            o.outcome.as_str(),
            o.rebound_velocity,
            o.wall_time / o.steps.max(1) as f64 * 1e6,
            o.steps,
            o.wall_time
        );
    }
    Ok(())
}

fn bench_fmu(fmu: &std::path::Path, scene: &Scene, step: f64) -> Result<()> {
    use coldspray::master::{run_cosim, CosimOptions, MAX_STEPS};
    // refused before the direct impact runs: the held run is the scene's end time plus
    // 100 000 steps, and the master takes at most MAX_STEPS
    let most = (scene.numerics.end_time / step).ceil() + 100_000.0;
    if !(step.is_finite() && step > 0.0) || most > MAX_STEPS {
        return Err(coldspray::Error::InvalidArgument {
            name: "--step".into(),
            reason: format!(
                "must be finite and > 0 s, with numerics.end_time / step + 100 000 held steps at \
                 most {MAX_STEPS:e} communication steps; got {} s, {most:.3e} steps",
                coldspray::error::num(step)
            ),
        }
        .into());
    }
    eprintln!("the impact, direct …");
    let t0 = std::time::Instant::now();
    let direct = Impact::new(scene)?.run()?;
    let t_direct = t0.elapsed().as_secs_f64();
    let t_end = (direct.time / step).ceil() * step;
    // the scene without the particle's velocity, diameter and temperature: the FMU's inputs
    // carry those (as start values below), and a scene text that also set them would draw a
    // warning per key
    let mut table: toml::Table = toml::from_str(&scene.to_toml_string()?)?;
    if let Some(toml::Value::Table(p)) = table.get_mut("particle") {
        for k in ["velocity", "diameter", "temperature"] {
            p.remove(k);
        }
    }
    let scene_text = toml::to_string(&table)?;
    let opts = |stop: f64| CosimOptions {
        step: Some(step),
        stop_time: Some(stop),
        start_values: vec![
            ("particle_velocity".into(), scene.particle.velocity),
            ("particle_diameter".into(), scene.particle.diameter),
            ("particle_temperature".into(), scene.particle.temperature),
        ],
        start_strings: vec![("scene".into(), scene_text.clone())],
    };
    let run = |stop: f64| -> Result<(f64, coldspray::master::CosimReport)> {
        let o = opts(stop);
        let t = std::time::Instant::now();
        let r = run_cosim(fmu, None, None, o)?;
        Ok((t.elapsed().as_secs_f64(), r))
    };
    eprintln!("the impact through the FMU …");
    let (t1, r1) = run(t_end)?;
    eprintln!("100 000 held communication steps through the FMU …");
    // Then 100 000 more communication steps holding the decided outputs: the cost of the FMU
    // calls alone (doStep, getters, the master's bookkeeping), well above timing noise.
    let held = 100_000.0;
    let (_, r2) = run(t_end + held * step)?;
    // the held steps' own wall times (not the difference of two runs: the impact's seconds
    // vary more between runs than the held steps take)
    let held_times = r2.step_wall_times.get(r1.steps as usize..).unwrap_or(&[]);
    if held_times.is_empty() {
        anyhow::bail!(
            "the held run did no communication step beyond the impact's {} (it ended at t = {:e} s): no cost per step to report",
            r1.steps,
            r2.time
        );
    }
    let calls = held_times.len();
    let per_step = held_times.iter().map(|&s| f64::from(s)).sum::<f64>() / calls as f64;
    let overhead = per_step * r1.steps as f64 / t_direct;
    let same = r1.output("rebound_velocity") == Some(direct.rebound_velocity);
    println!(
        "impact: {} in {:.3e} s simulated, {} communication steps of {step:e} s",
        direct.outcome.as_str(),
        direct.time,
        r1.steps
    );
    println!("direct Impact::run        {t_direct:.3} s");
    println!("through the FMU           {t1:.3} s (includes unpacking and loading the FMU)");
    println!(
        "FMU call cost per step    {:.2} µs (doStep + getters, measured on {} held steps)",
        per_step * 1e6,
        calls
    );
    println!(
        "FMU overhead              {:.4} % of the impact's time",
        100.0 * overhead
    );
    println!("same rebound velocity     {same}");
    Ok(())
}
