//! The stepping component: `Impact::new(scene)` → `step(dt)` → `outputs()`.
//!
//! This is what the CLI, the C ABI and the FMU all drive.
//!
//! Time semantics: the solver integrates on its own CFL time-step grid, independent of how the
//! caller slices time. `step(h)` advances the component's communication time by exactly `h` and
//! performs every internal step that ends at or before that time; the outputs are those of the
//! latest internal step (held once the outcome is decided). Results are therefore bit-identical
//! whatever the communication step, and identical to [`Impact::run`].
//!
//! Outcome criteria (decided as early as they are certain, then the solver stops):
//! - **rebounded**: after contact, the projectile's centre of mass moves away from the substrate
//!   (v_z > 0), no adhesion link is left, and either no pinball pair is within 0.1 dx of
//!   touching or it has flown free (no active contact row, no contact force) for the hold time
//!   below. `rebound_velocity` is then the centre-of-mass velocity normal to the substrate.
//! - **stuck**: after the compression phase ended (centre-of-mass v_z ≥ 0 once), the projectile is
//!   still touching or linked, and its centre-of-mass normal speed has stayed below 1 % of the
//!   impact speed for a hold time of `numerics.stuck_hold` (default 6) acoustic transits d/c_L,
//!   and something holds it at the decision (an active contact row, a contact force or an
//!   adhesion link: a projectile moving away with none of them is in free flight and leaves),
//!   and, if it is moving away, its links can still dissipate its centre-of-mass kinetic
//!   energy (½ M v_z² ≤ Σ (G_adh·S − dissipated) over the unbroken links: only the links pull
//!   it back, so one with more is leaving);
//!   with `numerics.stuck_drift` > 0 its mean normal speed over that hold must also stay below
//!   that fraction of the impact speed (a particle creeping away is not held).
//! - **fragmented** (damage on): after contact, the projectile's largest intact fragment holds
//!   less than half of its mass (the rest failed by damage, was eroded or broke into smaller
//!   fragments). Damage never heals, so this is certain the moment it holds.
//! - **undecided**: `numerics.end_time` reached first.

use crate::outcome::Outcome;
use crate::scene::Scene;
use crate::solver::Solver;
use crate::sph::V3;
use crate::Error;
use serde::{Deserialize, Serialize};

/// The projectile counts as fragmented once its largest intact fragment holds less than this
/// share of its mass.
pub const FRAGMENTED_MASS_FRACTION: f64 = 0.5;

/// What an impact reports (SI units). The same fields appear in `coldspray impact --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outputs {
    /// "stuck", "rebounded", "fragmented" or "undecided".
    pub outcome: Outcome,
    /// Projectile centre-of-mass velocity normal to the substrate after separation, m/s,
    /// positive away from the substrate (0 while not rebounded).
    pub rebound_velocity: f64,
    /// Coefficient of restitution rebound_velocity / impact velocity (dimensionless).
    pub restitution: f64,
    /// Energy dissipated by the adhesion links, J.
    pub adhesion_energy: f64,
    /// Plastic work, J.
    pub plastic_work: f64,
    /// Kinetic energy at the start, J.
    pub initial_kinetic_energy: f64,
    /// |E_now − E_initial| / E_initial of the energy ledger (dimensionless).
    pub energy_error: f64,
    /// Highest particle temperature reached, K.
    pub max_temperature: f64,
    /// Highest equivalent plastic strain (dimensionless).
    pub max_plastic_strain: f64,
    /// Time from first to last contact, s.
    pub contact_time: f64,
    /// Largest contact force, N: the sum of the contact pairs' force magnitudes (multiplier
    /// impulses over the step, or penalty forces), averaged over the last
    /// [`crate::solver::FORCE_WINDOW`] steps. Against a rigid flat it is the normal force; on
    /// an SPH substrate the pairs' lateral components count too, so it exceeds the net normal
    /// force.
    pub max_contact_force: f64,
    /// Largest pinball interpenetration, m.
    pub max_penetration: f64,
    /// Final projectile length along the impact axis, m.
    pub final_length: f64,
    /// Diameter of the projectile's impact face, m.
    pub face_diameter: f64,
    /// Simulated time, s.
    pub time: f64,
    /// Time steps taken.
    pub steps: u64,
    /// Number of SPH particles.
    pub particles: usize,
    /// Mean number of reference neighbours per particle.
    pub neighbors_per_particle: f64,
    /// Wall-clock time spent stepping, s.
    pub wall_time: f64,
    /// Fragments of the projectile: connected components of ≥ 2 particles of its intact bond
    /// graph (pairs not detached by erosion). 1 while the particle is whole; 0 once nothing
    /// bonded is left. With damage, failed (D = 1) particles are eroded.
    #[serde(default)]
    pub fragments: usize,
    /// Free projectile particles: eroded (failed by damage or over-distorted) or left with no
    /// intact bond. They move on as point masses and no longer touch anything.
    #[serde(default)]
    pub eroded_particles: usize,
    /// Mass of the largest fragment, kg (the whole particle's mass while it is intact; the
    /// fragment masses plus the free particles' masses add up to the particle's mass). Once the
    /// particle has lost bonds, the outcome is decided on this fragment (its centre-of-mass
    /// velocity and its contact): **stuck** if it stays in contact or linked, **rebounded** if
    /// it leaves the substrate, **fragmented** as soon as it holds less than half the mass.
    #[serde(default)]
    pub largest_fragment_mass: f64,
    /// Mass added by selective mass scaling (`numerics.mass_scaling`), kg (0 when off).
    #[serde(default)]
    pub added_mass: f64,
    /// Times the reference configuration moved to the current one (`numerics.reference_update`;
    /// 0 when off).
    #[serde(default)]
    pub reference_updates: u32,
    /// Energy held by the hourglass control at the end, J: its net work −∫ P_hg dt (stored in
    /// the stiffness form's springs, dissipated by the viscous form).
    #[serde(default)]
    pub hourglass_energy: f64,
    /// Largest value `hourglass_energy` reached during the run, J. Peak minus final is what
    /// the hourglass springs gave back on unloading: when that is not small next to the
    /// rebound energy ½ m v², the rebound velocity carries the hourglass control's numerical
    /// uncertainty (docs/accuracy.md, "The rebound velocity's energy budget").
    #[serde(default)]
    pub hourglass_energy_peak: f64,
    /// Net work of the multiplier contact's impulses on the nodes over the run, J (with
    /// implicit adhesion the links' pulls included; 0 with penalty contact, whose forces the
    /// balance counts with the other forces); the energy balance books it as external work.
    /// A frictionless contact between pinballs of fixed size that closes without bouncing does
    /// none; what it does comes mostly from the pinballs' sizes changing under a closed contact
    /// (the radius's breathing, an ellipsoid's turning). Next to the rebound energy ½ m v² it
    /// is, like the hourglass energy given back, a gauge of the rebound velocity's numerical
    /// uncertainty (docs/accuracy.md, "The rebound velocity's energy budget").
    #[serde(default)]
    pub contact_work: f64,
}

impl Outputs {
    /// Energy the hourglass control gave back after its peak (peak − final), J.
    pub fn hourglass_given_back(&self) -> f64 {
        self.hourglass_energy_peak - self.hourglass_energy
    }

    /// The rebound energy ½ m v² = E0 e², J, for a rebound (None otherwise).
    pub fn rebound_energy(&self) -> Option<f64> {
        let e_reb = self.initial_kinetic_energy * self.restitution.powi(2);
        (self.outcome == Outcome::Rebounded && e_reb > 0.0).then_some(e_reb)
    }

    /// [`Self::contact_work`] over [`Self::rebound_energy`] (dimensionless), for a rebound.
    pub fn contact_work_over_rebound(&self) -> Option<f64> {
        self.rebound_energy().map(|e| self.contact_work / e)
    }

    /// [`Self::hourglass_given_back`] over the rebound energy ½ m v² = E0 e² (dimensionless),
    /// for a rebound; well above 1, the rebound velocity is set by numerical energy.
    pub fn hourglass_back_over_rebound(&self) -> Option<f64> {
        self.rebound_energy()
            .map(|e| self.hourglass_given_back() / e)
    }
}

/// Progress of the sticking decision.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct Decision {
    outcome: Option<Outcome>,
    touched: bool,
    /// Time the compression phase ended (centre-of-mass v_z ≥ 0 after contact), s.
    compression_end: Option<f64>,
    /// Start of the current interval with |v_z| below the hold tolerance, s.
    calm_since: Option<f64>,
    /// Centre-of-mass height at `calm_since`, m (for the drift test).
    #[serde(default)]
    calm_z: f64,
    rebound_velocity: f64,
    /// Particles of the projectile's largest fragment once it has fragmented (empty: the
    /// whole projectile, as long as nothing was eroded).
    #[serde(default)]
    main_body: Vec<u32>,
    /// Erosion count at which `main_body` was computed.
    #[serde(default)]
    eroded_seen: usize,
    /// Share of the projectile mass in `main_body` (None: nothing eroded yet).
    #[serde(default)]
    main_share: Option<f64>,
    /// Start of the current free flight (moving away, no active row, no contact force, no
    /// link), s.
    #[serde(default)]
    free_since: Option<f64>,
}

/// One impact simulation, steppable by physical time.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Impact {
    scene: Scene,
    solver: Solver,
    decision: Decision,
    /// Communication time, s (≥ the solver's time).
    comm_time: f64,
    wall_time: f64,
    /// Hold time of the stuck criterion, s.
    hold_time: f64,
}

/// Runs one impact per item in parallel (rayon), `run` giving each item's outputs, and
/// `done(index, result)` once per item as its result is final (for progress and for outputs
/// written as the items finish); results in item order. An item refused for memory
/// ([`Error::TooLarge`]: impacts built at the same time count each other's claims,
/// [`crate::scene::MemoryLedger`]) runs again alone afterwards, so that what an item gives
/// does not depend on the threads or on which impacts met.
pub fn run_parallel<T: Sync>(
    items: &[T],
    run: impl Fn(&T) -> Result<Outputs, Error> + Sync,
    done: &(dyn Fn(usize, &Result<Outputs, Error>) + Sync),
) -> Vec<Result<Outputs, Error>> {
    use rayon::prelude::*;
    let retried = |r: &Result<Outputs, Error>| matches!(r, Err(Error::TooLarge(_)));
    let mut results: Vec<Result<Outputs, Error>> = items
        .par_iter()
        .enumerate()
        .map(|(k, item)| {
            let r = run(item);
            if !retried(&r) {
                done(k, &r);
            }
            r
        })
        .collect();
    for (k, (item, r)) in items.iter().zip(results.iter_mut()).enumerate() {
        if retried(r) {
            *r = run(item);
            done(k, r);
        }
    }
    results
}

impl Impact {
    /// Builds the bodies of `scene` (validated first).
    pub fn new(scene: &Scene) -> Result<Impact, Error> {
        scene.validate()?;
        // claimed until the bodies stand: impacts built beside this one count it
        let claim = crate::scene::BUILDS.claim(scene, crate::scene::available_memory())?;
        let solver = Solver::new(scene)?;
        drop(claim);
        let hold_time =
            scene.numerics.stuck_hold * scene.particle.diameter / solver.bodies[0].wave_speed;
        Ok(Impact {
            scene: scene.clone(),
            solver,
            decision: Decision::default(),
            comm_time: 0.0,
            wall_time: 0.0,
            hold_time,
        })
    }

    /// The scene this impact was built from.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The solver state (particles, ledger), read-only.
    pub fn solver(&self) -> &Solver {
        &self.solver
    }

    /// Advances the communication time by exactly `dt` seconds, running every internal step that
    /// ends at or before it. Once the outcome is decided, time advances and the outputs hold.
    /// `dt` must be finite and > 0 s, and the new time finite ([`Error::InvalidArgument`]
    /// otherwise, nothing changed). When an internal step fails, the communication time stops
    /// at the solver's time (where the failure happened), not at the requested end.
    pub fn step(&mut self, dt: f64) -> Result<(), Error> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(Error::InvalidArgument {
                name: "dt".into(),
                reason: format!("must be finite and > 0 s, got {dt}"),
            });
        }
        let target = self.comm_time + dt;
        if !target.is_finite() {
            // refused before anything moves: the impact stays as it was
            return Err(Error::InvalidArgument {
                name: "dt".into(),
                reason: format!(
                    "the communication time {} s + dt {dt} s is not finite (beyond the largest f64)",
                    self.comm_time
                ),
            });
        }
        let t0 = std::time::Instant::now();
        let mut result = Ok(());
        while self.next_step_by(target) {
            // each step on a pool worker, one at a time (`solver::stepping`)
            if let Err(e) = crate::solver::stepping(|| self.advance()) {
                result = Err(e);
                break;
            }
        }
        // a failed step ends the interval where the solver stopped, not at the target: the
        // time says how far the state is valid
        self.comm_time = match result {
            Ok(()) => target,
            Err(_) => self.comm_time.max(self.solver.time),
        };
        self.wall_time += t0.elapsed().as_secs_f64();
        result
    }

    /// Whether the next internal step is taken by a [`Impact::step`] to the communication
    /// time `target` (s): undecided, before `numerics.end_time`, and ending by `target`.
    fn next_step_by(&self, target: f64) -> bool {
        self.decision.outcome.is_none()
            && self.next_step_fits()
            && self.solver.time + self.solver.dt <= target * (1.0 + 1e-12)
    }

    /// Whether [`Impact::step`]`(dt)` would take at least one internal step, i.e. do solver
    /// work (a co-simulation wrapper hands only such steps to its worker threads: a held or
    /// sub-step interval costs no thread wake-up).
    pub fn steps_within(&self, dt: f64) -> bool {
        self.next_step_by(self.comm_time + dt)
    }

    /// Runs until the outcome is decided or `numerics.end_time` is reached.
    pub fn run(&mut self) -> Result<Outputs, Error> {
        self.run_with_progress(|_| {})
    }

    /// As [`Impact::run`], calling `progress(fraction of end_time)` every few steps.
    pub fn run_with_progress(&mut self, mut progress: impl FnMut(f64)) -> Result<Outputs, Error> {
        let t0 = std::time::Instant::now();
        let end = self.scene.numerics.end_time;
        let mut result = Ok(());
        // Every internal step that ends at or before end_time, as `step` does.
        while self.decision.outcome.is_none() && self.next_step_fits() {
            if let Err(e) = crate::solver::stepping(|| self.advance()) {
                result = Err(e);
                break;
            }
            if self.solver.steps.is_multiple_of(50) {
                progress(self.solver.time / end);
            }
        }
        self.comm_time = self.comm_time.max(self.solver.time);
        self.wall_time += t0.elapsed().as_secs_f64();
        result.map(|_| self.outputs())
    }

    fn advance(&mut self) -> Result<(), Error> {
        self.solver.advance()?;
        self.decide();
        Ok(())
    }

    /// Applies the outcome criteria after a step (see the module docs).
    fn decide(&mut self) {
        if self.solver.eroded_count != self.decision.eroded_seen {
            // bonds broke: the outcome follows the largest fragment from now on
            let s = &self.solver;
            let p = &s.particles;
            let fr = s.neighbors().fragments(s.n_projectile, &p.eroded);
            self.decision.main_body = fr
                .largest(&p.mass)
                .map_or_else(Vec::new, |k| fr.members[k].clone());
            self.decision.eroded_seen = s.eroded_count;
            let total: f64 = p.mass[..s.n_projectile].iter().sum();
            let largest: f64 = self
                .decision
                .main_body
                .iter()
                .map(|&i| p.mass[i as usize])
                .sum();
            self.decision.main_share = Some(largest / total);
        }
        let s = &self.solver;
        let v_impact = self.scene.particle.velocity;
        let (z, vz, mass) = self.com_height_velocity_mass();
        let drift_tol = self.scene.numerics.stuck_drift * v_impact;
        // once fragmented, what holds the largest fragment decides with its motion (a
        // fragment that flies off while a small one stays linked has rebounded)
        let mask = (!self.decision.main_body.is_empty()).then(|| {
            let mut mask = vec![false; s.len()];
            for &i in &self.decision.main_body {
                mask[i as usize] = true;
            }
            mask
        });
        let (touching, min_gap, linked) = match &mask {
            None => (
                s.contact.active > 0 || s.last_contact_force > 0.0,
                s.min_gap(),
                s.alive_links() > 0,
            ),
            Some(mask) => {
                let (active, gap, pushed, alive) = s.hold_on(mask);
                (active > 0 || pushed, gap, alive > 0)
            }
        };
        let capacity = || match &mask {
            None => s.link_capacity(),
            Some(mask) => s.link_capacity_on(mask),
        };
        let d = &mut self.decision;
        if touching {
            d.touched = true;
        }
        if !d.touched {
            return;
        }
        if d.main_share.is_some_and(|f| f < FRAGMENTED_MASS_FRACTION) {
            d.outcome = Some(Outcome::Fragmented);
            return;
        }
        if d.compression_end.is_none() && vz >= 0.0 {
            d.compression_end = Some(s.time);
        }
        let near = min_gap < 0.1 * s.particles.spacing;
        if vz > 0.0 && !near && !linked {
            d.outcome = Some(Outcome::Rebounded);
            d.rebound_velocity = vz;
            return;
        }
        // Nothing acts on a projectile that neither touches (no active row, no contact force)
        // nor is linked: moving away, it keeps its centre-of-mass velocity and leaves, however
        // slowly. Still within 0.1 dx of the substrate it could touch again (its surface
        // vibrates), so it is called rebounded once it has flown free for the hold time.
        let free_flight = !touching && !linked && vz > 0.0;
        if free_flight {
            let since = *d.free_since.get_or_insert(s.time);
            if s.time - since >= self.hold_time {
                d.outcome = Some(Outcome::Rebounded);
                d.rebound_velocity = vz;
                return;
            }
        } else {
            d.free_since = None;
        }
        if d.compression_end.is_some() && (near || linked) && vz.abs() < 0.01 * v_impact {
            let since = match d.calm_since {
                Some(t) => t,
                None => {
                    d.calm_since = Some(s.time);
                    d.calm_z = z;
                    s.time
                }
            };
            let held = s.time - since;
            // A projectile in free flight (above) is not called stuck while it flies away.
            // Only the links pull a projectile back (the contact only pushes): one that moves
            // away with more kinetic energy than its links can still dissipate, ½ M v_z² >
            // Σ (G_adh·S − dissipated), is leaving, not held, however slowly; it is called stuck
            // only once they can stop it (or it comes back), rebounded once they are gone.
            // (M is the largest fragment's once fragments form, the sum over all unbroken
            // links: with damage the test is approximate until the fragmented rule decides.)
            let escaping = || vz > 0.0 && linked && 0.5 * mass * vz * vz > capacity();
            if held >= self.hold_time && !free_flight && !escaping() {
                // a projectile that creeps away (the links letting go one by one) is not held,
                // however slowly: with a drift tolerance, its mean speed over the hold decides
                let drift = (z - d.calm_z) / held;
                if drift_tol == 0.0 || drift.abs() < drift_tol {
                    d.outcome = Some(Outcome::Stuck);
                } else {
                    d.calm_since = Some(s.time);
                    d.calm_z = z;
                }
            }
        } else {
            d.calm_since = None;
        }
    }

    /// Projectile centre-of-mass velocity normal to the substrate (positive away), m/s; once the
    /// projectile has fragmented, that of its largest fragment (of all its particles if no
    /// fragment is left).
    pub fn com_velocity_z(&self) -> f64 {
        self.com_height_velocity_mass().1
    }

    /// Centre-of-mass height (m), normal velocity (m/s, positive away from the substrate) and
    /// mass (kg) of the projectile, or of its largest fragment once it has fragmented.
    fn com_height_velocity_mass(&self) -> (f64, f64, f64) {
        let p = &self.solver.particles;
        let (mut m, mut mz, mut mv) = (0.0, 0.0, 0.0);
        let mut add = |i: usize| {
            m += p.mass[i];
            mz += p.mass[i] * p.x[i].z;
            mv += p.mass[i] * p.v[i].z;
        };
        if self.decision.main_body.is_empty() {
            (0..self.solver.n_projectile).for_each(&mut add);
        } else {
            self.decision
                .main_body
                .iter()
                .for_each(|&i| add(i as usize));
        }
        (mz / m, mv / m, m)
    }

    /// Current communication time, s.
    pub fn time(&self) -> f64 {
        self.comm_time
    }

    /// True once the outcome is stuck or rebounded.
    pub fn is_decided(&self) -> bool {
        self.decision.outcome.is_some()
    }

    /// True once no further internal step will run: the outcome is decided, or the next step
    /// would end after `numerics.end_time` (the solver's time then stays below end_time by
    /// less than one step).
    pub fn is_finished(&self) -> bool {
        self.is_decided() || !self.next_step_fits()
    }

    fn next_step_fits(&self) -> bool {
        self.solver.time + self.solver.dt <= self.scene.numerics.end_time * (1.0 + 1e-12)
    }

    /// The outputs at the current time.
    pub fn outputs(&self) -> Outputs {
        let s = &self.solver;
        let p = &s.particles;
        let np = s.n_projectile;
        let dx = p.spacing;
        let outcome = self.decision.outcome.unwrap_or(Outcome::Undecided);
        let rebound_velocity = if outcome == Outcome::Rebounded {
            self.decision.rebound_velocity
        } else {
            0.0
        };
        let max_temperature = match &p.effects.temperature {
            Some(t) => t.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            None => s
                .bodies
                .iter()
                .map(|b| b.initial_temperature)
                .fold(f64::NEG_INFINITY, f64::max),
        };
        let max_plastic_strain = p
            .effects
            .plastic_strain
            .as_ref()
            .map_or(0.0, |e| e.iter().cloned().fold(0.0, f64::max));
        // Extents of the deformed projectile: particle centres plus half a lattice spacing
        // mapped by each particle's own deformation gradient (a flattened particle at the rim
        // of a mushroomed face reaches further than half the reference spacing).
        // Eroded particles are free point masses that have left the body (a jetting rim
        // particle would otherwise set the face diameter): only intact ones count, unless
        // none is left.
        let all_eroded = p.eroded[..np].iter().all(|&e| e);
        let counts = |i: usize| all_eroded || !p.eroded[i];
        let half = 0.5 * dx;
        let ez = V3::z();
        let (zmin, zmax) = (0..np).filter(|&i| counts(i)).fold(
            (f64::INFINITY, f64::NEG_INFINITY),
            |(lo, hi), i| {
                let ext = half * (p.total_def_grad(i) * ez).z.abs();
                (lo.min(p.x[i].z - ext), hi.max(p.x[i].z + ext))
            },
        );
        // Impact face: the particles of the lowest reference layer.
        let z0min = (0..np)
            .map(|i| p.initial_position(i).z)
            .fold(f64::INFINITY, f64::min);
        let (mut cx, mut cy, mut m) = (0.0, 0.0, 0.0);
        let (mut cx0, mut cy0) = (0.0, 0.0);
        for i in (0..np).filter(|&i| counts(i)) {
            cx += p.mass[i] * p.x[i].x;
            cy += p.mass[i] * p.x[i].y;
            let x0 = p.initial_position(i);
            cx0 += p.mass[i] * x0.x;
            cy0 += p.mass[i] * x0.y;
            m += p.mass[i];
        }
        let (cx, cy, cx0, cy0) = (cx / m, cy / m, cx0 / m, cy0 / m);
        let mut rmax: f64 = 0.0;
        for i in (0..np).filter(|&i| counts(i)) {
            let x0 = p.initial_position(i);
            if x0.z < z0min + 0.5 * dx {
                let d = V3::new(p.x[i].x - cx, p.x[i].y - cy, 0.0);
                let d0 = V3::new(x0.x - cx0, x0.y - cy0, 0.0);
                let r = d.norm();
                let ext = if r > 0.0 && d0.norm() > 0.0 {
                    half * (p.total_def_grad(i) * d0.normalize()).dot(&(d / r)).abs()
                } else {
                    half
                };
                rmax = rmax.max(r + ext);
            }
        }
        let fr = s.neighbors().fragments(np, &p.eroded);
        let contact_time = match (s.contact.first, s.contact.last) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        Outputs {
            outcome,
            rebound_velocity,
            restitution: rebound_velocity / self.scene.particle.velocity,
            adhesion_energy: s.ledger.adhesion_dissipated,
            plastic_work: s.ledger.plastic_work,
            initial_kinetic_energy: s.ledger.initial,
            energy_error: s.ledger.error(),
            max_temperature,
            max_plastic_strain,
            contact_time,
            max_contact_force: s.contact.max_force,
            max_penetration: s.contact.max_penetration,
            final_length: zmax - zmin,
            face_diameter: 2.0 * rmax,
            time: s.time,
            steps: s.steps,
            particles: p.len(),
            neighbors_per_particle: s.neighbors().mean_count(),
            wall_time: self.wall_time,
            fragments: fr.members.len(),
            eroded_particles: fr.free.len(),
            largest_fragment_mass: fr.largest(&p.mass).map_or(0.0, |k| {
                fr.members[k].iter().map(|&i| p.mass[i as usize]).sum()
            }),
            added_mass: s.added_mass,
            reference_updates: s.reference_updates(),
            hourglass_energy: s.ledger.hourglass_dissipated,
            hourglass_energy_peak: s.hourglass_peak.max(s.ledger.hourglass_dissipated),
            contact_work: s.ledger.contact_work,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step whose end is not a finite time is refused naming `dt`, with nothing moved.
    #[test]
    fn step_to_a_non_finite_time_is_refused() {
        let mut scene = Scene::default_scene();
        scene.numerics.resolution = 6;
        let mut impact = Impact::new(&scene).unwrap();
        impact.comm_time = f64::MAX;
        let steps = impact.solver.steps;
        let e = impact.step(f64::MAX).unwrap_err().to_string();
        assert!(e.contains("dt") && e.contains("not finite"), "{e}");
        assert_eq!(impact.time(), f64::MAX);
        assert_eq!(impact.solver.steps, steps);
    }

    /// A step that fails part-way leaves the communication time where the solver stopped, not at
    /// the requested end: the run of `tests/hard_cases.rs::unsound_run_stops_with_a_named_failure`
    /// (copper at 1000 m/s onto a rigid wall, sphere pinballs; it fails with "energy balance
    /// lost" at ≈ 89 ns) asked to step the whole end time in one call.
    #[test]
    fn a_failed_step_stops_the_time_where_the_solver_stopped() {
        let mut s = Scene::default_scene();
        s.numerics.resolution = 8;
        s.substrate.kind = crate::scene::SubstrateKind::Rigid;
        s.effects.adhesion = false;
        s.particle.velocity = 1000.0;
        let mut impact = Impact::new(&s).unwrap();
        let end = s.numerics.end_time;
        match impact.step(end) {
            Err(Error::Numerical { time, .. }) => {
                assert!(time < end, "failed at {time} s");
                assert_eq!(impact.time(), impact.solver.time);
                assert!(impact.time() < end, "time {} s", impact.time());
            }
            other => panic!("expected a numerical failure, got {other:?}"),
        }
    }
}
