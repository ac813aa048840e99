//! The critical diameter over a ladder of resolutions (`coldspray critical --resolutions
//! 8,12,16`): one bisection per resolution, what each costs, and how far each rung is from the
//! finest, as a markdown table, a CSV and a PNG.
//!
//! The first rung searches between the caller's `lo` and `hi`; every later rung starts from a
//! bracket of ratio [`RUNG_RATIO`] around the rung before's estimate, and slides
//! ([`critical_diameter`]) when the critical diameter has moved out of it, so that a rung costs
//! two ends and a few bisections rather than a search over the whole range again.
//!
//! Under the table, [`trend`] says what the three finest rungs show: a Richardson
//! extrapolation ([`crate::study::richardson`]) with its observed order when they converge
//! monotonically, or why none is given (their brackets overlap, the differences change sign,
//! they do not shrink, or the extrapolation is not a positive diameter); differences that
//! shrink faster than the formal order 2 are extrapolated at order 2 and said so. Resolutions must increase down the ladder. The caller gets every rung as it finishes (`on_rung`), so a long
//! ladder's files can be written rung by rung and an interrupted run loses only its last rung.

use crate::scene::Scene;
use crate::sweep::{critical_diameter, write_png_atomic, Critical, CriticalRun};
use crate::Error;
use std::path::Path;

/// Bracket ratio (hi / lo) a rung after the first starts from, centred on the rung before's
/// estimate in log d. With the default three slides a rung finds a critical diameter within
/// 0.46–2.18 times the one before (1.25^±3.5: the start ends are 1.25^±½ from it).
pub const RUNG_RATIO: f64 = 1.25;

/// One rung of the ladder: its resolution and bisection.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Rung {
    /// Particles per projectile diameter (`numerics.resolution`).
    pub resolution: u32,
    /// Courant number of the rung's impacts (the scene's, or its preset's).
    pub cfl: f64,
    /// The bisection: bracket (m) and every impact.
    pub critical: Critical,
}

impl Rung {
    /// Wall-clock time of all the rung's impacts, s.
    pub fn wall_time(&self) -> f64 {
        self.critical.runs.iter().map(|r| r.wall_time).sum()
    }

    /// Particles of the model: the largest over the rung's impacts (the same at every
    /// diameter when the substrate is sized in diameters, as by default; with a substrate
    /// sized in metres the largest diameter's).
    pub fn particles(&self) -> usize {
        self.critical
            .runs
            .iter()
            .map(|r| r.particles)
            .max()
            .unwrap_or(0)
    }
}

/// Critical diameters of `base` at each resolution of `resolutions` (in the order given; the
/// last is "the finest" the table compares with), each to a bracket ratio of 1 + `rel_tol`
/// with up to `expand` slides per rung. `progress` gets the resolution and each impact,
/// `on_rung` the rungs so far after each rung.
#[allow(clippy::too_many_arguments)]
pub fn critical_ladder(
    base: &Scene,
    resolutions: &[u32],
    lo: f64,
    hi: f64,
    rel_tol: f64,
    expand: u32,
    progress: &mut dyn FnMut(u32, &CriticalRun),
    on_rung: &mut dyn FnMut(&[Rung]) -> Result<(), Error>,
) -> Result<Vec<Rung>, Error> {
    if resolutions.is_empty() {
        return Err(Error::InvalidArgument {
            name: "--resolutions".into(),
            reason: "no resolution given".into(),
        });
    }
    // the last rung is the one the others are compared with, and the trend reads the three
    // finest: a ladder refines from rung to rung
    if let Some(w) = resolutions.windows(2).find(|w| w[1] <= w[0]) {
        return Err(Error::InvalidArgument {
            name: "--resolutions".into(),
            reason: format!(
                "must increase from coarse to fine (the last rung is the reference), got {} after {}",
                w[1], w[0]
            ),
        });
    }
    // every rung fits in memory at the bracket's larger end, before any impact (not a late
    // rung that fails after the coarser ones ran for hours)
    let available = crate::scene::available_memory();
    for &res in resolutions {
        let mut s = base.clone();
        s.numerics.resolution = res;
        if hi.is_finite() && hi > 0.0 {
            s.particle.diameter = hi.max(lo);
        }
        s.check_memory(available)
            .map_err(|e| Error::InvalidArgument {
                name: "--resolutions".into(),
                reason: format!("resolution {res} at --hi {hi} m: {e}"),
            })?;
    }
    let mut rungs: Vec<Rung> = Vec::with_capacity(resolutions.len());
    for &res in resolutions {
        let mut s = base.clone();
        s.set("numerics.resolution", &res.to_string())?;
        s.validate()?;
        let (a, b) = match rungs.last() {
            None => (lo, hi),
            Some(prev) => {
                let half = RUNG_RATIO.sqrt();
                (prev.critical.estimate / half, prev.critical.estimate * half)
            }
        };
        // a later rung's ends are not the caller's --lo/--hi: say where they came from
        let origin = match rungs.last() {
            None => String::new(),
            Some(prev) => format!(
                " (this rung's ends {:.4}–{:.4} µm are a bracket of ratio {RUNG_RATIO} around \
                 resolution {}'s estimate: --lo/--hi set only the first rung's, --expand how far \
                 a rung's bracket may slide)",
                a * 1e6,
                b * 1e6,
                prev.resolution
            ),
        };
        let critical = critical_diameter(&s, a, b, rel_tol, expand, &mut |r| progress(res, r))
            .map_err(|e| match e {
                Error::InvalidArgument { name, reason } => Error::InvalidArgument {
                    name,
                    reason: format!("at resolution {res}: {reason}{origin}"),
                },
                e => e,
            })?;
        rungs.push(Rung {
            resolution: res,
            cfl: s.numerics.cfl,
            critical,
        });
        on_rung(&rungs)?;
    }
    Ok(rungs)
}

/// What the three finest rungs of a ladder say about convergence in the spacing h ∝ 1/res.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Trend {
    /// Monotone with shrinking differences: Richardson's extrapolation (m) at the observed
    /// order (in h).
    Converging { extrapolated: f64, order: f64 },
    /// The two finest rungs' brackets overlap: their difference is within the bisection
    /// tolerance, too small to extrapolate from.
    Unresolved,
    /// The differences change sign.
    NotMonotone,
    /// Monotone, but the differences do not shrink with the spacing, or shrink slower than
    /// order 0.1 in h (the trend line says which).
    NotShrinking,
    /// Monotone with differences shrinking faster than [`crate::study::FORMAL_ORDER`] in h:
    /// extrapolated at that order (`observed`: the observed order, infinite beyond 8).
    FasterThanFormal { extrapolated: f64, observed: f64 },
    /// Monotone and shrinking, but the extrapolation is not a positive diameter (the rungs
    /// are too far from the asymptotic range): none given.
    NotAsymptotic,
}

/// Trend of the three finest rungs (None with fewer than three, or with resolutions not
/// increasing down the ladder).
pub fn trend(rungs: &[Rung]) -> Option<Trend> {
    let n = rungs.len();
    if n < 3 {
        return None;
    }
    let r = &rungs[n - 3..];
    if !(r[0].resolution < r[1].resolution && r[1].resolution < r[2].resolution) {
        return None;
    }
    let (fine, mid) = (&r[2].critical, &r[1].critical);
    if fine.stuck < mid.rebounded && mid.stuck < fine.rebounded {
        return Some(Trend::Unresolved);
    }
    let h = [0, 1, 2].map(|i| 1.0 / r[i].resolution as f64);
    let f = [0, 1, 2].map(|i| r[i].critical.estimate);
    if (f[0] - f[1]) * (f[1] - f[2]) <= 0.0 {
        return Some(Trend::NotMonotone);
    }
    use crate::study::Fallback;
    match crate::study::richardson(h, f) {
        Ok(x) if x.observed() && x.value > 0.0 => Some(Trend::Converging {
            extrapolated: x.value,
            order: x.order,
        }),
        Ok(x) if x.observed() => Some(Trend::NotAsymptotic),
        Ok(x) if x.fallback == Some(Fallback::AboveFormalOrder) && x.value > 0.0 => {
            Some(Trend::FasterThanFormal {
                extrapolated: x.value,
                observed: x.observed_order,
            })
        }
        Ok(x) if x.fallback == Some(Fallback::AboveFormalOrder) => Some(Trend::NotAsymptotic),
        Ok(x) if x.fallback == Some(Fallback::NotShrinking) => Some(Trend::NotShrinking),
        // (monotone: checked above; the spacings and values are finite and decreasing)
        _ => Some(Trend::NotMonotone),
    }
}

/// One line on the ladder's trend (empty with fewer than three rungs).
pub fn trend_line(rungs: &[Rung]) -> String {
    let n = rungs.len();
    let names = || {
        rungs[n.saturating_sub(3)..]
            .iter()
            .map(|r| r.resolution.to_string())
            .collect::<Vec<_>>()
            .join(" / ")
    };
    // the three finest rungs' estimates (m; only called with a trend, n ≥ 3)
    let est = |k: usize| rungs[n - 3 + k].critical.estimate;
    let steps = || {
        format!(
            "{:+.2} then {:+.2} µm",
            (est(1) - est(0)) * 1e6,
            (est(2) - est(1)) * 1e6
        )
    };
    match trend(rungs) {
        None => String::new(),
        Some(Trend::Converging {
            extrapolated,
            order,
        }) => format!(
            "Trend of resolutions {}: converging at order {order:.2} in the spacing; \
             Richardson extrapolation {:.2} µm (finest rung {:+.1} % from it).\n",
            names(),
            extrapolated * 1e6,
            100.0 * (rungs[n - 1].critical.estimate - extrapolated) / extrapolated
        ),
        Some(Trend::Unresolved) => format!(
            "Trend of resolutions {}: the two finest brackets overlap (their difference is \
             within the bisection tolerance): no extrapolation.\n",
            names()
        ),
        Some(Trend::NotMonotone) => format!(
            "Trend of resolutions {}: not monotone ({}): no extrapolation.\n",
            names(),
            steps()
        ),
        Some(Trend::NotShrinking) => {
            let how = if (est(2) - est(1)).abs() >= (est(1) - est(0)).abs() {
                "the differences do not shrink"
            } else {
                "the differences shrink slower than order 0.1 in the spacing"
            };
            format!(
                "Trend of resolutions {}: {how} ({}): not converging, no extrapolation.\n",
                names(),
                steps()
            )
        }
        Some(Trend::FasterThanFormal {
            extrapolated,
            observed,
        }) => format!(
            "Trend of resolutions {}: the differences shrink faster than the method's order {} \
             ({}; observed order {}): extrapolated at order {}, {:.2} µm (finest rung {:+.1} % \
             from it), unreliable.\n",
            names(),
            crate::study::FORMAL_ORDER,
            steps(),
            if observed.is_finite() {
                format!("{observed:.2}")
            } else {
                "> 8".into()
            },
            crate::study::FORMAL_ORDER,
            extrapolated * 1e6,
            100.0 * (rungs[n - 1].critical.estimate - extrapolated) / extrapolated
        ),
        Some(Trend::NotAsymptotic) => format!(
            "Trend of resolutions {}: shrinking ({}), but the extrapolation is not a positive \
             diameter: not yet in the asymptotic range, no extrapolation.\n",
            names(),
            steps()
        ),
    }
}

/// Each rung's estimate relative to the last (finest) rung's, `(d − d_last) / d_last`.
pub fn relative_to_finest(rungs: &[Rung]) -> Vec<f64> {
    let last = rungs.last().map_or(f64::NAN, |r| r.critical.estimate);
    rungs
        .iter()
        .map(|r| (r.critical.estimate - last) / last)
        .collect()
}

/// Markdown table of the ladder (diameters in µm, wall time in s).
pub fn to_markdown(rungs: &[Rung], velocity: f64) -> String {
    let mut s = format!(
        "Critical diameter at {velocity} m/s by resolution (bracket: the largest diameter that \
         stuck, the smallest that rebounded)\n\n\
         | resolution | CFL | particles | stuck, µm | rebounded, µm | d_c, µm | vs finest | impacts | wall time, s |\n\
         |---|---|---|---|---|---|---|---|---|\n"
    );
    for (i, (r, rel)) in rungs.iter().zip(relative_to_finest(rungs)).enumerate() {
        let c = &r.critical;
        // the finest rung is the reference, not a difference
        let vs = if i + 1 == rungs.len() {
            "—".to_string()
        } else {
            format!("{:+.1} %", 100.0 * rel)
        };
        s.push_str(&format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.2} | {vs} | {} | {:.1} |\n",
            r.resolution,
            r.cfl,
            r.particles(),
            c.stuck * 1e6,
            c.rebounded * 1e6,
            c.estimate * 1e6,
            c.runs.len(),
            r.wall_time()
        ));
    }
    let t = trend_line(rungs);
    if !t.is_empty() {
        s.push('\n');
        s.push_str(&t);
    }
    s
}

/// CSV of the ladder, SI units.
pub fn to_csv(rungs: &[Rung]) -> String {
    let mut s = String::from(
        "resolution,cfl,particles,stuck_m,rebounded_m,estimate_m,relative_to_finest,impacts,wall_time_s\n",
    );
    for (r, rel) in rungs.iter().zip(relative_to_finest(rungs)) {
        let c = &r.critical;
        s.push_str(&format!(
            "{},{},{},{:e},{:e},{:e},{:e},{},{:e}\n",
            r.resolution,
            r.cfl,
            r.particles(),
            c.stuck,
            c.rebounded,
            c.estimate,
            rel,
            c.runs.len(),
            r.wall_time()
        ));
    }
    s
}

/// PNG of the ladder: the critical diameter (µm) against the resolution with its bracket as an
/// error bar, each rung labelled with its wall time, and the trend line ([`trend_line`]) at
/// the top; written atomically. Labels need DejaVu
/// Sans; without it the plot is unlabelled.
pub fn write_png(path: &Path, rungs: &[Rung], velocity: f64) -> Result<(), Error> {
    draw_png(path, rungs, velocity).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

fn draw_png(path: &Path, rungs: &[Rung], velocity: f64) -> Result<(), String> {
    use plotters::prelude::*;
    let font = crate::sweep::register_font();
    let x1 = rungs.iter().map(|r| r.resolution).max().unwrap_or(8) as f64 * 1.1 + 1.0;
    let y1 = rungs
        .iter()
        .map(|r| r.critical.rebounded * 1e6)
        .fold(0.0, f64::max)
        * 1.25; // headroom for the labels above the points and the trend line
    write_png_atomic(path, |tmp| {
        let root = BitMapBackend::new(tmp, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut b = ChartBuilder::on(&root);
        b.margin(20);
        if font {
            b.caption(
                format!("Critical diameter at {velocity} m/s by resolution"),
                ("sans-serif", 22),
            )
            .x_label_area_size(50)
            .y_label_area_size(70);
        }
        let mut chart = b
            .build_cartesian_2d(0.0..x1, 0.0..y1)
            .map_err(|e| e.to_string())?;
        if font {
            chart
                .configure_mesh()
                .x_desc("resolution (particles per diameter)")
                .y_desc("critical diameter (µm)")
                .x_label_formatter(&|v| format!("{v:.0}"))
                .draw()
                .map_err(|e| e.to_string())?;
        }
        let pts: Vec<(f64, f64)> = rungs
            .iter()
            .map(|r| (r.resolution as f64, r.critical.estimate * 1e6))
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts.clone(),
                BLUE.stroke_width(2),
            )))
            .map_err(|e| e.to_string())?;
        // each bracket as a bar from the largest stuck to the smallest rebounded diameter
        chart
            .draw_series(rungs.iter().map(|r| {
                let x = r.resolution as f64;
                PathElement::new(
                    vec![(x, r.critical.stuck * 1e6), (x, r.critical.rebounded * 1e6)],
                    BLUE.stroke_width(3),
                )
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, BLUE.filled())))
            .map_err(|e| e.to_string())?;
        if font {
            chart
                .draw_series(rungs.iter().map(|r| {
                    EmptyElement::at((r.resolution as f64, r.critical.estimate * 1e6))
                        + Text::new(
                            format!(
                                "{:.1} µm, {:.0} s",
                                r.critical.estimate * 1e6,
                                r.wall_time()
                            ),
                            // above the point: the ladder's line leaves it to the right
                            (-40, -24),
                            ("sans-serif", 14).into_font().color(&BLUE),
                        )
                }))
                .map_err(|e| e.to_string())?;
            // the trend line, split after its "Trend of resolutions …:" head, top left
            let trend = trend_line(rungs);
            if let Some((head, verdict)) = trend.trim_end().split_once(": ") {
                for (k, text) in [format!("{head}:"), verdict.to_string()].iter().enumerate() {
                    root.draw(&Text::new(
                        text.clone(),
                        (110, 60 + 18 * k as i32),
                        ("sans-serif", 14).into_font().color(&BLACK),
                    ))
                    .map_err(|e| e.to_string())?;
                }
            }
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rung whose bracket is `d · (1 ± w)` (m).
    fn rung(resolution: u32, d: f64, w: f64) -> Rung {
        Rung {
            resolution,
            cfl: 0.45,
            critical: Critical {
                stuck: d * (1.0 - w),
                rebounded: d * (1.0 + w),
                estimate: d,
                runs: Vec::new(),
            },
        }
    }

    /// d = d∞ + C h² on three rungs is recognised as converging at order 2 and extrapolated to
    /// d∞ (Richardson is exact for a pure power); growing, sign-changing and within-tolerance
    /// differences give no extrapolation; fewer than three rungs, or a ladder not refining,
    /// no trend.
    #[test]
    fn trend_of_the_finest_rungs() {
        let d = |res: u32, p: f64, c: f64| 20e-6 + c * (1.0 / res as f64).powf(p);
        let ladder: Vec<Rung> = [12, 16, 24].map(|r| rung(r, d(r, 2.0, 2e-3), 1e-3)).into();
        match trend(&ladder) {
            Some(Trend::Converging {
                extrapolated,
                order,
            }) => {
                assert!((order - 2.0).abs() < 1e-6, "{order}");
                assert!((extrapolated - 20e-6).abs() < 1e-12, "{extrapolated}");
            }
            t => panic!("{t:?}"),
        }
        assert!(trend_line(&ladder).contains("converging at order 2.00"));
        assert!(to_markdown(&ladder, 500.0).contains("Richardson extrapolation 20.00 µm"));
        // the measured ladder's shape (res 20 / 24 / 28: 27.9, 35.3, 47.3 µm): growing steps
        let grow: Vec<Rung> = [(20, 27.9e-6), (24, 35.3e-6), (28, 47.3e-6)]
            .map(|(r, x)| rung(r, x, 0.01))
            .into();
        assert_eq!(trend(&grow), Some(Trend::NotShrinking));
        assert!(trend_line(&grow).contains("+7.40 then +12.00 µm"));
        assert!(trend_line(&grow).contains("the differences do not shrink"));
        // shrinking, but slower than order 0.1 (+5 then +4 µm at 8 / 12 / 16, where order 0.1
        // would shrink them by 1.46×): said so, not "do not shrink"
        let slow: Vec<Rung> = [(8, 20e-6), (12, 25e-6), (16, 29e-6)]
            .map(|(r, x)| rung(r, x, 0.01))
            .into();
        assert_eq!(trend(&slow), Some(Trend::NotShrinking));
        assert!(
            trend_line(&slow).contains("shrink slower than order 0.1"),
            "{}",
            trend_line(&slow)
        );
        let zigzag: Vec<Rung> = [(12, 14.7e-6), (16, 29.0e-6), (20, 27.9e-6)]
            .map(|(r, x)| rung(r, x, 0.01))
            .into();
        assert_eq!(trend(&zigzag), Some(Trend::NotMonotone));
        let close: Vec<Rung> = [(12, 20e-6), (16, 24e-6), (20, 24.3e-6)]
            .map(|(r, x)| rung(r, x, 0.015))
            .into();
        assert_eq!(trend(&close), Some(Trend::Unresolved));
        assert_eq!(trend(&ladder[1..]), None);
        assert_eq!(trend_line(&ladder[1..]), "");
        let coarsening: Vec<Rung> = [24, 16, 12].map(|r| rung(r, d(r, 2.0, 2e-3), 1e-3)).into();
        assert_eq!(trend(&coarsening), None);
        // a fast settle (−5 then −0.4 µm at 12 / 16 / 24: beyond order 8) is not "not
        // shrinking": it is extrapolated at order 2 (24.6 − 0.4/1.25 = 24.28 µm) and flagged
        let settle: Vec<Rung> = [(12, 30e-6), (16, 25e-6), (24, 24.6e-6)]
            .map(|(r, x)| rung(r, x, 0.005))
            .into();
        match trend(&settle) {
            Some(Trend::FasterThanFormal {
                extrapolated,
                observed,
            }) => {
                assert!((extrapolated - 24.28e-6).abs() < 1e-12, "{extrapolated}");
                assert!(observed.is_infinite());
            }
            other => panic!("{other:?}"),
        }
        let line = trend_line(&settle);
        assert!(
            line.contains("order 2") && line.contains("24.28 µm"),
            "{line}"
        );
        // a ladder that does not refine is refused before any impact runs
        let e = critical_ladder(
            &Scene::default_scene(),
            &[16, 8],
            5e-6,
            40e-6,
            0.1,
            3,
            &mut |_, _| panic!("no impact runs"),
            &mut |_| Ok(()),
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::InvalidArgument { name, reason }
                if name == "--resolutions" && reason.contains("8 after 16")),
            "{e}"
        );
        let plunge: Vec<Rung> = [(12, 30e-6), (16, 20e-6), (24, 10.5e-6)]
            .map(|(r, x)| rung(r, x, 0.005))
            .into();
        assert_eq!(trend(&plunge), Some(Trend::NotAsymptotic));
    }
}
