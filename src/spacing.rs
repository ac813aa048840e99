//! A resolution ladder read against the lattice spacing: least-squares lines in 1/res (the
//! spacing in particle diameters) through the finest rungs, their limits at 1/res = 0, and a
//! PNG of the rungs with those lines. This is how `docs/accuracy.md` ("Read against the
//! spacing") reads the rebound ladder to resolution 40: a first-order output lies on such a
//! line, and its limit is the value the ladder converges to if the order holds.

use crate::Error;
use std::path::Path;

/// A straight line y = limit + slope · (1/res) fitted through some rungs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Line {
    /// The line's value at 1/res = 0 (infinite resolution), in the output's unit.
    pub limit: f64,
    /// dy / d(1/res), in the output's unit.
    pub slope: f64,
    /// Largest distance of a fitted rung from the line, in the output's unit.
    pub max_deviation: f64,
    /// The coarsest resolution the line was fitted from.
    pub from: u32,
}

/// Least-squares line in 1/res through the rungs `(resolution, value)` with resolution ≥
/// `from`. At least two distinct resolutions are needed; the values must be finite.
pub fn line_in_spacing(rungs: &[(u32, f64)], from: u32) -> Result<Line, Error> {
    let pts: Vec<(f64, f64)> = rungs
        .iter()
        .filter(|(r, _)| *r >= from)
        .map(|&(r, y)| (1.0 / f64::from(r.max(1)), y))
        .collect();
    let bad = |reason: String| Error::InvalidArgument {
        name: "rungs".into(),
        reason,
    };
    if pts.iter().any(|p| !p.1.is_finite()) {
        return Err(bad("a value is not finite".into()));
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if pts.len() < 2 || sxx <= 0.0 {
        return Err(bad(format!(
            "a line needs two distinct resolutions ≥ {from}, got {}",
            pts.len()
        )));
    }
    let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx;
    let limit = my - slope * mx;
    let max_deviation = pts
        .iter()
        .map(|p| (limit + slope * p.0 - p.1).abs())
        .fold(0.0, f64::max);
    // the coarsest rung fitted (the plot draws the line from it), not the threshold asked for
    let from = rungs
        .iter()
        .map(|&(r, _)| r)
        .filter(|&r| r >= from)
        .min()
        .unwrap_or(from);
    Ok(Line {
        limit,
        slope,
        max_deviation,
        from,
    })
}

/// One panel of [`write_png`]: an output's rungs and the line fitted to its finest ones.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Axis label with the unit, e.g. "rebound velocity (m/s)".
    pub label: String,
    /// (resolution, value) per rung.
    pub rungs: Vec<(u32, f64)>,
    /// The line through the rungs from `line.from` on.
    pub line: Line,
}

/// PNG with one panel per output side by side: the rungs against 1/res (0 on the left, the
/// limit), the fitted line drawn from 1/res = 0 to its coarsest rung and dashed beyond, its
/// limit labelled; written atomically. Labels need DejaVu Sans; without it the plot is
/// unlabelled.
pub fn write_png(path: &Path, title: &str, panels: &[Panel]) -> Result<(), Error> {
    draw(path, title, panels).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

fn draw(path: &Path, title: &str, panels: &[Panel]) -> Result<(), String> {
    use plotters::prelude::*;
    if panels.is_empty() {
        return Err("no panels".into());
    }
    let font = crate::sweep::register_font();
    crate::sweep::write_png_atomic(path, |tmp| {
        let root = BitMapBackend::new(tmp, (600 * panels.len() as u32, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = if font {
            root.titled(title, ("sans-serif", 20))
                .map_err(|e| e.to_string())?
        } else {
            root
        };
        for (area, p) in root.split_evenly((1, panels.len())).iter().zip(panels) {
            let hmax = p
                .rungs
                .iter()
                .map(|r| 1.0 / f64::from(r.0.max(1)))
                .fold(0.0, f64::max)
                * 1.08;
            let ys: Vec<f64> = p.rungs.iter().map(|r| r.1).chain([p.line.limit]).collect();
            let (lo, hi) = ys
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                    (a.min(y), b.max(y))
                });
            let pad = 0.08 * (hi - lo).max(1e-12);
            let mut b = ChartBuilder::on(area);
            b.margin(18);
            if font {
                b.x_label_area_size(45).y_label_area_size(60);
            }
            let mut chart = b
                .build_cartesian_2d(0.0..hmax, (lo - pad)..(hi + pad))
                .map_err(|e| e.to_string())?;
            if font {
                chart
                    .configure_mesh()
                    .x_desc("1 / resolution (spacing in particle diameters)")
                    .y_desc(p.label.as_str())
                    .x_label_formatter(&|v| format!("{v:.3}"))
                    .draw()
                    .map_err(|e| e.to_string())?;
            }
            let l = p.line;
            let h_from = 1.0 / f64::from(l.from.max(1));
            let at = |h: f64| l.limit + l.slope * h;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, at(0.0)), (h_from, at(h_from))],
                    RED.stroke_width(2),
                )))
                .map_err(|e| e.to_string())?;
            // beyond the fitted rungs, dashed: 12 dashes over the rest of the axis
            let dash = (hmax - h_from) / 24.0;
            chart
                .draw_series((0..12).map(|k| {
                    let a = h_from + 2.0 * k as f64 * dash;
                    PathElement::new(
                        vec![(a, at(a)), (a + dash, at(a + dash))],
                        RED.stroke_width(1),
                    )
                }))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(
                    p.rungs.iter().map(|&(r, y)| {
                        Circle::new((1.0 / f64::from(r.max(1)), y), 5, BLUE.filled())
                    }),
                )
                .map_err(|e| e.to_string())?;
            if font {
                chart
                    .draw_series(p.rungs.iter().map(|&(r, y)| {
                        EmptyElement::at((1.0 / f64::from(r.max(1)), y))
                            + Text::new(
                                format!("{r}"),
                                (6, 6),
                                ("sans-serif", 13).into_font().color(&BLUE),
                            )
                    }))
                    .map_err(|e| e.to_string())?;
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at((0.0, l.limit))
                            + Text::new(
                                format!(
                                    "line through res ≥ {}: limit {:.3}, max deviation {:.2e}",
                                    l.from, l.limit, l.max_deviation
                                ),
                                (8, -18),
                                ("sans-serif", 13).into_font().color(&RED),
                            ),
                    ))
                    .map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An exact first-order ladder y = 7 − 40/res is recovered exactly: limit 7, slope −40,
    /// deviation 0; rungs below `from` are left out; one rung is an error.
    #[test]
    fn a_first_order_ladder_is_recovered() {
        let rungs: Vec<(u32, f64)> = [8u32, 16, 24, 32, 40]
            .iter()
            .map(|&r| (r, 7.0 - 40.0 / f64::from(r)))
            .collect();
        let l = line_in_spacing(&rungs, 24).unwrap();
        assert!((l.limit - 7.0).abs() < 1e-12 && (l.slope + 40.0).abs() < 1e-9);
        assert!(l.max_deviation < 1e-12);
        let mut bent = rungs.clone();
        bent[0].1 += 100.0; // resolution 8, not fitted from 24 on
        assert_eq!(line_in_spacing(&bent, 24).unwrap(), l);
        assert!(line_in_spacing(&rungs, 40).is_err());
        assert!(line_in_spacing(&[(24, f64::NAN), (32, 1.0)], 8).is_err());
        // `from` is the coarsest rung fitted, where the plot starts the line: not a
        // threshold below every rung
        assert_eq!(line_in_spacing(&rungs, 20).unwrap().from, 24);
    }
}
