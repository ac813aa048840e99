//! Hard cases stay numerically stable (issue 6): each scene must give a decided outcome with no
//! NaN or infinity in the outputs or the state, an energy error ≤ 5 %, and a time step that
//! never collapsed (the solver stops with a numerical-failure error below 1 % of the initial
//! step, so a run that returns Ok had none). Small resolutions keep the suite fast.

use coldspray::{Impact, Outcome, Scene};

fn hard(set: &[(&str, &str)]) -> coldspray::Outputs {
    run_hard(set, None).0
}

/// Runs the default scene at resolution 8 with `set` (and `end_time`, s, when given) and
/// asserts what every hard case must give: the run returns (the solver stops with a numerical
/// failure below 1 % of the initial step and on a lost energy balance), no NaN or infinity in
/// the outputs or the state (positions, velocities, pressures, deformation gradients), a step
/// above 1 % of the initial one, an energy error ≤ 5 % and a decided outcome.
fn run_hard(set: &[(&str, &str)], end_time: Option<f64>) -> (coldspray::Outputs, Impact) {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    if let Some(t) = end_time {
        s.numerics.end_time = t;
    }
    for (k, v) in set {
        s.set(k, v).unwrap();
    }
    s.validate().unwrap();
    let mut imp = Impact::new(&s).unwrap();
    let o = imp
        .run()
        .unwrap_or_else(|e| panic!("{set:?}: the run failed: {e}"));
    let v = serde_json::to_value(&o).unwrap();
    for (k, x) in v.as_object().unwrap() {
        if let Some(f) = x.as_f64() {
            assert!(f.is_finite(), "{set:?}: output {k} = {f}");
        }
    }
    let sv = imp.solver();
    let p = &sv.particles;
    assert!(
        p.x.iter()
            .chain(&p.v)
            .all(|x| x.iter().all(|c| c.is_finite()))
            && p.pressure.iter().all(|x| x.is_finite())
            && p.def_grad.iter().all(|f| f.iter().all(|c| c.is_finite())),
        "{set:?}: non-finite state"
    );
    assert!(
        sv.dt >= 0.01 * sv.dt0,
        "{set:?}: time step {} of {}",
        sv.dt,
        sv.dt0
    );
    assert!(
        o.energy_error <= 0.05,
        "{set:?}: energy error {}",
        o.energy_error
    );
    assert_ne!(
        o.outcome,
        Outcome::Undecided,
        "{set:?}: undecided at {} s",
        o.time
    );
    (o, imp)
}

/// Copper on copper at 1000 and 1200 m/s: jetting at the contact rim, very large local strain.
#[test]
fn copper_at_1000_and_1200_m_s() {
    let a = hard(&[("particle.velocity", "1000")]);
    assert!(a.max_plastic_strain > 1.0);
    let b = hard(&[("particle.velocity", "1200")]);
    assert!(b.max_plastic_strain > a.max_plastic_strain);
}

/// A hot particle at 0.9 of copper's melting temperature (1220 K of 1356 K): strength near zero,
/// thermal softening must neither divide by zero nor go negative. It still heats, but never past
/// the melting point: the Johnson-Cook flow stress is zero there (physics.md §2, 1 − T*^m with
/// T* = 1), so no plastic work, the only heat source, is done above it (measured 1278.5 K).
#[test]
fn hot_particle_near_melting() {
    let o = hard(&[("particle.temperature", "1220")]);
    assert!(
        o.max_temperature > 1220.0 && o.max_temperature <= 1356.0,
        "T_max {} K",
        o.max_temperature
    );
}

/// Hard into soft: Ti-6Al-4V into Al-6061-T6 at 800 m/s: the substrate takes the
/// deformation, the particle keeps most of its height (final length above 0.7 d; measured
/// 0.79 d, where the soft particle of the next test pancakes to 0.29 d).
#[test]
fn hard_particle_into_soft_substrate() {
    let o = hard(&[
        ("particle.material", "Ti-6Al-4V"),
        ("substrate.material", "Al-6061-T6"),
        ("particle.velocity", "800"),
    ]);
    assert!(
        o.final_length > 0.7 * 20e-6,
        "final length {} m",
        o.final_length
    );
}

/// Soft onto hard: aluminium onto a 4340 steel SPH substrate at 900 m/s pancakes: final
/// length below 0.4 d (measured 0.29 d, face diameter 0.90 d), plastic strain above 1.
#[test]
fn soft_particle_onto_hard_substrate() {
    let o = hard(&[
        ("particle.material", "Al-6061-T6"),
        ("substrate.material", "steel-4340"),
        ("particle.velocity", "900"),
    ]);
    assert!(o.max_plastic_strain > 1.0);
    assert!(
        o.final_length < 0.4 * 20e-6,
        "final length {} m",
        o.final_length
    );
}

/// A tiny particle (1 µm) with strong adhesion sticks; a large one (100 µm) at coarse
/// resolution (6) rebounds — the size effect at both ends.
#[test]
fn tiny_and_large_particles() {
    let tiny = hard(&[("particle.diameter", "1e-6"), ("adhesion.energy", "100")]);
    assert_eq!(tiny.outcome, Outcome::Stuck);
    let large = hard(&[
        ("particle.diameter", "100e-6"),
        ("numerics.resolution", "6"),
        ("numerics.end_time", "1e-6"),
    ]);
    assert_eq!(large.outcome, Outcome::Rebounded);
}

/// Extreme numerics: resolution 6 with CFL 0.9, and a very long end time after the outcome is
/// decided (the run stops at the decision and the outputs are the same as with a short one).
#[test]
fn extreme_numerics() {
    hard(&[("numerics.resolution", "6"), ("numerics.cfl", "0.9")]);
    let short = hard(&[]);
    let long = hard(&[("numerics.end_time", "1e-5")]);
    assert_eq!(short.outcome, long.outcome);
    assert_eq!(short.rebound_velocity, long.rebound_velocity);
    assert_eq!(short.steps, long.steps);
}

/// The hard cases above with reference updates (`numerics.reference_update = 0.7`): copper at
/// 1000 m/s, the particle at 1220 K, aluminium onto steel at 900 m/s and resolution 6 at the
/// Courant number 0.6 (the highest the README recommends with updates) all stay stable and
/// decided, and the reference does move in each.
#[test]
fn hard_cases_with_reference_updates() {
    for set in [
        &[("particle.velocity", "1000")][..],
        &[("particle.temperature", "1220")],
        &[
            ("particle.material", "Al-6061-T6"),
            ("substrate.material", "steel-4340"),
            ("particle.velocity", "900"),
        ],
        &[("numerics.resolution", "6"), ("numerics.cfl", "0.6")],
    ] {
        let mut with = set.to_vec();
        with.push(("numerics.reference_update", "0.7"));
        let o = hard(&with);
        assert!(o.reference_updates > 0, "{set:?}: no reference update");
    }
}

/// The viscous hourglass form on plastic pairs (`numerics.hourglass_plastic = "viscous"`) in
/// hard cases. Its damper grows with the pair error, so the step limit counts it
/// (`sph::tlsph`, the force pass's step loop). Without that, a 30 µm copper particle at
/// 500 m/s onto a rigid wall at resolution 16 and the default CFL 0.3 lost its energy balance
/// at 83 ns (error 1.6 of the initial energy); with it the energy error is 9.3e-5 (measured),
/// asserted below 1e-3. And three of the SPH-substrate hard cases with the form: copper at
/// 1000 m/s, the particle at 1220 K, resolution 6 at CFL 0.9.
#[test]
fn hard_cases_with_the_viscous_hourglass_form() {
    let viscous = ("numerics.hourglass_plastic", "viscous");
    let rigid = hard(&[
        viscous,
        ("substrate.kind", "rigid"),
        ("effects.adhesion", "false"),
        ("particle.diameter", "30e-6"),
        ("numerics.resolution", "16"),
    ]);
    assert!(
        rigid.energy_error < 1e-3,
        "rigid wall, resolution 16: energy error {}",
        rigid.energy_error
    );
    for set in [
        &[("particle.velocity", "1000")][..],
        &[("particle.temperature", "1220")],
        &[("numerics.resolution", "6"), ("numerics.cfl", "0.9")],
    ] {
        let mut with = set.to_vec();
        with.push(viscous);
        hard(&with);
    }
}

/// Ellipsoidal pinballs (`contact.pinball_radius = "ellipsoid"`) in hard cases. A rigid wall
/// at 1000 m/s: the particle spreads into a sheet thinner than the lattice spacing; with sphere
/// pinballs (volume radii, ½ dx) the sheet's nodes sit half a spacing off the wall while their
/// layer is a twentieth of it thick, and the run lost its energy balance at resolution 8
/// (94 ns, error 2.7 of the initial energy) and 10 (48 ns, error 4.8). The ellipsoid's extent
/// across the sheet, ½ dx |Fᵀ e_z|, follows the sheet's thickness: measured energy errors
/// 3.8e-4 / 2.9e-4 at 8 / 10, asserted below 1e-3. And two SPH-substrate hard cases with
/// them: copper at 1000 m/s, and the brittle particle at 600 m/s, whose fragments' surfaces
/// carry ellipsoids of cracked material (eroded particles keep spheres).
#[test]
fn hard_cases_with_ellipsoidal_pinballs() {
    let ellipsoid = ("contact.pinball_radius", "ellipsoid");
    for res in ["8", "10"] {
        let o = hard(&[
            ellipsoid,
            ("substrate.kind", "rigid"),
            ("effects.adhesion", "false"),
            ("particle.velocity", "1000"),
            ("numerics.resolution", res),
        ]);
        assert!(
            o.energy_error < 1e-3,
            "rigid wall, resolution {res}: energy error {}",
            o.energy_error
        );
    }
    hard(&[ellipsoid, ("particle.velocity", "1000")]);
    hard(&[
        ellipsoid,
        ("effects.damage", "true"),
        ("damage.model", "brittle"),
        ("particle.velocity", "600"),
    ]);
}

/// Determinism: the same scene gives bit-identical outputs on 1 and 2 threads and from run to run
/// (gathers over fixed chunks, partial sums combined in chunk order, serial multiplier solve).
#[test]
fn bit_identical_across_thread_counts() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // the default scene, and with damage (its kernel-averaged pressure) and the
            // kernel-averaged J: every averaging pass is a gather in fixed chunks
            [
                vec![],
                vec![("effects.damage", "true"), ("particle.velocity", "1000")],
                vec![("numerics.volumetric", "averaged")],
            ]
            .into_iter()
            .map(|set| {
                let mut s = Scene::default_scene();
                s.numerics.resolution = 8;
                for (k, v) in set {
                    s.set(k, v).unwrap();
                }
                let mut o = Impact::new(&s).unwrap().run().unwrap();
                o.wall_time = 0.0;
                o
            })
            .collect::<Vec<_>>()
        })
    };
    let one = run(1);
    let two = run(2);
    let again = run(2);
    assert_eq!(one, two);
    assert_eq!(two, again);
    assert!(one[1].eroded_particles > 0, "the damage run erodes");
}

/// Lemaitre damage at 1000 m/s used to end in a numerical failure; since failed particles are
/// eroded the run returns, and soundly: the hard cases' checks (decided, every output and the
/// particle state finite, energy error ≤ 5 %, no step collapse).
#[test]
fn lemaitre_at_1000_m_s_returns_a_sound_run() {
    hard(&[
        ("effects.damage", "true"),
        ("damage.model", "lemaitre"),
        ("particle.velocity", "1000"),
    ]);
}

/// A run that cannot be sound stops with a clear numerical failure naming the time and the
/// particle instead of returning NaN: copper at 1000 m/s onto a rigid wall with sphere pinballs,
/// the known limit of "Hard cases" in the README (the particle spreads into a sheet thinner
/// than the spacing; measured: t = 89 ns, "energy balance lost", error 0.155 of the initial
/// energy; the CLI test `thin_bodies_are_refused_and_a_blow_up_is_numerical` runs the same
/// scene through `coldspray impact`). (It was hourglass springs 333× the default's at Courant
/// number 1 until the stable step held the springs' stiffness.)
#[test]
fn unsound_run_stops_with_a_named_failure() {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 8;
    s.substrate.kind = coldspray::scene::SubstrateKind::Rigid;
    s.effects.adhesion = false;
    s.particle.velocity = 1000.0;
    let n = Impact::new(&s).unwrap().solver().len();
    match Impact::new(&s).unwrap().run() {
        Err(coldspray::Error::Numerical {
            time,
            particle,
            reason,
        }) => {
            assert!(time > 0.0 && time < s.numerics.end_time, "t = {time} s");
            assert!(particle < n, "particle {particle} of {n}");
            assert!(reason.contains("energy balance lost"), "{reason}");
        }
        other => panic!("expected a numerical failure, got {other:?}"),
    }
}

/// The stable step holds the elastic hourglass springs (`tlsph::step_chunk`: their stiffness
/// α E V0_i Σ_j V0_j W_ij / r0², the bound ω² ≤ 2K/m on their frequency, added to the wave
/// speed's): an elastic copper particle at 100 m/s onto a rigid wall at resolution 6 and Courant
/// number 1, the largest the scene allows, keeps its energy balance for every hourglass
/// coefficient from 1 to 1000, the largest allowed (measured energy errors 2.4e-3 / 1.0e-3 /
/// 3.9e-4 / 1.6e-4 at α = 1 / 3 / 30 / 1000; bound 5e-3). Before, the step held the wave speed
/// alone, and α = 1 and the default 3 lost the energy balance at Courant number 1, 10 at
/// 0.8 and 30 at 0.5.
#[test]
fn hourglass_springs_at_any_coefficient_are_stable_at_courant_number_1() {
    for alpha in ["1", "3", "30", "1000"] {
        let mut s = Scene::default_scene();
        for (k, v) in [
            ("numerics.resolution", "6"),
            ("substrate.kind", "rigid"),
            ("effects.plasticity", "false"),
            ("effects.adhesion", "false"),
            ("particle.velocity", "100"),
            ("numerics.cfl", "1"),
            ("numerics.hourglass", alpha),
        ] {
            s.set(k, v).unwrap();
        }
        let o = keeps_its_balance(&s, &format!("α = {alpha}"));
        assert_eq!(o.outcome, coldspray::Outcome::Rebounded, "α = {alpha}");
    }
}

/// Runs `s` (validated) and asserts that it returns with an energy error below 5e-3.
fn keeps_its_balance(s: &Scene, what: &str) -> coldspray::Outputs {
    s.validate().unwrap();
    let o = Impact::new(s)
        .unwrap()
        .run()
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(
        o.energy_error < 5e-3,
        "{what}: energy error {}",
        o.energy_error
    );
    o
}

/// The pair viscosity's dampers are not in the stable step; its coefficients are limited to
/// where they need not be ([`coldspray::scene::MAX_VISCOSITY_LINEAR`], `_QUADRATIC`): at the
/// largest allowed, Q1 = 1 at 500 m/s and Q2 = 10 at 1000 m/s, a copper impact at resolution 6
/// and Courant number 1 keeps its energy balance over 30 ns (measured 8.3e-4 and 2.1e-3; bound
/// 5e-3, as above), and a scene beyond them is refused naming the field.
#[test]
fn pair_viscosity_within_its_range_is_stable_at_courant_number_1() {
    use coldspray::scene::{MAX_VISCOSITY_LINEAR, MAX_VISCOSITY_QUADRATIC};
    for (field, max, velocity) in [
        ("numerics.viscosity_linear", MAX_VISCOSITY_LINEAR, "500"),
        (
            "numerics.viscosity_quadratic",
            MAX_VISCOSITY_QUADRATIC,
            "1000",
        ),
    ] {
        let mut s = Scene::default_scene();
        for (k, v) in [
            ("numerics.resolution", "6"),
            ("numerics.cfl", "1"),
            ("numerics.end_time", "3e-8"),
            ("particle.velocity", velocity),
        ] {
            s.set(k, v).unwrap();
        }
        s.set(field, &max.to_string()).unwrap();
        keeps_its_balance(&s, &format!("{field} = {max}"));
        s.set(field, &(1.01 * max).to_string()).unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains(field) && e.contains("allowed"), "{e}");
    }
}

/// Energy error bound of a damage scene, of the initial energy. Each erosion used to leave
/// about one step's stress work of the eroded particle and its re-corrected neighbours in the
/// ledger (booked with the gradients and the stress before the erosion, while the kick that
/// ends the step used the new ones): measured 1.2e-3 (brittle at 600 m/s), 1.7e-3 / 1.6e-3
/// (Johnson-Cook / Lemaitre at 1000 m/s) and 2.2e-3 (Johnson-Cook without the spall rule).
/// With the erosion's booking correction (`Solver::erode`, exact to rounding: unit test
/// `erosion_corrects_the_stress_work_to_what_the_kick_does`): 4.2e-4, 1.1e-4 / 1.1e-4 and
/// 1.0e-4; since the damage criteria read the kernel-averaged pressure (fewer, later
/// erosions): 1.1e-4 (brittle), 3.8e-4 / 1.8e-4 (Johnson-Cook / Lemaitre) and 1.3e-4
/// (Johnson-Cook without the spall rule, D2 = 0). What remains is the integration's Δt² error
/// (< 2e-4 in scenes without erosion at resolution 8); the bound leaves a margin of 2.6 over
/// the largest.
const DAMAGE_ENERGY_ERROR: f64 = 1e-3;

/// A damage scene at resolution 8 over 150 ns: everything [`run_hard`] asserts, an energy
/// error below [`DAMAGE_ENERGY_ERROR`], and fragment bookkeeping that accounts for the whole
/// particle: the masses of all fragments plus the free (eroded) particles sum to the
/// projectile mass to 1e-12 relative.
fn damaged(model: &str, velocity: &str) -> (coldspray::Outputs, Impact) {
    damaged_with(model, velocity, &[])
}

/// [`damaged`] with more scene keys.
fn damaged_with(
    model: &str,
    velocity: &str,
    more: &[(&str, &str)],
) -> (coldspray::Outputs, Impact) {
    let mut set = vec![
        ("effects.damage", "true"),
        ("damage.model", model),
        ("particle.velocity", velocity),
    ];
    set.extend_from_slice(more);
    // 150 ns: the impact and the fragmentation are over (≈ 15 transit times of the particle)
    let (o, imp) = run_hard(&set, Some(1.5e-7));
    assert!(
        o.energy_error < DAMAGE_ENERGY_ERROR,
        "{set:?}: energy error {:.3e} with {} erosions",
        o.energy_error,
        o.eroded_particles
    );
    let sv = imp.solver();
    let p = &sv.particles;
    // Fragment bookkeeping.
    let np = sv.n_projectile;
    let fr = sv.neighbors().fragments(np, &p.eroded);
    assert_eq!(fr.members.len(), o.fragments);
    assert_eq!(fr.free.len(), o.eroded_particles);
    let total: f64 = p.mass[..np].iter().sum();
    let parts: f64 = fr
        .members
        .iter()
        .flatten()
        .chain(&fr.free)
        .map(|&i| p.mass[i as usize])
        .sum();
    assert!(
        ((parts - total) / total).abs() <= 1e-12,
        "{set:?}: fragments {parts} kg vs particle {total} kg"
    );
    let largest = fr
        .members
        .iter()
        .map(|m| m.iter().map(|&i| p.mass[i as usize]).sum::<f64>())
        .fold(0.0, f64::max);
    assert_eq!(largest, o.largest_fragment_mass);
    // Every free particle is eroded or bondless; every eroded one is free.
    for i in 0..np {
        if p.eroded[i] {
            assert!(fr.free.contains(&(i as u32)));
        }
    }
    // (decided, as run_hard checks) "fragmented" exactly when the largest fragment holds less
    // than half of the particle (impact.rs FRAGMENTED_MASS_FRACTION).
    assert_eq!(
        o.outcome == Outcome::Fragmented,
        largest < 0.5 * total,
        "{set:?}: outcome {:?} with the largest fragment {largest:e} of {total:e} kg",
        o.outcome
    );
    // Every erosion has one recorded cause.
    assert_eq!(sv.erosions.iter().sum::<usize>(), sv.eroded_count);
    // Erosion exposes its intact neighbours: they join the contact surface (no holes).
    let surface = &sv.neighbors().surface;
    for i in (0..p.len()).filter(|&i| p.eroded[i]) {
        for q in sv.neighbors().range(i) {
            let j = sv.neighbors().index[q] as usize;
            assert!(
                p.eroded[j] || surface[j],
                "{set:?}: particle {j} exposed by eroded {i} is not a surface node"
            );
            if j < np && !p.eroded[j] {
                assert!(sv.projectile_surface.contains(&(j as u32)));
            }
        }
    }
    // An eroded particle is a free point mass: no adhesion link still holds it.
    if let Some(links) = sv.adhesion_links() {
        let held = links
            .links()
            .iter()
            .filter(|l| !l.broken && (p.eroded[l.a as usize] || p.eroded[l.b as usize]))
            .count();
        assert_eq!(held, 0, "{set:?}: unbroken links on eroded particles");
    }
    eprintln!(
        "{model} {velocity} m/s: outcome {:?} at {:.2} ns, energy error {:.2e}, fragments {}, \
         free {}, largest {:.3e} kg of {:.3e} kg, hourglass {:.3e} of E0, erosions by cause \
         {:?} {:?}, steps {}, wall {:.1} s",
        o.outcome,
        o.time * 1e9,
        o.energy_error,
        o.fragments,
        o.eroded_particles,
        o.largest_fragment_mass,
        total,
        sv.ledger.hourglass_dissipated / sv.ledger.initial,
        coldspray::sph::tlsph::Erosion::ALL,
        sv.erosions,
        o.steps,
        o.wall_time
    );
    (o, imp)
}

/// A brittle particle (Rankine crack-band damage, spall on hydrostatic tension) at 600 m/s: it
/// may fragment; fragments are tracked (failed particles are eroded, counted as free, and
/// fragment masses + free masses = particle mass) and nothing explodes (no NaN, energy ≤ 5 %,
/// no time-step collapse, particle speeds stay below 2 × the impact speed).
/// Outcome decided (here "fragmented": the largest fragment falls below half the particle).
#[test]
fn brittle_particle_at_600_m_s() {
    let (o, imp) = damaged("brittle", "600");
    assert!(
        o.eroded_particles > 0,
        "a brittle particle at 600 m/s fails somewhere"
    );
    let p = &imp.solver().particles;
    let vmax = p.v.iter().map(|v| v.norm()).fold(0.0, f64::max);
    assert!(vmax < 2.0 * 600.0, "speed {vmax} m/s: something exploded");
}

/// Johnson-Cook damage without the spall rule (σ_t = 1e12 Pa for OFHC copper, both bodies) at
/// 1000 m/s, with the failure strain cut to D1 (D2 = 0; ε_f = D1 (1 + D4 ln ε̇*)(1 + D5 T*),
/// ≈ 0.5 instead of OFHC's ≈ 5 at zero triaxiality): the particle fails by damage (README
/// "Hard cases": measured fragmented at 15.4 ns, 272 damage erosions), and the erosions book
/// their step's work as the kick does it ([`DAMAGE_ENERGY_ERROR`]). (With OFHC's own
/// constants the 1000 m/s particle does not fail by damage: its largest plastic strain, ≈ 3,
/// stays below the failure strain at the averaged pressure's triaxiality; before the damage
/// criteria read the averaged pressure, the odd–even tension next to the contact drove
/// σ* to ≈ 8 and failed it at 27 ns.)
#[test]
fn damage_erosions_without_spall_keep_the_energy_balance() {
    let (o, imp) = damaged_with(
        "johnson-cook",
        "1000",
        &[
            ("materials.cu.base", "Cu-OFHC"),
            ("materials.cu.brittle_tensile_strength", "1e12"),
            ("materials.cu.damage_d1", "0.54"),
            ("materials.cu.damage_d2", "0"),
            ("particle.material", "cu"),
            ("substrate.material", "cu"),
        ],
    );
    let sv = imp.solver();
    let by = |e: coldspray::sph::tlsph::Erosion| sv.erosions[e.index()];
    use coldspray::sph::tlsph::Erosion::{Damage, Spall};
    assert_eq!(by(Spall), 0, "erosions {:?}", sv.erosions);
    assert!(by(Damage) > 0, "erosions {:?}", sv.erosions);
    assert_eq!(o.outcome, Outcome::Fragmented);
}

/// Copper at 100, 300 and 500 m/s with Johnson-Cook damage and the default spall strength
/// σ_t = 2 (A + B) = 0.76 GPa: no particle fails. (Cold-spray copper bonds from its critical
/// velocity, ≈ 430–550 m/s, on: physics.md §5, Schmidt et al. 2006; a particle that spalled
/// at 100–500 m/s could never deposit intact. Before the damage criteria read the kernel-averaged pressure, the
/// odd–even pressure layers next to the plastic contact, ±3–4 GPa at 100 m/s, which exert no
/// force, spalled 60 particles at 100 m/s and fragmented the particle from 300 m/s on at this
/// resolution: `examples/tension_probe` shows both pressures.) Damage still accumulates.
#[test]
fn copper_below_1000_m_s_does_not_spall() {
    for v in ["100", "300", "500"] {
        let (o, imp) = damaged("johnson-cook", v);
        let sv = imp.solver();
        assert_eq!(o.eroded_particles, 0, "{v} m/s: erosions {:?}", sv.erosions);
        assert_ne!(o.outcome, Outcome::Fragmented, "{v} m/s");
        let d = sv.particles.effects.damage.as_ref().unwrap();
        assert!(d.iter().any(|&x| x > 0.0), "{v} m/s: no damage at all");
    }
}

/// Ductile damage (Johnson-Cook failure strain and Lemaitre) at 1000 m/s: particles fail (D = 1
/// somewhere; by spall at this speed, below) without hourglass blow-up: the energy
/// removed by hourglass control stays below 30 % of the impact energy (a blow-up shows as
/// hourglass work of the order of E0 or more; the undamaged 1000 m/s impact's hourglass
/// control holds 24.5 % of E0 at its peak, `coldspray impact --set particle.velocity=1000
/// --set numerics.resolution=8`, and the damaged runs measured 24.5 % (Johnson-Cook) and
/// 11.9 % (Lemaitre): the bound was 10 % while the odd–even tension next to the contact
/// spalled the particle within ≈ 8 ns, before the hourglass work had grown). Particle speeds stay below 2 × the
/// impact speed. The outcome is decided (at resolution 8 with the default spall strength
/// σ_t = 2 (A + B): Johnson-Cook fragmented at 21.2 ns, 172 spall and 4 cascade erosions;
/// Lemaitre rebounded at 70.1 ns with 72 spall and 8 cascade erosions: README, hard cases).
#[test]
fn ductile_damage_at_1000_m_s() {
    for model in ["johnson-cook", "lemaitre"] {
        let (o, imp) = damaged(model, "1000");
        let sv = imp.solver();
        let d = sv.particles.effects.damage.as_ref().unwrap();
        assert!(d.iter().any(|&x| x >= 1.0), "{model}: no particle failed");
        // Here the failures are spall (hydrostatic tension beyond σ_t, README "Hard cases")
        // and the cascades it causes; spall sets D = 1 whatever the model. The damage law
        // itself is what accumulates in the particles that have not failed (the Lemaitre law
        // has a damage threshold). Its failure strain is checked against Johnson & Cook's
        // formula in tests/tlsph.rs.
        let spall = sv.erosions[coldspray::sph::tlsph::Erosion::Spall.index()];
        assert!(spall > 0, "{model}: erosions {:?}", sv.erosions);
        if model == "johnson-cook" {
            let growing = d.iter().filter(|&&x| x > 0.0 && x < 1.0).count();
            assert!(growing > 0, "{model}: no particle accumulates damage");
        }
        let hg = sv.ledger.hourglass_dissipated / sv.ledger.initial;
        assert!(hg.abs() <= 0.30, "{model}: hourglass share {hg}");
        let vmax = sv.particles.v.iter().map(|v| v.norm()).fold(0.0, f64::max);
        assert!(vmax < 2.0 * 1000.0, "{model}: speed {vmax} m/s");
        assert!(o.plastic_work > 0.0);
    }
}

/// The absorbing block's dashpots are in the step limit: an elastic 100 m/s impact at Courant
/// numbers 0.7 and 0.9 (the scene allows up to 1) keeps its energy balance (an explicit
/// damper c on a mass m is unstable beyond c Δt/m = 2; when the corner dashpot was lumped as
/// 3 ρ c_p A and the step held the wave speed alone, a Courant number above ≈ 0.6 passed that:
/// "energy balance lost" at 18 ns) and rebounds as at 0.45 (within 0.2 %, the time
/// discretisation's share; measured 76.350 / 76.331 / 76.273 m/s at 0.45 / 0.7 / 0.9 with the
/// Hugoniot cold curve, 76.439 / 76.381 / 76.398 before it).
#[test]
fn absorbing_block_is_stable_at_a_large_courant_number() {
    let run = |cfl: &str| {
        hard(&[
            ("numerics.resolution", "6"),
            ("effects.plasticity", "false"),
            ("particle.velocity", "100"),
            ("numerics.cfl", cfl),
        ])
    };
    let base = run("0.45");
    for cfl in ["0.7", "0.9"] {
        let o = run(cfl);
        assert!(
            o.energy_error < 1e-3,
            "CFL {cfl}: energy error {}",
            o.energy_error
        );
        let rel = (o.rebound_velocity / base.rebound_velocity - 1.0).abs();
        assert!(
            rel < 2e-3,
            "CFL {cfl}: {} against {} m/s",
            o.rebound_velocity,
            base.rebound_velocity
        );
    }
}

/// Output files are written atomically (issue 6): a writer that fails midway leaves neither the
/// final name nor the temporary file, and an existing file under the final name is unchanged;
/// a writer that succeeds produces the complete content under the final name only.
#[test]
fn output_files_are_written_atomically() {
    use std::io::Write;
    let dir = std::env::temp_dir().join(format!("coldspray-atomic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("out.csv");
    let _ = std::fs::remove_file(&path);
    // a file of the user's under the old temporary name is not touched
    let users = dir.join("out.csv.partial");
    std::fs::write(&users, b"mine\n").unwrap();
    let leftovers = || -> Vec<String> {
        std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n != "out.csv" && n != "out.csv.partial")
            .collect()
    };
    let fail = |w: &mut dyn Write| -> std::io::Result<()> {
        w.write_all(b"a,b\n1,2\n")?;
        Err(std::io::Error::other("interrupted"))
    };
    assert!(coldspray::vtk::write_atomic_with(&path, fail).is_err());
    assert!(!path.exists(), "a truncated file under the final name");
    assert!(leftovers().is_empty(), "left behind: {:?}", leftovers());
    coldspray::vtk::write_atomic_with(&path, |w| w.write_all(b"old\n")).unwrap();
    assert!(coldspray::vtk::write_atomic_with(&path, fail).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old\n");
    assert!(leftovers().is_empty(), "left behind: {:?}", leftovers());
    let big: Vec<u8> = (0..200_000u32).flat_map(|i| i.to_le_bytes()).collect();
    coldspray::vtk::write_atomic(&path, &big).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), big);
    assert!(leftovers().is_empty(), "left behind: {:?}", leftovers());
    assert_eq!(std::fs::read(&users).unwrap(), b"mine\n");
    std::fs::remove_dir_all(&dir).unwrap();
}
