//! Benchmarks: `coldspray bench` (µs per particle-step per thread count, stage shares, the
//! growth of a full impact's time with resolution) and `coldspray effects` (what switching an
//! effect off saves).
//!
//! Timing method: 10 warm-up steps, then `steps` timed calls of [`Solver::advance`] on a scene
//! whose end time is pushed out of reach (a benchmark never stops on an outcome decision).
//! µs per particle-step = wall time / (particles × steps). With `threads`, each count runs in its
//! own rayon pool (`ThreadPoolBuilder::new().num_threads(n)`), so the global pool is untouched.

use crate::scene::{Scene, SubstrateKind};
use crate::solver::{Solver, StageTimes};
use crate::{Error, Impact};
use serde::Serialize;
use std::path::PathBuf;

/// Which scene `coldspray bench` times.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchCase {
    /// The given scene (the default scene when none is given), as is.
    Default,
    /// LAMMPS-comparable: see [`LAMMPS_PRESET`].
    Lammps,
}

impl BenchCase {
    /// Parses `default` or `lammps`.
    pub fn parse(text: &str) -> Result<BenchCase, Error> {
        match text.trim() {
            "default" => Ok(BenchCase::Default),
            "lammps" => Ok(BenchCase::Lammps),
            other => Err(Error::InvalidArgument {
                name: "--case".into(),
                reason: format!("`{other}`: expected default or lammps"),
            }),
        }
    }

    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            BenchCase::Default => "default",
            BenchCase::Lammps => "lammps",
        }
    }
}

/// The LAMMPS-comparable case (as LAMMPS' MACHDYN TLSPH examples: an elastic-plastic copper
/// sphere on a copper plate, both bodies TLSPH, Johnson-Cook strength without heating or
/// damage, penalty (Hertz-like) contact between the bodies with pinball radii that follow the
/// node's volume only, as LAMMPS' contact radius does not follow the surface's stretch, no
/// absorbing boundary), applied on
/// top of the given scene before the user's `--set`. At the default kernel radius the bodies
/// have ≈ 28 reference neighbours per particle (the bench prints the measured mean).
pub const LAMMPS_PRESET: &[(&str, &str)] = &[
    ("particle.material", "Cu-OFHC"),
    ("particle.shape", "sphere"),
    ("substrate.kind", "sph"),
    ("substrate.material", "Cu-OFHC"),
    ("substrate.absorbing", "false"),
    ("effects.plasticity", "true"),
    ("effects.strain_rate", "true"),
    ("effects.thermal", "false"),
    ("effects.damage", "false"),
    ("effects.adhesion", "false"),
    ("contact.method", "penalty"),
    ("contact.pinball_radius", "volume"),
];

/// Share of each stage of the step in the timed steps (fractions summing to 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageShare {
    /// Stress pass (deformation gradient, constitutive update).
    pub stress: f64,
    /// Force pass (internal, hourglass, viscosity).
    pub forces: f64,
    /// Dashpots, penalty contact and adhesion.
    pub external: f64,
    /// Contact search and the multiplier solve.
    pub contact: f64,
    /// Kicks, drift, energy sums.
    pub integrate: f64,
    /// Contact statistics for the outcome decision.
    pub stats: f64,
}

impl StageShare {
    fn of(st: &StageTimes) -> StageShare {
        let tot = st.total().max(1e-300);
        StageShare {
            stress: st.stress / tot,
            forces: st.forces / tot,
            external: st.external / tot,
            contact: st.contact / tot,
            integrate: st.integrate / tot,
            stats: st.stats / tot,
        }
    }

    /// One line: "stress 40.1 %, forces ...".
    pub fn line(&self) -> String {
        format!(
            "stress {:.1} %, forces {:.1} %, external {:.1} %, contact {:.1} %, integrate {:.1} %, stats {:.1} %",
            100.0 * self.stress,
            100.0 * self.forces,
            100.0 * self.external,
            100.0 * self.contact,
            100.0 * self.integrate,
            100.0 * self.stats
        )
    }
}

/// One timed run of steps.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepBench {
    /// Threads of the pool that ran it.
    pub threads: usize,
    /// SPH particles (both bodies).
    pub particles: usize,
    /// Timed steps.
    pub steps: u64,
    /// Mean reference neighbours per particle.
    pub neighbors_per_particle: f64,
    /// Wall time per particle per step, µs: per block of [`BENCH_BLOCK`] steps the fastest of
    /// `repeats` timings of the same steps (the least disturbed by other load on the
    /// machine), summed over the blocks.
    pub us_per_particle_step: f64,
    /// Median over the repeats, µs per particle-step.
    pub us_median: f64,
    /// How often the steps were timed.
    pub repeats: u32,
    /// Wall time of the timed steps, s.
    pub wall_time: f64,
    /// Share of each stage.
    pub stage_share: StageShare,
}

/// Times `steps` steps of `scene` (after 10 warm-up steps) in the current rayon pool.
pub fn time_steps(scene: &Scene, steps: u64) -> Result<StepBench, Error> {
    time_steps_with(scene, steps, false, 1)
}

/// As [`time_steps`]; with `from_contact` the warm-up runs until the bodies first touch (or the
/// scene's `numerics.end_time` is reached), then 10 more steps, so the timed steps are in the contact phase
/// where contact, adhesion and plasticity do their work. The same steps (from a copy of the
/// warmed-up state) are timed `repeats` times in blocks ([`time_thread_counts`]); the fastest
/// timing per block counts, the median of the per-repeat sums is reported too.
pub fn time_steps_with(
    scene: &Scene,
    steps: u64,
    from_contact: bool,
    repeats: u32,
) -> Result<StepBench, Error> {
    let n = rayon::current_num_threads();
    let (mut runs, _) = time_counts(scene, steps, from_contact, &[n], repeats, false)?;
    Ok(runs.remove(0))
}

fn check_counts(steps: u64, repeats: u32) -> Result<(), Error> {
    if steps == 0 {
        return Err(Error::InvalidArgument {
            name: "--steps".into(),
            reason: "must be ≥ 1".into(),
        });
    }
    if repeats == 0 {
        return Err(Error::InvalidArgument {
            name: "--repeat".into(),
            reason: "must be ≥ 1".into(),
        });
    }
    Ok(())
}

/// The solver of `scene` after its warm-up (see [`time_steps_with`]), stage times zeroed. The
/// state does not depend on the thread count (every reduction adds fixed chunks in order).
/// The scene is validated and its memory checked and claimed while it builds, as
/// [`crate::Impact::new`] does: a scene too large for the free memory is an
/// [`Error::TooLarge`], not an allocation failure that aborts the process.
fn warmed_up(scene: &Scene, from_contact: bool) -> Result<Solver, Error> {
    scene.validate()?;
    let end = scene.numerics.end_time;
    let mut scene = scene.clone();
    scene.numerics.end_time = f64::MAX / 4.0;
    // claimed until the bodies stand, as for an impact
    let claim = crate::scene::BUILDS.claim(&scene, crate::scene::available_memory())?;
    let solver = Solver::new(&scene);
    drop(claim);
    let mut solver = solver?;
    if from_contact {
        while solver.contact.first.is_none() && solver.time < end {
            solver.advance()?;
        }
    }
    for _ in 0..10 {
        solver.advance()?;
    }
    solver.stage_times = Default::default();
    Ok(solver)
}

/// Wall time (s) of `steps` steps from a copy of `start` in the current pool (after one
/// untimed step), and the solver after them.
fn time_from(start: &Solver, steps: u64) -> Result<(f64, Solver), Error> {
    let mut s = start.clone();
    // one untimed step first: the copy was written by this thread alone, and the other
    // threads' caches would start the timed steps cold
    s.advance()?;
    s.stage_times = StageTimes::default();
    let t0 = std::time::Instant::now();
    for _ in 0..steps {
        s.advance()?;
    }
    Ok((t0.elapsed().as_secs_f64(), s))
}

/// Steps per timed block of [`time_thread_counts`] (≈ 0.1 s at 8000 particles on one thread).
pub const BENCH_BLOCK: u64 = 20;

/// Times the same steps of `scene` on each thread count, in blocks of [`BENCH_BLOCK`] steps:
/// each block, from the same state, runs `repeats` times on every count, round-robin (repeat
/// k on every count before repeat k + 1), and its fastest timing per count counts; a count's
/// time is the sum of its blocks' fastest. Other load on the machine only ever slows a block
/// down, and a burst of it (seconds here) then spoils single blocks of either count, not a
/// whole run of one count. The median is that of the per-repeat sums. Also the machine
/// reference per count ([`reference_loop_seconds`]), interleaved the same way in the first block.
pub fn time_thread_counts(
    scene: &Scene,
    steps: u64,
    counts: &[usize],
    repeats: u32,
) -> Result<(Vec<StepBench>, Vec<f64>), Error> {
    time_counts(scene, steps, false, counts, repeats, true)
}

/// [`time_thread_counts`], warmed up as [`time_steps_with`] says for `from_contact`; the machine
/// reference only `with_reference` (all 1 otherwise).
fn time_counts(
    scene: &Scene,
    steps: u64,
    from_contact: bool,
    counts: &[usize],
    repeats: u32,
    with_reference: bool,
) -> Result<(Vec<StepBench>, Vec<f64>), Error> {
    check_counts(steps, repeats)?;
    let pools = counts
        .iter()
        .map(|&n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::InvalidArgument {
                    name: "--threads".into(),
                    reason: format!("cannot build a pool of {n} threads: {e}"),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let Some(first) = pools.first() else {
        return Ok((vec![], vec![]));
    };
    let state = first.install(|| warmed_up(scene, from_contact))?;
    // fastest reference loop per count: one copy alone, one copy per thread
    let mut reference = vec![(f64::INFINITY, f64::INFINITY); pools.len()];
    // every count steps the one state: each ends a block in the same state (reductions in
    // fixed order)
    let shared = vec![0; pools.len()];
    let runs = time_blocks(
        vec![state],
        &shared,
        steps,
        repeats,
        &mut |k, state, block, first_block| {
            let pool = &pools[k];
            let timed = pool.install(|| time_from(state, block))?;
            let n = pool.current_num_threads();
            if with_reference && n > 1 && first_block {
                let (one, all) = &mut reference[k];
                *one = one.min(pool.install(|| reference_loop_seconds(1)));
                *all = all.min(pool.install(|| reference_loop_seconds(n)));
            }
            Ok((timed, n))
        },
        &mut |_, _| (),
    )?;
    let reference = pools
        .iter()
        .zip(reference)
        .map(|(pool, (one, all))| match pool.current_num_threads() {
            n if n > 1 => n as f64 * one / all,
            _ => 1.0,
        })
        .collect();
    Ok((runs, reference))
}

/// One timing of [`time_blocks`]: (contender, state, steps, first block) → ((seconds, solver
/// after the steps), the contender's thread count).
type BlockRun<'a> =
    dyn FnMut(usize, &Solver, u64, bool) -> Result<((f64, Solver), usize), Error> + 'a;

/// The block protocol of [`time_thread_counts`] and [`time_scenes`]: contender c steps state
/// `state_of[c]`; per block of [`BENCH_BLOCK`] steps, `repeats` round-robin rounds time every
/// contender once each (`run(c, state, block, first_block)` → (seconds, solver after the block),
/// threads), the fastest timing per contender counts, and the fastest run of a state's last
/// contender becomes that state for the next block. Returns one [`StepBench`] per contender.
/// `progress(done, steps)` after each block.
fn time_blocks(
    mut states: Vec<Solver>,
    state_of: &[usize],
    steps: u64,
    repeats: u32,
    run: &mut BlockRun,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Vec<StepBench>, Error> {
    let k = state_of.len();
    // per contender: the sum over blocks of each block's fastest timing, the sum per repeat
    // (for the median), the stage times of each block's fastest timing, its thread count
    let mut best = vec![0.0; k];
    let mut per_repeat = vec![vec![0.0; k]; repeats as usize];
    let mut stages = vec![StageTimes::default(); k];
    let mut threads = vec![1; k];
    let mut done = 0;
    while done < steps {
        let block = BENCH_BLOCK.min(steps - done);
        let mut fastest: Vec<Option<(f64, Solver)>> = (0..k).map(|_| None).collect();
        for sums in per_repeat.iter_mut() {
            for (c, &st) in state_of.iter().enumerate() {
                let ((secs, s), n) = run(c, &states[st], block, done == 0)?;
                threads[c] = n;
                sums[c] += secs;
                if fastest[c].as_ref().is_none_or(|(b, _)| secs < *b) {
                    fastest[c] = Some((secs, s));
                }
            }
        }
        for (c, f) in fastest.into_iter().enumerate() {
            let (secs, mut s) = f.expect("repeats ≥ 1");
            best[c] += secs;
            stages[c].add(&s.stage_times);
            s.stage_times = StageTimes::default();
            states[state_of[c]] = s;
        }
        done += block;
        progress(done, steps);
    }
    Ok((0..k)
        .map(|c| {
            let state = &states[state_of[c]];
            let n = state.len();
            let per = |t: f64| t * 1e6 / (n as f64 * steps as f64);
            let mut sums: Vec<f64> = per_repeat.iter().map(|r| r[c]).collect();
            sums.sort_by(f64::total_cmp);
            StepBench {
                threads: threads[c],
                particles: n,
                steps,
                neighbors_per_particle: state.neighbors().mean_count(),
                us_per_particle_step: per(best[c]),
                // the mean of the two middle values for an even count
                us_median: per(0.5 * (sums[(sums.len() - 1) / 2] + sums[sums.len() / 2])),
                repeats,
                wall_time: best[c],
                stage_share: StageShare::of(&stages[c]),
            }
        })
        .collect())
}

/// Times `steps` steps of each of `scenes` (each warmed up as [`time_steps_with`] says for
/// `from_contact`) in the current pool, in blocks of [`BENCH_BLOCK`] steps taken in turn: each
/// block runs `repeats` times on every scene, round-robin (repeat k of every scene before
/// repeat k + 1), from that scene's state, and its fastest timing per scene counts; a scene's
/// time is the sum of its blocks' fastest. A slow phase of the host (minutes here) then falls
/// on the same blocks of every scene instead of on one scene's whole run, so the ratios between
/// the scenes hold better than their absolute times. As in [`time_thread_counts`], each timing
/// starts with one untimed step from a copy of the state, so a scene advances one step more per
/// block than it times. Up to 2k + 1 solvers are alive at once for k scenes (the states, the
/// fastest run per scene, the one being timed). `progress(done, steps)` after each block.
pub fn time_scenes(
    scenes: &[Scene],
    steps: u64,
    from_contact: bool,
    repeats: u32,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Vec<StepBench>, Error> {
    check_counts(steps, repeats)?;
    let states = scenes
        .iter()
        .map(|s| warmed_up(s, from_contact))
        .collect::<Result<Vec<_>, _>>()?;
    let own: Vec<usize> = (0..states.len()).collect();
    let threads = rayon::current_num_threads();
    time_blocks(
        states,
        &own,
        steps,
        repeats,
        &mut |_, state, block, _| Ok((time_from(state, block)?, threads)),
        progress,
    )
}

/// Runs `f` in a fresh rayon pool of `threads` threads.
pub fn in_pool<T: Send>(
    threads: usize,
    f: impl FnOnce() -> Result<T, Error> + Send,
) -> Result<T, Error> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::InvalidArgument {
            name: "--threads".into(),
            reason: format!("cannot build a pool of {threads} threads: {e}"),
        })?;
    pool.install(f)
}

/// One point of the resolution scaling: a full impact.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ScalingPoint {
    /// Particles per diameter.
    pub resolution: u32,
    /// SPH particles.
    pub particles: usize,
    /// Steps of the full impact.
    pub steps: u64,
    /// Simulated time at which the impact was decided (or the end time), s.
    pub time: f64,
    /// Wall time of the full impact, s.
    pub wall_time: f64,
    /// Wall time per particle per step over the full impact, µs: with `steps` it splits the
    /// wall time's growth with N into the step count's and the cost per step's.
    pub us_per_particle_step: f64,
    /// Share of each stage over the full impact, contact and adhesion included (the timed
    /// steps start 10 steps into the impact and see little of them).
    pub stage_share: StageShare,
    /// Outcome.
    pub outcome: String,
}

/// Full impacts of `scene` at each resolution (fixed physical settings), in the current pool.
pub fn scaling(scene: &Scene, resolutions: &[u32]) -> Result<Vec<ScalingPoint>, Error> {
    resolutions
        .iter()
        .enumerate()
        .map(|(k, &r)| {
            let mut s = scene.clone();
            s.numerics.resolution = r;
            eprintln!(
                "bench --scaling: impact {} of {} (resolution {r}, ~{} particles)…",
                k + 1,
                resolutions.len(),
                crate::error::num(s.estimate_particles() as f64)
            );
            let mut imp = Impact::new(&s)?;
            let o = imp.run()?;
            let particle_steps = (o.particles as f64 * o.steps as f64).max(1.0);
            Ok(ScalingPoint {
                resolution: r,
                particles: o.particles,
                steps: o.steps,
                time: o.time,
                wall_time: o.wall_time,
                us_per_particle_step: o.wall_time / particle_steps * 1e6,
                stage_share: StageShare::of(&imp.solver().stage_times),
                outcome: o.outcome.as_str().to_string(),
            })
        })
        .collect()
}

/// Checks a `--scaling` ladder before anything is timed: none (empty), or two or more
/// distinct resolutions (a fit needs two sizes), each giving a valid scene that fits in the
/// free memory.
pub fn check_scaling(scene: &Scene, resolutions: &[u32]) -> Result<(), Error> {
    let bad = |reason: String| Error::InvalidArgument {
        name: "--scaling".into(),
        reason,
    };
    if let Some((i, r)) = resolutions
        .iter()
        .enumerate()
        .find(|(i, r)| resolutions[..*i].contains(r))
    {
        return Err(bad(format!(
            "resolution {r} is given twice (value {})",
            i + 1
        )));
    }
    if resolutions.len() == 1 {
        return Err(bad(
            "one resolution: the fit of time ∝ N^k needs two or more".into(),
        ));
    }
    let available = crate::scene::available_memory();
    for &r in resolutions {
        let mut s = scene.clone();
        s.numerics.resolution = r;
        s.validate()
            .and_then(|()| s.check_memory(available))
            .map_err(|e| bad(format!("resolution {r}: {e}")))?;
    }
    Ok(())
}

/// Least-squares exponent k of y ∝ x^k (slope of ln y on ln x); `None` with fewer than two
/// distinct positive x or a non-positive value.
pub fn fit_exponent(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 2 || x.iter().chain(y).any(|v| !(v.is_finite() && *v > 0.0))
    {
        return None;
    }
    let lx: Vec<f64> = x.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = y.iter().map(|v| v.ln()).collect();
    let n = lx.len() as f64;
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxx: f64 = lx.iter().map(|a| (a - mx).powi(2)).sum();
    let sxy: f64 = lx.iter().zip(&ly).map(|(a, b)| (a - mx) * (b - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Most threads `--threads` may ask for (each count gets its own thread pool).
pub const MAX_THREADS: usize = 1024;

/// Parses `1,2` (thread counts in [1, [`MAX_THREADS`]]) for `name`.
pub fn parse_counts(name: &str, text: &str) -> Result<Vec<usize>, Error> {
    let v: Vec<usize> = text
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<usize>()
                .ok()
                .filter(|n| (1..=MAX_THREADS).contains(n))
                .ok_or_else(|| Error::InvalidArgument {
                    name: name.into(),
                    reason: format!("`{}` is not a count in [1, {MAX_THREADS}]", t.trim()),
                })
        })
        .collect::<Result<_, _>>()?;
    if v.is_empty() {
        return Err(Error::InvalidArgument {
            name: name.into(),
            reason: "no values".into(),
        });
    }
    // a count twice would time it against itself ("speed-up 1.18× over 1 thread")
    if let Some((i, n)) = v.iter().enumerate().find(|(i, n)| v[..*i].contains(n)) {
        return Err(Error::InvalidArgument {
            name: name.into(),
            reason: format!("{n} is given twice (value {} of `{text}`)", i + 1),
        });
    }
    Ok(v)
}

/// Options of `coldspray bench`.
#[derive(Clone, Debug, Default)]
pub struct BenchOptions {
    /// Scene file (the default scene when `None`).
    pub scene: Option<PathBuf>,
    /// `KEY=VALUE` overrides (after the case preset).
    pub sets: Vec<String>,
    /// Timed steps.
    pub steps: u64,
    /// One JSON object on stdout.
    pub json: bool,
    /// Thread counts, e.g. "1,2" (`None`: the current pool, from RAYON_NUM_THREADS).
    pub threads: Option<String>,
    /// "default" or "lammps".
    pub case: String,
    /// Resolutions of the full-impact scaling, e.g. "8,12,16".
    pub scaling: Option<String>,
    /// Timings of the same steps per thread count (the fastest counts).
    pub repeat: u32,
}

/// Everything `coldspray bench` measured.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// "default" or "lammps".
    pub case: String,
    /// Timed runs, one per thread count.
    pub runs: Vec<StepBench>,
    /// µs per particle-step of the first thread count over that of each run (1 for the first).
    pub speedup: Vec<f64>,
    /// Per run, the speed-up of a compute-bound reference loop (no memory traffic, no
    /// synchronisation) on that many threads over one: the ceiling this machine sets on
    /// `speedup` at the time of the run ([`reference_loop_seconds`]).
    pub machine_speedup: Vec<f64>,
    /// Full impacts per resolution (empty without `--scaling`).
    pub scaling: Vec<ScalingPoint>,
    /// Exponent k of wall time ∝ N^k (least squares on log-log), when `--scaling` has ≥ 2 points.
    pub scaling_exponent: Option<f64>,
    /// Exponent k of the work, particle-steps N × steps ∝ N^k (same fit): the wall time's
    /// exponent without the timing noise (deterministic for a build and platform); the two
    /// differ by how the time per particle-step changes with N.
    pub work_exponent: Option<f64>,
}

/// Iterations of the machine's reference loop ([`reference_loop_seconds`]; ≈ 30 ms on one core
/// here).
const REFERENCE_ITERATIONS: u64 = 20_000_000;

/// Wall time (s) of `items` copies of a compute-bound floating-point recurrence run in parallel
/// in the current rayon pool (registers only: no memory traffic, no synchronisation inside).
/// The machine reference of n threads is n × (time of one copy alone) / (time of n copies at
/// once): ≈ n on a machine whose cores are all free; a shared or throttled core lowers it, and
/// with it the best speed-up any code can show at that moment.
pub fn reference_loop_seconds(items: usize) -> f64 {
    use rayon::prelude::*;
    let t = std::time::Instant::now();
    let sum: f64 = (0..items)
        .into_par_iter()
        .map(|k| {
            let mut x = 1.0 + 1e-9 * k as f64;
            for _ in 0..std::hint::black_box(REFERENCE_ITERATIONS) {
                x = x * 1.000_000_1 + 1e-9;
                if x > 2.0 {
                    x -= 1.0;
                }
            }
            x
        })
        .sum();
    std::hint::black_box(sum);
    t.elapsed().as_secs_f64()
}

/// The scene of a bench case.
pub fn bench_scene(opts: &BenchOptions, case: BenchCase) -> Result<Scene, Error> {
    let preset: &[(&str, &str)] = match case {
        BenchCase::Default => &[],
        BenchCase::Lammps => LAMMPS_PRESET,
    };
    crate::study::load_scene(opts.scene.as_deref(), None, preset, &opts.sets)
}

/// Runs the bench of `opts` (no printing).
pub fn bench(opts: &BenchOptions) -> Result<BenchReport, Error> {
    let case = BenchCase::parse(&opts.case)?;
    let scene = bench_scene(opts, case)?;
    let counts = match &opts.threads {
        Some(t) => Some(parse_counts("--threads", t)?),
        None => None,
    };
    let resolutions: Vec<u32> = match &opts.scaling {
        // (checked before anything is timed)
        Some(t) => crate::study::parse_resolutions_of("--scaling", t)?,
        None => vec![],
    };
    check_scaling(&scene, &resolutions)?;
    let (runs, machine_speedup): (Vec<StepBench>, Vec<f64>) = match &counts {
        Some(c) => time_thread_counts(&scene, opts.steps, c, opts.repeat)?,
        None => time_counts(
            &scene,
            opts.steps,
            false,
            &[rayon::current_num_threads()],
            opts.repeat,
            true,
        )?,
    };
    let speedup = runs
        .iter()
        .map(|r| runs[0].us_per_particle_step / r.us_per_particle_step)
        .collect();
    let scaling = if resolutions.is_empty() {
        vec![]
    } else {
        match counts.as_ref().and_then(|c| c.iter().max().copied()) {
            Some(n) => in_pool(n, || scaling(&scene, &resolutions))?,
            None => scaling(&scene, &resolutions)?,
        }
    };
    let scaling_exponent = fit_exponent(
        &scaling
            .iter()
            .map(|p| p.particles as f64)
            .collect::<Vec<_>>(),
        &scaling.iter().map(|p| p.wall_time).collect::<Vec<_>>(),
    );
    let work_exponent = fit_exponent(
        &scaling
            .iter()
            .map(|p| p.particles as f64)
            .collect::<Vec<_>>(),
        &scaling
            .iter()
            .map(|p| p.particles as f64 * p.steps as f64)
            .collect::<Vec<_>>(),
    );
    Ok(BenchReport {
        case: case.name().into(),
        runs,
        speedup,
        machine_speedup,
        scaling,
        scaling_exponent,
        work_exponent,
    })
}

impl BenchReport {
    /// One JSON object: the last timed run's fields at the top level (`particles`, `steps`,
    /// `neighbors_per_particle`, `threads`, `us_per_particle_step`, `wall_time`, `stage_share`),
    /// then `case`, `kernels` (the passes' build: "x86-64 AVX2+FMA" or "baseline"), `runs` (every thread count), `speedup` (per run, and `parallel_speedup` of
    /// the last over the first), `scaling`, `scaling_exponent` and `work_exponent`.
    pub fn to_json(&self) -> serde_json::Value {
        let last = self.runs.last();
        serde_json::json!({
            "case": self.case,
            "kernels": crate::sph::tlsph::kernel_build(),
            "particles": last.map(|r| r.particles),
            "steps": last.map(|r| r.steps),
            "neighbors_per_particle": last.map(|r| r.neighbors_per_particle),
            "threads": last.map(|r| r.threads),
            "us_per_particle_step": last.map(|r| r.us_per_particle_step),
            "wall_time": last.map(|r| r.wall_time),
            "stage_share": last.map(|r| r.stage_share),
            "runs": self.runs,
            "speedup": self.speedup,
            "parallel_speedup": self.speedup.last(),
            "machine_speedup": self.machine_speedup,
            "scaling": self.scaling,
            "scaling_exponent": self.scaling_exponent,
            "work_exponent": self.work_exponent,
        })
    }

    /// Human-readable text.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        if let Some(r) = self.runs.first() {
            s.push_str(&format!("case                    {}\n", self.case));
            s.push_str(&format!(
                "kernels                 {}\n",
                crate::sph::tlsph::kernel_build()
            ));
            s.push_str(&format!("particles               {}\n", r.particles));
            s.push_str(&format!("steps                   {}\n", r.steps));
            s.push_str(&format!(
                "neighbours per particle {:.1}\n",
                r.neighbors_per_particle
            ));
        }
        for ((r, sp), ms) in self
            .runs
            .iter()
            .zip(&self.speedup)
            .zip(&self.machine_speedup)
        {
            s.push_str(&format!("threads                 {}\n", r.threads));
            s.push_str(&format!(
                "µs per particle-step    {:.4} (fastest of {} per {BENCH_BLOCK}-step block; median {:.4})\n",
                r.us_per_particle_step, r.repeats, r.us_median
            ));
            s.push_str(&format!(
                "particle-steps per s    {:.3e}\n",
                1.0 / (r.us_per_particle_step * 1e-6)
            ));
            if self.runs.len() > 1 {
                s.push_str(&format!(
                    "speed-up                {sp:.2}× over {} thread(s)\n",
                    self.runs[0].threads
                ));
            }
            if r.threads > 1 {
                s.push_str(&format!(
                    "machine reference       {ms:.2}× (a compute-bound loop on {} threads over 1: this machine's ceiling now)\n",
                    r.threads
                ));
            }
            s.push_str(&format!(
                "stage shares            {}\n",
                r.stage_share.line()
            ));
        }
        if !self.scaling.is_empty() {
            s.push_str("full impact per resolution:\n");
            s.push_str(
                "  resolution  particles   steps  wall time (s)  µs per particle-step  outcome\n",
            );
            for p in &self.scaling {
                s.push_str(&format!(
                    "  {:>10}  {:>9}  {:>6}  {:>13.3}  {:>20.4}  {} at {:.2} ns\n",
                    p.resolution,
                    p.particles,
                    p.steps,
                    p.wall_time,
                    p.us_per_particle_step,
                    p.outcome,
                    p.time * 1e9
                ));
            }
            s.push_str("stage shares over the full impact:\n");
            for p in &self.scaling {
                s.push_str(&format!(
                    "  {:>10}  {}\n",
                    p.resolution,
                    p.stage_share.line()
                ));
            }
            match self.scaling_exponent {
                Some(k) => s.push_str(&format!(
                    "wall time ∝ N^k, k = {k:.3} (least squares on log-log)\n"
                )),
                None => s.push_str("wall time ∝ N^k: needs two or more distinct sizes\n"),
            }
            if let Some(k) = self.work_exponent {
                s.push_str(&format!(
                    "particle-steps ∝ N^k, k = {k:.3} (the work: no timing noise)\n"
                ));
            }
        }
        s
    }
}

/// `coldspray bench`: prints the report (text, or one JSON object with `json`).
pub fn bench_command(opts: &BenchOptions) -> Result<BenchReport, Error> {
    let r = bench(opts)?;
    if opts.json {
        println!("{}", r.to_json());
    } else {
        print!("{}", r.to_text());
    }
    Ok(r)
}

/// One row of the effects table. A variant that [`Scene::validate`] refuses (e.g. damage
/// switched on beside `numerics.reference_update`) is not timed: its numbers are `None` and
/// `refused` says why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EffectRow {
    /// What differs from the baseline, e.g. "thermal off".
    pub label: String,
    /// SPH particles.
    pub particles: Option<usize>,
    /// µs per particle-step.
    pub us_per_particle_step: Option<f64>,
    /// Wall time per step, µs.
    pub us_per_step: Option<f64>,
    /// Saving of wall time per step against the baseline, % (negative: a cost).
    pub saving_percent: Option<f64>,
    /// Why the variant was not timed (the validation error); `None` when it was.
    pub refused: Option<String>,
}

/// The variants of the effects table: (label, scene). The baseline is the scene as given; each
/// other row flips one switch relative to it (rigid ↔ sph substrate, thermal, damage, adhesion,
/// plasticity, strain_rate), the label saying which way.
pub fn effect_variants(base: &Scene) -> Vec<(String, Scene)> {
    let onoff = |b: bool| if b { "off" } else { "on" };
    let mut v = vec![("all as given (baseline)".to_string(), base.clone())];
    let mut s = base.clone();
    let label = match base.substrate.kind {
        SubstrateKind::Sph => {
            s.substrate.kind = SubstrateKind::Rigid;
            "rigid substrate (instead of sph)"
        }
        SubstrateKind::Rigid => {
            s.substrate.kind = SubstrateKind::Sph;
            "sph substrate (instead of rigid)"
        }
    };
    v.push((label.to_string(), s));
    let e = base.effects;
    let mut s = base.clone();
    s.effects.thermal = !e.thermal;
    v.push((format!("thermal {}", onoff(e.thermal)), s));
    let mut s = base.clone();
    s.effects.damage = !e.damage;
    v.push((format!("damage {}", onoff(e.damage)), s));
    let mut s = base.clone();
    s.effects.adhesion = !e.adhesion;
    v.push((format!("adhesion {}", onoff(e.adhesion)), s));
    let mut s = base.clone();
    s.effects.plasticity = !e.plasticity;
    v.push((format!("plasticity {}", onoff(e.plasticity)), s));
    let mut s = base.clone();
    s.effects.strain_rate = !e.strain_rate;
    v.push((format!("strain_rate {}", onoff(e.strain_rate)), s));
    v
}

/// Timings of each block per variant in [`effects`] (the fastest per variant and block counts).
/// This VM's speed drifts by up to 2× over minutes: the variants take each block in turn
/// ([`time_scenes`]), five times.
pub const EFFECT_REPEATS: usize = 5;

/// Times every variant of [`effect_variants`] for `steps` steps from 10 steps after first
/// contact, the variants taking each block of [`BENCH_BLOCK`] steps in turn, [`EFFECT_REPEATS`]
/// times, the fastest per variant and block counting ([`time_scenes`]); `progress(message)`
/// after each block. A variant that [`Scene::validate`] refuses gets a row with the reason and
/// no numbers; the baseline must validate.
pub fn effects(
    base: &Scene,
    steps: u64,
    progress: &mut dyn FnMut(&str),
) -> Result<Vec<EffectRow>, Error> {
    base.validate()?;
    let variants: Vec<(String, Scene, Option<String>)> = effect_variants(base)
        .into_iter()
        .map(|(label, s)| {
            let refused = s.validate().err().map(|e| e.to_string());
            (label, s, refused)
        })
        .collect();
    let scenes: Vec<Scene> = variants
        .iter()
        .filter(|(_, _, refused)| refused.is_none())
        .map(|(_, s, _)| s.clone())
        .collect();
    let runs = time_scenes(
        &scenes,
        steps,
        true,
        EFFECT_REPEATS as u32,
        &mut |done, all| {
            progress(&format!(
                "{done} of {all} steps of all {} variants timed",
                scenes.len()
            ))
        },
    )?;
    let mut runs = runs.into_iter();
    let mut rows: Vec<EffectRow> = Vec::new();
    // the baseline validated: it is timed, and first
    let mut base_step = None;
    for (label, _, refused) in variants {
        if refused.is_some() {
            rows.push(EffectRow {
                label,
                particles: None,
                us_per_particle_step: None,
                us_per_step: None,
                saving_percent: None,
                refused,
            });
            continue;
        }
        let b = runs.next().expect("one timing per valid variant");
        let us_per_step = b.wall_time * 1e6 / b.steps as f64;
        let base_step = *base_step.get_or_insert(us_per_step);
        rows.push(EffectRow {
            label,
            particles: Some(b.particles),
            us_per_particle_step: Some(b.us_per_particle_step),
            us_per_step: Some(us_per_step),
            saving_percent: Some(100.0 * (1.0 - us_per_step / base_step)),
            refused: None,
        });
    }
    Ok(rows)
}

/// Markdown table of the effects rows (a refused variant: `n/a` and the reason).
pub fn effects_markdown(rows: &[EffectRow], steps: u64, threads: usize) -> String {
    let mut s = format!(
        "What switching an effect saves ({steps} timed steps from 10 steps after first contact, in blocks of {BENCH_BLOCK} steps that the variants take in turn, {EFFECT_REPEATS} times, the fastest per block counting; {threads} threads; saving = 1 − wall time per step / the baseline's):\n\n"
    );
    s.push_str(
        "| variant | particles | µs per particle-step | µs per step | saving vs baseline |\n",
    );
    s.push_str("|---|---|---|---|---|\n");
    for r in rows {
        match (
            r.particles,
            r.us_per_particle_step,
            r.us_per_step,
            r.saving_percent,
        ) {
            (Some(n), Some(pps), Some(ps), Some(save)) => s.push_str(&format!(
                "| {} | {n} | {pps:.4} | {ps:.0} | {save:+.1} % |\n",
                r.label
            )),
            _ => s.push_str(&format!(
                "| {} | n/a | n/a | n/a | n/a (not timed: {}) |\n",
                r.label,
                r.refused
                    .as_deref()
                    .unwrap_or("no timing")
                    .replace('|', "/")
                    .replace('\n', " ")
            )),
        }
    }
    s
}

/// `coldspray effects`: the table on stdout and, with `output`, into that file (atomically).
pub fn effects_command(
    scene: Option<PathBuf>,
    sets: &[String],
    steps: u64,
    output: Option<PathBuf>,
) -> Result<Vec<EffectRow>, Error> {
    let base = crate::study::load_scene(scene.as_deref(), None, &[], sets)?;
    // the output before the timing: a table timed for minutes must not end unsaved
    if let Some(p) = &output {
        crate::vtk::check_writable("--output", p)?;
    }
    let rows = effects(&base, steps, &mut |l| eprintln!("effects: timed {l}"))?;
    let md = effects_markdown(&rows, steps, rayon::current_num_threads());
    print!("{md}");
    if let Some(p) = output {
        crate::vtk::write_atomic(&p, md.as_bytes())
            .map_err(|e| Error::Io(format!("{}: {e}", p.display())))?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Timing in blocks, the counts in turn: 25 steps are two full blocks and a partial one;
    /// every count reports all 25 steps, the fastest-per-block sum is at most the median of the
    /// per-repeat sums, and the machine reference is 1 on one thread.
    #[test]
    fn thread_counts_timed_in_blocks() {
        let mut scene = Scene::default_scene();
        scene.numerics.resolution = 5;
        let steps = 2 * BENCH_BLOCK + 5;
        let (runs, reference) = time_thread_counts(&scene, steps, &[1, 2], 2).unwrap();
        assert_eq!(runs.iter().map(|r| r.threads).collect::<Vec<_>>(), [1, 2]);
        for r in &runs {
            assert_eq!((r.steps, r.repeats), (steps, 2));
            assert!(r.wall_time > 0.0 && r.us_per_particle_step > 0.0);
            assert!(r.us_per_particle_step <= r.us_median);
            assert_eq!(r.particles, runs[0].particles);
        }
        assert_eq!(reference[0], 1.0);
        assert!(reference[1] > 0.0);
        assert!(time_thread_counts(&scene, 0, &[1], 1).is_err());
        assert!(time_thread_counts(&scene, 1, &[1], 0).is_err());
    }

    /// Scenes timed in turn, in blocks: 25 steps of two scenes (a rigid substrate and an SPH
    /// one: different particle counts) are two full blocks and a partial one each, reported
    /// per scene with its own particle count; the fastest-per-block sum is at most the median
    /// of the per-repeat sums; the progress reports every block; zero steps or repeats are
    /// errors.
    #[test]
    fn scenes_timed_in_turn_in_blocks() {
        let mut sph = Scene::default_scene();
        sph.numerics.resolution = 5;
        let mut rigid = sph.clone();
        rigid.substrate.kind = SubstrateKind::Rigid;
        let steps = 2 * BENCH_BLOCK + 5;
        let mut blocks = Vec::new();
        let runs = time_scenes(
            &[sph.clone(), rigid.clone()],
            steps,
            true,
            2,
            &mut |d, a| blocks.push((d, a)),
        )
        .unwrap();
        assert_eq!(
            blocks,
            [
                (BENCH_BLOCK, steps),
                (2 * BENCH_BLOCK, steps),
                (steps, steps)
            ]
        );
        for (r, s) in runs.iter().zip([&sph, &rigid]) {
            assert_eq!((r.steps, r.repeats), (steps, 2));
            assert!(r.wall_time > 0.0 && r.us_per_particle_step > 0.0);
            assert!(r.us_per_particle_step <= r.us_median);
            assert_eq!(r.particles, Solver::new(s).unwrap().len());
        }
        assert!(runs[0].particles > runs[1].particles);
        assert!(time_scenes(&[sph.clone()], 0, true, 1, &mut |_, _| ()).is_err());
        assert!(time_scenes(&[sph], 1, true, 0, &mut |_, _| ()).is_err());
    }

    /// The least-squares exponent of an exact power law y = 3 x^1.3 is 1.3 (to rounding).
    #[test]
    fn exponent_of_power_law() {
        let x = [1000.0, 3000.0, 8000.0, 27000.0];
        let y = x.map(|x: f64| 3.0 * x.powf(1.3));
        assert!((fit_exponent(&x, &y).unwrap() - 1.3).abs() < 1e-12);
        assert!(fit_exponent(&[1.0], &[1.0]).is_none());
        assert!(fit_exponent(&[1.0, 2.0], &[1.0, 0.0]).is_none());
    }

    /// Every switch named in the issue has a row, flipped relative to the baseline.
    #[test]
    fn effect_rows_flip_one_switch() {
        let base = Scene::default_scene();
        let v = effect_variants(&base);
        let labels: Vec<&str> = v.iter().map(|(l, _)| l.as_str()).collect();
        assert_eq!(
            labels,
            vec![
                "all as given (baseline)",
                "rigid substrate (instead of sph)",
                "thermal off",
                "damage on",
                "adhesion off",
                "plasticity off",
                "strain_rate off"
            ]
        );
        assert!(v[3].1.effects.damage && !base.effects.damage);
        assert_eq!(v[1].1.substrate.kind, SubstrateKind::Rigid);
    }

    /// Thread lists parse; zero and junk are errors naming the flag.
    #[test]
    fn counts() {
        assert_eq!(parse_counts("--threads", "1, 2").unwrap(), vec![1, 2]);
        let e = parse_counts("--threads", "0").unwrap_err().to_string();
        assert!(e.contains("--threads"), "{e}");
        assert!(parse_counts("--scaling", "8,x").is_err());
        let e = parse_counts("--threads", "1,1").unwrap_err().to_string();
        assert!(e.contains("1 is given twice"), "{e}");
    }
}
