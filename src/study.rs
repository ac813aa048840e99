//! What accuracy costs: `coldspray study`.
//!
//! For a case (a scene and the quantity checked), runs a ladder of resolutions with both contact
//! methods (`contact.method` = lagrange | penalty) and, at one or two rungs of the ladder, two
//! more Courant numbers; records each run's outputs, wall time, particles and steps, and the
//! relative error of the checked outputs against a reference:
//!
//! | case | scene | outputs checked | reference |
//! |---|---|---|---|
//! | `default` | SCENE (default: `examples/default.toml`) with `effects.adhesion = false` | rebound velocity | Richardson extrapolation of the three finest runs of the same contact method |
//! | `hertz` | `examples/hertz.toml` | contact time, peak contact force | Hertz (physics.md §5), from the scene's materials, diameter and speed |
//! | `taylor` | `examples/taylor_bar.toml` | final length, impact-face diameter | DynELA / Abaqus: 26.54 mm, 11.18 mm (physics.md §5) |
//!
//! The *primary error* of a run (plotted against wall time, one curve per contact method: the
//! accuracy–cost front) is the largest relative error of its checked outputs.
//!
//! Ladders (particles per diameter) and Courant numbers, full study / `--quick`:
//! - `default`: 8, 12, 16, 24 / 5, 6, 8
//! - `hertz`: 8, 12, 16, 24, 32 / 8, 12, 16
//! - `taylor`: 6, 8, 12, 16 / 5, 6, 8
//! - every rung runs at the scene's CFL (0.3 in the example scenes); the 2nd and 3rd rungs (full)
//!   or the 2nd rung (quick) also run at 0.5× and 1.5× that CFL (capped at 1). The extra CFL runs
//!   show the cost and error of the time step alone; they are not used for the extrapolation.
//!
//! Richardson extrapolation ([`richardson`]): from the three finest runs h1 > h2 > h3
//! (h = 1/resolution) with values f1, f2, f3, the observed order p solves
//! (f1 − f2)/(f2 − f3) = (h1^p − h2^p)/(h2^p − h3^p); then f∞ = f3 + (f3 − f2)/((h2/h3)^p − 1).
//! When the sequence is not monotone (the differences change sign) or the differences shrink
//! slower than order 0.1, order 1 is used instead; when they shrink faster than the method's
//! formal order [`FORMAL_ORDER`] (2: corrected-kernel SPH is second-order consistent; the
//! contact and the plastic front converge at first order, docs/accuracy.md) the observed order
//! is no measure of the error but of the ladder's luck, and the extrapolation uses the formal
//! order instead (Roache's safeguard in the grid convergence index, J. Fluids Eng. 116, 1994):
//! a three-run sequence stepping 7.5 m/s after 28 m/s had been called "settled" and its finest
//! run taken as the exact value, 0 % off. All are flagged with the reason ([`Fallback`]). "Slower than order 0.1" is the observed order's own scale, not the
//! differences' ratio: on a ladder whose last two steps are equal in h (12, 16, 24) an order
//! below 1 means growing differences, and differences that grow by up to g(0.1) = 1/0.7345 =
//! 1.36× still give an observed order in 0.1..1, whose extrapolation amplifies the last
//! difference up to ≈ 24× (the reference line says "observed order p = …"; read a p below 1
//! as a weak reference). A rebound-velocity reference that comes out ≤ 0 m/s is no speed:
//! the finest run is the reference then, flagged [`Fallback::NotPositive`].
//!
//! Flattening ratio: the final largest lateral extent of the projectile (twice the largest
//! distance of an intact projectile particle from the impact axis through the intact ones'
//! centre of mass, plus one particle spacing) over the initial diameter; 1 for an undeformed
//! sphere or cylinder.
//!
//! The critical diameter is not part of the study (it needs a bisection over diameters at each
//! rung, too costly for the ladder); `coldspray sweep` brackets it at one resolution.

use crate::scene::{ContactMethod, Scene, SubstrateKind};
use crate::solver::Solver;
use crate::{Error, Impact, Outcome, Outputs};
use std::path::{Path, PathBuf};

/// `examples/hertz.toml`, embedded so the study runs from any directory.
pub const HERTZ_SCENE: &str = include_str!("../examples/hertz.toml");
/// `examples/taylor_bar.toml`, embedded.
pub const TAYLOR_SCENE: &str = include_str!("../examples/taylor_bar.toml");
/// Taylor bar reference final length, m (DynELA 26.52 mm / Abaqus 26.56 mm, physics.md §5).
pub const TAYLOR_FINAL_LENGTH: f64 = 26.54e-3;
/// Taylor bar reference impact-face diameter, m (11.15–11.22 mm, physics.md §5).
pub const TAYLOR_FACE_DIAMETER: f64 = 11.18e-3;

/// A study case: which scene and which outputs are checked against which reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Case {
    /// SCENE (the default scene) with adhesion off: rebound velocity against Richardson.
    Default,
    /// Elastic sphere on a rigid wall: contact time and peak force against Hertz.
    Hertz,
    /// Taylor bar: final length and face diameter against DynELA / Abaqus.
    Taylor,
}

impl Case {
    /// Name used on the command line and in the outputs.
    pub fn name(self) -> &'static str {
        match self {
            Case::Default => "default",
            Case::Hertz => "hertz",
            Case::Taylor => "taylor",
        }
    }

    /// Parses `default`, `hertz`, `taylor` or `all` (all three).
    pub fn parse_list(text: &str) -> Result<Vec<Case>, Error> {
        match text.trim() {
            "default" => Ok(vec![Case::Default]),
            "hertz" => Ok(vec![Case::Hertz]),
            "taylor" => Ok(vec![Case::Taylor]),
            "all" => Ok(vec![Case::Default, Case::Hertz, Case::Taylor]),
            other => Err(Error::InvalidArgument {
                name: "--case".into(),
                reason: format!("`{other}`: expected default, hertz, taylor or all"),
            }),
        }
    }

    /// What the case checks, for the table headings.
    pub fn description(self) -> &'static str {
        match self {
            Case::Default => {
                "rebound velocity (adhesion off) against a Richardson extrapolation of the three finest runs"
            }
            Case::Hertz => {
                "contact time and peak force against Hertz (physics.md §5)"
            }
            Case::Taylor => {
                "final length and impact-face diameter against DynELA / Abaqus (26.54 mm, 11.18 mm; physics.md §5)"
            }
        }
    }
}

/// Which runs a case makes.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Particles per diameter, coarse to fine.
    pub resolutions: Vec<u32>,
    /// The base Courant number (every rung), dimensionless.
    pub cfl: f64,
    /// Extra Courant numbers, run only at `cfl_rungs`.
    pub extra_cfls: Vec<f64>,
    /// The rungs (resolutions) that also run the extra Courant numbers.
    pub cfl_rungs: Vec<u32>,
}

impl Plan {
    /// The ladder of a case (see the module docs); `cfl` is the scene's Courant number.
    pub fn for_case(case: Case, quick: bool, cfl: f64) -> Plan {
        let resolutions: Vec<u32> = match (case, quick) {
            (Case::Default, false) => vec![8, 12, 16, 24],
            (Case::Default, true) => vec![5, 6, 8],
            (Case::Hertz, false) => vec![8, 12, 16, 24, 32],
            (Case::Hertz, true) => vec![8, 12, 16],
            (Case::Taylor, false) => vec![6, 8, 12, 16],
            (Case::Taylor, true) => vec![5, 6, 8],
        };
        Plan::with_resolutions(resolutions, quick, cfl)
    }

    /// A plan over the given ladder (sorted, duplicates dropped): the extra Courant numbers run
    /// at the 2nd rung (`quick`) or the 2nd and 3rd rungs (a one-rung ladder: at that rung).
    pub fn with_resolutions(mut resolutions: Vec<u32>, quick: bool, cfl: f64) -> Plan {
        resolutions.sort_unstable();
        resolutions.dedup();
        let take = if quick { 1 } else { 2 };
        let cfl_rungs: Vec<u32> = if resolutions.len() <= 1 {
            resolutions.clone()
        } else {
            resolutions.iter().skip(1).take(take).copied().collect()
        };
        Plan {
            resolutions,
            cfl,
            extra_cfls: extra_cfls(cfl),
            cfl_rungs,
        }
    }

    /// Every (resolution, CFL) pair of the plan, ladder first.
    pub fn points(&self) -> Vec<(u32, f64)> {
        let mut v: Vec<(u32, f64)> = self.resolutions.iter().map(|&r| (r, self.cfl)).collect();
        for &r in &self.cfl_rungs {
            for &c in &self.extra_cfls {
                v.push((r, c));
            }
        }
        v
    }
}

/// 0.5× and 1.5× the base Courant number, capped at 1, rounded to 12 significant digits (1.5 ×
/// 0.3 is 0.44999999999999996 in binary: the files say 0.45).
fn extra_cfls(cfl: f64) -> Vec<f64> {
    let round = |x: f64| format!("{x:.11e}").parse::<f64>().unwrap_or(x);
    let mut v = vec![round(0.5 * cfl)];
    let hi = round((1.5 * cfl).min(1.0));
    if hi > cfl * (1.0 + 1e-9) {
        v.push(hi);
    }
    v
}

/// What one run gave besides [`Outputs`].
#[derive(Clone, Debug, PartialEq)]
pub struct RunOutputs {
    /// The impact's outputs.
    pub outputs: Outputs,
    /// Final largest lateral extent of the projectile over its initial diameter
    /// (dimensionless; see the module docs).
    pub flattening_ratio: f64,
}

/// Relative errors of one run's checked outputs (|value / reference − 1|, dimensionless);
/// `None` where the case does not check the output or no reference exists.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    /// Rebound velocity (default case).
    pub rebound_velocity: Option<f64>,
    /// Contact time (Hertz).
    pub contact_time: Option<f64>,
    /// Peak contact force (Hertz).
    pub peak_force: Option<f64>,
    /// Final length (Taylor).
    pub final_length: Option<f64>,
    /// Impact-face diameter (Taylor).
    pub face_diameter: Option<f64>,
}

impl Errors {
    /// The largest of the errors present (the run's primary error).
    pub fn primary(&self) -> Option<f64> {
        [
            self.rebound_velocity,
            self.contact_time,
            self.peak_force,
            self.final_length,
            self.face_diameter,
        ]
        .into_iter()
        .flatten()
        .fold(None, |m: Option<f64>, e| Some(m.map_or(e, |m| m.max(e))))
    }
}

/// One run of a study.
#[derive(Clone, Debug)]
pub struct Run {
    /// Contact method.
    pub method: ContactMethod,
    /// Particles per diameter.
    pub resolution: u32,
    /// Courant number.
    pub cfl: f64,
    /// The outputs, or why the run failed.
    pub result: Result<RunOutputs, Error>,
    /// Errors against the case's reference (filled by [`CaseStudy::evaluate`]).
    pub errors: Errors,
}

/// Result of a Richardson extrapolation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Richardson {
    /// Extrapolated value at h → 0 (the finest value for three equal values or when the
    /// extrapolation is not a positive speed).
    pub value: f64,
    /// Order used (in h): the observed one, 1 for the order-1 fallbacks, [`FORMAL_ORDER`] above
    /// it, infinite for three equal values (or no extrapolation).
    pub order: f64,
    /// The observed order (in h) where one was found (also when it was not used: above
    /// [`FORMAL_ORDER`], infinite beyond order 8), NaN where none was (not monotone, not
    /// shrinking, equal values).
    pub observed_order: f64,
    /// Why the observed order was not used (None: it was).
    pub fallback: Option<Fallback>,
}

impl Richardson {
    /// True when `order` is the observed order (no fallback).
    pub fn observed(&self) -> bool {
        self.fallback.is_none()
    }

    /// What the order says, for a table's reference line.
    pub fn describe(&self) -> String {
        match self.fallback {
            None if self.order.is_infinite() => {
                "the three values are equal: converged to the digits run".into()
            }
            None => format!("observed order p = {:.2}", self.order),
            Some(Fallback::NotMonotone) => "not monotone: order 1 assumed, unreliable".into(),
            Some(Fallback::NotShrinking) => {
                "the differences shrink slower than order 0.1 (or grow faster than that order \
                 allows): order 1 assumed, unreliable"
                    .into()
            }
            Some(Fallback::NotPositive) => {
                "the extrapolation is not a positive speed: the finest run is the reference, \
                 unreliable"
                    .into()
            }
            Some(Fallback::AboveFormalOrder) => {
                let p = if self.observed_order.is_finite() {
                    format!("p = {:.2}", self.observed_order)
                } else {
                    "p > 8".into()
                };
                format!(
                    "the differences shrink faster than the method's order {FORMAL_ORDER} \
                     (observed {p}): extrapolated at order {FORMAL_ORDER}, unreliable"
                )
            }
        }
    }
}

/// Why a Richardson extrapolation did not use the observed order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fallback {
    /// The differences change sign (or the finest one is zero): order 1 assumed.
    NotMonotone,
    /// Monotone, but the differences shrink slower than order 0.1 in h (or grow by more than
    /// that order allows): order 1 assumed.
    NotShrinking,
    /// Monotone with the differences shrinking faster than [`FORMAL_ORDER`] in h: extrapolated
    /// at that order, not at the observed one.
    AboveFormalOrder,
    /// The extrapolation of a magnitude (the rebound velocity) is ≤ 0: the finest value is
    /// the reference. Set by the study, not by [`richardson`], which extrapolates any value.
    NotPositive,
}

/// The highest order in the spacing a Richardson extrapolation uses (see the module docs).
pub const FORMAL_ORDER: f64 = 2.0;

/// Richardson extrapolation from three runs, coarse to fine: spacings `h` (h1 > h2 > h3 > 0,
/// any ratios) and values `f` (see the module docs for the formulas and the fallback).
pub fn richardson(h: [f64; 3], f: [f64; 3]) -> Result<Richardson, Error> {
    let bad = |why: &str| Error::InvalidArgument {
        name: "richardson".into(),
        reason: why.into(),
    };
    if !(h.iter().all(|x| x.is_finite() && *x > 0.0) && h[0] > h[1] && h[1] > h[2]) {
        return Err(bad("spacings must be finite, > 0 and decreasing"));
    }
    if !f.iter().all(|x| x.is_finite()) {
        return Err(bad("values must be finite"));
    }
    let (d12, d23) = (f[0] - f[1], f[1] - f[2]);
    let extrapolate = |p: f64| f[2] + (f[2] - f[1]) / ((h[1] / h[2]).powf(p) - 1.0);
    if d12 == 0.0 && d23 == 0.0 {
        return Ok(Richardson {
            value: f[2],
            order: f64::INFINITY,
            observed_order: f64::NAN,
            fallback: None,
        });
    }
    let order_one = |why| {
        Ok(Richardson {
            value: extrapolate(1.0),
            order: 1.0,
            observed_order: f64::NAN,
            fallback: Some(why),
        })
    };
    if d23 == 0.0 || d12 * d23 <= 0.0 {
        return order_one(Fallback::NotMonotone);
    }
    let ratio = d12 / d23;
    // g(p) = (h1^p − h2^p)/(h2^p − h3^p) increases with p: bisection in ln p-free form.
    let g = |p: f64| (h[0].powf(p) - h[1].powf(p)) / (h[1].powf(p) - h[2].powf(p));
    let (mut lo, mut hi) = (0.1_f64, 8.0_f64);
    if ratio < g(lo) {
        return order_one(Fallback::NotShrinking);
    }
    let above_formal = |observed_order: f64| {
        Ok(Richardson {
            value: extrapolate(FORMAL_ORDER),
            order: FORMAL_ORDER,
            observed_order,
            fallback: Some(Fallback::AboveFormalOrder),
        })
    };
    if ratio > g(hi) {
        return above_formal(f64::INFINITY);
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if g(mid) < ratio {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    let p = 0.5 * (lo + hi);
    if p > FORMAL_ORDER * (1.0 + 1e-9) {
        // (beyond the bisection's rounding: an exact order 2 comes out 2 + 1e-15)
        return above_formal(p);
    }
    Ok(Richardson {
        value: extrapolate(p),
        order: p,
        observed_order: p,
        fallback: None,
    })
}

/// Hertz contact time (s) and peak force (N) for the scene's sphere hitting its substrate
/// (rigid flat or an elastic half-space of the substrate material), physics.md §5:
/// δ_max = (15 m* v² / (16 E* √R*))^{2/5}, t_c = 2.9433 δ_max / v, F_max = 4/3 E* √R* δ_max^{3/2}.
pub fn hertz_reference(scene: &Scene) -> Result<(f64, f64), Error> {
    let pm = scene.particle_material()?;
    let r = 0.5 * scene.particle.diameter;
    let v = scene.particle.velocity;
    let m = pm.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let inv_e1 = (1.0 - pm.poisson_ratio.powi(2)) / pm.youngs_modulus;
    let e_star = match scene.substrate.kind {
        SubstrateKind::Rigid => 1.0 / inv_e1,
        SubstrateKind::Sph => {
            let sm = scene.substrate_material()?;
            1.0 / (inv_e1 + (1.0 - sm.poisson_ratio.powi(2)) / sm.youngs_modulus)
        }
    };
    let delta = (15.0 * m * v * v / (16.0 * e_star * r.sqrt())).powf(0.4);
    let tc = 2.9433 * delta / v;
    let f = 4.0 / 3.0 * e_star * r.sqrt() * delta.powf(1.5);
    Ok((tc, f))
}

/// Final largest lateral extent of the projectile over its initial diameter (module docs).
///
/// Eroded particles are free point masses that have left the body, so only intact ones count
/// (unless none is left), as for [`crate::Outputs::face_diameter`]: one particle thrown off
/// the rim would otherwise set the width.
pub fn flattening_ratio(solver: &Solver, diameter: f64) -> f64 {
    let p = &solver.particles;
    let n = solver.n_projectile;
    let all_eroded = p.eroded[..n].iter().all(|&e| e);
    let body = || (0..n).filter(move |&i| all_eroded || !p.eroded[i]);
    let (mut m, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in body() {
        m += p.mass[i];
        cx += p.mass[i] * p.x[i].x;
        cy += p.mass[i] * p.x[i].y;
    }
    let (cx, cy) = (cx / m, cy / m);
    let rmax = body()
        .map(|i| ((p.x[i].x - cx).powi(2) + (p.x[i].y - cy).powi(2)).sqrt())
        .fold(0.0, f64::max);
    (2.0 * rmax + p.spacing) / diameter
}

/// The reference a case's errors were measured against.
#[derive(Clone, Debug, PartialEq)]
pub enum Reference {
    /// Hertz contact time (s) and peak force (N).
    Hertz { contact_time: f64, peak_force: f64 },
    /// Taylor bar final length and face diameter, m.
    Taylor {
        final_length: f64,
        face_diameter: f64,
    },
    /// Richardson extrapolation of the rebound velocity (m/s) per contact method, from the
    /// listed resolutions; `None` where fewer than three finest runs rebounded.
    Richardson(Vec<(ContactMethod, Option<Richardson>, Vec<u32>)>),
    /// No reference could be computed for the case's scene (why; no errors are given).
    Unavailable(String),
}

/// One case of a study: its scene, plan, runs and reference.
#[derive(Clone, Debug)]
pub struct CaseStudy {
    /// The case.
    pub case: Case,
    /// The scene (resolution, CFL and contact method are set per run).
    pub scene: Scene,
    /// The plan.
    pub plan: Plan,
    /// The runs, in the order made.
    pub runs: Vec<Run>,
    /// The reference (after [`CaseStudy::evaluate`]).
    pub reference: Option<Reference>,
}

/// Contact methods compared.
pub const METHODS: [ContactMethod; 2] = [ContactMethod::Lagrange, ContactMethod::Penalty];

/// Name of a contact method.
pub fn method_name(m: ContactMethod) -> &'static str {
    match m {
        ContactMethod::Lagrange => "lagrange",
        ContactMethod::Penalty => "penalty",
    }
}

/// Runs one impact of `scene` at the given method, resolution and CFL.
pub fn run_one(
    scene: &Scene,
    method: ContactMethod,
    resolution: u32,
    cfl: f64,
) -> Result<RunOutputs, Error> {
    let mut s = scene.clone();
    s.contact.method = method;
    s.numerics.resolution = resolution;
    s.numerics.cfl = cfl;
    let mut imp = Impact::new(&s)?;
    let outputs = imp.run()?;
    let flattening_ratio = flattening_ratio(imp.solver(), s.particle.diameter);
    Ok(RunOutputs {
        outputs,
        flattening_ratio,
    })
}

impl CaseStudy {
    /// Runs every point of `plan` with both contact methods (sequentially, so that each wall
    /// time is measured on an otherwise idle pool), calling `progress(case, index, total)`
    /// after each with the case so far (its runs up to and including run `index` of `total`,
    /// the last one just made, evaluated against them), and returns the evaluated case.
    pub fn run(
        case: Case,
        scene: &Scene,
        plan: Plan,
        progress: &mut dyn FnMut(&CaseStudy, usize, usize),
    ) -> CaseStudy {
        let points = plan.points();
        let total = points.len() * METHODS.len();
        let mut cs = CaseStudy {
            case,
            scene: scene.clone(),
            plan,
            runs: Vec::with_capacity(total),
            reference: None,
        };
        for method in METHODS {
            for &(resolution, cfl) in &points {
                cs.runs.push(Run {
                    method,
                    resolution,
                    cfl,
                    result: run_one(scene, method, resolution, cfl),
                    errors: Errors::default(),
                });
                cs.evaluate();
                progress(&cs, cs.runs.len(), total);
            }
        }
        cs
    }

    /// Computes the reference and every run's errors.
    pub fn evaluate(&mut self) {
        let rel = |x: f64, r: f64| {
            let e = (x / r - 1.0).abs();
            e.is_finite().then_some(e)
        };
        let reference = match self.case {
            Case::Hertz => match hertz_reference(&self.scene) {
                Ok((contact_time, peak_force)) => Some(Reference::Hertz {
                    contact_time,
                    peak_force,
                }),
                Err(e) => Some(Reference::Unavailable(format!("Hertz: {e}"))),
            },
            Case::Taylor => Some(Reference::Taylor {
                final_length: TAYLOR_FINAL_LENGTH,
                face_diameter: TAYLOR_FACE_DIAMETER,
            }),
            Case::Default => Some(Reference::Richardson(
                METHODS
                    .iter()
                    .map(|&m| {
                        let (r, res) = self.richardson_rebound(m);
                        (m, r, res)
                    })
                    .collect(),
            )),
        };
        for run in &mut self.runs {
            let mut e = Errors::default();
            if let Ok(ro) = &run.result {
                let o = &ro.outputs;
                match &reference {
                    Some(Reference::Hertz {
                        contact_time,
                        peak_force,
                    }) => {
                        e.contact_time = rel(o.contact_time, *contact_time);
                        e.peak_force = rel(o.max_contact_force, *peak_force);
                    }
                    Some(Reference::Taylor {
                        final_length,
                        face_diameter,
                    }) => {
                        e.final_length = rel(o.final_length, *final_length);
                        e.face_diameter = rel(o.face_diameter, *face_diameter);
                    }
                    Some(Reference::Richardson(per)) => {
                        if let Some((_, Some(r), _)) = per.iter().find(|(m, _, _)| *m == run.method)
                        {
                            if o.outcome == Outcome::Rebounded {
                                e.rebound_velocity = rel(o.rebound_velocity, r.value);
                            }
                        }
                    }
                    Some(Reference::Unavailable(_)) | None => {}
                }
            }
            run.errors = e;
        }
        self.reference = reference;
    }

    /// Richardson extrapolation of the rebound velocity from the three finest ladder runs
    /// (base CFL) of `method`; `None` unless all three ran and rebounded.
    fn richardson_rebound(&self, method: ContactMethod) -> (Option<Richardson>, Vec<u32>) {
        let mut ladder: Vec<(u32, f64)> = self
            .runs
            .iter()
            .filter(|r| r.method == method && r.cfl == self.plan.cfl)
            .filter_map(|r| match &r.result {
                Ok(o) => Some((r.resolution, o)),
                Err(_) => None,
            })
            .filter(|(_, o)| o.outputs.outcome == Outcome::Rebounded)
            .map(|(res, o)| (res, o.outputs.rebound_velocity))
            .collect();
        ladder.sort_by_key(|(r, _)| *r);
        ladder.dedup_by_key(|(r, _)| *r);
        // the three finest planned rungs, all rebounded (not the finest that happened to
        // rebound: a rung that stuck or failed must not be skipped silently)
        let mut planned = self.plan.resolutions.clone();
        planned.sort_unstable();
        planned.dedup();
        let want = &planned[planned.len().saturating_sub(3)..];
        if ladder.len() < 3
            || want.len() < 3
            || !ladder[ladder.len() - 3..]
                .iter()
                .map(|l| l.0)
                .eq(want.iter().copied())
        {
            return (None, ladder.iter().map(|l| l.0).collect());
        }
        let t = &ladder[ladder.len() - 3..];
        let h = [
            1.0 / t[0].0 as f64,
            1.0 / t[1].0 as f64,
            1.0 / t[2].0 as f64,
        ];
        let f = [t[0].1, t[1].1, t[2].1];
        let r = richardson(h, f).ok().map(|r| {
            if r.value > 0.0 {
                r
            } else {
                Richardson {
                    value: f[2],
                    order: f64::INFINITY, // no extrapolation
                    fallback: Some(Fallback::NotPositive),
                    ..r
                }
            }
        });
        (r, t.iter().map(|(r, _)| *r).collect())
    }
}

/// A whole study (one or more cases).
#[derive(Clone, Debug)]
pub struct Study {
    /// The cases, in the order run.
    pub cases: Vec<CaseStudy>,
}

/// Formats an optional number for CSV (empty when absent).
fn csv_opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:e}"))
}

/// CSV columns of [`Study::to_csv`] (SI units; errors are relative, dimensionless).
pub const CSV_COLUMNS: &[&str] = &[
    "case",
    "method",
    "resolution",
    "cfl",
    "particles",
    "steps",
    "wall_time_s",
    "outcome",
    "rebound_velocity_m_s",
    "adhesion_energy_J",
    "flattening_ratio",
    "max_plastic_strain",
    "energy_error",
    "contact_time_s",
    "max_contact_force_N",
    "final_length_m",
    "face_diameter_m",
    "hourglass_energy_peak_J",
    "hourglass_released_J",
    "contact_work_J",
    "err_rebound_velocity",
    "err_contact_time",
    "err_peak_force",
    "err_final_length",
    "err_face_diameter",
    "error",
    "failure",
];

impl Study {
    /// One row per run (columns [`CSV_COLUMNS`]); a failed run has empty outputs and the
    /// reason in `failure`.
    pub fn to_csv(&self) -> String {
        csv_of(&self.cases.iter().collect::<Vec<_>>())
    }

    /// Markdown: per case, the reference and a table of the runs.
    pub fn to_markdown(&self) -> String {
        markdown_of(&self.cases.iter().collect::<Vec<_>>())
    }
}

/// Markdown of the given cases ([`Study::to_markdown`]).
fn markdown_of(cases: &[&CaseStudy]) -> String {
    let mut s = String::new();
    for cs in cases {
        s.push_str(&cs.to_markdown());
        s.push('\n');
    }
    s
}

/// Writes `study.csv` and `study.md` of the given cases, each atomically (a reader, or an
/// interrupted study, leaves either the previous complete file or the new one); `note`, when
/// given, is a line put above the markdown (e.g. that the study is still running).
pub fn write_tables(
    csv: &Path,
    md: &Path,
    cases: &[&CaseStudy],
    note: Option<&str>,
) -> Result<String, Error> {
    crate::vtk::write_atomic(csv, csv_of(cases).as_bytes())
        .map_err(|e| Error::Io(format!("{}: {e}", csv.display())))?;
    let mut text = markdown_of(cases);
    if let Some(n) = note {
        text = format!("{n}\n\n{text}");
    }
    crate::vtk::write_atomic(md, text.as_bytes())
        .map_err(|e| Error::Io(format!("{}: {e}", md.display())))?;
    Ok(text)
}

/// CSV of the given cases ([`Study::to_csv`]).
fn csv_of(cases: &[&CaseStudy]) -> String {
    let mut s = CSV_COLUMNS.join(",");
    s.push('\n');
    for cs in cases {
        for r in &cs.runs {
            s.push_str(&format!(
                "{},{},{},{},",
                cs.case.name(),
                method_name(r.method),
                r.resolution,
                r.cfl
            ));
            match &r.result {
                Ok(ro) => {
                    let o = &ro.outputs;
                    let e = &r.errors;
                    s.push_str(&format!(
                            "{},{},{:e},{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{},{},{},{},{},{},\n",
                            o.particles,
                            o.steps,
                            o.wall_time,
                            o.outcome.as_str(),
                            o.rebound_velocity,
                            o.adhesion_energy,
                            ro.flattening_ratio,
                            o.max_plastic_strain,
                            o.energy_error,
                            o.contact_time,
                            o.max_contact_force,
                            o.final_length,
                            o.face_diameter,
                            o.hourglass_energy_peak,
                            o.hourglass_given_back(),
                            o.contact_work,
                            csv_opt(e.rebound_velocity),
                            csv_opt(e.contact_time),
                            csv_opt(e.peak_force),
                            csv_opt(e.final_length),
                            csv_opt(e.face_diameter),
                            csv_opt(e.primary()),
                        ));
                }
                Err(err) => {
                    s.push_str(&",".repeat(CSV_COLUMNS.len() - 5));
                    s.push_str(&format!("\"{}\"\n", err.to_string().replace('"', "'")));
                }
            }
        }
    }
    s
}

fn pct(x: Option<f64>) -> String {
    x.map_or("–".into(), |v| format!("{:.2} %", 100.0 * v))
}

impl CaseStudy {
    /// Markdown section of this case.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "### Case `{}`: {}\n\n",
            self.case.name(),
            self.case.description()
        );
        match &self.reference {
            Some(Reference::Hertz {
                contact_time,
                peak_force,
            }) => s.push_str(&format!(
                "Reference (Hertz): contact time {:.3} ns, peak force {:.4} N.\n\n",
                contact_time * 1e9,
                peak_force
            )),
            Some(Reference::Taylor {
                final_length,
                face_diameter,
            }) => s.push_str(&format!(
                "Reference: final length {:.2} mm, face diameter {:.2} mm.\n\n",
                final_length * 1e3,
                face_diameter * 1e3
            )),
            Some(Reference::Richardson(per)) => {
                for (m, r, res) in per {
                    let res: Vec<String> = res.iter().map(|r| r.to_string()).collect();
                    match r {
                        Some(r) => s.push_str(&format!(
                            "Reference ({}): rebound velocity {:.3} m/s extrapolated from resolutions {} ({}).\n",
                            method_name(*m),
                            r.value,
                            res.join(", "),
                            r.describe()
                        )),
                        None if self.plan.resolutions.len() < 3 => s.push_str(&format!(
                            "Reference ({}): none (a Richardson extrapolation needs three resolutions; the study ran {}).\n",
                            method_name(*m),
                            self.plan.resolutions.len()
                        )),
                        None => s.push_str(&format!(
                            "Reference ({}): none (the three finest runs did not all rebound; rebounded at resolutions {}).\n",
                            method_name(*m),
                            if res.is_empty() { "none".into() } else { res.join(", ") }
                        )),
                    }
                }
                s.push_str(
                    "\n`hg back / E_reb`: the energy the hourglass springs gave back during unloading (peak − final hourglass energy) over the rebound's kinetic energy ½ m v²; well above 1, the rebound velocity is set by numerical (hourglass) energy rather than by the material's elastic spring-back. `W_c / E_reb`: the net work of the multipliers' contact impulses (the ledger books it as external work, so the energy error does not see it) over the same rebound energy; positive, the contact pushed more than it took (– for penalty contact, whose forces are in the ledger's other external work).\n",
                );
                s.push('\n');
            }
            Some(Reference::Unavailable(why)) => {
                s.push_str(&format!("Reference: none ({why}): no errors.\n\n"))
            }
            None => s.push_str("Reference: none.\n\n"),
        }
        let (extra_head, extra_rule): (&str, &str) = match self.case {
            Case::Default => (
                " hg back / E_reb | W_c / E_reb | err v_reb |",
                "---|---|---|",
            ),
            Case::Hertz => (
                " t_c (ns) | F_max (N) | err t_c | err F_max |",
                "---|---|---|---|",
            ),
            Case::Taylor => (
                " length (mm) | face (mm) | err length | err face |",
                "---|---|---|---|",
            ),
        };
        s.push_str(&format!(
            "| method | res | CFL | particles | steps | wall (s) | outcome | v_reb (m/s) | adhesion (J) | flattening | max ε_p | energy err |{extra_head} error |\n"
        ));
        s.push_str(&format!(
            "|---|---|---|---|---|---|---|---|---|---|---|---|{extra_rule}---|\n"
        ));
        for r in &self.runs {
            let head = format!(
                "| {} | {} | {:.2} |",
                method_name(r.method),
                r.resolution,
                r.cfl
            );
            match &r.result {
                Ok(ro) => {
                    let o = &ro.outputs;
                    let e = &r.errors;
                    let extra = match self.case {
                        Case::Default => format!(
                            " {} | {} | {} |",
                            o.hourglass_back_over_rebound()
                                .map_or("–".to_string(), |r| format!("{r:.1}")),
                            o.contact_work_over_rebound()
                                .filter(|_| r.method == ContactMethod::Lagrange)
                                .map_or("–".to_string(), |r| format!("{r:.1}")),
                            pct(e.rebound_velocity)
                        ),
                        Case::Hertz => format!(
                            " {:.2} | {:.4} | {} | {} |",
                            o.contact_time * 1e9,
                            o.max_contact_force,
                            pct(e.contact_time),
                            pct(e.peak_force)
                        ),
                        Case::Taylor => format!(
                            " {:.2} | {:.2} | {} | {} |",
                            o.final_length * 1e3,
                            o.face_diameter * 1e3,
                            pct(e.final_length),
                            pct(e.face_diameter)
                        ),
                    };
                    s.push_str(&format!(
                        "{head} {} | {} | {:.2} | {} | {:.3} | {:.3e} | {:.3} | {:.3} | {:.2e} |{extra} {} |\n",
                        o.particles,
                        o.steps,
                        o.wall_time,
                        o.outcome.as_str(),
                        o.rebound_velocity,
                        o.adhesion_energy,
                        ro.flattening_ratio,
                        o.max_plastic_strain,
                        o.energy_error,
                        pct(e.primary())
                    ));
                }
                Err(err) => {
                    let n_extra = extra_rule.matches('|').count();
                    s.push_str(&format!(
                        "{head} failed: {} |{}{} |\n",
                        err.to_string().replace('|', "/"),
                        " |".repeat(8),
                        " |".repeat(n_extra)
                    ));
                }
            }
        }
        s
    }

    /// Writes the accuracy–cost front (primary error against wall time, log-log, one curve per
    /// contact method through the resolution ladder; extra-CFL runs as hollow markers) to
    /// `path`, atomically. Labels need DejaVu Sans; without it the plot is unlabelled.
    pub fn write_png(&self, path: &Path) -> Result<(), Error> {
        self.draw_png(path)
            .map_err(|e| Error::Io(format!("{}: {e}", path.display())))
    }

    fn draw_png(&self, path: &Path) -> Result<(), String> {
        use plotters::prelude::*;
        let font = crate::sweep::register_font();
        let pts: Vec<(&Run, f64, f64)> = self
            .runs
            .iter()
            .filter_map(|r| {
                let o = r.result.as_ref().ok()?;
                let e = r.errors.primary()?;
                (e > 0.0 && o.outputs.wall_time > 0.0).then_some((r, o.outputs.wall_time, e))
            })
            .collect();
        let span = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
            if lo.is_finite() {
                (lo / 2.0, hi * 2.0)
            } else {
                (1e-3, 1.0)
            }
        };
        let (x0, x1) = span(&mut pts.iter().map(|p| p.1));
        let (y0, y1) = span(&mut pts.iter().map(|p| p.2));
        crate::sweep::write_png_atomic(path, |tmp| {
            let root = BitMapBackend::new(tmp, (900, 650)).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            let mut b = ChartBuilder::on(&root);
            b.margin(20);
            if font {
                b.caption(
                    format!("Accuracy–cost front: case `{}`", self.case.name()),
                    ("sans-serif", 22),
                )
                .x_label_area_size(50)
                .y_label_area_size(80);
            }
            let mut chart = b
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                .map_err(|e| e.to_string())?;
            if font {
                chart
                    .configure_mesh()
                    .x_desc("wall time (s)")
                    .y_desc("relative error (largest checked output)")
                    .y_label_formatter(&|v| {
                        if *v >= 0.01 {
                            format!("{:.0} %", 100.0 * v)
                        } else {
                            format!("{:.1e} %", 100.0 * v)
                        }
                    })
                    .x_label_formatter(&|v| format!("{v:.2}"))
                    .draw()
                    .map_err(|e| e.to_string())?;
            }
            for (m, color) in [
                (ContactMethod::Lagrange, BLUE),
                (ContactMethod::Penalty, RED),
            ] {
                let mut ladder: Vec<(f64, f64, u32)> = pts
                    .iter()
                    .filter(|p| p.0.method == m && p.0.cfl == self.plan.cfl)
                    .map(|p| (p.1, p.2, p.0.resolution))
                    .collect();
                ladder.sort_by_key(|p| p.2);
                let series = chart
                    .draw_series(std::iter::once(PathElement::new(
                        ladder.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>(),
                        color.stroke_width(2),
                    )))
                    .map_err(|e| e.to_string())?;
                if font {
                    series
                        .label(format!(
                            "{} (resolution ladder, CFL {})",
                            method_name(m),
                            self.plan.cfl
                        ))
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                        });
                }
                chart
                    .draw_series(
                        ladder
                            .iter()
                            .map(|p| Circle::new((p.0, p.1), 4, color.filled())),
                    )
                    .map_err(|e| e.to_string())?;
                if font {
                    chart
                        .draw_series(ladder.iter().map(|p| {
                            EmptyElement::at((p.0, p.1))
                                + Text::new(
                                    format!("res {}", p.2),
                                    (6, -20),
                                    ("sans-serif", 14).into_font().color(&color),
                                )
                        }))
                        .map_err(|e| e.to_string())?;
                }
                let extra: Vec<(f64, f64, f64)> = pts
                    .iter()
                    .filter(|p| p.0.method == m && p.0.cfl != self.plan.cfl)
                    .map(|p| (p.1, p.2, p.0.cfl))
                    .collect();
                let series = chart
                    .draw_series(
                        extra
                            .iter()
                            .map(|p| Circle::new((p.0, p.1), 6, color.stroke_width(2))),
                    )
                    .map_err(|e| e.to_string())?;
                if font {
                    series
                        .label(format!("{} (other CFL, labelled)", method_name(m)))
                        .legend(move |(x, y)| Circle::new((x + 10, y), 6, color.stroke_width(2)));
                    chart
                        .draw_series(extra.iter().map(|p| {
                            EmptyElement::at((p.0, p.1))
                                + Text::new(
                                    format!("CFL {:.2}", p.2),
                                    (8, 6),
                                    ("sans-serif", 12).into_font().color(&color),
                                )
                        }))
                        .map_err(|e| e.to_string())?;
                }
            }
            if font {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()
                    .map_err(|e| e.to_string())?;
            }
            root.present().map_err(|e| e.to_string())?;
            Ok(())
        })
    }
}

/// Loads a scene: the file at `path` (or `default_text` when `None`), then the `preset` keys,
/// then the user's `KEY=VALUE` overrides, then validates. Errors name the file or the key;
/// settings without effect ([`Scene::inactive_settings`]) are printed as warnings on stderr.
pub fn load_scene(
    path: Option<&Path>,
    default_text: Option<&str>,
    preset: &[(&str, &str)],
    sets: &[String],
) -> Result<Scene, Error> {
    let mut scene = match (path, default_text) {
        (Some(p), _) => {
            // an unreadable scene file is a bad argument (exit code 2), as for `impact`
            let text =
                crate::scene::read_text_file(p).map_err(|reason| Error::InvalidArgument {
                    name: "SCENE".into(),
                    reason,
                })?;
            Scene::parse_toml_str(&text).map_err(|e| match e {
                Error::Parse(m) => Error::Parse(format!("{}: {m}", p.display())),
                other => other,
            })?
        }
        (None, Some(t)) => Scene::parse_toml_str(t)?,
        (None, None) => Scene::default_scene(),
    };
    for (k, v) in preset {
        scene.set(k, v)?;
    }
    for kv in sets {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| Error::scene(kv.trim(), format!("--set {kv}: expected KEY=VALUE")))?;
        scene.set(k.trim(), v.trim())?;
    }
    scene.validate()?;
    // as `coldspray impact` does: a setting that has no effect is said, on stderr
    for note in scene.warnings() {
        eprintln!("warning: {note}");
    }
    Ok(scene)
}

/// Parses a ladder `8,12,16` (particles per diameter, 4..=200) for `--resolutions`.
pub fn parse_resolutions(text: &str) -> Result<Vec<u32>, Error> {
    parse_resolutions_of("--resolutions", text)
}

/// [`parse_resolutions`] for the flag `flag` (the name its errors give).
pub fn parse_resolutions_of(flag: &str, text: &str) -> Result<Vec<u32>, Error> {
    text.split(',')
        .map(|t| {
            t.trim()
                .parse::<u32>()
                .ok()
                .filter(|r| (4..=200).contains(r))
                .ok_or_else(|| Error::InvalidArgument {
                    name: flag.into(),
                    reason: format!(
                        "`{}` is not a resolution in 4..=200 (particles per diameter)",
                        t.trim()
                    ),
                })
        })
        .collect()
}

/// Options of `coldspray study`.
#[derive(Clone, Debug, Default)]
pub struct StudyOptions {
    /// Scene file of the `default` case (the embedded default scene when `None`).
    pub scene: Option<PathBuf>,
    /// `KEY=VALUE` overrides, applied to every case's scene.
    pub sets: Vec<String>,
    /// The short ladders.
    pub quick: bool,
    /// Cases to run.
    pub cases: Vec<Case>,
    /// A ladder replacing every case's own (particles per diameter), e.g. `8,12,16`.
    pub resolutions: Option<Vec<u32>>,
    /// Directory for `study.csv`, `study.md`, `study_<case>.png` (created if missing).
    pub output_dir: PathBuf,
}

/// The scene of a case: `default` from the SCENE file (adhesion switched off before the
/// overrides), `hertz` and `taylor` from the embedded example scenes; then the overrides.
pub fn case_scene(case: Case, opts: &StudyOptions) -> Result<Scene, Error> {
    // The analytic cases' references hold for their scenes as shipped (Taylor: the published
    // bar at 287 m/s; Hertz: recomputed from the scene, but elastic and without adhesion): an
    // override that leaves them would be measured against a reference it no longer has.
    // (what the reference is, which keys keep it) for a key that leaves it
    // by the key's section, so that an inline table of the section (`effects={...}`, which
    // `Scene::set` merges into it) is judged as its keys are
    let leaves = |key: &str| match (case, key.split('.').next().unwrap_or_default()) {
        (Case::Default, _) => None,
        (Case::Hertz, "effects" | "adhesion") => Some((
            "the Hertz case, whose reference is elastic contact without adhesion",
            "any key but effects.* and adhesion.*",
        )),
        (Case::Taylor, section) if !matches!(section, "numerics" | "contact") => Some((
            "the Taylor bar case, whose reference (final length 26.54 mm, face 11.18 mm, \
             physics.md §5) is for examples/taylor_bar.toml as shipped",
            "numerics.* and contact.* keys",
        )),
        _ => None,
    };
    for set in &opts.sets {
        let key = crate::scene::normalize_key(set.split_once('=').map_or(set.as_str(), |(k, _)| k));
        if let Some((what, allowed)) = leaves(&key) {
            return Err(Error::InvalidArgument {
                name: "--set".into(),
                reason: format!(
                    "`{set}` changes {what}; allowed for this case: {allowed} (study another \
                     scene as `--case default` with it as the SCENE file)"
                ),
            });
        }
    }
    match case {
        Case::Default => load_scene(
            opts.scene.as_deref(),
            None,
            &[("effects.adhesion", "false")],
            &opts.sets,
        ),
        Case::Hertz => load_scene(None, Some(HERTZ_SCENE), &[], &opts.sets),
        Case::Taylor => load_scene(None, Some(TAYLOR_SCENE), &[], &opts.sets),
    }
}

/// The runs of `case` on its `scene` under `opts` (its own ladder, or `--resolutions`).
fn plan_of(case: Case, scene: &Scene, opts: &StudyOptions) -> Plan {
    match &opts.resolutions {
        Some(r) => Plan::with_resolutions(r.clone(), opts.quick, scene.numerics.cfl),
        None => Plan::for_case(case, opts.quick, scene.numerics.cfl),
    }
}

/// `coldspray study`: runs the cases, writes `study.csv`, `study.md` and one
/// `study_<case>.png` per case into the output directory (each atomically), prints the markdown
/// on stdout and one progress line per run on stderr. The CSV and the markdown are rewritten
/// after every run (the markdown headed by a line saying the study is in progress), so an
/// interrupted study keeps the runs it finished; the last write drops that line.
pub fn command(opts: &StudyOptions) -> Result<Study, Error> {
    // keys every run sets itself: a --set of one would be replaced without a word
    crate::scene::refuse_override(&opts.sets, "numerics.resolution", "its ladder")?;
    crate::scene::refuse_override(&opts.sets, "contact.method", "its runs of both methods")?;
    if let Some(r) = &opts.resolutions {
        if r.is_empty() || r.iter().any(|&x| !(4..=200).contains(&x)) {
            return Err(Error::InvalidArgument {
                name: "--resolutions".into(),
                reason: format!("{r:?}: give one or more of 4..=200 particles per diameter"),
            });
        }
    }
    if opts.output_dir.exists() && !opts.output_dir.is_dir() {
        return Err(Error::InvalidArgument {
            name: "--output-dir".into(),
            reason: format!(
                "{} exists and is not a directory",
                opts.output_dir.display()
            ),
        });
    }
    // Build every scene first so that a bad key fails before any work.
    let scenes: Vec<(Case, Scene)> = opts
        .cases
        .iter()
        .map(|&c| case_scene(c, opts).map(|s| (c, s)))
        .collect::<Result<_, _>>()?;
    // every run's scene is valid and fits in memory, before any run (not a rung that fails
    // after the coarser ones ran for hours)
    let available = crate::scene::available_memory();
    for (case, scene) in &scenes {
        for &r in &plan_of(*case, scene, opts).resolutions {
            let mut s = scene.clone();
            s.numerics.resolution = r;
            s.validate()
                .and_then(|()| s.check_memory(available))
                .map_err(|e| Error::InvalidArgument {
                    name: "--resolutions".into(),
                    reason: format!("the {} case at resolution {r}: {e}", case.name()),
                })?;
        }
    }
    std::fs::create_dir_all(&opts.output_dir)
        .map_err(|e| Error::Io(format!("{}: {e}", opts.output_dir.display())))?;
    // every file can be written, before any run: a long study must not end with nothing saved
    let csv = opts.output_dir.join("study.csv");
    let mdp = opts.output_dir.join("study.md");
    // the tables so far go beside the final ones while the study runs, so that an interrupted
    // study keeps its finished runs without replacing an earlier, complete study's tables
    let partial_csv = opts.output_dir.join("study.partial.csv");
    let partial_md = opts.output_dir.join("study.partial.md");
    let pngs: Vec<PathBuf> = scenes
        .iter()
        .map(|(c, _)| opts.output_dir.join(format!("study_{}.png", c.name())))
        .collect();
    for p in [&csv, &mdp, &partial_csv, &partial_md]
        .into_iter()
        .chain(&pngs)
    {
        crate::vtk::check_writable("--output-dir", p)?;
    }
    let t0 = std::time::Instant::now();
    let mut study = Study { cases: vec![] };
    let n_cases = scenes.len();
    // a failed rewrite of the tables mid-study is said once; the final write is an error
    let mut warned = false;
    // the plots this run wrote (not an earlier run's file left where one failed)
    let mut plotted: Vec<&PathBuf> = Vec::new();
    for ((case, scene), png) in scenes.into_iter().zip(&pngs) {
        let plan = plan_of(case, &scene, opts);
        let done = &study.cases;
        let mut progress = |cs: &CaseStudy, i: usize, n: usize| {
            // the tables so far, before the progress line: an interrupted study keeps them
            let cases: Vec<&CaseStudy> = done.iter().chain([cs]).collect();
            let note = format!(
                "_Study in progress: case {} of {n_cases} (`{}`), run {i} of {n}; errors are \
                 against the runs so far._",
                done.len() + 1,
                case.name()
            );
            if let Err(e) = write_tables(&partial_csv, &partial_md, &cases, Some(&note)) {
                if !warned {
                    eprintln!("warning: the study's tables were not updated: {e}");
                    warned = true;
                }
            }
            let Some(r) = cs.runs.last() else { return };
            let what = match &r.result {
                Ok(o) => format!(
                    "{}, v_reb {:.3} m/s, {} particles, {} steps, {:.2} s",
                    o.outputs.outcome.as_str(),
                    o.outputs.rebound_velocity,
                    o.outputs.particles,
                    o.outputs.steps,
                    o.outputs.wall_time
                ),
                Err(e) => format!("failed: {e}"),
            };
            eprintln!(
                "study {} [{i}/{n}] {} res {} CFL {:.2}: {what} (total {:.0} s)",
                case.name(),
                method_name(r.method),
                r.resolution,
                r.cfl,
                t0.elapsed().as_secs_f64()
            );
        };
        let cs = CaseStudy::run(case, &scene, plan, &mut progress);
        // a plot that fails is a warning: the runs still go into the CSV and the table
        match cs.write_png(png) {
            Ok(()) => plotted.push(png),
            Err(e) => eprintln!("warning: {}: the plot was not written: {e}", png.display()),
        }
        study.cases.push(cs);
    }
    let md = write_tables(&csv, &mdp, &study.cases.iter().collect::<Vec<_>>(), None)?;
    for p in [&partial_csv, &partial_md] {
        let _ = std::fs::remove_file(p);
    }
    println!("{md}");
    // the files as written: every case's plot by its path
    let written: Vec<String> = [&csv, &mdp]
        .into_iter()
        .chain(plotted)
        .map(|p| p.display().to_string())
        .collect();
    eprintln!(
        "study: {} runs in {:.1} s → {}",
        study.cases.iter().map(|c| c.runs.len()).sum::<usize>(),
        t0.elapsed().as_secs_f64(),
        written.join(", ")
    );
    Ok(study)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Richardson on f(h) = 1 + h² (order 2) with a non-uniform ladder 8, 12, 16 recovers the
    /// limit 1 and p = 2 to 1e-9 (exact arithmetic identity of the method).
    #[test]
    fn richardson_recovers_known_order() {
        let h = [1.0 / 8.0, 1.0 / 12.0, 1.0 / 16.0];
        let f = h.map(|h| 1.0 + h * h);
        let r = richardson(h, f).unwrap();
        assert!(r.observed());
        assert!((r.order - 2.0).abs() < 1e-9, "p = {}", r.order);
        assert!((r.value - 1.0).abs() < 1e-9, "f∞ = {}", r.value);
        // order 1 with uniform ratio 2
        let h = [0.4, 0.2, 0.1];
        let f = h.map(|h| 3.0 - 5.0 * h);
        let r = richardson(h, f).unwrap();
        assert!((r.order - 1.0).abs() < 1e-9 && (r.value - 3.0).abs() < 1e-9);
    }

    /// A non-monotone sequence and one whose differences do not shrink fall back to order 1
    /// and say why; one that shrinks faster than the formal order 2 is extrapolated at order 2
    /// and flagged: beyond order 8 (the study's multiplier default case, 24.65 / 16.741 /
    /// 16.725 m/s at 12 / 16 / 24, which took its finest value before) and at an observed
    /// 4.44 (a review's quick study, 5 / 6 / 8 per diameter: reference 21.785 m/s at p = 4.44,
    /// 9 % from the finest run, while resolution 40 gives 13.29 m/s); bad spacings are errors.
    #[test]
    fn richardson_fallback_and_errors() {
        let r = richardson([0.3, 0.2, 0.1], [1.0, 2.0, 1.5]).unwrap();
        assert_eq!(r.fallback, Some(Fallback::NotMonotone));
        assert_eq!(r.order, 1.0);
        // f∞ = f3 + (f3 − f2)/((h2/h3) − 1) = 1.5 − 0.5
        assert!((r.value - 1.0).abs() < 1e-12);
        // growing differences (+1 then +2)
        let r = richardson([0.3, 0.2, 0.1], [1.0, 2.0, 4.0]).unwrap();
        assert_eq!(r.fallback, Some(Fallback::NotShrinking));
        assert!((r.value - 6.0).abs() < 1e-12);
        assert!(r.describe().contains("slower than order 0.1"));
        let h = [1.0 / 12.0, 1.0 / 16.0, 1.0 / 24.0];
        let r = richardson(h, [24.65, 16.741, 16.725]).unwrap();
        assert_eq!(r.fallback, Some(Fallback::AboveFormalOrder));
        assert!(r.observed_order.is_infinite() && r.order == 2.0);
        // f∞ = f3 + (f3 − f2)/((h2/h3)² − 1) = 16.725 − 0.016/1.25
        assert!(
            (r.value - (16.725 - 0.016 / 1.25)).abs() < 1e-12,
            "{}",
            r.value
        );
        assert!(r.describe().contains("p > 8") && r.describe().contains("unreliable"));
        // order 4 exactly: f = 1 + h⁴ on 5 / 6 / 8
        let h = [1.0 / 5.0, 1.0 / 6.0, 1.0 / 8.0];
        let f = h.map(|h: f64| 1.0 + h.powi(4));
        let r = richardson(h, f).unwrap();
        assert_eq!(r.fallback, Some(Fallback::AboveFormalOrder));
        assert!(
            (r.observed_order - 4.0).abs() < 1e-9,
            "{}",
            r.observed_order
        );
        let at_two = f[2] + (f[2] - f[1]) / ((h[1] / h[2]).powi(2) - 1.0);
        assert!((r.value - at_two).abs() < 1e-15 && r.value < 1.0 + h[2].powi(4));
        assert!(r.describe().contains("p = 4.00"));
        assert!(richardson([0.1, 0.2, 0.3], [1.0, 2.0, 3.0]).is_err());
        assert!(richardson([0.3, 0.2, 0.1], [1.0, f64::NAN, 3.0]).is_err());
    }

    /// The Hertz reference of examples/hertz.toml (20 µm Cu at 50 m/s on a rigid flat)
    /// matches physics.md §5: t_c = 67.4 ns · v^(−1/5) = 30.8 ns, F_max = 2.05 mN · v^(6/5)
    /// = 0.224 N, within 1 % (the rounding of the quoted constants).
    #[test]
    fn hertz_reference_matches_physics_md() {
        let s = Scene::parse_toml_str(HERTZ_SCENE).unwrap();
        let (tc, f) = hertz_reference(&s).unwrap();
        assert!((tc / 30.8e-9 - 1.0).abs() < 0.01, "t_c {tc}");
        assert!((f / 0.224 - 1.0).abs() < 0.01, "F {f}");
    }

    /// An eroded particle (a free point mass far off the rim) does not set the flattening
    /// ratio, as it does not set the outputs' face diameter.
    #[test]
    fn flattening_ignores_eroded_particles() {
        let s = Scene::parse_toml_str(TAYLOR_SCENE).unwrap();
        let mut sv = Solver::new(&s).unwrap();
        let d = s.particle.diameter;
        let before = flattening_ratio(&sv, d);
        assert!(before > 0.5 && before < 1.5, "{before}");
        sv.particles.eroded[0] = true;
        sv.particles.x[0].x += 10.0 * d;
        let after = flattening_ratio(&sv, d);
        // the others' centre moves by one particle's share: well below a spacing here
        assert!((after - before).abs() < 0.05, "{before} → {after}");
        sv.particles.eroded[0] = false;
        assert!(flattening_ratio(&sv, d) > 10.0);
    }

    /// Rebound velocities whose extrapolation is below zero (20, 12, 5 m/s at 12, 16, 24:
    /// observed order 1.39, limit −4.2 m/s) give the finest run as the reference, flagged.
    #[test]
    fn a_rebound_reference_below_zero_is_the_finest_run() {
        let h = [1.0 / 12.0, 1.0 / 16.0, 1.0 / 24.0];
        let raw = richardson(h, [20.0, 12.0, 5.0]).unwrap();
        assert!(raw.observed() && raw.value < 0.0, "{raw:?}");
        let scene = Scene::parse_toml_str(HERTZ_SCENE).unwrap();
        let one = run_one(&scene, ContactMethod::Lagrange, 4, 0.3).unwrap();
        let plan = Plan::with_resolutions(vec![12, 16, 24], false, 0.3);
        let runs = [(12, 20.0), (16, 12.0), (24, 5.0)]
            .map(|(res, v)| {
                let mut o = one.clone();
                o.outputs.outcome = Outcome::Rebounded;
                o.outputs.rebound_velocity = v;
                Run {
                    method: ContactMethod::Lagrange,
                    resolution: res,
                    cfl: plan.cfl,
                    result: Ok(o),
                    errors: Errors::default(),
                }
            })
            .to_vec();
        let mut cs = CaseStudy {
            case: Case::Default,
            scene,
            plan,
            runs,
            reference: None,
        };
        cs.evaluate();
        let Some(Reference::Richardson(per)) = &cs.reference else {
            panic!("{:?}", cs.reference)
        };
        let (_, r, _) = per
            .iter()
            .find(|(m, _, _)| *m == ContactMethod::Lagrange)
            .unwrap();
        let r = r.as_ref().unwrap();
        assert_eq!(r.fallback, Some(Fallback::NotPositive));
        assert_eq!(r.value, 5.0);
        assert!(r.describe().contains("not a positive speed"));
        assert_eq!(cs.runs[2].errors.rebound_velocity, Some(0.0));
    }

    /// An output the study could not write fails before the first run, naming the flag.
    #[test]
    fn an_unwritable_output_fails_before_any_run() {
        let dir = std::env::temp_dir().join(format!("coldspray-study-out-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("study_default.png")).unwrap();
        let opts = StudyOptions {
            cases: vec![Case::Default],
            resolutions: Some(vec![4]),
            quick: true,
            output_dir: dir.clone(),
            ..Default::default()
        };
        let e = command(&opts).unwrap_err().to_string();
        assert!(
            e.contains("--output-dir") && e.contains("is a directory"),
            "{e}"
        );
        // refused before any run: neither table was written
        assert!(!dir.join("study.csv").exists() && !dir.join("study.partial.csv").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The plans follow the documented ladders; extra CFL values are 0.5× and 1.5×.
    #[test]
    fn plans() {
        let p = Plan::for_case(Case::Default, true, 0.3);
        assert_eq!(p.resolutions, vec![5, 6, 8]);
        assert_eq!(p.cfl_rungs, vec![6]);
        assert_eq!(p.points().len(), 5);
        // (the files say 0.45, not 1.5 × 0.3 = 0.44999999999999996)
        assert_eq!(p.extra_cfls, vec![0.15, 0.45]);
        let p = Plan::with_resolutions(vec![16, 8, 8, 12], true, 0.3);
        assert_eq!(p.resolutions, vec![8, 12, 16]);
        assert_eq!(p.cfl_rungs, vec![12]);
        let p = Plan::for_case(Case::Taylor, false, 0.8);
        assert_eq!(p.extra_cfls, vec![0.4, 1.0]);
        assert_eq!(p.cfl_rungs, vec![8, 12]);
        assert!(Case::parse_list("everything").is_err());
        assert_eq!(Case::parse_list("all").unwrap().len(), 3);
    }
}
