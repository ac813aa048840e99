//! Pinball contact between two SPH bodies (physics.md §3).

use coldspray::scene::Scene;
use coldspray::solver::Solver;
use nalgebra::Vector3;

/// Two identical elastic Cu spheres (d = 20 µm, resolution 8) hit head-on at ±100 m/s. With
/// Lagrange multipliers (issue 3): total momentum stays zero to 1e-10 of Σ m|v| (the pair
/// impulses are equal and opposite), the motion stays mirror-symmetric about z = 0 (to 1e-9 d,
/// round-off of differently ordered sums), the worst pinball interpenetration is below 1 % of
/// the pinball radius, and the energy ledger closes to 2 %.
#[test]
fn two_elastic_spheres_head_on() {
    two_spheres_head_on(coldspray::scene::ContactMethod::Lagrange);
}

/// The same with penalty contact: its pair forces are equal and opposite too, so momentum
/// stays zero to 1e-10 of Σ m|v| and the motion mirror-symmetric, and the energy closes to
/// the same 2 %; the overlap is the penalty's own (F = k δ at the default factor 1: measured
/// 1.25 pinball radii here; README "Lagrange multipliers vs penalty": 86 % of a radius at
/// 500 m/s), bounded by 1.5 radii (a regression bound, no reference: the pinballs must not
/// pass through each other).
#[test]
fn two_elastic_spheres_head_on_with_penalty_contact() {
    two_spheres_head_on(coldspray::scene::ContactMethod::Penalty);
}

fn two_spheres_head_on(method: coldspray::scene::ContactMethod) {
    let mut s = Scene::default_scene();
    s.contact.method = method;
    s.numerics.resolution = 8;
    s.particle.velocity = 100.0;
    s.effects.plasticity = false;
    s.effects.thermal = false;
    s.effects.adhesion = false;
    let mut sol = Solver::head_on(&s).unwrap();
    let n = sol.len();
    let np = sol.n_projectile;
    assert_eq!(n, 2 * np);
    let scale: f64 = (0..n)
        .map(|i| sol.particles.mass[i] * sol.particles.v[i].norm())
        .sum();
    let mut touched = false;
    while sol.time < 80e-9 {
        sol.advance().unwrap();
        touched |= sol.contact.active > 0;
    }
    assert!(touched, "the spheres never met");
    let p = sol.particles.momentum();
    assert!(
        p.norm() < 1e-10 * scale,
        "momentum {p:?} of scale {scale:e}"
    );
    let d = s.particle.diameter;
    let mut asym: f64 = 0.0;
    for i in 0..np {
        let a = sol.particles.x[i];
        let b = sol.particles.x[np + i];
        asym = asym.max((Vector3::new(a.x, a.y, -a.z) - b).norm());
    }
    assert!(asym < 1e-9 * d, "mirror asymmetry {asym:e} m");
    let pinball = 0.5 * d / 8.0;
    let bound = match method {
        coldspray::scene::ContactMethod::Lagrange => 0.01,
        coldspray::scene::ContactMethod::Penalty => 1.5,
    };
    assert!(
        sol.contact.max_penetration < bound * pinball,
        "penetration {:e} m",
        sol.contact.max_penetration
    );
    assert!(
        sol.ledger.error() < 0.02,
        "energy error {}",
        sol.ledger.error()
    );
    // They separate again: the upper sphere moves up.
    let vz: f64 = (0..np).map(|i| sol.particles.v[i].z).sum::<f64>() / np as f64;
    assert!(vz > 50.0, "upper sphere's mean velocity {vz} m/s");
}

/// Hertz on the elastic SPH half-space (physics.md §5, combined E* of Cu on Cu): a 20 µm
/// elastic Cu sphere at 100 m/s; Hertz t_c = 88.9 ns · v^(−1/5), F_max = 1.55 mN · v^(6/5).
/// Tolerance 15 % on both (the for the half-space); measured 0.89 of Hertz at resolution
/// 10 and 0.93 at 14, peak force 1.08 / 1.03 (the pairs' force magnitudes, lateral components
/// included: `Outputs::max_contact_force`). No restitution is asserted: the finite block keeps
/// the elastic waves the impact radiates (Hunter 1957 puts ≈ 11 % of the energy into them at
/// v/c = 0.026) and gives part back late; measured e = 0.85.
#[test]
fn hertz_on_elastic_sph_half_space() {
    let mut s = Scene::from_path(std::path::Path::new("examples/hertz.toml")).unwrap();
    s.substrate.kind = coldspray::scene::SubstrateKind::Sph;
    s.substrate.material = "Cu-OFHC".into();
    s.numerics.resolution = 10;
    s.numerics.hourglass = 1.0;
    s.particle.velocity = 100.0;
    let o = coldspray::Impact::new(&s).unwrap().run().unwrap();
    let tc = 88.9e-9 * f64::powf(100.0, -0.2);
    assert_eq!(o.outcome, coldspray::Outcome::Rebounded);
    assert!(
        (o.contact_time / tc - 1.0).abs() < 0.15,
        "t_c {} vs Hertz {tc}",
        o.contact_time
    );
    let fmax = 1.55e-3 * f64::powf(100.0, 1.2);
    assert!(
        (o.max_contact_force / fmax - 1.0).abs() < 0.15,
        "F_max {} vs Hertz {fmax}",
        o.max_contact_force
    );
    assert!(o.energy_error < 0.02);
}

/// Flat on flat: a cylinder's end face lands on the SPH substrate's top face, its lattice
/// shifted by half a spacing in x and y against the block's, so that each face node sits
/// above four of the other face's and is pressed by up to four rows at once: a coupled system
/// with many rows per node, the setting of the EUROPLEXUS pathologies (physics.md §3). (With
/// the two lattices aligned, as the scene builds them, every row joins a node to the one
/// straight below it and the system is diagonal: a read-only review measured 0 dependent
/// steps and a worst λ_min/λ_max of 0.48 there.) Asserted: up to four active rows per
/// projectile node, the solve never fails, and the pinball interpenetration stays below 1 %
/// of the pinball radius over the whole contact, with no growth in its second half (no
/// progressive penetration). Measured: 208 active rows at most, 4 on one node, the worst
/// penetration 1.0e-9 m (0.08 % of the pinball radius).
#[test]
fn flat_end_face_on_substrate() {
    let mut s = Scene::default_scene();
    s.particle.shape = coldspray::scene::Shape::Cylinder;
    s.particle.length = Some(20e-6);
    s.particle.velocity = 300.0;
    s.numerics.resolution = 8;
    s.effects.adhesion = false;
    s.numerics.end_time = 60e-9;
    let mut sol = Solver::new(&s).unwrap();
    // a rigid shift of the projectile (current and reference positions alike: its kernel
    // data and deformation gradient are unchanged), half a spacing in x and y
    let dx = sol.particles.spacing;
    let shift = Vector3::new(0.5 * dx, 0.5 * dx, 0.0);
    for i in 0..sol.n_projectile {
        sol.particles.x[i] += shift;
        sol.particles.x0[i] += shift;
    }
    let pinball = 0.5 * s.particle.diameter / 8.0;
    let mut max_active = 0;
    let mut most_rows_on_a_node = 0;
    let mut half = 0.0;
    while sol.time < s.numerics.end_time {
        sol.advance().unwrap();
        max_active = max_active.max(sol.contact.active);
        let mut per_node = std::collections::HashMap::<u32, usize>::new();
        for (row, impulse) in sol.contact_rows() {
            if impulse > 0.0 {
                *per_node.entry(row.a).or_default() += 1;
            }
        }
        most_rows_on_a_node =
            most_rows_on_a_node.max(per_node.values().copied().max().unwrap_or(0));
        if sol.time < 0.5 * s.numerics.end_time {
            half = sol.contact.max_penetration;
        }
    }
    assert!(max_active >= 30, "contact rows active at most {max_active}");
    assert!(
        most_rows_on_a_node >= 4,
        "at most {most_rows_on_a_node} active rows on one projectile node: the faces are not staggered"
    );
    assert!(
        sol.contact.max_penetration < 0.01 * pinball,
        "penetration {:e}",
        sol.contact.max_penetration
    );
    // no growth in the second half of the run beyond the first half's worst (+ 25 %: a
    // margin on the measured worst; a floor of 1e-3 pinball radii stood here before, above
    // the measured 1.0e-9 m, so that no growth could fail it)
    assert!(half > 0.0, "no penetration in the first half");
    assert!(
        sol.contact.max_penetration <= 1.25 * half,
        "penetration grew: {half:e} → {:e}",
        sol.contact.max_penetration
    );
}

/// Absorbing (Lysmer-Kuhlemeyer dashpot) faces make the default 2d × 2d × 1d block behave like
/// a larger one: growing it to 3d × 3d × 1.5d keeps the outcome and changes the rebound velocity
/// by less than 10 % (measured 24.1 → 23.2 m/s at resolution 8, adhesion off).
#[test]
fn outcome_independent_of_block_size() {
    let run = |w: f64, depth: f64| {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 8;
        s.effects.adhesion = false;
        s.substrate.width = Some(w);
        s.substrate.depth = Some(depth);
        coldspray::Impact::new(&s).unwrap().run().unwrap()
    };
    let small = run(40e-6, 20e-6);
    let large = run(60e-6, 30e-6);
    assert_eq!(small.outcome, large.outcome);
    for o in [&small, &large] {
        assert!(o.energy_error < 0.02, "energy error {}", o.energy_error);
    }
    let rel = (small.rebound_velocity / large.rebound_velocity - 1.0).abs();
    assert!(
        rel < 0.10,
        "{} vs {} m/s",
        small.rebound_velocity,
        large.rebound_velocity
    );
}

/// The projectile's normal momentum Σ m v_z (kg·m/s).
fn projectile_pz(imp: &coldspray::Impact) -> f64 {
    let sv = imp.solver();
    let p = &sv.particles;
    (0..sv.n_projectile)
        .map(|i| p.mass[i] * p.v[i].z)
        .sum::<f64>()
}

/// The projectile touches nothing but the substrate, so its momentum changes only by the
/// multiplier contact impulses (Newton's third law at the interface; internal, hourglass and
/// viscous pair forces cancel within the body): P_z(end) − P_z(0) = `impulse_out` −
/// `impulse_in` (`ContactStats`). Default scene, adhesion off, resolution 8, the three pinball
/// rules. Tolerance 1e-9 of the initial momentum (round-off of the sums over ~10⁵ steps × rows).
///
/// The same runs check the sign of the contact's work (`Outputs::contact_work`), which a
/// frictionless contact of fixed-size pinballs would keep at its lattice-scale impact loss
/// (≤ 0: each arriving surface node's approach speed is stopped). Area radii grow as the
/// particle's face spreads, and the closed rows push the bodies apart by that growth: positive
/// work. Volume radii barely change (J ≈ 1 in plastic flow): the impact loss, negative.
/// Ellipsoid extents across the flattening surface layer shrink: negative. Each at least 1 %
/// of the initial kinetic energy, so the sign is not round-off (measured +8.1 / −3.8 / −12.3
/// %, against a rebound energy of 0.2 %: the gauge docs/accuracy.md, "The rebound velocity's
/// energy budget", cites).
#[test]
fn projectile_momentum_changes_by_the_contact_impulse() {
    use coldspray::scene::PinballRadius;
    for mode in [
        PinballRadius::Volume,
        PinballRadius::Area,
        PinballRadius::Ellipsoid,
    ] {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 8;
        s.effects.adhesion = false;
        s.contact.pinball_radius = mode;
        let mut imp = coldspray::Impact::new(&s).unwrap();
        let p0 = projectile_pz(&imp);
        let o = imp.run().unwrap();
        assert_eq!(o.outcome.as_str(), "rebounded", "{mode:?}");
        let c = &imp.solver().contact;
        let dp = projectile_pz(&imp) - p0;
        assert!(
            c.impulse_out > 0.0 && c.impulse_in >= 0.0,
            "{mode:?}: {c:?}"
        );
        let err = (dp - (c.impulse_out - c.impulse_in)).abs() / p0.abs();
        assert!(
            err < 1e-9,
            "{mode:?}: ΔP = {dp:e} N·s, impulses {:e} − {:e} N·s (error {err:e})",
            c.impulse_out,
            c.impulse_in
        );
        assert_eq!(o.contact_work, imp.solver().ledger.contact_work);
        let share = o.contact_work / o.initial_kinetic_energy;
        let expected = if mode == PinballRadius::Area {
            1.0
        } else {
            -1.0
        };
        assert!(
            share * expected > 0.01,
            "{mode:?}: contact work {:e} J = {share:.3e} of the initial kinetic energy",
            o.contact_work
        );
    }
}

/// Dugdale links inside the multiplier solve (`adhesion.integration = "implicit"`, the
/// default) give the same impact whatever the step: the default scene with adhesion at
/// resolution 8, Courant numbers 0.15 and 0.9 (6× the step), rebounds at speeds within 3 %
/// and dissipates adhesion energies within 2 % (measured 17.23 / 16.96 m/s, 1.5 %; 9.74 / 9.87
/// nJ, 1.3 %; 17.30 m/s and 9.75 nJ at 0.45; since the links book the work of every pull on
/// the full-step motion, catches included: 15.75 / 15.63 m/s and 9.82 / 9.88 nJ before, when a
/// catch cost the link nothing). Booked on the post-kick speed instead (the trapezoid of
/// the step's two speeds), a pull that only cancels what the step's forces added would be
/// charged too, ½ (F Δt)²/m* a step: first order in the step (17.44 / 18.37 m/s, 5.3 %).
/// The explicit links (forces of the next force
/// pass) moved by 6.9 % and 3.4 % (20.81 / 22.24 m/s, 8.67 / 8.37 nJ), which at resolution 16
/// moved the critical diameter from 26.8–27.6 to 21.3–21.9 µm. The projectile, touched only
/// by the rows, changes momentum by exactly their impulses, pulls included
/// (`impulse_out − impulse_in + impulse_pull`, 1e-9 of the initial momentum).
#[test]
fn implicit_adhesion_does_not_depend_on_the_step() {
    let run = |cfl: f64| {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 8;
        s.numerics.cfl = cfl;
        let mut imp = coldspray::Impact::new(&s).unwrap();
        let p0 = projectile_pz(&imp);
        let o = imp.run().unwrap();
        let c = &imp.solver().contact;
        assert!(c.impulse_pull < 0.0, "CFL {cfl}: no pull booked: {c:?}");
        let dp = projectile_pz(&imp) - p0;
        let err = (dp - (c.impulse_out - c.impulse_in + c.impulse_pull)).abs() / p0.abs();
        assert!(err < 1e-9, "CFL {cfl}: momentum error {err:e}");
        assert_eq!(o.outcome.as_str(), "rebounded", "CFL {cfl}");
        // the reported adhesion energy is what the links themselves hold as dissipated (the
        // ledger books each step's catches and pulls apart from the links' own sums), and a
        // rebounded particle has no link left
        let links = imp.solver().adhesion_links().expect("adhesion on");
        let held = links.total_dissipated();
        assert!(
            (o.adhesion_energy - held).abs() <= 1e-12 * held && held > 0.0,
            "CFL {cfl}: reported {:e} J, the links hold {held:e} J",
            o.adhesion_energy
        );
        assert_eq!(links.alive(), 0, "CFL {cfl}: rebounded with links alive");
        assert!(
            o.energy_error < 0.02,
            "CFL {cfl}: energy error {}",
            o.energy_error
        );
        o
    };
    let (small, large) = (run(0.15), run(0.9));
    let dv = (large.rebound_velocity / small.rebound_velocity - 1.0).abs();
    let de = (large.adhesion_energy / small.adhesion_energy - 1.0).abs();
    assert!(
        dv < 0.03 && de < 0.02,
        "rebound {} / {} m/s, adhesion {:e} / {:e} J",
        small.rebound_velocity,
        large.rebound_velocity,
        small.adhesion_energy,
        large.adhesion_energy
    );
}

/// `Impact::is_finished`: a master stepping until it holds stops at `end_time` even though
/// the solver's last internal step ends short of it (the next one would pass it), and the run
/// is then exactly the one `Impact::run` gives (same steps, same time). Resolution 6, end time
/// 7 ns (undecided), communication step 1 ns.
#[test]
fn stepping_until_finished_stops_at_end_time() {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 6;
    s.numerics.end_time = 7e-9;
    let mut imp = coldspray::Impact::new(&s).unwrap();
    let mut calls = 0;
    while !imp.is_finished() {
        imp.step(1e-9).unwrap();
        calls += 1;
        assert!(
            calls <= 8,
            "still not finished after {calls} communication steps"
        );
    }
    let sv = imp.solver();
    assert!(sv.time <= 7e-9 * (1.0 + 1e-12) && sv.time + sv.dt > 7e-9);
    assert!(!imp.is_decided());
    let o = coldspray::Impact::new(&s).unwrap().run().unwrap();
    assert_eq!((o.steps, o.time), (sv.steps, sv.time));
}

/// `contact.pinball_radius = "auto"` (the default) is "area" on an SPH substrate and "volume"
/// against a rigid one: after 15 ns at resolution 6 every pinball radius equals, bit for bit,
/// the explicit rule's, and differs from the other rule's.
#[test]
fn auto_pinball_radius_is_area_on_sph_and_volume_on_rigid() {
    use coldspray::scene::{PinballRadius, SubstrateKind};
    assert_eq!(
        Scene::default_scene().contact.pinball_radius,
        PinballRadius::Auto
    );
    for (kind, same, other) in [
        (
            SubstrateKind::Sph,
            PinballRadius::Area,
            PinballRadius::Volume,
        ),
        (
            SubstrateKind::Rigid,
            PinballRadius::Volume,
            PinballRadius::Area,
        ),
    ] {
        let run = |mode: PinballRadius| {
            let mut s = Scene::default_scene();
            s.numerics.resolution = 6;
            s.numerics.end_time = 15e-9;
            s.substrate.kind = kind;
            s.contact.pinball_radius = mode;
            let mut imp = coldspray::Impact::new(&s).unwrap();
            imp.run().unwrap();
            imp.solver().radii.clone()
        };
        let auto = run(PinballRadius::Auto);
        assert_eq!(auto, run(same), "{kind:?}");
        assert_ne!(
            auto,
            run(other),
            "{kind:?}: the two rules differ (the test can fail)"
        );
    }
}

/// What holds a part of the projectile (`Solver::hold_on`, `link_capacity_on`: how the outcome
/// is decided for the largest fragment once the projectile has fragmented): over the whole
/// projectile it is what the solver reports for it, over no node nothing, and the links and
/// the capacity of two halves (x > 0 and x ≤ 0; a link has one projectile node) add up to the
/// whole. Default scene at resolution 6, 30 ns in (in contact, links formed).
#[test]
fn what_holds_a_fragment_is_its_share_of_the_contact() {
    let mut s = Scene::default_scene();
    s.numerics.resolution = 6;
    let mut imp = coldspray::Impact::new(&s).unwrap();
    imp.step(30e-9).unwrap();
    let sol = imp.solver();
    let (n, np) = (sol.len(), sol.n_projectile);
    let mask = |f: &dyn Fn(usize) -> bool| (0..n).map(|i| i < np && f(i)).collect::<Vec<_>>();
    let all = mask(&|_| true);
    let (active, gap, pushed, alive) = sol.hold_on(&all);
    assert!(active > 0 && alive > 0, "in contact and linked at 30 ns");
    assert_eq!(
        (active, gap, alive),
        (sol.contact.active, sol.min_gap(), sol.alive_links())
    );
    assert_eq!(pushed, sol.contact_rows().any(|(_, p)| p > 0.0));
    let whole = sol.link_capacity();
    assert!(whole > 0.0);
    assert!((sol.link_capacity_on(&all) - whole).abs() <= 1e-12 * whole);
    let none = mask(&|_| false);
    assert_eq!(sol.hold_on(&none), (0, f64::INFINITY, false, 0));
    assert_eq!(sol.link_capacity_on(&none), 0.0);
    let p = &sol.particles;
    let (right, left) = (mask(&|i| p.x[i].x > 0.0), mask(&|i| p.x[i].x <= 0.0));
    let (r, l) = (sol.hold_on(&right), sol.hold_on(&left));
    assert_eq!(r.3 + l.3, alive);
    assert!(r.3 > 0 && l.3 > 0, "both halves linked: {r:?} {l:?}");
    assert_eq!(r.1.min(l.1), gap);
    let halves = sol.link_capacity_on(&right) + sol.link_capacity_on(&left);
    assert!((halves - whole).abs() <= 1e-12 * whole);
}
