//! The rebound ladder read against the spacing: least-squares lines in 1/res through the
//! rungs of `docs/rebound_ladder.csv` (the runs of docs/accuracy.md, "The rebound velocity
//! beyond resolution 28"), their limits, and a PNG of the rungs with the lines.
//!
//! `cargo run --release --example spacing_plot -- [CSV] [PNG]` (defaults
//! `docs/rebound_ladder.csv`, `docs/rebound_ladder.png`). The rebound velocity's line goes
//! through resolutions 32–40 (28 → 32 is off any line), the crater depth's and the hourglass
//! energy's through all rungs.
use coldspray::spacing::{line_in_spacing, write_png, Panel};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let csv = args
        .next()
        .unwrap_or_else(|| "docs/rebound_ladder.csv".into());
    let png = args
        .next()
        .unwrap_or_else(|| "docs/rebound_ladder.png".into());
    let text = std::fs::read_to_string(&csv).map_err(|e| format!("{csv}: {e}"))?;
    let mut lines = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'));
    let header: Vec<&str> = lines.next().ok_or("no header")?.split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| format!("{csv}: no column {name}"))
    };
    // the fields as text: only the columns plotted are parsed (others may be empty)
    let rows: Vec<Vec<&str>> = lines
        .map(|l| l.split(',').map(str::trim).collect())
        .collect();
    let ires = col("resolution")?;
    let series = |name: &str| -> Result<Vec<(u32, f64)>, String> {
        let c = col(name)?;
        rows.iter()
            .map(|r| {
                let field = |i: usize| -> Result<f64, String> {
                    let f = r.get(i).copied().unwrap_or("");
                    f.parse::<f64>()
                        .map_err(|e| format!("{csv}: {} `{f}`: {e}", header[i]))
                };
                Ok((field(ires)? as u32, field(c)?))
            })
            .collect()
    };
    let mut panels = Vec::new();
    for (name, label, from) in [
        ("rebound_velocity_m_s", "rebound velocity (m/s)", 32),
        (
            "depth_at_turn_um",
            "lowest projectile node at the turn (µm below the surface)",
            24,
        ),
        ("hourglass_peak_uJ", "hourglass energy at its peak (µJ)", 24),
    ] {
        let rungs = series(name)?;
        let line = line_in_spacing(&rungs, from)?;
        println!(
            "{name}: line in 1/res through res ≥ {from}: limit {:.4}, slope {:.4}, max deviation {:.3e}",
            line.limit, line.slope, line.max_deviation
        );
        panels.push(Panel {
            label: label.into(),
            rungs,
            line,
        });
    }
    // lines printed, not plotted: the centre-of-mass velocity at 20 and 36 ns (m/s)
    for (name, from) in [
        ("com_velocity_20ns_m_s", 32),
        ("com_velocity_20ns_m_s", 28),
        ("com_velocity_36ns_m_s", 28),
    ] {
        let line = line_in_spacing(&series(name)?, from)?;
        println!(
            "{name}: line in 1/res through res ≥ {from}: limit {:.4}, slope {:.4}, max deviation {:.3e}",
            line.limit, line.slope, line.max_deviation
        );
    }
    // the rebound energy's line, as a velocity: v ∝ √E
    let energy = series("rebound_energy_percent")?;
    let el = line_in_spacing(&energy, 32)?;
    let (r_last, v_last) = *panels[0].rungs.last().ok_or("no rungs")?;
    let (_, e_last) = *energy.last().ok_or("no rungs")?;
    println!(
        "rebound_energy_percent: line through res ≥ 32: limit {:.5} % (max deviation {:.2e}), \
         as a velocity {:.2} m/s (from res {r_last}: {v_last} m/s at {e_last} %)",
        el.limit,
        el.max_deviation,
        v_last * (el.limit.max(0.0) / e_last).sqrt()
    );
    write_png(
        std::path::Path::new(&png),
        "Default scene without adhesion, resolutions 24–40, against the spacing (lines: least squares in 1/res)",
        &panels,
    )?;
    println!("plot → {png}");
    Ok(())
}
