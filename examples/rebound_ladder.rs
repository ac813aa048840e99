//! The rebound ladder: one impact per resolution, sampled as `history_probe` samples it, and
//! one CSV row each (the rows of `docs/rebound_ladder.csv`, which `spacing_plot` reads).
//!
//! `cargo run --release --example rebound_ladder -- RESOLUTIONS [key=value ...]`, e.g.
//! `-- 24,28,32,36,40 effects.adhesion=false numerics.cfl=0.45 probe.every=2e-9` (any scene
//! key, as `--set` takes it; `probe.every` in s, default 2e-9). The runs are those of
//! `history_probe` with the same keys, step for step (the same sampling, so the same steps).
//! The CSV goes to stdout, rung by rung; progress and wall times to stderr.
//!
//! Columns: particles; steps; rebound velocity (m/s, 0 unless rebounded); the projectile's
//! lowest node at the turn (the first sample whose centre-of-mass velocity points away from
//! the substrate), µm below the substrate's surface; the hourglass energy's peak and what it
//! gave back after it (µJ, [`coldspray::Outputs::hourglass_given_back`]); the rebound energy
//! (% of the impact energy); the projectile's centre-of-mass velocity at 20 and 36 ns (m/s,
//! positive away from the substrate; the samples at those times, empty when `probe.every`
//! does not divide them); the plastic work done after the turn (µJ); the run's wall time
//! (s, stepping only). A value a run does not have (no turn) is an empty field; spacing_plot
//! reads only its own columns.

mod common;

use coldspray::Impact;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let resolutions: Vec<u32> = std::env::args()
        .nth(1)
        .ok_or("usage: rebound_ladder RESOLUTIONS [key=value ...], e.g. 24,28,32")?
        .split(',')
        .map(|r| {
            r.trim()
                .parse()
                .map_err(|e| format!("resolution {r:?}: {e}"))
        })
        .collect::<Result<_, _>>()?;
    // the scene keys after the resolutions, as the probes take them
    let (base, [every]) = common::scene_and_probe_keys_from(
        std::env::args().skip(2),
        [("every", 2e-9)], // s
    )?;
    let args: Vec<String> = std::env::args().skip(1).collect();
    println!(
        "# The rebound ladder of the default scene with {}:\n\
         # cargo run --release --example rebound_ladder -- {} > docs/rebound_ladder.csv\n\
         # (docs/accuracy.md, \"The rebound velocity beyond resolution 28\"; SI-prefixed units in \
         the names; wall time on 2 threads, stepping only)",
        args[1..].join(" "),
        args.join(" ")
    );
    println!(
        "resolution,particles,steps,rebound_velocity_m_s,depth_at_turn_um,hourglass_peak_uJ,\
         hourglass_given_back_uJ,rebound_energy_percent,com_velocity_20ns_m_s,\
         com_velocity_36ns_m_s,plastic_work_after_turn_uJ,wall_time_s"
    );
    for res in resolutions {
        let mut s = base.clone();
        s.set("numerics.resolution", &res.to_string())?;
        s.validate()?;
        let mut imp = Impact::new(&s)?;
        let started = std::time::Instant::now();
        let mut depth_at_turn = None; // m
        let mut plastic_at_turn = None; // J
        let mut vz_at = [None, None]; // m/s at 20 and 36 ns
        let mut sample = 0u64; // the k-th sample is at communication time k · every
        common::run_probe_quiet(&mut imp, every, |imp| {
            let sv = imp.solver();
            for (v, t) in vz_at.iter_mut().zip([20e-9, 36e-9]) {
                // the sample at t itself (none when `every` does not divide t: empty)
                if (sample as f64 * every - t).abs() <= 1e-6 * every {
                    *v = Some(imp.com_velocity_z());
                }
            }
            sample += 1;
            if depth_at_turn.is_none() && sv.steps > 0 && imp.com_velocity_z() >= 0.0 {
                let zmin = sv.particles.x[..sv.n_projectile]
                    .iter()
                    .fold(f64::INFINITY, |a, x| a.min(x.z));
                depth_at_turn = Some(-zmin);
                plastic_at_turn = Some(sv.ledger.plastic_work);
            }
        })?;
        let wall = started.elapsed().as_secs_f64(); // s
        let o = imp.outputs();
        let rebound_percent = o
            .rebound_energy()
            .map_or(0.0, |e| 100.0 * e / o.initial_kinetic_energy);
        eprintln!(
            "resolution {res}: {} at {:.1} ns, {} steps, rebound {:.3} m/s, {wall:.0} s",
            o.outcome.as_str(),
            o.time * 1e9,
            o.steps,
            o.rebound_velocity
        );
        let opt = |x: Option<f64>, scale: f64, digits: usize| {
            x.map_or(String::new(), |x| format!("{:.*}", digits, x * scale))
        };
        println!(
            "{res},{},{},{:.2},{},{:.3},{:.4},{:.3},{},{},{},{wall:.0}",
            o.particles,
            o.steps,
            o.rebound_velocity,
            opt(depth_at_turn, 1e6, 2),
            o.hourglass_energy_peak * 1e6,
            o.hourglass_given_back() * 1e6,
            rebound_percent,
            opt(vz_at[0], 1.0, 1),
            opt(vz_at[1], 1.0, 1),
            opt(plastic_at_turn.map(|p| o.plastic_work - p), 1e6, 4),
        );
    }
    Ok(())
}
