//! Johnson-Cook flow stress with radial return and adiabatic heating (physics.md §2).
//!
//! Johnson & Cook, "A constitutive model and data for metals subjected to large strains, high
//! strain rates and high temperatures", 7th Int. Symp. Ballistics, 1983.

// `!(x > 0.0)` is deliberate throughout: unlike `x <= 0.0` it is also true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::{Deserialize, Serialize};

/// Johnson-Cook strength parameters:
/// σ_y = (A + B ε_p^n)(1 + C ln max(ε̇_p/ε̇0, 1))(1 − T*^m), T* = (T − T_ref)/(T_melt − T_ref).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JohnsonCook {
    /// A, Pa.
    pub a: f64,
    /// B, Pa.
    pub b: f64,
    /// n (dimensionless).
    pub n: f64,
    /// C (dimensionless).
    pub c: f64,
    /// m (dimensionless).
    pub m: f64,
    /// Reference strain rate ε̇0, 1/s.
    pub eps_dot0: f64,
    /// Reference temperature T_ref, K.
    pub t_ref: f64,
    /// Melting temperature T_melt, K.
    pub t_melt: f64,
}

/// Result of a radial return ([`JohnsonCook::radial_return`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReturnMap {
    /// Equivalent plastic strain increment Δε_p of the step (dimensionless, ≥ 0).
    pub delta_eps_p: f64,
    /// Flow stress σ_y at the end of the step, Pa: the returned von Mises stress. Scale the
    /// trial deviatoric stress by `flow_stress / q_trial` when `delta_eps_p > 0`.
    pub flow_stress: f64,
}

/// Upper bound of the plastic strain fed to the hardening law (keeps σ_y finite for any input).
const EPS_P_MAX: f64 = 1.0e6;
/// Newton/bisection iteration cap of the radial return (bisection alone would reach full double
/// precision of the bracket in ~55 halvings).
const MAX_ITER: u32 = 80;
/// Relative step tolerance of the radial return: iterations stop once the next Newton step
/// would change Δε_p by less than this fraction.
const STEP_TOL: f64 = 1.0e-12;

/// Adiabatic temperature rise of a plastic increment, K: ΔT = β σ_y Δε_p / (ρ c_p)
/// (physics.md §2). `taylor_quinney` β (dimensionless), `flow_stress` Pa, `delta_eps_p`
/// dimensionless, `density` kg/m³ (the current density if σ_y Δε_p is per current volume),
/// `specific_heat` J/(kg·K). Returns 0 for a non-positive heat capacity or a negative increment.
#[inline]
pub fn adiabatic_temperature_rise(
    taylor_quinney: f64,
    flow_stress: f64,
    delta_eps_p: f64,
    density: f64,
    specific_heat: f64,
) -> f64 {
    let heat_capacity = density * specific_heat; // J/(m³·K)
    if !(heat_capacity > 0.0) || !(delta_eps_p > 0.0) {
        return 0.0;
    }
    taylor_quinney * flow_stress * delta_eps_p / heat_capacity
}

impl JohnsonCook {
    /// Homologous temperature T* = (T − T_ref)/(T_melt − T_ref), clamped to [0, 1]
    /// (dimensionless; `t` in K). A NaN temperature gives 0.
    #[inline]
    pub fn homologous_temperature(&self, t: f64) -> f64 {
        let span = self.t_melt - self.t_ref;
        if !(span > 0.0) {
            return if t >= self.t_melt { 1.0 } else { 0.0 };
        }
        let ts = (t - self.t_ref) / span;
        if ts > 0.0 {
            ts.min(1.0)
        } else {
            0.0
        }
    }

    /// Thermal softening factor 1 − T*^m at `temperature` (K): 1 at and below T_ref, 0 at
    /// and above melt.
    pub fn softening(&self, temperature: f64) -> f64 {
        self.thermal_factor::<true>(temperature)
    }

    /// Thermal softening factor 1 − T*^m (1 when THERMAL is off; 0 at and above melt).
    #[inline]
    fn thermal_factor<const THERMAL: bool>(&self, temperature: f64) -> f64 {
        if !THERMAL {
            return 1.0;
        }
        let ts = self.homologous_temperature(temperature);
        if ts >= 1.0 {
            0.0
        } else if ts <= 0.0 {
            1.0
        } else {
            (1.0 - ts.powf(self.m)).max(0.0)
        }
    }

    /// Strain-rate factor 1 + C ln max(ε̇/ε̇0, 1) and its derivative with respect to ε̇.
    #[inline]
    fn rate_factor<const RATE: bool>(&self, rate: f64) -> (f64, f64) {
        if !RATE {
            return (1.0, 0.0);
        }
        let ratio = rate / self.eps_dot0;
        if ratio > 1.0 {
            let r = 1.0 + self.c * ratio.min(f64::MAX).ln();
            if r > 0.0 {
                (r, self.c / rate)
            } else {
                (0.0, 0.0)
            }
        } else {
            (1.0, 0.0)
        }
    }

    /// Strain hardening A + B ε^n and its derivative B n ε^(n−1) (∞ at ε = 0 when n < 1).
    #[inline]
    fn hardening(&self, eps_p: f64) -> (f64, f64) {
        let e = eps_p.clamp(0.0, EPS_P_MAX); // NaN → 0 is handled below
        let e = if e.is_nan() { 0.0 } else { e };
        if e > 0.0 {
            let en = e.powf(self.n);
            (self.a + self.b * en, self.b * self.n * en / e)
        } else {
            let slope = if self.n < 1.0 {
                f64::INFINITY
            } else if self.n == 1.0 {
                self.b
            } else {
                0.0
            };
            (self.a, slope)
        }
    }

    /// Johnson-Cook flow stress σ_y, Pa, at equivalent plastic strain `eps_p`, plastic strain
    /// rate `eps_p_rate` (1/s) and temperature `temperature` (K). `RATE = false` drops the rate
    /// factor, `THERMAL = false` drops the softening factor 1 − T*^m.
    ///
    /// Always ≥ 0 and finite: negative or NaN strain and rate count as 0, the strain is capped at
    /// 1e6, T ≥ T_melt gives 0.
    #[inline]
    pub fn flow_stress<const RATE: bool, const THERMAL: bool>(
        &self,
        eps_p: f64,
        eps_p_rate: f64,
        temperature: f64,
    ) -> f64 {
        let theta = self.thermal_factor::<THERMAL>(temperature);
        if theta == 0.0 {
            return 0.0;
        }
        let (h, _) = self.hardening(eps_p);
        let (r, _) = self.rate_factor::<RATE>(eps_p_rate);
        let s = h * r * theta;
        if s > 0.0 && s.is_finite() {
            s
        } else if s > 0.0 {
            f64::MAX
        } else {
            0.0
        }
    }

    /// Radial return of a von Mises trial stress `q_trial` (Pa) with shear modulus
    /// `shear_modulus` G (Pa), plastic strain `eps_p` at the start of the step, time step `dt`
    /// (s, for the plastic strain rate Δε_p/dt) and temperature `temperature` (K, held fixed over
    /// the step).
    ///
    /// Elastic if `q_trial ≤ σ_y(ε_p, 0, T)`: `delta_eps_p = 0`, `flow_stress` = that σ_y.
    /// Otherwise solves q_trial − 3G Δε = σ_y(ε_p + Δε, Δε/dt, T) for Δε > 0 by Newton's method
    /// in z = ln Δε, started at the tightest of three cheap upper bounds of the root
    /// (elastic-perfectly-plastic, hardening-only and rate-only increments). In z the residual
    /// is concave and decreasing, so the iteration descends monotonically onto the root without
    /// overshoot, including at ε_p = 0 where dσ_y/dε = ∞ for n < 1; a bracket with bisection in z
    /// guards against rounding. Converged when the next step changes Δε by < 1e-12 relative or
    /// the residual is at rounding level of q_trial. At melt σ_y = 0 and Δε = q_trial/(3G)
    /// exactly. Typically 1–4 iterations (≤ 8 over the unit-test sweep of all library
    /// materials, overstress 1e-9 to 100×, dt 1e-12 to 1e-3 s); no allocation.
    ///
    /// Degenerate inputs: `dt ≤ 0` (or not finite) drops the rate factor for this call; a
    /// non-positive shear modulus gives no plastic flow; a NaN or +∞ `q_trial` gives a NaN
    /// `delta_eps_p` so that the caller's finiteness check sees it.
    #[inline]
    pub fn radial_return<const RATE: bool, const THERMAL: bool>(
        &self,
        q_trial: f64,
        shear_modulus: f64,
        eps_p: f64,
        dt: f64,
        temperature: f64,
    ) -> ReturnMap {
        self.radial_return_warm::<RATE, THERMAL>(
            q_trial,
            shear_modulus,
            eps_p,
            dt,
            temperature,
            0.0,
        )
    }

    /// [`Self::radial_return`] warm-started at `guess` (the expected increment: the stress pass
    /// passes the point's plastic strain rate of the last step × this Δt; ≤ 0 or not finite: no
    /// guess). Newton in z = ln Δε
    /// converges from any start on this concave decreasing residual (a start below the root
    /// overshoots once above it, then descends monotonically), so the guess only changes the
    /// number of iterations, not the root (to the 1e-12 tolerance): in an impact a flowing
    /// point's increment changes little from step to step and the iteration needs ≈ 2–3
    /// residual evaluations instead of ≈ 6 from the upper bounds.
    #[inline]
    pub fn radial_return_warm<const RATE: bool, const THERMAL: bool>(
        &self,
        q_trial: f64,
        shear_modulus: f64,
        eps_p: f64,
        dt: f64,
        temperature: f64,
        guess: f64,
    ) -> ReturnMap {
        if RATE && dt > 0.0 && dt.is_finite() {
            self.radial_return_counted::<true, THERMAL>(
                q_trial,
                shear_modulus,
                eps_p,
                dt,
                temperature,
                guess,
            )
            .0
        } else {
            self.radial_return_counted::<false, THERMAL>(
                q_trial,
                shear_modulus,
                eps_p,
                1.0,
                temperature,
                guess,
            )
            .0
        }
    }

    /// [`Self::radial_return`] that also reports the number of residual evaluations after the
    /// first one (Newton or bisection iterations). `dt` must be > 0 when RATE is on.
    pub(crate) fn radial_return_counted<const RATE: bool, const THERMAL: bool>(
        &self,
        q_trial: f64,
        shear_modulus: f64,
        eps_p: f64,
        dt: f64,
        temperature: f64,
        guess: f64,
    ) -> (ReturnMap, u32) {
        let theta = self.thermal_factor::<THERMAL>(temperature);
        let eps0 = if eps_p > 0.0 {
            eps_p.min(EPS_P_MAX)
        } else {
            0.0
        };
        // ε0^n once: used for σ0 and for the hardening bound below.
        let en0 = if eps0 > 0.0 { eps0.powf(self.n) } else { 0.0 };
        let sigma0 = (self.a + self.b * en0) * theta;
        if q_trial.is_nan() || q_trial == f64::INFINITY {
            return (
                ReturnMap {
                    delta_eps_p: f64::NAN,
                    flow_stress: sigma0,
                },
                0,
            );
        }
        if q_trial <= sigma0 || !(shear_modulus > 0.0) {
            return (
                ReturnMap {
                    delta_eps_p: 0.0,
                    flow_stress: sigma0,
                },
                0,
            );
        }
        let g3 = 3.0 * shear_modulus;
        // Residual f(x) = q − 3G x − σ_y(ε0 + x, x/dt), decreasing in x, and x·f'(x) = df/dz
        // with z = ln x. In z every term is smooth: 3G e^z, the hardening (ε0 + e^z)^n (convex in
        // z), the rate factor 1 + C (z − ln ε̇0 dt) (linear above its kink). So −f is a product/sum
        // of positive nondecreasing convex functions and f is concave and decreasing in z: Newton
        // in z started at an upper bound of the root moves monotonically down onto the root
        // without overshoot, even where dσ/dε = ∞ at ε = 0 (n < 1).
        //
        // The residual is evaluated at x with z = ln x carried along, so that the rate factor
        // needs no logarithm (ln(x/(ε̇0 dt)) = z − ln(ε̇0 dt)), and the hardening needs no power
        // while x ≤ 1e-3 ε0 (the usual increment of a flowing point): (ε0 + x)^n =
        // ε0^n (1 + u)^n, u = x/ε0, by its binomial series to u⁴ (truncation ≤ u⁵ ≤ 1e-15);
        // beyond that, the same series about the last power computed in this call when the
        // iterate lies within 1e-3 of it (Newton's last steps), a power otherwise.
        let lz0 = if RATE { (self.eps_dot0 * dt).ln() } else { 0.0 };
        let n = self.n;
        let (c1, c2, c3) = (0.5 * (n - 1.0), (n - 2.0) / 3.0, 0.25 * (n - 3.0));
        let series = |u: f64| 1.0 + n * u * (1.0 + c1 * u * (1.0 + c2 * u * (1.0 + c3 * u)));
        // The last power computed in this call, (e, e^n): an iterate within SERIES_MAX_U · e of
        // it takes the same series about e (Newton's last steps are small), not another power.
        let anchor = std::cell::Cell::new((0.0f64, 0.0f64));
        let eval = |x: f64, z: f64| -> (f64, f64, f64) {
            let e = eps0 + x;
            let (b, bn) = anchor.get();
            // e^n: by the series about ε0 or about the anchor, or a power (as `hardening`,
            // keeping e^n); `hardening` itself outside (0, EPS_P_MAX]
            let en = if eps0 > 0.0 && x <= SERIES_MAX_U * eps0 {
                Some(en0 * series(x / eps0))
            } else if b > 0.0 && e <= EPS_P_MAX && (e - b).abs() <= SERIES_MAX_U * b {
                // |e − b| ≤ 1e-3 b: the difference is exact (Sterbenz)
                Some(bn * series((e - b) / b))
            } else if e > 0.0 && e <= EPS_P_MAX {
                let en = e.powf(n);
                anchor.set((e, en));
                Some(en)
            } else {
                None
            };
            let (h, dh) = match en {
                Some(en) => (self.a + self.b * en, self.b * n * en / e),
                None => self.hardening(e),
            };
            // rate factor 1 + C ln max(ε̇/ε̇0, 1) and x dr/dx (as rate_factor, in z)
            let (r, x_dr) = if RATE && z > lz0 {
                let r = 1.0 + self.c * (z - lz0);
                if r > 0.0 {
                    (r, self.c)
                } else {
                    (0.0, 0.0)
                }
            } else {
                (1.0, 0.0)
            };
            let sigma = h * r * theta;
            let x_dsigma = (dh * r * x + h * x_dr) * theta;
            (q_trial - g3 * x - sigma, -g3 * x - x_dsigma, sigma)
        };
        // Upper bounds of the root (the start of the iteration; the tightest wins):
        // - the elastic-perfectly-plastic increment (q − σ0)/(3G);
        // - the hardening-only increment that raises A + B ε^n by q − σ0;
        // - the rate-only increment σ0 (1 + C ln(x/(ε̇0 dt))) = q.
        // Each ignores resistances the others add, so each over-estimates the root.
        let x_elastic = (q_trial - sigma0) / g3;
        // Residual at rounding level of q: no further progress possible.
        let f_floor = 4.0 * f64::EPSILON * q_trial;
        if guess > 0.0 && guess < x_elastic {
            // Warm start: x_elastic bounds the root from above (σ_y ≥ σ0 for Δε ≥ 0).
            let z = guess.ln();
            let (fx, dfz, sig) = eval(guess, z);
            let (lo, hi) = if fx > 0.0 {
                (guess, x_elastic)
            } else {
                (0.0, guess)
            };
            return newton_in_z(eval, (guess, z), (fx, dfz, sig), lo, hi, f_floor);
        }
        let bt = self.b * theta;
        let x_hard = if bt > 0.0 && self.n > 0.0 {
            (en0 + (q_trial - sigma0) / bt).powf(1.0 / self.n) - eps0
        } else {
            f64::INFINITY
        };
        let x_rate = if RATE && self.c > 0.0 && sigma0 > 0.0 {
            self.eps_dot0 * dt * ((q_trial / sigma0 - 1.0) / self.c).exp()
        } else {
            f64::INFINITY
        };
        let mut start = x_elastic;
        for cand in [x_hard, x_rate] {
            if cand > 0.0 && cand < start {
                start = cand;
            }
        }
        let mut lo = 0.0; // f(lo) > 0
        let mut hi = start;
        let mut x = hi;
        let (mut fx, mut dfz, mut sig) = eval(x, x.ln());
        // Rounding (cancellation in x_hard) can leave the start a hair below the root: move up to
        // the next bound, x_elastic, then q/(3G) (where σ_y ≥ 0 makes f ≤ 0 certain).
        for next in [x_elastic, q_trial / g3] {
            if fx <= f_floor || next <= x {
                break;
            }
            lo = x;
            hi = next;
            x = next;
            (fx, dfz, sig) = eval(x, x.ln());
        }
        newton_in_z(eval, (x, x.ln()), (fx, dfz, sig), lo, hi, f_floor)
    }
}

/// Largest x/ε0 at which the return map's hardening uses the binomial series.
const SERIES_MAX_U: f64 = 1e-3;

/// Safeguarded Newton iteration in z = ln x from (x, z) (with residual fx, x f'(x) = dfz and
/// flow stress sig there) inside the bracket [lo, hi] (f(lo) > 0 ≥ f(hi); lo = 0 when no point
/// with f > 0 is known); `eval(x, z)` gives the residual triple. Returns the root and the
/// number of iterations.
#[inline]
fn newton_in_z(
    eval: impl Fn(f64, f64) -> (f64, f64, f64),
    (mut x, mut z): (f64, f64),
    (mut fx, mut dfz, mut sig): (f64, f64, f64),
    mut lo: f64,
    mut hi: f64,
    f_floor: f64,
) -> (ReturnMap, u32) {
    let mut iters = 0;
    while fx.abs() > f_floor && iters < MAX_ITER {
        let dz = -fx / dfz;
        if dz.abs() <= STEP_TOL {
            // The next Newton step would change x by < STEP_TOL relative: x is converged
            // (quadratically: its error is about dz·x) and `sig` belongs to it.
            break;
        }
        iters += 1;
        let newton = x * dz.exp();
        (x, z) = if newton > lo && newton < hi && newton.is_finite() {
            (newton, z + dz)
        } else if lo > 0.0 {
            let b = (lo * hi).sqrt(); // bisection in z
            (b, b.ln())
        } else {
            let b = 0.0625 * hi;
            (b, b.ln())
        };
        (fx, dfz, sig) = eval(x, z);
        if fx > 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        if hi - lo <= 4.0 * f64::EPSILON * hi {
            break;
        }
    }
    (
        ReturnMap {
            delta_eps_p: x,
            // not above q − 3GΔε_p = sig + fx beyond the iteration's tolerance: with a tiny n
            // the root Δε_p ≈ δ^(1/n) can be below the smallest double, and σ_y at the x that
            // stands for it exceeds q_trial (A = 1 MPa, B = 2 GPa, n = 0.01, q = 2 MPa gave
            // 1.16 q): the return must not raise the stress
            flow_stress: if fx < -1e-6 * (sig + fx).abs() {
                sig + fx
            } else {
                sig
            }
            .max(0.0),
        },
        iters,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::library_material;

    fn cu() -> JohnsonCook {
        library_material("Cu-OFHC").unwrap().jc
    }

    /// The return never raises the stress: at ε_p = 0 with a tiny hardening exponent (A = 1 MPa,
    /// B = 2 GPa, n = 0.01, 0.03, 0.05; q_trial 1.001–10 × A) the root Δε_p ≈ ((q − A)/B)^(1/n)
    /// underflows, and the flow stress came back up to 2.9 × q_trial (a review's fuzz: 2141 of
    /// 300 000 cases at n ≤ 0.03). Bound: flow stress ≤ q_trial − 3GΔε_p (exact, no tolerance).
    #[test]
    fn return_never_raises_the_stress_at_tiny_hardening_exponents() {
        let g = 46e9;
        for n in [0.01, 0.03, 0.05] {
            let jc = JohnsonCook {
                a: 1e6,
                b: 2e9,
                n,
                ..cu()
            };
            for q in [1.001e6, 1.1e6, 2e6, 5e6, 1e7] {
                let r = jc.radial_return::<false, false>(q, g, 0.0, 1e-12, 300.0);
                assert!(
                    r.delta_eps_p >= 0.0 && r.flow_stress.is_finite(),
                    "{n} {q} {r:?}"
                );
                assert!(
                    r.flow_stress <= q - 3.0 * g * r.delta_eps_p,
                    "n {n}, q {q} Pa: flow stress {} Pa",
                    r.flow_stress
                );
            }
        }
    }

    #[test]
    fn flow_stress_reference_state_is_a_plus_b_eps_n() {
        // At the reference rate and temperature both JC factors are 1, so σ_y = A + B ε^n
        // exactly (Johnson & Cook 1983; physics.md §2, OFHC Cu row). Tolerance 1e-12 relative.
        let jc = cu();
        for &eps in &[0.0, 1e-6, 0.01, 0.1, 0.5, 1.0, 2.0, 5.0] {
            let expect = 90e6 + 292e6 * f64::powf(eps, 0.31);
            for s in [
                jc.flow_stress::<true, true>(eps, 1.0, 298.0),
                jc.flow_stress::<true, true>(eps, 0.5, 250.0), // below ε̇0 and T_ref: factors 1
                jc.flow_stress::<false, false>(eps, 1e6, 1000.0), // factors switched off
            ] {
                assert!(
                    ((s - expect) / expect).abs() <= 1e-12,
                    "eps {eps}: {s} vs {expect}"
                );
            }
        }
        // The rate and thermal factors themselves: 1 + C ln(1e3) and 1 − T*^m.
        let s = jc.flow_stress::<true, true>(0.0, 1e3, 298.0 + 0.5 * (1356.0 - 298.0));
        let expect = 90e6 * (1.0 + 0.025 * 1e3f64.ln()) * (1.0 - 0.5f64.powf(1.09));
        assert!(((s - expect) / expect).abs() <= 1e-12);
    }

    #[test]
    fn zero_strength_at_and_above_melt() {
        // JC thermal softening: T* = 1 at T_melt so 1 − T*^m = 0, and T* is clamped to 1 above
        // (physics.md §2). The flow stress must be exactly 0 and never negative or NaN.
        let jc = cu();
        for &t in &[1356.0, 1356.0001, 1500.0, 1e6, f64::INFINITY] {
            assert_eq!(jc.flow_stress::<true, true>(0.3, 1e5, t), 0.0);
        }
        // Any input gives a finite, non-negative stress.
        let odd = [f64::NAN, f64::INFINITY, -f64::INFINITY, -1.0, 0.0, 1e300];
        for &e in &odd {
            for &r in &odd {
                for &t in &odd {
                    let s = jc.flow_stress::<true, true>(e, r, t);
                    assert!(s.is_finite() && s >= 0.0, "{e} {r} {t} -> {s}");
                }
            }
        }
        // At melt the radial return removes the whole trial stress: Δε = q/(3G).
        let g = 46e9;
        let rm = jc.radial_return::<true, true>(300e6, g, 0.2, 1e-9, 1400.0);
        assert_eq!(rm.flow_stress, 0.0);
        assert!((rm.delta_eps_p - 300e6 / (3.0 * g)).abs() <= 1e-15 * rm.delta_eps_p);
    }

    fn check_on_surface<const R: bool, const T: bool>(
        jc: &JohnsonCook,
        q: f64,
        g: f64,
        eps: f64,
        dt: f64,
        temp: f64,
    ) -> u32 {
        let (rm, it) = jc.radial_return_counted::<R, T>(q, g, eps, dt, temp, 0.0);
        assert!(rm.delta_eps_p > 0.0);
        let sy = jc.flow_stress::<R, T>(eps + rm.delta_eps_p, rm.delta_eps_p / dt, temp);
        let resid = q - 3.0 * g * rm.delta_eps_p - sy;
        assert!(
            resid.abs() <= 1e-9 * q,
            "q {q} eps {eps} dt {dt}: residual {resid}"
        );
        assert!((rm.flow_stress - sy).abs() <= 1e-12 * sy.max(1.0));
        it
    }

    #[test]
    fn radial_return_lands_on_yield_surface() {
        // Consistency of the radial return: the returned von Mises stress q_trial − 3GΔε must equal
        // the JC flow stress at the end state (ε_p + Δε, Δε/dt, T) (Simo & Hughes, Computational
        // Inelasticity, 1998, §3.3). Residual ≤ 1e-9 relative, for ε_p = 0 (infinite hardening
        // slope, n < 1), moderate and huge trial stresses, and strain rates up to ~1e9 /s.
        let mut max_it = 0;
        for name in crate::material::library_names() {
            let m = library_material(name).unwrap();
            let g = m.shear_modulus();
            let jc = m.jc;
            for &eps in &[0.0, 1e-8, 0.05, 1.0, 4.0] {
                let s0 = jc.flow_stress::<false, false>(eps, 0.0, 0.0);
                for &over in &[1.0 + 1e-9, 1.0 + 1e-4, 1.01, 1.5, 3.0, 10.0, 100.0] {
                    let q = s0 * over;
                    for &dt in &[1e-3, 1e-6, 1e-9, 1e-12] {
                        let it = check_on_surface::<true, false>(&jc, q, g, eps, dt, 300.0);
                        max_it = max_it.max(it);
                        let t = 0.5 * (jc.t_ref + jc.t_melt);
                        let s0t = jc.flow_stress::<false, true>(eps, 0.0, t);
                        let it = check_on_surface::<true, true>(&jc, s0t * over, g, eps, dt, t);
                        max_it = max_it.max(it);
                    }
                    let it = check_on_surface::<false, false>(&jc, q, g, eps, 1.0, 300.0);
                    max_it = max_it.max(it);
                }
            }
        }
        // Elastic below yield: no plastic increment, flow stress reported at the current state.
        let jc = cu();
        let rm = jc.radial_return::<true, true>(100e6, 46e9, 0.1, 1e-9, 298.0);
        let sy = jc.flow_stress::<false, true>(0.1, 0.0, 298.0);
        assert_eq!(rm.delta_eps_p, 0.0);
        assert_eq!(rm.flow_stress, sy);
        // Robustness: iteration count stays bounded over the whole sweep.
        assert!(max_it <= 8, "max iterations {max_it}"); // measured 7
    }

    #[test]
    fn warm_started_return_finds_the_same_root() {
        // The warm start changes the iteration, not the consistency condition (Simo & Hughes
        // 1998, §3.3): from guesses 1e-6× to 1e3× the cold-start root (and no guess) the
        // returned increment equals the cold-start one to 1e-10 relative (both converge to the
        // 1e-12 Newton step tolerance; 1e-12 q in stress where Δε is at rounding level), for every library material, with strain rate and
        // thermal softening on; and a guess within 1 % of the root needs ≤ 3 iterations.
        for name in crate::material::library_names() {
            let m = library_material(name).unwrap();
            let g = m.shear_modulus();
            let jc = m.jc;
            let t = 0.5 * (jc.t_ref + jc.t_melt);
            for &eps in &[0.0, 0.05, 1.0] {
                let s0 = jc.flow_stress::<false, true>(eps, 0.0, t);
                for &over in &[1.0 + 1e-6, 1.01, 1.5, 10.0] {
                    for &dt in &[1e-6, 1e-9, 1e-11] {
                        let q = s0 * over;
                        let (cold, _) =
                            jc.radial_return_counted::<true, true>(q, g, eps, dt, t, 0.0);
                        let x = cold.delta_eps_p;
                        assert!(x > 0.0);
                        for &k in &[1e-6, 0.3, 0.99, 1.01, 3.0, 1e3] {
                            let (warm, it) =
                                jc.radial_return_counted::<true, true>(q, g, eps, dt, t, k * x);
                            // (or, where Δε is so small that the residual floor 4ε·q covers
                            // a wider range of it, equal in its effect on the stress, 3GΔε)
                            let diff = (warm.delta_eps_p - x).abs();
                            assert!(
                                diff <= 1e-10 * x || 3.0 * g * diff <= 1e-12 * q,
                                "{name} eps {eps} over {over} dt {dt} guess {k}×: {} vs {x}",
                                warm.delta_eps_p
                            );
                            if (k - 1.0f64).abs() <= 0.011 {
                                assert!(it <= 3, "{name}: {it} iterations from {k}× the root");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn radial_return_converges_fast_on_typical_states() {
        // Cost check of the hot-loop return map: for a Cu particle at cold-spray rates (trial
        // overstress of a step ≤ 10 %, dt = 1 ns, ε_p from 0 to 3) safeguarded Newton needs
        // only a few iterations (design target 3–6; measured ≤ 4, mean 1.5; asserted ≤ 5 worst,
        // ≤ 3 on average).
        let jc = cu();
        let g = 46e9;
        let (mut total, mut n, mut worst) = (0u32, 0u32, 0u32);
        for &eps in &[0.0, 0.01, 0.1, 0.5, 1.0, 3.0] {
            let s0 = jc.flow_stress::<false, true>(eps, 0.0, 400.0);
            for &over in &[1.0001, 1.001, 1.01, 1.05, 1.1] {
                let it = check_on_surface::<true, true>(&jc, s0 * over, g, eps, 1e-9, 400.0);
                total += it;
                n += 1;
                worst = worst.max(it);
            }
        }
        let mean = total as f64 / n as f64;
        assert!(worst <= 5 && mean <= 3.0, "worst {worst}, mean {mean}");
    }

    #[test]
    fn adiabatic_heating_equals_plastic_work_fraction() {
        // Adiabatic heating ΔT = β σ_y Δε_p/(ρ c_p) summed over a strain-driven sequence of radial
        // returns must equal β W_p/(ρ c_p) with the closed-form plastic work
        // W_p = ∫σ_y dε = A ε + B ε^(n+1)/(n+1) (rate- and temperature-independent path,
        // physics.md §2, Cu). 20000 increments to ε_p ≈ 0.5; tolerance 1e-4 relative.
        let m = library_material("Cu-OFHC").unwrap();
        let g = m.shear_modulus();
        let jc = m.jc;
        let (mut eps, mut t_rise) = (0.0, 0.0);
        let mut q = jc.flow_stress::<false, false>(0.0, 0.0, 0.0);
        let d_eps_total = 0.5 / 20000.0;
        for _ in 0..20000 {
            q += 3.0 * g * d_eps_total; // trial stress of a deviatoric strain increment
            let rm = jc.radial_return::<false, false>(q, g, eps, 1e-9, 300.0);
            eps += rm.delta_eps_p;
            q = rm.flow_stress.max(q - 3.0 * g * rm.delta_eps_p);
            t_rise += adiabatic_temperature_rise(
                m.taylor_quinney,
                rm.flow_stress,
                rm.delta_eps_p,
                m.density,
                m.specific_heat,
            );
        }
        let w = 90e6 * eps + 292e6 * eps.powf(1.31) / 1.31;
        let expect = 0.9 * w / (8960.0 * 383.0);
        assert!(eps > 0.49);
        assert!(
            ((t_rise - expect) / expect).abs() < 1e-4,
            "{t_rise} vs {expect}"
        );
        // Degenerate heat capacity gives no heating instead of a NaN.
        assert_eq!(adiabatic_temperature_rise(0.9, 1e8, 0.1, 0.0, 383.0), 0.0);
    }

    #[test]
    fn adiabatic_heating_with_thermal_softening_matches_ode() {
        // Coupled adiabatic shear: dT/dε = β σ_y(ε, T)/(ρ c_p) with JC softening. The sequence of
        // radial returns plus heating must follow the ODE solution (RK4, 1e5 steps) to ε = 1
        // (Cu, physics.md §2). Tolerance 1e-3 relative on the temperature rise (the explicit
        // split of heating and return is first order in the increment size).
        let m = library_material("Cu-OFHC").unwrap();
        let g = m.shear_modulus();
        let jc = m.jc;
        let rhs = |e: f64, t: f64| {
            0.9 * jc.flow_stress::<false, true>(e, 0.0, t) / (m.density * m.specific_heat)
        };
        let (mut e, mut t) = (0.0f64, 298.0f64);
        let h = 1e-5;
        for _ in 0..100_000 {
            let k1 = rhs(e, t);
            let k2 = rhs(e + 0.5 * h, t + 0.5 * h * k1);
            let k3 = rhs(e + 0.5 * h, t + 0.5 * h * k2);
            let k4 = rhs(e + h, t + h * k3);
            t += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            e += h;
        }
        let t_ode = t;
        let (mut eps, mut temp) = (0.0, 298.0);
        let mut q = jc.flow_stress::<false, true>(0.0, 0.0, temp);
        while eps < 1.0 {
            q += 3.0 * g * 2e-5;
            let rm = jc.radial_return::<false, true>(q, g, eps, 1e-9, temp);
            let de = rm.delta_eps_p.min(1.0 - eps);
            eps += de;
            q = rm.flow_stress;
            temp += adiabatic_temperature_rise(0.9, rm.flow_stress, de, m.density, m.specific_heat);
        }
        let rel = ((temp - 298.0) - (t_ode - 298.0)) / (t_ode - 298.0);
        assert!(rel.abs() < 1e-3, "{temp} vs ODE {t_ode}");
    }
}
