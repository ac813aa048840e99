//! Deposition efficiency of a powder: the sticking outcome integrated over a particle-size
//! distribution, mass-weighted.
//!
//! 1. The size distribution (by mass) is discretised into size classes: a log-normal
//!    distribution ([`lognormal_classes`], mass-median diameter d50 and geometric standard
//!    deviation σ_g) or a table of diameters and mass fractions ([`table_classes`]).
//! 2. Each class gets its impact velocity and temperature from [`Conditions`]: a power law
//!    v = v_ref (d / d_ref)^(−α) at one temperature, or a table (diameter, velocity, temperature)
//!    interpolated linearly in the diameter.
//! 3. One impact per class (the scene with the class's particle, in parallel with rayon).
//! 4. DE = Σ_classes (mass fraction) × [outcome = stuck]; undecided or failed classes count as
//!    not deposited (and are reported).
//!
//! The binning is also implemented, operation for operation, in `examples/sweep_dask.py`
//! (same floating-point results on the same machine), so the Dask sweep's DE can be compared
//! with `coldspray deposition` exactly.

use crate::scene::Scene;
use crate::{Error, Impact, Outcome, Outputs};
use std::path::{Path, PathBuf};

/// Half-width of the discretised log-normal range in standard deviations of ln d: the classes
/// cover d50·σ_g^(±3), 99.73 % of the mass (renormalised to 1).
pub const LOGNORMAL_HALF_WIDTH: f64 = 3.0;
/// Simpson sub-intervals per class for the mass of a log-normal class (quadrature error of
/// the Gaussian mass below 1e-13 for any class width ≤ 6 standard deviations).
const SIMPSON_INTERVALS: usize = 512;

/// One size class of a powder.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SizeClass {
    /// Representative particle diameter of the class, m.
    pub diameter: f64,
    /// Lower edge of the class, m.
    pub lower: f64,
    /// Upper edge of the class, m.
    pub upper: f64,
    /// Fraction of the powder mass in this class (dimensionless, the classes sum to 1).
    pub mass_fraction: f64,
}

/// An argument error naming the command-line flag `--{name}` (`d50`, `sigma-g`, `psd`, ...),
/// as the other commands name theirs.
fn arg_err(name: &str, reason: impl Into<String>) -> Error {
    Error::InvalidArgument {
        name: format!("--{name}"),
        reason: reason.into(),
    }
}

/// Most size classes (one impact each) a deposition run may have.
pub const MAX_BINS: usize = 10_000;

fn check_bins(bins: usize) -> Result<(), Error> {
    if (1..=MAX_BINS).contains(&bins) {
        Ok(())
    } else {
        Err(arg_err(
            "bins",
            format!("must be in [1, {MAX_BINS}] (one impact per class), got {bins}"),
        ))
    }
}

/// Unnormalised standard normal density exp(−z²/2) (the normalisation cancels).
fn gauss(z: f64) -> f64 {
    (-0.5 * z * z).exp()
}

/// ∫_a^b exp(−z²/2) dz by composite Simpson with [`SIMPSON_INTERVALS`] sub-intervals.
fn gauss_mass(a: f64, b: f64) -> f64 {
    let m = SIMPSON_INTERVALS;
    let h = (b - a) / m as f64;
    let mut s = gauss(a) + gauss(b);
    for k in 1..m {
        let w = if k % 2 == 1 { 4.0 } else { 2.0 };
        s += w * gauss(a + h * k as f64);
    }
    s * h / 3.0
}

/// Discretises a log-normal mass distribution (mass-median diameter `d50` m, geometric standard
/// deviation `sigma_g` ≥ 1) into `bins` classes of equal width in ln d over
/// d50·σ_g^(±3). Each class's mass fraction is the Gaussian mass of its ln d interval
/// (renormalised over the covered range), its diameter the geometric centre of its edges.
/// `sigma_g` = 1 (a monodisperse powder) gives one class at d50.
pub fn lognormal_classes(d50: f64, sigma_g: f64, bins: usize) -> Result<Vec<SizeClass>, Error> {
    if !(d50.is_finite() && d50 > 0.0) {
        return Err(arg_err(
            "d50",
            format!("must be finite and > 0 m, got {d50}"),
        ));
    }
    if !(sigma_g.is_finite() && sigma_g >= 1.0) {
        return Err(arg_err(
            "sigma-g",
            format!("the geometric standard deviation must be finite and ≥ 1, got {sigma_g}"),
        ));
    }
    check_bins(bins)?;
    if sigma_g == 1.0 {
        return Ok(vec![SizeClass {
            diameter: d50,
            lower: d50,
            upper: d50,
            mass_fraction: 1.0,
        }]);
    }
    let ln_s = sigma_g.ln();
    let z = LOGNORMAL_HALF_WIDTH;
    let n = bins;
    let edge = |k: usize| -z + 2.0 * z * k as f64 / n as f64;
    let masses: Vec<f64> = (0..n).map(|k| gauss_mass(edge(k), edge(k + 1))).collect();
    let mut total = 0.0;
    for m in &masses {
        total += m;
    }
    Ok((0..n)
        .map(|k| {
            let (a, b) = (edge(k), edge(k + 1));
            let c = 0.5 * (a + b);
            SizeClass {
                diameter: d50 * (ln_s * c).exp(),
                lower: d50 * (ln_s * a).exp(),
                upper: d50 * (ln_s * b).exp(),
                mass_fraction: masses[k] / total,
            }
        })
        .collect())
}

/// Size classes from a table of (diameter m, mass fraction) rows, normalised to a total of 1.
/// Rows of zero mass are left out and rows of equal diameter summed. With at most `bins` such
/// rows each is a class (edges at the geometric midpoints between neighbours); with more, they
/// are merged into `bins` classes of equal width in ln d between the smallest and the largest
/// diameter with mass (class diameter: the mass-weighted geometric mean of its rows; empty
/// classes are dropped).
pub fn table_classes(rows: &[(f64, f64)], bins: usize) -> Result<Vec<SizeClass>, Error> {
    check_bins(bins)?;
    if rows.is_empty() {
        return Err(arg_err("psd", "the table has no rows"));
    }
    for (i, &(d, w)) in rows.iter().enumerate() {
        if !(d.is_finite() && d > 0.0) {
            return Err(arg_err(
                "psd",
                format!("row {}: diameter must be finite and > 0 m, got {d}", i + 1),
            ));
        }
        if !(w.is_finite() && w >= 0.0) {
            return Err(arg_err(
                "psd",
                format!(
                    "row {}: mass fraction must be finite and ≥ 0, got {w}",
                    i + 1
                ),
            ));
        }
    }
    // rows with mass only, equal diameters as one (an instrument's export lists its empty
    // channels over the whole range: they would widen the bins, or each cost an impact)
    let mut rows: Vec<(f64, f64)> = rows.iter().copied().filter(|r| r.1 > 0.0).collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    rows.dedup_by(|later, kept| {
        let same = later.0 == kept.0;
        if same {
            kept.1 += later.1;
        }
        same
    });
    let total: f64 = rows.iter().map(|r| r.1).sum();
    if total <= 0.0 {
        return Err(arg_err("psd", "the mass fractions sum to 0"));
    }
    if rows.len() <= bins {
        let n = rows.len();
        return Ok((0..n)
            .map(|i| {
                let d = rows[i].0;
                let lower = if i > 0 {
                    (rows[i - 1].0 * d).sqrt()
                } else if n > 1 {
                    d * d / (rows[1].0 * d).sqrt()
                } else {
                    d
                };
                let upper = if i + 1 < n {
                    (rows[i + 1].0 * d).sqrt()
                } else if n > 1 {
                    d * d / (rows[n - 2].0 * d).sqrt()
                } else {
                    d
                };
                SizeClass {
                    diameter: d,
                    lower,
                    upper,
                    mass_fraction: rows[i].1 / total,
                }
            })
            .collect());
    }
    let (lo, hi) = (rows[0].0.ln(), rows[rows.len() - 1].0.ln());
    let width = (hi - lo) / bins as f64;
    let mut mass = vec![0.0; bins];
    let mut lnd = vec![0.0; bins];
    for &(d, w) in &rows {
        let k = (((d.ln() - lo) / width).floor() as usize).min(bins - 1);
        mass[k] += w;
        lnd[k] += w * d.ln();
    }
    Ok((0..bins)
        .filter(|&k| mass[k] > 0.0)
        .map(|k| SizeClass {
            diameter: (lnd[k] / mass[k]).exp(),
            lower: (lo + width * k as f64).exp(),
            upper: (lo + width * (k + 1) as f64).exp(),
            mass_fraction: mass[k] / total,
        })
        .collect())
}

/// Mass-median diameter of a discretised distribution, m: the cumulative mass reaches 1/2
/// inside a class; interpolated linearly in ln d between that class's edges.
pub fn mass_median(classes: &[SizeClass]) -> f64 {
    let mut cum = 0.0;
    for c in classes {
        if cum + c.mass_fraction >= 0.5 && c.mass_fraction > 0.0 {
            let t = (0.5 - cum) / c.mass_fraction;
            return (c.lower.ln() + t * (c.upper.ln() - c.lower.ln())).exp();
        }
        cum += c.mass_fraction;
    }
    classes.last().map(|c| c.diameter).unwrap_or(f64::NAN)
}

/// Impact velocity and temperature as functions of the particle diameter.
#[derive(Clone, Debug, PartialEq)]
pub enum Conditions {
    /// v = v_ref (d / d_ref)^(−alpha) (m/s), at one particle temperature (K).
    PowerLaw {
        /// Velocity at the reference diameter, m/s.
        v_ref: f64,
        /// Reference diameter, m.
        d_ref: f64,
        /// Exponent (dimensionless; > 0: small particles are faster).
        alpha: f64,
        /// Particle temperature, K.
        temperature: f64,
    },
    /// Rows (diameter m, velocity m/s, temperature K), sorted by diameter; linear
    /// interpolation in the diameter, the end values held outside the table.
    Table(Vec<(f64, f64, f64)>),
}

impl Conditions {
    /// Checks the parameters (positive, finite; a table with at least one row).
    pub fn validate(&self) -> Result<(), Error> {
        let pos = |name: &str, v: f64, unit: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(arg_err(
                    name,
                    format!("must be finite and > 0 {unit}, got {v}"),
                ))
            }
        };
        match self {
            Conditions::PowerLaw {
                v_ref,
                d_ref,
                alpha,
                temperature,
            } => {
                pos("v-ref", *v_ref, "m/s")?;
                pos("d-ref", *d_ref, "m")?;
                pos("temperature", *temperature, "K")?;
                if !alpha.is_finite() {
                    return Err(arg_err("alpha", format!("must be finite, got {alpha}")));
                }
            }
            Conditions::Table(rows) => {
                if rows.is_empty() {
                    return Err(arg_err("table", "the table has no rows"));
                }
                for (i, &(d, v, t)) in rows.iter().enumerate() {
                    // (the column's name, not a flag: `pos` names its flag `--{name}`)
                    let row = |e: Error| match e {
                        Error::InvalidArgument { name, reason } => arg_err(
                            "table",
                            format!("row {}: {} {reason}", i + 1, name.trim_start_matches('-')),
                        ),
                        e => e,
                    };
                    pos("diameter", d, "m").map_err(row)?;
                    pos("velocity", v, "m/s").map_err(row)?;
                    pos("temperature", t, "K").map_err(row)?;
                }
                if rows.windows(2).any(|w| w[1].0 <= w[0].0) {
                    return Err(arg_err("table", "diameters must be strictly increasing"));
                }
            }
        }
        Ok(())
    }

    /// (velocity m/s, temperature K, outside the table's range) at diameter `d` m.
    pub fn at(&self, d: f64) -> (f64, f64, bool) {
        match self {
            Conditions::PowerLaw {
                v_ref,
                d_ref,
                alpha,
                temperature,
            } => (v_ref * (d / d_ref).powf(-alpha), *temperature, false),
            Conditions::Table(rows) => {
                let first = rows[0];
                let last = rows[rows.len() - 1];
                if d <= first.0 {
                    return (first.1, first.2, d < first.0);
                }
                if d >= last.0 {
                    return (last.1, last.2, d > last.0);
                }
                let i = rows.partition_point(|r| r.0 <= d) - 1;
                let (a, b) = (rows[i], rows[i + 1]);
                let t = (d - a.0) / (b.0 - a.0);
                (a.1 + t * (b.1 - a.1), a.2 + t * (b.2 - a.2), false)
            }
        }
    }
}

/// Numeric rows of a CSV with `cols` columns: blank lines and `#` comments are skipped, and
/// so is one header line, the first line that is not blank or a comment, when none of its
/// fields is or starts like a number; any other line must hold exactly `cols` numbers. `name` is the flag
/// named in errors.
pub fn parse_csv_rows(name: &str, text: &str, cols: usize) -> Result<Vec<Vec<f64>>, Error> {
    let mut rows = Vec::new();
    let mut first = true;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        // a header names its columns: no field is, or starts like, a number
        let header = first
            && fields.iter().all(|f| {
                f.parse::<f64>().is_err()
                    && !f.starts_with(|c: char| c.is_ascii_digit() || "+-.".contains(c))
            });
        first = false;
        if header {
            continue;
        }
        if fields.len() != cols {
            return Err(arg_err(
                name,
                format!(
                    "line {}: expected {cols} comma-separated columns, got {}: `{line}`",
                    i + 1,
                    fields.len()
                ),
            ));
        }
        let row = fields[..cols]
            .iter()
            .map(|f| {
                f.parse::<f64>()
                    .map_err(|_| arg_err(name, format!("line {}: `{f}` is not a number", i + 1)))
            })
            .collect::<Result<Vec<f64>, Error>>()?;
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(arg_err(name, "no data rows"));
    }
    Ok(rows)
}

/// One class's impact.
#[derive(Clone, Debug)]
pub struct ClassResult {
    /// The size class.
    pub class: SizeClass,
    /// Impact velocity, m/s.
    pub velocity: f64,
    /// Particle temperature, K.
    pub temperature: f64,
    /// The impact's outputs, or why it could not run.
    pub result: Result<Outputs, Error>,
}

impl ClassResult {
    /// True when the particle stuck.
    pub fn stuck(&self) -> bool {
        matches!(&self.result, Ok(o) if o.outcome == Outcome::Stuck)
    }

    /// "stuck", "rebounded", "fragmented", "undecided" or "error".
    pub fn outcome_str(&self) -> &'static str {
        match &self.result {
            Ok(o) => o.outcome.as_str(),
            Err(_) => "error",
        }
    }
}

/// A powder's deposition: every class and the efficiency.
#[derive(Clone, Debug)]
pub struct Deposition {
    /// The classes, smallest first.
    pub classes: Vec<ClassResult>,
    /// Mass-weighted deposition efficiency Σ mass fraction × stuck (dimensionless, 0..1).
    pub efficiency: f64,
    /// The range the efficiency can lie in given the classes' outcomes ([`efficiency_range`]),
    /// (lowest, highest), dimensionless.
    pub efficiency_range: (f64, f64),
}

/// Σ mass fraction over the stuck classes (in class order).
pub fn efficiency(classes: &[ClassResult]) -> f64 {
    let mut de = 0.0;
    for c in classes {
        if c.stuck() {
            de += c.class.mass_fraction;
        }
    }
    de
}

/// The range of the deposition efficiency the class outcomes allow, (lowest, highest): a
/// class's outcome holds at its representative diameter, so where neighbouring classes differ
/// the transition lies anywhere between their diameters, and the half of each class that faces
/// a neighbour with another outcome may go either way (half its mass: the class taken as
/// uniform in ln d); a class without an outcome (undecided, failed) may go either way in
/// whole. The efficiency itself, Σ mass × stuck, puts each transition at the class edge. With
/// 15 classes of a σ_g = 1.3 powder a class near the median holds ≈ 16 % of the mass, so the
/// range is ≈ ± 8 points wide at each transition: more classes narrow it.
pub fn efficiency_range(classes: &[ClassResult]) -> (f64, f64) {
    #[derive(PartialEq, Clone, Copy)]
    enum Side {
        Stuck,
        Not,
        Unknown,
    }
    let side = |c: &ClassResult| match &c.result {
        Ok(o) if o.outcome == Outcome::Stuck => Side::Stuck,
        Ok(o) if matches!(o.outcome, Outcome::Rebounded | Outcome::Fragmented) => Side::Not,
        _ => Side::Unknown,
    };
    let (mut lo, mut hi) = (0.0, 0.0);
    for (k, c) in classes.iter().enumerate() {
        let m = c.class.mass_fraction;
        let me = side(c);
        let neighbours = [k.checked_sub(1), Some(k + 1)]
            .into_iter()
            .flatten()
            .filter_map(|j| classes.get(j).map(side));
        match me {
            Side::Stuck => {
                lo += m;
                hi += m;
                lo -= 0.5 * m * neighbours.filter(|&n| n != Side::Stuck).count() as f64;
            }
            Side::Not => hi += 0.5 * m * neighbours.filter(|&n| n != Side::Not).count() as f64,
            Side::Unknown => hi += m,
        }
    }
    (lo.max(0.0), hi.min(1.0))
}

/// Runs one impact per class (in parallel): `base` with the class's diameter and the velocity
/// and temperature of `conditions` at that diameter. `done(index, class)` is called once per
/// class as its impact finishes (its index in `classes`).
pub fn run(
    base: &Scene,
    classes: &[SizeClass],
    conditions: &Conditions,
    done: &(dyn Fn(usize, &ClassResult) + Sync),
) -> Result<Deposition, Error> {
    conditions.validate()?;
    let class_scene = |c: &SizeClass| -> Result<Scene, Error> {
        let (velocity, temperature, _) = conditions.at(c.diameter);
        let mut s = base.clone();
        s.particle.diameter = c.diameter;
        s.particle.velocity = velocity;
        s.particle.temperature = temperature;
        s.validate()?;
        Ok(s)
    };
    // every class's impact within the scene's ranges before the first one runs: a powder or
    // a velocity law that leaves them is an argument error, not a column of failed impacts
    for (k, c) in classes.iter().enumerate() {
        let (velocity, temperature, _) = conditions.at(c.diameter);
        class_scene(c).map_err(|e| {
            Error::InvalidArgument {
                // (no flag of its own: the size distribution and the impact conditions)
                name: "classes".into(),
                reason: format!(
                    "class {} of {} (d = {:e} m, v = {velocity:e} m/s, T = {temperature:e} K, \
                     from the size distribution and the impact conditions given): {e}",
                    k + 1,
                    classes.len(),
                    c.diameter
                ),
            }
        })?;
    }
    let class_result = |c: &SizeClass, result| {
        let (velocity, temperature, _) = conditions.at(c.diameter);
        ClassResult {
            class: *c,
            velocity,
            temperature,
            result,
        }
    };
    let runs = crate::impact::run_parallel(
        classes,
        |c| class_scene(c).and_then(|s| Impact::new(&s)?.run()),
        &|k, result| done(k, &class_result(&classes[k], result.clone())),
    );
    let results: Vec<ClassResult> = classes
        .iter()
        .zip(runs)
        .map(|(c, result)| class_result(c, result))
        .collect();
    let efficiency = efficiency(&results);
    let efficiency_range = efficiency_range(&results);
    Ok(Deposition {
        classes: results,
        efficiency,
        efficiency_range,
    })
}

/// CSV: one row per class (SI units), shortest round-trip floats.
pub fn to_csv(classes: &[ClassResult]) -> String {
    let mut s = String::from(
        "diameter_m,lower_m,upper_m,mass_fraction,velocity_m_s,temperature_K,outcome,rebound_velocity_m_s,adhesion_energy_J,error\n",
    );
    for c in classes {
        s.push_str(&format!(
            "{:e},{:e},{:e},{:e},{:e},{:e},{},",
            c.class.diameter,
            c.class.lower,
            c.class.upper,
            c.class.mass_fraction,
            c.velocity,
            c.temperature,
            c.outcome_str()
        ));
        match &c.result {
            Ok(o) => s.push_str(&format!(
                "{:e},{:e},\n",
                o.rebound_velocity, o.adhesion_energy
            )),
            Err(e) => s.push_str(&format!(",,\"{}\"\n", e.to_string().replace('"', "'"))),
        }
    }
    s
}

/// JSON: `deposition_efficiency` and the classes.
pub fn to_json(dep: &Deposition) -> serde_json::Value {
    let classes: Vec<serde_json::Value> = dep
        .classes
        .iter()
        .map(|c| {
            let mut v = serde_json::json!({
                "diameter": c.class.diameter,
                "lower": c.class.lower,
                "upper": c.class.upper,
                "mass_fraction": c.class.mass_fraction,
                "velocity": c.velocity,
                "temperature": c.temperature,
                "outcome": c.outcome_str(),
            });
            match &c.result {
                Ok(o) => {
                    v["rebound_velocity"] = o.rebound_velocity.into();
                    v["adhesion_energy"] = o.adhesion_energy.into();
                }
                Err(e) => v["error"] = e.to_string().into(),
            }
            v
        })
        .collect();
    serde_json::json!({
        "deposition_efficiency": dep.efficiency,
        "deposition_efficiency_min": dep.efficiency_range.0,
        "deposition_efficiency_max": dep.efficiency_range.1,
        "mass_median_diameter": mass_median(&dep.classes.iter().map(|c| c.class).collect::<Vec<_>>()),
        "classes": classes,
    })
}

/// PNG: the mass distribution as bars over the diameter (log axis), each bar coloured by its
/// outcome (green stuck, red rebounded, orange fragmented, grey undecided or error), the impact velocity as a line
/// on the right axis, the DE in the title. Labels need a TrueType font (DejaVu Sans from the
/// system); without one the plot is drawn unlabelled.
pub fn write_png(path: &Path, dep: &Deposition) -> Result<(), String> {
    use plotters::prelude::*;
    if dep.classes.is_empty() {
        return Err("no classes".into());
    }
    let font = crate::sweep::register_font();
    crate::sweep::write_png_atomic(path, |tmp| {
        let root = BitMapBackend::new(tmp, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let um = 1e6;
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for c in &dep.classes {
            lo = lo.min(c.class.lower.min(c.class.diameter));
            hi = hi.max(c.class.upper.max(c.class.diameter));
        }
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0) {
            return Err(format!("class diameters {lo:e}..{hi:e} m: no log axis"));
        }
        if hi <= lo * 1.0001 {
            lo /= 1.2;
            hi *= 1.2;
        }
        let (x0, x1) = (lo * um / 1.05, hi * um * 1.05);
        let fmax = dep
            .classes
            .iter()
            .map(|c| c.class.mass_fraction)
            .fold(0.0, f64::max)
            .max(1e-12)
            * 1.15;
        let vmin = dep
            .classes
            .iter()
            .map(|c| c.velocity)
            .fold(f64::INFINITY, f64::min);
        let vmax = dep
            .classes
            .iter()
            .map(|c| c.velocity)
            .fold(f64::NEG_INFINITY, f64::max);
        if !(vmin.is_finite() && vmax.is_finite()) {
            return Err(format!("impact velocities {vmin:e}..{vmax:e} m/s: no axis"));
        }
        let (v0, v1) = if vmax - vmin < 1e-9 * vmax.abs().max(1.0) {
            (vmin * 0.9, vmax * 1.1)
        } else {
            (vmin - 0.1 * (vmax - vmin), vmax + 0.1 * (vmax - vmin))
        };
        let mut b = ChartBuilder::on(&root);
        b.margin(20);
        if font {
            b.caption(
                format!(
                    "Deposition efficiency {:.4} (range {:.3}-{:.3}) - green: stuck, red: rebounded, orange: fragmented, grey: undecided",
                    dep.efficiency, dep.efficiency_range.0, dep.efficiency_range.1
                ),
                ("sans-serif", 15),
            )
            .x_label_area_size(50)
            .y_label_area_size(70)
            .right_y_label_area_size(70);
        }
        let mut chart = b
            .build_cartesian_2d((x0..x1).log_scale(), 0.0..fmax)
            .map_err(|e| e.to_string())?
            .set_secondary_coord((x0..x1).log_scale(), v0..v1);
        if font {
            chart
                .configure_mesh()
                .x_desc("particle diameter (µm)")
                .y_desc("mass fraction per class (-)")
                .draw()
                .map_err(|e| e.to_string())?;
            chart
                .configure_secondary_axes()
                .y_desc("impact velocity (m/s)")
                .draw()
                .map_err(|e| e.to_string())?;
        }
        for c in &dep.classes {
            let color = match &c.result {
                Ok(o) if o.outcome == Outcome::Stuck => RGBColor(40, 170, 60),
                Ok(o) if o.outcome == Outcome::Rebounded => RGBColor(210, 50, 50),
                Ok(o) if o.outcome == Outcome::Fragmented => RGBColor(235, 140, 30),
                _ => RGBColor(170, 170, 170),
            };
            let (l, u) = if c.class.upper > c.class.lower {
                (c.class.lower * um, c.class.upper * um)
            } else {
                (c.class.diameter * um / 1.02, c.class.diameter * um * 1.02)
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(l, 0.0), (u, c.class.mass_fraction)],
                    color.filled(),
                )))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(l, 0.0), (u, c.class.mass_fraction)],
                    BLACK.stroke_width(1),
                )))
                .map_err(|e| e.to_string())?;
        }
        chart
            .draw_secondary_series(std::iter::once(PathElement::new(
                dep.classes
                    .iter()
                    .map(|c| (c.class.diameter * um, c.velocity))
                    .collect::<Vec<_>>(),
                BLUE.stroke_width(2),
            )))
            .map_err(|e| e.to_string())?;
        chart
            .draw_secondary_series(
                dep.classes
                    .iter()
                    .map(|c| Circle::new((c.class.diameter * um, c.velocity), 4, BLUE.filled())),
            )
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    })
}

/// `coldspray deposition`: the powder, the impact conditions and the outputs.
#[derive(Clone, Debug, clap::Args)]
pub struct DepositionArgs {
    /// Scene file (TOML); the embedded default scene when omitted. Its particle diameter,
    /// velocity and temperature are replaced per size class.
    pub scene: Option<PathBuf>,
    /// Override a scene key by its dotted name, e.g. `--set numerics.resolution=8` (SI units).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Log-normal size distribution by mass: mass-median diameter, m.
    #[arg(
        long,
        value_name = "M",
        conflicts_with = "psd",
        requires = "sigma_g",
        allow_hyphen_values = true
    )]
    pub d50: Option<f64>,
    /// Log-normal size distribution: geometric standard deviation (dimensionless, ≥ 1).
    #[arg(
        long,
        value_name = "SIGMA",
        requires = "d50",
        allow_hyphen_values = true
    )]
    pub sigma_g: Option<f64>,
    /// Size distribution as a CSV: diameter (m), mass fraction (dimensionless, normalised to
    /// sum 1); one row per size, a header line is allowed.
    #[arg(long, value_name = "CSV")]
    pub psd: Option<PathBuf>,
    /// Power law v = v_ref (d/d_ref)^(−alpha): velocity at the reference diameter, m/s.
    #[arg(
        long,
        value_name = "M_PER_S",
        conflicts_with = "table",
        allow_hyphen_values = true
    )]
    pub v_ref: Option<f64>,
    /// Power law: reference diameter, m (default: d50, or the median of --psd).
    #[arg(
        long,
        value_name = "M",
        conflicts_with = "table",
        allow_hyphen_values = true
    )]
    pub d_ref: Option<f64>,
    /// Power law: exponent alpha (dimensionless; > 0 means small particles fly faster).
    #[arg(
        long,
        value_name = "ALPHA",
        default_value_t = 0.0,
        conflicts_with = "table",
        allow_hyphen_values = true
    )]
    pub alpha: f64,
    /// Power law: particle temperature, K (default: the scene's particle temperature).
    #[arg(
        long,
        value_name = "K",
        conflicts_with = "table",
        allow_hyphen_values = true
    )]
    pub temperature: Option<f64>,
    /// Impact conditions as a CSV: diameter (m), velocity (m/s), temperature (K); linear in
    /// the diameter between rows, the end rows held outside.
    #[arg(long, value_name = "CSV")]
    pub table: Option<PathBuf>,
    /// Number of size classes (one impact each).
    #[arg(long, default_value_t = 15)]
    pub bins: usize,
    /// CSV output: one row per class (SI units), written atomically at the end; while the
    /// run goes, the finished classes (in class order) go to STEM.partial.csv beside it, so
    /// a run cut short keeps what it ran and an earlier CSV stays as it was.
    #[arg(long, default_value = "deposition.csv")]
    pub output: PathBuf,
    /// PNG plot: the mass distribution coloured by outcome, impact velocity, DE in the title.
    #[arg(long, default_value = "deposition.png")]
    pub png: PathBuf,
    /// Print one JSON object (DE and the classes) on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

impl DepositionArgs {
    /// Refuses a `--set` of a key that the command sets per size class: the diameter and the
    /// velocity always, the temperature when `--table` or `--temperature` gives it (otherwise
    /// the scene's temperature, `--set` included, is the power law's).
    pub fn check_overrides(&self) -> Result<(), Error> {
        use crate::scene::refuse_override;
        refuse_override(
            &self.set,
            "particle.diameter",
            "the size classes (--d50/--sigma-g or --psd)",
        )?;
        refuse_override(
            &self.set,
            "particle.velocity",
            "the impact conditions (--v-ref or --table)",
        )?;
        match (&self.table, self.temperature) {
            (Some(_), _) => refuse_override(&self.set, "particle.temperature", "--table"),
            (None, Some(_)) => refuse_override(&self.set, "particle.temperature", "--temperature"),
            (None, None) => Ok(()),
        }
    }

    /// The size classes these arguments describe.
    pub fn classes(&self) -> Result<Vec<SizeClass>, Error> {
        match (self.d50, self.sigma_g, &self.psd) {
            (Some(d50), Some(sg), None) => lognormal_classes(d50, sg, self.bins),
            (None, None, Some(p)) => {
                let text = crate::scene::read_text_file(p).map_err(|e| arg_err("psd", e))?;
                let rows: Vec<(f64, f64)> = parse_csv_rows("psd", &text, 2)?
                    .into_iter()
                    .map(|r| (r[0], r[1]))
                    .collect();
                table_classes(&rows, self.bins)
            }
            _ => Err(arg_err(
                "d50",
                "give the size distribution: --d50 M and --sigma-g SIGMA, or --psd CSV",
            )),
        }
    }

    /// The impact conditions these arguments describe (`scene` gives the default temperature,
    /// `classes` the default reference diameter).
    pub fn conditions(&self, scene: &Scene, classes: &[SizeClass]) -> Result<Conditions, Error> {
        let c = match (&self.table, self.v_ref) {
            (Some(p), None) => {
                let text = crate::scene::read_text_file(p).map_err(|e| arg_err("table", e))?;
                let mut rows: Vec<(f64, f64, f64)> = parse_csv_rows("table", &text, 3)?
                    .into_iter()
                    .map(|r| (r[0], r[1], r[2]))
                    .collect();
                rows.sort_by(|a, b| a.0.total_cmp(&b.0));
                Conditions::Table(rows)
            }
            (None, Some(v_ref)) => Conditions::PowerLaw {
                v_ref,
                d_ref: self
                    .d_ref
                    .or(self.d50)
                    .unwrap_or_else(|| mass_median(classes)),
                alpha: self.alpha,
                temperature: self.temperature.unwrap_or(scene.particle.temperature),
            },
            _ => {
                return Err(arg_err(
                    "v-ref",
                    "give the impact conditions: --v-ref M_PER_S [--d-ref M --alpha A \
                     --temperature K], or --table CSV",
                ))
            }
        };
        c.validate()?;
        Ok(c)
    }
}

/// Runs `coldspray deposition` on the loaded `scene`: the impacts, the table (or JSON), the CSV
/// and the PNG.
pub fn run_cli(scene: &Scene, args: &DepositionArgs) -> anyhow::Result<()> {
    use anyhow::Context;
    let classes = args.classes()?;
    let conditions = args.conditions(scene, &classes)?;
    let outside = classes
        .iter()
        .filter(|c| conditions.at(c.diameter).2)
        .count();
    if outside > 0 {
        eprintln!(
            "warning: {outside} size classes lie outside the --table diameters (end rows held)"
        );
    }
    crate::vtk::check_writable("--output", &args.output)?;
    crate::vtk::check_writable("--png", &args.png)?;
    crate::vtk::check_distinct(&[("--output", &args.output), ("--png", &args.png)])?;
    let inputs: Vec<(&str, &std::path::Path)> = [
        ("SCENE", &args.scene),
        ("--psd", &args.psd),
        ("--table", &args.table),
    ]
    .into_iter()
    .filter_map(|(w, p)| p.as_deref().map(|p| (w, p)))
    .collect();
    crate::vtk::check_not_inputs(&[("--output", &args.output), ("--png", &args.png)], &inputs)?;
    let pb = indicatif::ProgressBar::new(classes.len() as u64);
    pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    let t0 = std::time::Instant::now();
    // the finished classes go to STEM.partial.csv as they come (class order, the others
    // absent), so a run cut short keeps what it ran without replacing an earlier, complete
    // CSV; the complete file goes to the CSV at the end and the partial one is removed
    let running = crate::vtk::RunningCsv::new(&args.output);
    let partial = running.partial();
    let dep = run(scene, &classes, &conditions, &|k, class| {
        if let Some(e) = running.add(k, class, to_csv) {
            let out = partial.display();
            pb.suspend(|| eprintln!("warning: writing {out} as classes finish: {e}"));
        }
        pb.inc(1);
        crate::vtk::progress_line(&pb, "classes", t0);
    })?;
    pb.finish_and_clear();
    let text = to_csv(&dep.classes);
    let failed = dep.classes.iter().filter(|c| c.result.is_err()).count();
    if failed == dep.classes.len() {
        // every class failed: the efficiency of 0 measures nothing; an error, not a summary,
        // and an earlier CSV stays where it is
        running
            .keep(&text)
            .with_context(|| format!("writing {}", partial.display()))?;
        let first = dep
            .classes
            .iter()
            .find_map(|c| c.result.as_ref().err())
            .map_or_else(String::new, |e| e.to_string());
        anyhow::bail!(
            "all {failed} classes failed (see the error column of {}; {} is left as it was); \
             the first: {first}",
            partial.display(),
            args.output.display()
        );
    }
    running
        .complete(&text)
        .with_context(|| format!("writing {}", args.output.display()))?;
    let png = write_png(&args.png, &dep);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&to_json(&dep))?);
    } else {
        println!("| diameter (µm) | velocity (m/s) | temperature (K) | mass fraction | outcome |");
        println!("|---|---|---|---|---|");
        for c in &dep.classes {
            println!(
                "| {:.3} | {:.1} | {:.1} | {:.4} | {} |",
                c.class.diameter * 1e6,
                c.velocity,
                c.temperature,
                c.class.mass_fraction,
                c.outcome_str()
            );
        }
        println!(
            "deposition efficiency {:.4}, between {:.4} and {:.4} where the outcomes change \
             between classes ({} class{} in {:.1} s) → {}",
            dep.efficiency,
            dep.efficiency_range.0,
            dep.efficiency_range.1,
            dep.classes.len(),
            if dep.classes.len() == 1 { "" } else { "es" },
            t0.elapsed().as_secs_f64(),
            args.output.display()
        );
    }
    match png {
        Ok(()) => eprintln!("plot → {}", args.png.display()),
        Err(e) => eprintln!("warning: no PNG plot: {e}"),
    }
    let undecided = dep
        .classes
        .iter()
        .filter(|c| {
            !c.stuck()
                && !matches!(&c.result, Ok(o) if matches!(o.outcome, Outcome::Rebounded | Outcome::Fragmented))
        })
        .count();
    if undecided > 0 {
        eprintln!(
            "warning: {undecided} classes undecided or failed (counted as not deposited; see the CSV)"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `run` hands each class to `done` once, under its own index, with the result the
    /// deposition then holds (what the CLI writes to its CSV as the classes finish).
    #[test]
    fn each_class_is_handed_over_once_as_it_finishes() {
        let mut scene = Scene::default_scene();
        scene.numerics.resolution = 4;
        scene.numerics.end_time = 3e-9;
        let classes: Vec<SizeClass> = [6e-6, 9e-6, 12e-6]
            .iter()
            .map(|&d| SizeClass {
                diameter: d,
                lower: d,
                upper: d,
                mass_fraction: 1.0 / 3.0,
            })
            .collect();
        let conditions = Conditions::PowerLaw {
            v_ref: 500.0,
            d_ref: 1e-5,
            alpha: 0.0,
            temperature: 293.0,
        };
        let seen = std::sync::Mutex::new(Vec::new());
        let dep = run(&scene, &classes, &conditions, &|k, c| {
            seen.lock()
                .unwrap()
                .push((k, c.class.diameter, c.result.clone()))
        })
        .unwrap();
        let mut seen = seen.into_inner().unwrap();
        seen.sort_by_key(|(k, _, _)| *k);
        assert_eq!(seen.len(), classes.len());
        for (k, (j, d, result)) in seen.iter().enumerate() {
            assert_eq!((k, *d), (*j, classes[k].diameter));
            assert_eq!(result, &dep.classes[k].result);
        }
    }

    /// The efficiency's range from the class outcomes: the half of a class facing a neighbour
    /// with another outcome may go either way, a class without an outcome wholly (exact sums).
    #[test]
    fn efficiency_range_spans_the_transitions() {
        let mut scene = Scene::default_scene();
        scene.numerics.resolution = 4;
        let base = crate::impact::Impact::new(&scene).unwrap().outputs();
        let classes = |cells: &[(f64, Option<Outcome>)]| -> Vec<ClassResult> {
            cells
                .iter()
                .map(|&(m, outcome)| ClassResult {
                    class: SizeClass {
                        diameter: 1e-5,
                        lower: 1e-5,
                        upper: 1e-5,
                        mass_fraction: m,
                    },
                    velocity: 500.0,
                    temperature: 293.0,
                    result: match outcome {
                        Some(outcome) => Ok(Outputs {
                            outcome,
                            ..base.clone()
                        }),
                        None => Err(Error::InvalidArgument {
                            name: "x".into(),
                            reason: "failed".into(),
                        }),
                    },
                })
                .collect()
        };
        let (s, r, f, u) = (
            Some(Outcome::Stuck),
            Some(Outcome::Rebounded),
            Some(Outcome::Fragmented),
            Some(Outcome::Undecided),
        );
        let close = |(a, b): (f64, f64), (x, y): (f64, f64)| {
            assert!((a - x).abs() < 1e-15 && (b - y).abs() < 1e-15, "({a}, {b})")
        };
        // stuck, stuck | rebounded, rebounded: DE 0.5, the transition's halves 0.2 each way
        let c = classes(&[(0.1, s), (0.4, s), (0.4, r), (0.1, r)]);
        assert!((efficiency(&c) - 0.5).abs() < 1e-15);
        close(efficiency_range(&c), (0.3, 0.7));
        // all stuck, or all rebounded/fragmented: no uncertainty
        close(
            efficiency_range(&classes(&[(0.5, s), (0.5, s)])),
            (1.0, 1.0),
        );
        close(
            efficiency_range(&classes(&[(0.5, r), (0.5, f)])),
            (0.0, 0.0),
        );
        // an undecided class and a failed one between: wholly either way, and their neighbours'
        // facing halves too
        let c = classes(&[(0.3, s), (0.2, u), (0.2, None), (0.3, r)]);
        close(efficiency_range(&c), (0.15, 0.3 + 0.2 + 0.2 + 0.15));
    }

    /// The log-normal classes carry the whole mass (fractions sum to 1) and their mass-median
    /// diameter is d50 (the distribution is symmetric in ln d about ln d50), for odd and even
    /// class counts and several widths.
    #[test]
    fn lognormal_bins_sum_to_one_and_median_is_d50() {
        for &sg in &[1.2, 1.6, 2.5] {
            for &n in &[1usize, 4, 7, 20] {
                let c = lognormal_classes(20e-6, sg, n).unwrap();
                assert_eq!(c.len(), n);
                let sum: f64 = c.iter().map(|c| c.mass_fraction).sum();
                assert!((sum - 1.0).abs() < 1e-14, "σg {sg}, {n} bins: Σ {sum}");
                let med = mass_median(&c);
                assert!(
                    (med / 20e-6 - 1.0).abs() < 1e-9,
                    "σg {sg}, {n} bins: median {med}"
                );
                for w in c.windows(2) {
                    assert!(w[0].upper == w[1].lower && w[0].diameter < w[1].diameter);
                }
                assert!((c[0].lower / (20e-6 * sg.powf(-3.0)) - 1.0).abs() < 1e-12);
            }
        }
    }

    /// Class masses are the Gaussian masses of their ln d intervals: with 6 classes over ±3σ
    /// the middle two hold P(|Z| < 1) / P(|Z| < 3) = 0.682689492137086 / 0.997300203936740
    /// (standard normal table, Abramowitz & Stegun 26.2), to 1e-12.
    #[test]
    fn lognormal_class_masses_are_normal_probabilities() {
        let c = lognormal_classes(10e-6, 1.5, 6).unwrap();
        let mid = c[2].mass_fraction + c[3].mass_fraction;
        let want = 0.682689492137086 / 0.997300203936740;
        assert!((mid - want).abs() < 1e-12, "{mid} vs {want}");
        let outer = c[0].mass_fraction + c[5].mass_fraction;
        let want = (0.997300203936740 - 0.954499736103642) / 0.997300203936740;
        assert!((outer - want).abs() < 1e-12, "{outer} vs {want}");
    }

    /// Bad distribution parameters are errors naming the flag.
    #[test]
    fn bad_parameters_name_the_flag() {
        let e = lognormal_classes(-1.0, 1.5, 5).unwrap_err().to_string();
        assert!(e.contains("d50"), "{e}");
        let e = lognormal_classes(1e-5, 0.5, 5).unwrap_err().to_string();
        assert!(e.contains("sigma-g"), "{e}");
        let e = table_classes(&[(1e-5, -1.0)], 5).unwrap_err().to_string();
        assert!(e.contains("psd") && e.contains("row 1"), "{e}");
        let bad = Conditions::PowerLaw {
            v_ref: 0.0,
            d_ref: 1e-5,
            alpha: 0.3,
            temperature: 293.0,
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`--v-ref`"));
        // a table row names its column, not a flag (as the Dask script's `--table: row N:
        // velocity must …`)
        let e = Conditions::Table(vec![(1e-5, -5.0, 293.0)])
            .validate()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("`--table`: row 1: velocity must") && !e.contains("--velocity"),
            "{e}"
        );
    }

    /// A PSD table with few rows keeps them as classes (normalised); with more rows than bins
    /// they merge into log-uniform classes that conserve the mass.
    #[test]
    fn table_classes_normalise_and_merge() {
        let rows = [(10e-6, 1.0), (20e-6, 2.0), (40e-6, 1.0)];
        let c = table_classes(&rows, 5).unwrap();
        assert_eq!(c.len(), 3);
        assert_eq!(c[1].mass_fraction, 0.5);
        assert!((c[0].upper - (200e-12f64).sqrt()).abs() < 1e-18);
        let many: Vec<(f64, f64)> = (0..40).map(|i| (1e-6 * (1.0 + i as f64), 1.0)).collect();
        let m = table_classes(&many, 4).unwrap();
        assert!(m.len() <= 4);
        let sum: f64 = m.iter().map(|c| c.mass_fraction).sum();
        assert!((sum - 1.0).abs() < 1e-14);
        for c in &m {
            assert!(c.lower <= c.diameter && c.diameter <= c.upper * (1.0 + 1e-12));
        }
        // zero-mass rows are no classes and equal diameters are one: the three rows above
        // padded with empty channels (one far outside the scene's range) and a repeat
        let padded = [
            (5e-8, 0.0),
            (10e-6, 1.0),
            (20e-6, 1.5),
            (20e-6, 0.5),
            (40e-6, 1.0),
            (1e-3, 0.0),
        ];
        assert_eq!(table_classes(&padded, 5).unwrap(), c);
        // an instrument's 100 channels over 0.1–1000 µm, mass only over 10–45 µm: the 15 bins
        // span the channels with mass (they spanned all 100: 3 classes of 15)
        let channels: Vec<(f64, f64)> = (0..100)
            .map(|i| {
                let d = 1e-7 * 10f64.powf(4.0 * i as f64 / 99.0);
                (
                    d,
                    if (10e-6..=45e-6).contains(&d) {
                        1.0
                    } else {
                        0.0
                    },
                )
            })
            .collect();
        let with_mass = channels.iter().filter(|r| r.1 > 0.0).count();
        assert!(with_mass > 15, "{with_mass}");
        let k = table_classes(&channels, 15).unwrap();
        assert!(k.len() >= 12, "{} classes", k.len());
        assert!(k[0].lower >= 10e-6 && k[k.len() - 1].upper <= 45e-6 * (1.0 + 1e-12));
    }

    /// The power law gives v_ref at d_ref and scales as d^(−α); the table interpolates linearly
    /// and holds its end rows.
    #[test]
    fn conditions_power_law_and_table() {
        let p = Conditions::PowerLaw {
            v_ref: 600.0,
            d_ref: 20e-6,
            alpha: 0.5,
            temperature: 400.0,
        };
        assert_eq!(p.at(20e-6), (600.0, 400.0, false));
        assert!((p.at(80e-6).0 - 300.0).abs() < 1e-9);
        let t = Conditions::Table(vec![(10e-6, 700.0, 300.0), (30e-6, 500.0, 400.0)]);
        t.validate().unwrap();
        let (v, temp, out) = t.at(20e-6);
        assert!((v - 600.0).abs() < 1e-9 && (temp - 350.0).abs() < 1e-9 && !out);
        assert_eq!(t.at(5e-6), (700.0, 300.0, true));
        assert_eq!(t.at(40e-6), (500.0, 400.0, true));
    }

    fn small_scene() -> Scene {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 6;
        s
    }

    /// The critical diameter bounds the DE (physics.md §4: adhesion energy ∝ G_adh d², rebound
    /// energy ∝ d³, so d_c ∝ G_adh; tests/oracles.rs `small_sticks_large_rebounds`: a 5 µm
    /// copper particle at 500 m/s sticks with G_adh = 20 J/m²; resolution 6). A narrow powder around 5 µm
    /// (σ_g 1.1, classes between 3.76 and 6.65 µm) lies entirely below d_c with the default
    /// G_adh = 20 J/m²: DE = 1; with G_adh = 0 the critical diameter is 0, the same powder lies
    /// entirely above it and rebounds: DE = 0.
    #[test]
    fn de_is_one_below_and_zero_above_the_critical_diameter() {
        let mut s = small_scene();
        let cond = Conditions::PowerLaw {
            v_ref: 500.0,
            d_ref: 5e-6,
            alpha: 0.0,
            temperature: 293.0,
        };
        let powder = lognormal_classes(5e-6, 1.1, 3).unwrap();
        let dep = run(&s, &powder, &cond, &|_, _| {}).unwrap();
        for c in &dep.classes {
            assert!(c.stuck(), "{:?}", c);
        }
        assert!(
            (dep.efficiency - 1.0).abs() < 1e-14,
            "DE {}",
            dep.efficiency
        );
        s.adhesion.energy = 0.0;
        let dep = run(&s, &powder, &cond, &|_, _| {}).unwrap();
        for c in &dep.classes {
            assert_eq!(c.outcome_str(), "rebounded", "{:?}", c);
        }
        assert_eq!(dep.efficiency, 0.0);
    }
}
