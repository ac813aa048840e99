//! Parameter sweeps: many impacts in parallel over a grid of scene keys, a CSV of the outputs,
//! a PNG map of the sticking window, and the critical diameter per condition (the other swept
//! keys at one value each).

use crate::scene::Scene;
use crate::{Error, Impact, Outcome, Outputs};
use rayon::prelude::*;

/// One swept scene key and its values (SI units of that key).
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted scene key, e.g. `particle.velocity`.
    pub key: String,
    /// Values.
    pub values: Vec<f64>,
}

/// Most values one axis of a sweep may have.
pub const MAX_AXIS_VALUES: usize = 100_000;
/// Most points (impacts) one sweep may have: the product of its axes' lengths.
pub const MAX_POINTS: usize = 1_000_000;

/// Parses `a:b:n` (n values from a to b, linear; 1 ≤ n ≤ [`MAX_AXIS_VALUES`]) or `v1,v2,...`.
pub fn parse_values(key: &str, text: &str) -> Result<Vec<f64>, Error> {
    let bad = |why: String| Error::InvalidArgument {
        name: key.to_string(),
        reason: why,
    };
    let num = |s: &str| -> Result<f64, Error> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| bad(format!("`{s}` is not a finite number")))
    };
    let parts: Vec<&str> = text.split(':').collect();
    let v = match parts.as_slice() {
        [a, b, n] => {
            let (a, b) = (num(a)?, num(b)?);
            let n: usize = n
                .trim()
                .parse()
                .ok()
                .filter(|n| (1..=MAX_AXIS_VALUES).contains(n))
                .ok_or_else(|| {
                    bad(format!(
                        "`{}` is not a count in [1, {MAX_AXIS_VALUES}]",
                        n.trim()
                    ))
                })?;
            if n == 1 {
                // one value cannot span START..END: an END that differs is a mistake
                if a != b {
                    return Err(bad(format!(
                        "`{text}`: a count of 1 gives START alone; give START:START:1, or \
                         a count of 2 or more for START to END"
                    )));
                }
                vec![a]
            } else {
                (0..n)
                    .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
                    .collect()
            }
        }
        [_] => text.split(',').map(num).collect::<Result<_, _>>()?,
        _ => {
            return Err(bad(format!(
                "`{text}`: expected START:END:COUNT or v1,v2,..."
            )))
        }
    };
    if v.is_empty() {
        return Err(bad("no values".into()));
    }
    if v.len() > MAX_AXIS_VALUES {
        return Err(bad(format!(
            "{} values; at most {MAX_AXIS_VALUES}",
            v.len()
        )));
    }
    Ok(v)
}

/// The text a swept value is set as: an integral value as an integer (so that an integer key
/// such as `numerics.resolution` accepts it), any other exactly (`{:e}` round-trips).
fn value_text(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:e}")
    }
}

/// The scene of one point of the grid, validated: the error names the point's values.
fn point_scene(base: &Scene, axes: &[Axis], values: &[f64]) -> Result<Scene, Error> {
    let mut s = base.clone();
    for (ax, v) in axes.iter().zip(values) {
        s.set(&ax.key, &value_text(*v))?;
    }
    s.validate()?;
    Ok(s)
}

/// Most points [`check`] validates one by one; a larger grid gets every value of every axis
/// checked with the other axes at their first value (a point's check costs a scene round
/// trip per key, ≈ 50 µs).
pub const MAX_POINTS_CHECKED: usize = 100_000;

/// Checks a sweep before any impact runs: no key twice (in any spelling [`Scene::set`]
/// reads as the same key), at most [`MAX_POINTS`] points, and
/// every point's scene valid and within the free memory (the first invalid one is the
/// error, naming its values); past
/// [`MAX_POINTS_CHECKED`] points, every value of every axis with the others at their first
/// (rules that tie two keys, like the substrate's width against the diameter, then show in
/// the error column of the points they fail).
pub fn check(base: &Scene, axes: &[Axis]) -> Result<(), Error> {
    // keys as `Scene::set` reads them: `particle. velocity` is `particle.velocity`
    let keys: Vec<String> = axes
        .iter()
        .map(|a| crate::scene::normalize_key(&a.key))
        .collect();
    for (i, key) in keys.iter().enumerate() {
        if keys[..i].contains(key) {
            return Err(Error::InvalidArgument {
                name: key.clone(),
                reason: "swept twice (one axis per key)".into(),
            });
        }
    }
    let points = axes
        .iter()
        .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
        .filter(|n| *n <= MAX_POINTS)
        .ok_or_else(|| Error::InvalidArgument {
            name: "sweep".into(),
            reason: format!(
                "{} points; at most {MAX_POINTS}",
                axes.iter()
                    .map(|a| a.values.len().to_string())
                    .collect::<Vec<_>>()
                    .join(" × ")
            ),
        })?;
    // a check fails here rather than in the error column; a point too large for the free
    // memory too (alone: points built at the same time are checked against each other's
    // claims when they run)
    let available = crate::scene::available_memory();
    let checked = |values: &[f64]| {
        point_scene(base, axes, values).and_then(|s| s.check_memory(available).map(|()| s))
    };
    if points <= MAX_POINTS_CHECKED {
        // in parallel; the first invalid point in grid order is the error
        let bad = grid(axes).into_par_iter().find_map_first(|values| {
            checked(&values).err().map(|e| Error::InvalidArgument {
                name: match &e {
                    Error::InvalidScene { field, .. } => field.clone(),
                    _ => "sweep".into(),
                },
                reason: format!("the sweep point {}: {e}", describe(axes, &values)),
            })
        });
        return bad.map_or(Ok(()), Err);
    }
    // every value of every axis, each with the other axes at their first value
    let first: Vec<f64> = axes.iter().map(|a| a.values[0]).collect();
    for (k, ax) in axes.iter().enumerate() {
        for v in &ax.values {
            let mut values = first.clone();
            values[k] = *v;
            checked(&values).map_err(|e| Error::InvalidArgument {
                name: ax.key.clone(),
                reason: format!("the sweep point {}: {e}", describe(axes, &values)),
            })?;
        }
    }
    Ok(())
}

/// The grid's points: the cartesian product of the axes' values, the last axis fastest.
fn grid(axes: &[Axis]) -> Vec<Vec<f64>> {
    let mut grid: Vec<Vec<f64>> = vec![vec![]];
    for ax in axes {
        grid = grid
            .into_iter()
            .flat_map(|p| {
                ax.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(*v);
                    q
                })
            })
            .collect();
    }
    grid
}

fn describe(axes: &[Axis], values: &[f64]) -> String {
    axes.iter()
        .zip(values)
        .map(|(a, v)| format!("{} = {v}", a.key))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One point of a sweep and what it gave.
#[derive(Clone, Debug)]
pub struct Point {
    /// The swept values, in axis order.
    pub values: Vec<f64>,
    /// The outputs, or why the impact could not run.
    pub result: Result<Outputs, Error>,
}

/// Runs every point of the grid (cartesian product of the axes) in parallel, after
/// [`check`]. `done(index, point)` is called once per finished point (its index in the grid,
/// which is the order of the result), as it finishes.
pub fn run(
    base: &Scene,
    axes: &[Axis],
    done: &(dyn Fn(usize, &Point) + Sync),
) -> Result<Vec<Point>, Error> {
    check(base, axes)?;
    let grid = grid(axes);
    let results = crate::impact::run_parallel(
        &grid,
        |values| point_scene(base, axes, values).and_then(|s| Impact::new(&s)?.run()),
        &|k, result| {
            done(
                k,
                &Point {
                    values: grid[k].clone(),
                    result: result.clone(),
                },
            )
        },
    );
    Ok(grid
        .into_iter()
        .zip(results)
        .map(|(values, result)| Point { values, result })
        .collect())
}

/// Bracket of the critical diameter found by [`critical_diameter`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct Critical {
    /// Largest diameter seen to stick, m.
    pub stuck: f64,
    /// Smallest diameter seen to rebound, m.
    pub rebounded: f64,
    /// Geometric midpoint of the bracket, m.
    pub estimate: f64,
    /// Every impact run, in the order they ran (the ends first, with any slides of the
    /// bracket, then the bisection).
    pub runs: Vec<CriticalRun>,
}

/// One impact of a critical-diameter bisection: how far it was from the other outcome.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CriticalRun {
    /// Particle diameter, m.
    pub diameter: f64,
    /// Outcome of the impact.
    pub outcome: Outcome,
    /// Rebound velocity, m/s (0 unless rebounded: a small value is a near-stick).
    pub rebound_velocity: f64,
    /// Energy dissipated by the adhesion links, J.
    pub adhesion_energy: f64,
    /// Wall-clock time of the impact, s.
    pub wall_time: f64,
    /// Particles of the model (projectile and substrate).
    pub particles: usize,
    /// Time steps the impact took.
    pub steps: u64,
}

impl std::fmt::Display for CriticalRun {
    /// `d = 24.1898 µm: stuck (adhesion 22.31 nJ; 38.2 s)`, with the rebound velocity when
    /// rebounded.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "d = {:.4} µm: {}",
            self.diameter * 1e6,
            self.outcome.as_str()
        )?;
        if self.outcome == Outcome::Rebounded {
            write!(f, " at {:.2} m/s", self.rebound_velocity)?;
        }
        write!(
            f,
            " (adhesion {:.2} nJ; {:.1} s)",
            self.adhesion_energy * 1e9,
            self.wall_time
        )
    }
}

/// Critical diameter of a scene (all its keys as given, `particle.diameter` varied) by
/// bisection in log d between `lo` (should stick) and `hi` (should rebound, m), until the
/// bracket's ratio is below 1 + `rel_tol`. `progress` is called after each impact with its
/// record. An end with the other outcome is not wasted: it becomes the other end, and the
/// bracket slides by its own ratio hi/lo away from it, up to `expand` times (a `lo` that
/// rebounds is the new `hi`, `lo / r` the new `lo`; a `hi` that sticks the new `lo`, `hi · r`
/// the new `hi`). An undecided or fragmenting impact, or ends that still do not bracket after
/// `expand` slides, is an error saying so.
pub fn critical_diameter(
    base: &Scene,
    lo: f64,
    hi: f64,
    rel_tol: f64,
    expand: u32,
    progress: &mut dyn FnMut(&CriticalRun),
) -> Result<Critical, Error> {
    let bad = |name: &str, reason: String| Error::InvalidArgument {
        name: name.to_string(),
        reason,
    };
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return Err(bad(
            "--lo/--hi",
            format!("need 0 < lo < hi, got {lo:e} and {hi:e} m"),
        ));
    }
    // below ~1e-12 the geometric midpoint of neighbouring floats is one of them: no progress
    if !(rel_tol.is_finite() && rel_tol >= 1e-9) {
        return Err(bad("--tol", format!("must be ≥ 1e-9, got {rel_tol}")));
    }
    // the scene at diameter d, validated
    let at_diameter = |d: f64| -> Result<Scene, Error> {
        let mut s = base.clone();
        s.set("particle.diameter", &format!("{d:e}"))?;
        s.validate()?;
        Ok(s)
    };
    // both ends within the scene's diameter range before the first impact (a slide beyond it
    // later names the flag it slid from, below)
    for (name, d) in [("--lo", lo), ("--hi", hi)] {
        at_diameter(d).map_err(|e| bad(name, format!("{d:e} m: {e}")))?;
    }
    let mut runs = Vec::new();
    let mut outcome_at = |d: f64, runs: &mut Vec<CriticalRun>| -> Result<Outcome, Error> {
        let s = at_diameter(d)?;
        let o = Impact::new(&s)?.run()?;
        let run = CriticalRun {
            diameter: d,
            outcome: o.outcome,
            rebound_velocity: o.rebound_velocity,
            adhesion_energy: o.adhesion_energy,
            wall_time: o.wall_time,
            particles: o.particles,
            steps: o.steps,
        };
        progress(&run);
        runs.push(run);
        match o.outcome {
            Outcome::Undecided => Err(bad(
                "particle.diameter",
                format!(
                    "the impact at {d:e} m is undecided at numerics.end_time = {:e} s; raise it",
                    s.numerics.end_time
                ),
            )),
            // the critical diameter separates sticking from rebounding: a particle that comes
            // apart has neither outcome
            Outcome::Fragmented => Err(bad(
                "particle.diameter",
                format!(
                    "a {d:e} m particle fragments: the stuck/rebounded bisection does not apply \
                     (lower the impact speed or switch damage off)"
                ),
            )),
            o => Ok(o),
        }
    };
    let ratio = hi / lo;
    // One end: while its impact has not the outcome `want`, the end just run becomes the other
    // end and this one moves on by `factor` (1/ratio down, ratio up), up to `expand` slides in
    // all. Returns the end with `want` and the last end seen with the other outcome.
    let mut slides = 0;
    let mut slide = |start: f64,
                     want: Outcome,
                     factor: f64,
                     (flag, seen, fix, way): (&str, &str, &str, &str),
                     runs: &mut Vec<CriticalRun>|
     -> Result<(f64, Option<f64>), Error> {
        let (mut end, mut other) = (start, None);
        while outcome_at(end, runs)? != want {
            if slides == expand {
                let slid = match slides {
                    0 => String::new(),
                    n => format!(
                        " ({n} slide{} {way} {flag} = {:.4} µm by the bracket's ratio {ratio:.3})",
                        if n == 1 { "" } else { "s" },
                        start * 1e6
                    ),
                };
                return Err(bad(
                    flag,
                    format!("a {:.4} µm particle {seen}{slid}: {fix}", end * 1e6),
                ));
            }
            slides += 1;
            (end, other) = (end * factor, Some(end));
            // a slide beyond the diameter range is this flag's end of the road, not a bad
            // particle.diameter
            if let Err(e) = at_diameter(end) {
                return Err(bad(
                    flag,
                    format!(
                        "a {:.4} µm particle {seen}, and sliding {way} {flag} = {:.4} µm by the \
                         bracket's ratio {ratio:.3} leaves the diameter range at {:.4} µm ({e})",
                        end / factor * 1e6,
                        start * 1e6,
                        end * 1e6
                    ),
                ));
            }
        }
        Ok((end, other))
    };
    // the low end: slide down while it rebounds; unless a slide down has seen one rebound,
    // the high end: slide up while it sticks
    let (mut a, rebounded) = slide(
        lo,
        Outcome::Stuck,
        1.0 / ratio,
        (
            "--lo",
            "rebounds",
            "lower --lo or raise --expand",
            "down from",
        ),
        &mut runs,
    )?;
    let mut b = match rebounded {
        Some(b) => b,
        None => {
            let (b, stuck) = slide(
                hi,
                Outcome::Rebounded,
                ratio,
                ("--hi", "sticks", "raise --hi or --expand", "up from"),
                &mut runs,
            )?;
            if let Some(s) = stuck {
                a = s;
            }
            b
        }
    };
    while b / a > 1.0 + rel_tol {
        let m = (a * b).sqrt();
        if !(m > a && m < b) {
            break; // the bracket is down to neighbouring floats
        }
        match outcome_at(m, &mut runs)? {
            Outcome::Stuck => a = m,
            _ => b = m,
        }
    }
    Ok(Critical {
        stuck: a,
        rebounded: b,
        estimate: (a * b).sqrt(),
        runs,
    })
}

/// CSV of a sweep: the swept keys (each with its unit as a suffix,
/// [`crate::scene::column_name`]: `particle.velocity_m_s`), then outcome and the main outputs
/// (SI units).
pub fn to_csv(axes: &[Axis], points: &[Point]) -> String {
    let mut s = String::new();
    for ax in axes {
        s.push_str(&crate::scene::column_name(&ax.key));
        s.push(',');
    }
    s.push_str("outcome,rebound_velocity_m_s,restitution,adhesion_energy_J,plastic_work_J,energy_error,time_s,wall_time_s,error\n");
    for p in points {
        for v in &p.values {
            s.push_str(&format!("{v:e},"));
        }
        match &p.result {
            Ok(o) => s.push_str(&format!(
                "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},\n",
                o.outcome.as_str(),
                o.rebound_velocity,
                o.restitution,
                o.adhesion_energy,
                o.plastic_work,
                o.energy_error,
                o.time,
                o.wall_time
            )),
            Err(e) => s.push_str(&format!(
                "error,,,,,,,,\"{}\"\n",
                e.to_string().replace('"', "'")
            )),
        }
    }
    s
}

/// The critical diameter of one condition of a sweep over `particle.diameter` (the other
/// swept keys at one value each).
#[derive(Clone, Debug, PartialEq)]
pub struct CriticalAt {
    /// Every other swept key with its value (SI), in axis order; empty when the diameter is
    /// the only axis (the scene's velocity and temperature hold).
    pub condition: Vec<(String, f64)>,
    /// (estimate, largest diameter that sticks, smallest larger one that rebounds), m: the
    /// estimate is their midpoint; `None` when the swept diameters do not bracket it.
    pub bracket: Option<(f64, f64, f64)>,
    /// Points of the condition that stuck.
    pub stuck: usize,
    /// Points of the condition that rebounded.
    pub rebounded: usize,
    /// Points of the condition whose impact failed (an error, no outcome).
    pub failed: usize,
    /// Points of the condition.
    pub points: usize,
    /// Changes between stuck and rebounded along increasing diameter (points without either
    /// outcome skipped): 1 for a monotone sweep with a bracket, more when the outcome flips
    /// back (not monotone: the bracket is then one of several).
    pub transitions: usize,
    /// Points strictly inside the bracket with neither outcome (undecided, fragmented or
    /// failed): the transition may lie on either side of them.
    pub unsettled_inside: usize,
}

/// Critical diameter per condition: between the largest diameter that sticks and the
/// smallest larger one that rebounds (their midpoint); when no rebound lies above the largest
/// stuck diameter, between the smallest diameter that is stuck with a rebound above it and
/// that rebound (a sweep that sticks again at its large end). Counted with it: the changes
/// between stuck and rebounded along the diameter, and the points without either outcome
/// inside the bracket. For every combination of the other
/// swept keys' values (velocity, temperature, any `--param`), so that one temperature's
/// points never bracket another's. Empty without a `particle.diameter` axis.
pub fn critical_diameters(axes: &[Axis], points: &[Point]) -> Vec<CriticalAt> {
    let Some(id) = axes.iter().position(|a| a.key == "particle.diameter") else {
        return vec![];
    };
    let others: Vec<usize> = (0..axes.len()).filter(|&k| k != id).collect();
    // the points of each condition, the conditions in grid order (first axis slowest); keyed
    // by the values' bits (the points copy the axes' values)
    let mut index: std::collections::HashMap<Vec<u64>, usize> = Default::default();
    let mut groups: Vec<(Vec<f64>, Vec<&Point>)> = Vec::new();
    for p in points {
        let c: Vec<f64> = others.iter().map(|&k| p.values[k]).collect();
        let key: Vec<u64> = c.iter().map(|v| v.to_bits()).collect();
        let g = *index.entry(key).or_insert_with(|| {
            groups.push((c, Vec::new()));
            groups.len() - 1
        });
        groups[g].1.push(p);
    }
    groups
        .into_iter()
        .map(|(c, at)| {
            let of = |o: Outcome| {
                at.iter()
                    .filter(move |p| matches!(&p.result, Ok(r) if r.outcome == o))
                    .map(|p| p.values[id])
            };
            // the decided outcomes along increasing diameter (true: stuck)
            let mut decided: Vec<(f64, bool)> = at
                .iter()
                .filter_map(|p| match &p.result {
                    Ok(r) if r.outcome == Outcome::Stuck => Some((p.values[id], true)),
                    Ok(r) if r.outcome == Outcome::Rebounded => Some((p.values[id], false)),
                    _ => None,
                })
                .collect();
            decided.sort_by(|a, b| a.0.total_cmp(&b.0));
            let transitions = decided.windows(2).filter(|w| w[0].1 != w[1].1).count();
            // the largest stuck diameter and the smallest larger rebound; without one, the
            // first stuck → rebounded change from the small end
            let last_stuck = decided.iter().rposition(|d| d.1);
            let ends = last_stuck
                .and_then(|k| {
                    let stick = decided[k].0;
                    decided[k + 1..]
                        .iter()
                        .find(|d| !d.1 && d.0 > stick)
                        .map(|r| (stick, r.0))
                })
                .or_else(|| {
                    decided
                        .windows(2)
                        .find(|w| w[0].1 && !w[1].1)
                        .map(|w| (w[0].0, w[1].0))
                });
            let unsettled_inside = if let Some((stick, reb)) = ends {
                at.iter()
                    .filter(|p| p.values[id] > stick && p.values[id] < reb)
                    .filter(|p| {
                        !matches!(&p.result, Ok(r) if matches!(r.outcome, Outcome::Stuck | Outcome::Rebounded))
                    })
                    .count()
            } else {
                0
            };
            CriticalAt {
                condition: others
                    .iter()
                    .zip(&c)
                    .map(|(&k, &v)| (axes[k].key.clone(), v))
                    .collect(),
                bracket: ends.map(|(stick, reb)| (0.5 * (stick + reb), stick, reb)),
                stuck: of(Outcome::Stuck).count(),
                rebounded: of(Outcome::Rebounded).count(),
                failed: at.iter().filter(|p| p.result.is_err()).count(),
                points: at.len(),
                transitions,
                unsettled_inside,
            }
        })
        .collect()
}

/// Writes a PNG map of the sticking window over the first two axes: one cell per point,
/// reaching halfway to its neighbours, a dot at the swept values; green = stuck (shade by
/// adhesion energy), red = rebounded (shade by rebound velocity), orange = fragmented, grey =
/// undecided or error. Lengths below a millimetre are drawn in µm, times below a microsecond
/// in ns, pressures in MPa or GPa.
/// Axis labels need a TrueType font (DejaVu Sans from the system); without one the map is
/// drawn unlabelled.
pub fn write_png(path: &std::path::Path, axes: &[Axis], points: &[Point]) -> Result<(), String> {
    use plotters::prelude::*;
    if axes.len() < 2 {
        return Err("a map needs two swept keys".into());
    }
    let font = register_font();
    let (ax, ay) = (&axes[0], &axes[1]);
    write_png_atomic(path, |tmp| {
        let root = BitMapBackend::new(tmp, (900, 700)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        // each axis in a readable unit (µm, ns, MPa, ...), each cell reaching halfway to its
        // neighbours: unevenly spaced values keep their own cells
        let (fx, ux) = display_unit(&ax.key, &ax.values);
        let (fy, uy) = display_unit(&ay.key, &ay.values);
        let (cells_x, cells_y) = (cell_edges(&ax.values, fx), cell_edges(&ay.values, fy));
        let extent = |cells: &[(f64, f64, f64)]| {
            let lo = cells.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
            let hi = cells.iter().map(|c| c.2).fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        };
        let ((x0, x1), (y0, y1)) = (extent(&cells_x), extent(&cells_y));
        let cell = |cells: &[(f64, f64, f64)], v: f64, f: f64| {
            let c = cells
                .iter()
                .find(|c| c.0 == v * f)
                .expect("every swept value has its cell");
            // a thin white gap between cells
            let gap = 0.02 * (c.2 - c.1);
            (c.1 + gap, c.2 - gap)
        };
        let mut b = ChartBuilder::on(&root);
        b.margin(20);
        if font {
            b.caption(
                "Sticking window (green: stuck, red: rebounded, orange: fragmented, grey: undecided)",
                ("sans-serif", 20),
            )
            .x_label_area_size(50)
            .y_label_area_size(80);
        }
        let mut chart = b
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        if font {
            chart
                .configure_mesh()
                .x_desc(format!("{} ({ux})", ax.key))
                .y_desc(format!("{} ({uy})", ay.key))
                .x_label_formatter(&|v| tick_label(*v))
                .y_label_formatter(&|v| tick_label(*v))
                .draw()
                .map_err(|e| e.to_string())?;
        }
        let vmax = points
            .iter()
            .filter_map(|p| p.result.as_ref().ok().map(|o| o.rebound_velocity))
            .fold(1e-30, f64::max);
        let emax = points
            .iter()
            .filter_map(|p| p.result.as_ref().ok().map(|o| o.adhesion_energy))
            .fold(1e-300, f64::max);
        for p in points {
            let (x, y) = (p.values[0], p.values[1]);
            let color = match &p.result {
                Ok(o) if o.outcome == Outcome::Stuck => {
                    let t = (o.adhesion_energy / emax).clamp(0.0, 1.0);
                    RGBColor(40, (120.0 + 120.0 * t) as u8, 60)
                }
                Ok(o) if o.outcome == Outcome::Rebounded => {
                    let t = (o.rebound_velocity / vmax).clamp(0.0, 1.0);
                    RGBColor((140.0 + 115.0 * t) as u8, 50, 50)
                }
                Ok(o) if o.outcome == Outcome::Fragmented => RGBColor(235, 140, 30),
                _ => RGBColor(170, 170, 170),
            };
            let ((xa, xb), (ya, yb)) = (cell(&cells_x, x, fx), cell(&cells_y, y, fy));
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(xa, ya), (xb, yb)],
                    color.filled(),
                )))
                .map_err(|e| e.to_string())?;
            // the swept point itself: the cells' edges are only halfway marks
            chart
                .draw_series(std::iter::once(Circle::new(
                    (x * fx, y * fy),
                    3,
                    BLACK.filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// Unit of a swept scene key, for axis labels ([`crate::scene::unit_of`]; `-` when it has none).
fn unit_of(key: &str) -> &'static str {
    crate::scene::unit_of(key).unwrap_or("-")
}

/// The factor and unit label an axis of `key`'s `values` is drawn in: metres below a
/// millimetre in µm, seconds below a microsecond in ns, pascals from a megapascal in MPa
/// (GPa from a gigapascal); any other unit as it is (SI).
fn display_unit(key: &str, values: &[f64]) -> (f64, String) {
    let big = values.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    match unit_of(key) {
        "m" if big < 1e-3 => (1e6, "µm".into()),
        "s" if big < 1e-6 => (1e9, "ns".into()),
        "Pa" if big >= 1e9 => (1e-9, "GPa".into()),
        "Pa" if big >= 1e6 => (1e-6, "MPa".into()),
        u => (1.0, u.into()),
    }
}

/// A tick label with four significant digits, trailing zeros dropped (exponent form beyond
/// 1e-4..1e6).
fn tick_label(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor();
    if !(-4.0..6.0).contains(&mag) {
        return format!("{v:.3e}");
    }
    let text = format!("{v:.*}", (3.0 - mag).max(0.0) as usize);
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// The cells of a map axis: per distinct value (× `factor`), sorted, (value, lower edge,
/// upper edge), each edge halfway to the neighbouring value, the end cells as wide on their
/// outer side as on their inner one; a single value gets ± 10 % of its magnitude (± 0.1 at 0).
fn cell_edges(values: &[f64], factor: f64) -> Vec<(f64, f64, f64)> {
    let mut v: Vec<f64> = values.iter().map(|x| x * factor).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    if v.len() == 1 {
        let h = if v[0] == 0.0 { 0.1 } else { 0.1 * v[0].abs() };
        return vec![(v[0], v[0] - h, v[0] + h)];
    }
    let n = v.len();
    (0..n)
        .map(|k| {
            let lo = if k == 0 {
                v[0] - 0.5 * (v[1] - v[0])
            } else {
                0.5 * (v[k - 1] + v[k])
            };
            let hi = if k + 1 == n {
                v[n - 1] + 0.5 * (v[n - 1] - v[n - 2])
            } else {
                0.5 * (v[k] + v[k + 1])
            };
            (v[k], lo, hi)
        })
        .collect()
}

/// Draws a PNG under a temporary name beside `path` (`crate::vtk::temp_beside`, ending in
/// `.png`), then renames it into place: an interrupted or failed plot never leaves a truncated
/// PNG under the final name, nor its temporary file. Shared by every plot of the crate.
pub(crate) fn write_png_atomic(
    path: &std::path::Path,
    draw: impl FnOnce(&std::path::Path) -> Result<(), String>,
) -> Result<(), String> {
    let tmp = crate::vtk::temp_beside(path, ".png");
    match draw(&tmp).and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string())) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Registers DejaVu Sans (if the system has it) as plotters' "sans-serif"; true on success.
/// Shared by every plot of the crate (sweep, deposition, study).
pub(crate) fn register_font() -> bool {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *DONE.get_or_init(|| {
        for p in [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
        ] {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font(
                    "sans-serif",
                    plotters::style::FontStyle::Normal,
                    bytes,
                )
                .is_ok()
                {
                    return true;
                }
            }
        }
        false
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The critical diameter is bracketed per condition, every other swept key at one value:
    /// one temperature's points do not hide another's bracket (grouped by velocity alone,
    /// the 600 K points sticking up to 40 µm hid the 300 K bracket 10–20 µm, and nothing was
    /// printed); a sweep of the diameter alone has one condition, the scene's.
    #[test]
    fn critical_diameters_are_bracketed_per_condition() {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 4;
        s.numerics.end_time = 1e-12;
        let base = crate::Impact::new(&s).unwrap().run().unwrap();
        let with = |o: Outcome| {
            let mut r = base.clone();
            r.outcome = o;
            Ok(r)
        };
        let (st, rb) = (Outcome::Stuck, Outcome::Rebounded);
        // (velocity, temperature, diameter, outcome)
        let grid = [
            (500.0, 300.0, 10e-6, st),
            (500.0, 300.0, 20e-6, rb),
            (500.0, 300.0, 30e-6, rb),
            (500.0, 300.0, 40e-6, rb),
            (500.0, 600.0, 10e-6, st),
            (500.0, 600.0, 20e-6, st),
            (500.0, 600.0, 30e-6, st),
            (500.0, 600.0, 40e-6, st),
        ];
        let axes = [
            Axis {
                key: "particle.velocity".into(),
                values: vec![500.0],
            },
            Axis {
                key: "particle.temperature".into(),
                values: vec![300.0, 600.0],
            },
            Axis {
                key: "particle.diameter".into(),
                values: vec![10e-6, 20e-6, 30e-6, 40e-6],
            },
        ];
        let points: Vec<Point> = grid
            .iter()
            .map(|&(v, t, d, o)| Point {
                values: vec![v, t, d],
                result: with(o),
            })
            .collect();
        let c = critical_diameters(&axes, &points);
        assert_eq!(c.len(), 2);
        let key = |k: &str, v: f64| (k.to_string(), v);
        assert_eq!(
            c[0].condition,
            vec![
                key("particle.velocity", 500.0),
                key("particle.temperature", 300.0)
            ]
        );
        assert_eq!(c[0].bracket, Some((0.5 * (10e-6 + 20e-6), 10e-6, 20e-6)));
        assert_eq!((c[0].stuck, c[0].rebounded, c[0].points), (1, 3, 4));
        assert_eq!(c[1].condition[1], key("particle.temperature", 600.0));
        assert_eq!(c[1].bracket, None, "all stuck: not bracketed");
        assert_eq!((c[1].stuck, c[1].rebounded, c[1].points), (4, 0, 4));

        // the diameter alone: one condition, empty (the scene's velocity)
        let points: Vec<Point> = grid[..4]
            .iter()
            .map(|&(_, _, d, o)| Point {
                values: vec![d],
                result: with(o),
            })
            .collect();
        let c = critical_diameters(&axes[2..], &points);
        assert_eq!(c.len(), 1);
        assert!(c[0].condition.is_empty());
        assert_eq!(c[0].bracket, Some((0.5 * (10e-6 + 20e-6), 10e-6, 20e-6)));
        // no diameter axis: nothing to bracket
        assert!(critical_diameters(&axes[..2], &[]).is_empty());
        assert_eq!((c[0].transitions, c[0].unsettled_inside), (1, 0));

        // not monotone, or undecided inside: said, and a bracket wherever one exists (a
        // review's cases over 10 / 20 / 30 / 40 µm)
        let (fr, un) = (Outcome::Fragmented, Outcome::Undecided);
        let one = |outcomes: [Outcome; 4]| {
            let points: Vec<Point> = [10e-6, 20e-6, 30e-6, 40e-6]
                .iter()
                .zip(outcomes)
                .map(|(&d, o)| Point {
                    values: vec![d],
                    result: with(o),
                })
                .collect();
            critical_diameters(&axes[2..], &points).remove(0)
        };
        let c = one([st, rb, st, rb]);
        assert_eq!(c.bracket, Some((0.5 * (30e-6 + 40e-6), 30e-6, 40e-6)));
        assert_eq!(c.transitions, 3);
        let c = one([st, rb, rb, st]);
        assert_eq!(
            c.bracket,
            Some((0.5 * (10e-6 + 20e-6), 10e-6, 20e-6)),
            "was: not bracketed"
        );
        assert_eq!(c.transitions, 2);
        let c = one([st, un, fr, rb]);
        assert_eq!(c.bracket, Some((0.5 * (10e-6 + 40e-6), 10e-6, 40e-6)));
        assert_eq!((c.transitions, c.unsettled_inside), (1, 2));
    }

    /// A key swept twice is refused also when spelt differently (`Scene::set` trims the
    /// segments: `particle. velocity` is `particle.velocity`), naming the normalised key.
    #[test]
    fn a_key_swept_twice_in_another_spelling_is_refused() {
        let s = Scene::default_scene();
        let axes = [
            Axis {
                key: "particle.velocity".into(),
                values: vec![300.0, 600.0],
            },
            Axis {
                key: "particle. velocity ".into(),
                values: vec![400.0, 500.0],
            },
        ];
        match check(&s, &axes) {
            Err(Error::InvalidArgument { name, reason }) => {
                assert_eq!(name, "particle.velocity");
                assert!(reason.contains("swept twice"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }

    /// A point that only a pair of values makes invalid (a 50 µm particle on a 20 µm wide
    /// block; each value is valid with the other axis's first) is refused before any impact.
    #[test]
    fn check_refuses_a_point_two_axes_make_invalid() {
        let axes = [
            Axis {
                key: "particle.diameter".into(),
                values: vec![10e-6, 50e-6],
            },
            Axis {
                key: "substrate.width".into(),
                values: vec![100e-6, 20e-6],
            },
        ];
        let e = check(&Scene::default_scene(), &axes)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("substrate.width") && e.contains("particle.diameter = 0.00005"),
            "{e}"
        );
        let fine = [Axis {
            key: "particle.diameter".into(),
            values: vec![10e-6, 20e-6],
        }];
        check(&Scene::default_scene(), &fine).unwrap();
    }

    /// Axis labels carry the swept key's unit, material keys included.
    #[test]
    fn map_cells_and_ticks() {
        // uneven values keep their own cells, edges halfway between neighbours
        let c = cell_edges(&[400.0, 900.0, 450.0, 400.0], 1.0);
        assert_eq!(
            c,
            vec![
                (400.0, 375.0, 425.0),
                (450.0, 425.0, 675.0),
                (900.0, 675.0, 1125.0)
            ]
        );
        assert_eq!(cell_edges(&[5.0], 1.0), vec![(5.0, 4.5, 5.5)]);
        assert_eq!(
            display_unit("particle.diameter", &[5e-6, 4e-5]),
            (1e6, "µm".to_string())
        );
        assert_eq!(
            display_unit("particle.velocity", &[400.0]),
            (1.0, "m/s".to_string())
        );
        assert_eq!(tick_label(5.000000000000001), "5");
        assert_eq!(tick_label(12.5), "12.5");
        assert_eq!(tick_label(0.00035), "0.00035");
        assert_eq!(tick_label(2.5e-7), "2.500e-7");
    }

    #[test]
    fn axis_units() {
        for (key, unit) in [
            ("particle.velocity", "m/s"),
            ("particle.diameter", "m"),
            ("particle.temperature", "K"),
            ("adhesion.energy", "J/m²"),
            ("materials.cu.density", "kg/m³"),
            ("materials.cu.youngs_modulus", "Pa"),
            ("materials.cu.jc_t_melt", "K"),
            ("materials.cu.jc_n", "-"),
        ] {
            assert_eq!(unit_of(key), unit, "{key}");
        }
    }

    /// Ranges and lists parse to the values they name; malformed ones are errors naming the key.
    #[test]
    fn value_syntax() {
        assert_eq!(
            parse_values("v", "300:900:3").unwrap(),
            vec![300.0, 600.0, 900.0]
        );
        assert_eq!(parse_values("v", "1,2.5").unwrap(), vec![1.0, 2.5]);
        assert!(parse_values("v", "1:2").is_err());
        assert!(parse_values("v", "1:2:0").is_err());
        let e = parse_values("particle.velocity", "a,b")
            .unwrap_err()
            .to_string();
        assert!(e.contains("particle.velocity"), "{e}");
    }
}
