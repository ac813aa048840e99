//! Four f64 lanes for the passes' pair loops: four pairs of the force pass go through the same
//! arithmetic at once, and the 3-vector sums (F, the internal force, a particle's pair slots)
//! keep their three components in one register. Two builds of the same operations: [`Avx`] (AVX vector registers, for the passes'
//! AVX2 + FMA kernels) and [`Scalar`] (plain arrays, for the baseline kernels). Each lane does
//! the IEEE operation its scalar code would (no fused multiply-add, selects instead of
//! branches, the same NaN rules for max, min and the selects), so both builds give bit-identical results.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Number of lanes.
pub const LANES: usize = 4;

/// Four f64 lanes.
pub trait F4:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Lane l = `f(l)`.
    fn new(f: impl FnMut(usize) -> f64) -> Self;
    /// Every lane = `x`.
    fn splat(x: f64) -> Self;
    /// Lanes 0–2 = `v`, lane 3 = 0 (a 3-vector or a matrix column, one element per lane).
    fn load3(v: &[f64; 3]) -> Self;
    /// The lanes.
    fn to_array(self) -> [f64; LANES];
    /// The four single-precision values widened (exactly), one per lane.
    fn widen4(v: &[f32; 4]) -> Self;
    /// Four records of single-precision values (rounded to nearest): record l holds lane l of
    /// `a`, `b`, `c`, `d`.
    fn round4(a: Self, b: Self, c: Self, d: Self) -> [[f32; 4]; LANES];
    /// Per lane `if self < o { self } else { o }` (so `o` when either is NaN).
    fn min(self, o: Self) -> Self;
    /// Square root per lane.
    fn sqrt(self) -> Self;
    /// Per lane `if self > o { self } else { o }` (so `o` when either is NaN).
    fn max(self, o: Self) -> Self;
    /// Per lane `if a < b { x } else { y }` (`y` when either is NaN).
    fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self;
    /// Per lane `if a > b { x } else { y }` (`y` when either is NaN).
    fn select_gt(a: Self, b: Self, x: Self, y: Self) -> Self;
    /// Per lane `if a <= b { x } else { y }` (`y` when either is NaN).
    fn select_le(a: Self, b: Self, x: Self, y: Self) -> Self;
}

/// Lanes as a plain array (any CPU).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scalar(pub [f64; LANES]);

macro_rules! scalar_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl $tr for Scalar {
            type Output = Scalar;
            #[inline(always)]
            fn $f(self, o: Scalar) -> Scalar {
                Scalar(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
scalar_op!(Add, add, +);
scalar_op!(Sub, sub, -);
scalar_op!(Mul, mul, *);
scalar_op!(Div, div, /);

impl Neg for Scalar {
    type Output = Scalar;
    #[inline(always)]
    fn neg(self) -> Scalar {
        Scalar(self.0.map(|x| -x))
    }
}

impl F4 for Scalar {
    #[inline(always)]
    fn new(f: impl FnMut(usize) -> f64) -> Self {
        Scalar(std::array::from_fn(f))
    }
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Scalar([x; LANES])
    }
    #[inline(always)]
    fn load3(v: &[f64; 3]) -> Self {
        Scalar([v[0], v[1], v[2], 0.0])
    }
    #[inline(always)]
    fn to_array(self) -> [f64; LANES] {
        self.0
    }
    #[inline(always)]
    fn widen4(v: &[f32; 4]) -> Self {
        Scalar(v.map(|x| x as f64))
    }
    #[inline(always)]
    fn round4(a: Self, b: Self, c: Self, d: Self) -> [[f32; 4]; LANES] {
        std::array::from_fn(|l| [a.0[l] as f32, b.0[l] as f32, c.0[l] as f32, d.0[l] as f32])
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        Scalar::select(self, o, self, o, |a, b| a < b)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Scalar(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        Scalar::select(self, o, self, o, |a, b| a > b)
    }
    #[inline(always)]
    fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self {
        Scalar::select(a, b, x, y, |a, b| a < b)
    }
    #[inline(always)]
    fn select_gt(a: Self, b: Self, x: Self, y: Self) -> Self {
        Scalar::select(a, b, x, y, |a, b| a > b)
    }
    #[inline(always)]
    fn select_le(a: Self, b: Self, x: Self, y: Self) -> Self {
        Scalar::select(a, b, x, y, |a, b| a <= b)
    }
}

impl Scalar {
    /// Per lane `if cond(a, b) { x } else { y }`.
    #[inline(always)]
    fn select(a: Self, b: Self, x: Self, y: Self, cond: impl Fn(f64, f64) -> bool) -> Self {
        Scalar(std::array::from_fn(|l| {
            if cond(a.0[l], b.0[l]) {
                x.0[l]
            } else {
                y.0[l]
            }
        }))
    }
}

#[cfg(target_arch = "x86_64")]
pub use avx::Avx;

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::{F4, LANES};
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Lanes in an AVX register.
    ///
    /// A value of this type is only ever made by code that runs on a CPU with AVX2 (the
    /// passes' `*_wide` kernels, entered only when [`crate::sph::tlsph::wide_kernels`] found
    /// the features): that is what makes the intrinsics below sound. The operations are
    /// `#[inline(always)]` and inline into those kernels, which are compiled with the features.
    #[derive(Clone, Copy, Debug)]
    pub struct Avx(__m256d);

    macro_rules! avx_op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl $tr for Avx {
                type Output = Avx;
                #[inline(always)]
                fn $f(self, o: Avx) -> Avx {
                    // SAFETY: the CPU has AVX (see the type's docs).
                    Avx(unsafe { $intr(self.0, o.0) })
                }
            }
        };
    }
    avx_op!(Add, add, _mm256_add_pd);
    avx_op!(Sub, sub, _mm256_sub_pd);
    avx_op!(Mul, mul, _mm256_mul_pd);
    avx_op!(Div, div, _mm256_div_pd);

    impl Neg for Avx {
        type Output = Avx;
        #[inline(always)]
        fn neg(self) -> Avx {
            // SAFETY: as above; flips the sign bit, as scalar negation does.
            Avx(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    impl F4 for Avx {
        #[inline(always)]
        fn new(mut f: impl FnMut(usize) -> f64) -> Self {
            let (a, b, c, d) = (f(0), f(1), f(2), f(3));
            // SAFETY: as above.
            Avx(unsafe { _mm256_set_pd(d, c, b, a) })
        }
        #[inline(always)]
        fn splat(x: f64) -> Self {
            // SAFETY: as above.
            Avx(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn load3(v: &[f64; 3]) -> Self {
            // SAFETY: as above; the masked load reads the three elements only (the fourth
            // lane is zeroed, its address never touched).
            Avx(unsafe { _mm256_maskload_pd(v.as_ptr(), _mm256_set_epi64x(0, -1, -1, -1)) })
        }
        #[inline(always)]
        fn to_array(self) -> [f64; LANES] {
            let mut out = [0.0; LANES];
            // SAFETY: as above; `out` holds four f64.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), self.0) };
            out
        }
        #[inline(always)]
        fn widen4(v: &[f32; 4]) -> Self {
            // SAFETY: as above; `v` holds four f32.
            Avx(unsafe { _mm256_cvtps_pd(_mm_loadu_ps(v.as_ptr())) })
        }
        #[inline(always)]
        fn round4(a: Self, b: Self, c: Self, d: Self) -> [[f32; 4]; LANES] {
            let mut out = [[0.0f32; 4]; LANES];
            // SAFETY: as above; `out` holds sixteen f32. The conversions round to nearest
            // (the default MXCSR mode, as `as f32`); then a 4 × 4 transpose.
            unsafe {
                let (a, b) = (_mm256_cvtpd_ps(a.0), _mm256_cvtpd_ps(b.0));
                let (c, d) = (_mm256_cvtpd_ps(c.0), _mm256_cvtpd_ps(d.0));
                let ab_lo = _mm_unpacklo_ps(a, b); // a0 b0 a1 b1
                let ab_hi = _mm_unpackhi_ps(a, b); // a2 b2 a3 b3
                let cd_lo = _mm_unpacklo_ps(c, d);
                let cd_hi = _mm_unpackhi_ps(c, d);
                let o = out.as_mut_ptr() as *mut f32;
                _mm_storeu_ps(o, _mm_movelh_ps(ab_lo, cd_lo));
                _mm_storeu_ps(o.add(4), _mm_movehl_ps(cd_lo, ab_lo));
                _mm_storeu_ps(o.add(8), _mm_movelh_ps(ab_hi, cd_hi));
                _mm_storeu_ps(o.add(12), _mm_movehl_ps(cd_hi, ab_hi));
            }
            out
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            // SAFETY: as above. minpd returns its second operand when the lanes are
            // unordered or equal.
            Avx(unsafe { _mm256_min_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: as above.
            Avx(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            // SAFETY: as above. maxpd returns its second operand when the lanes are
            // unordered or equal: `if self > o { self } else { o }`.
            Avx(unsafe { _mm256_max_pd(self.0, o.0) })
        }
        #[inline(always)]
        fn select_lt(a: Self, b: Self, x: Self, y: Self) -> Self {
            // SAFETY: as above. Ordered, quiet: false on NaN.
            Avx(unsafe { _mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_LT_OQ>(a.0, b.0)) })
        }
        #[inline(always)]
        fn select_gt(a: Self, b: Self, x: Self, y: Self) -> Self {
            // SAFETY: as above.
            Avx(unsafe { _mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_GT_OQ>(a.0, b.0)) })
        }
        #[inline(always)]
        fn select_le(a: Self, b: Self, x: Self, y: Self) -> Self {
            // SAFETY: as above.
            Avx(unsafe { _mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_LE_OQ>(a.0, b.0)) })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The operations of both builds, lane by lane, on values that include the edge cases
    /// of the pair loop (zeros of both signs, infinities, NaN).
    fn ops<T: F4>(a: [f64; 4], b: [f64; 4]) -> Vec<[f64; 4]> {
        let (x, y) = (T::new(|l| a[l]), T::new(|l| b[l]));
        let mut out = vec![
            (x + y).to_array(),
            (x - y).to_array(),
            (x * y).to_array(),
            (x / y).to_array(),
            (-x).to_array(),
            x.sqrt().to_array(),
            x.max(y).to_array(),
            T::select_lt(x, y, x * y, x + y).to_array(),
            T::select_gt(x, y, x * y, x + y).to_array(),
            T::select_le(x, y, x * y, x + y).to_array(),
            T::splat(a[2]).to_array(),
            T::load3(&[b[0], a[1], b[3]]).to_array(),
            x.min(y).to_array(),
            T::widen4(&a.map(|v| v as f32)).to_array(),
        ];
        out.extend(T::round4(x, y, x * y, x - y).map(|r| r.map(|v| v as f64)));
        out
    }

    #[test]
    fn scalar_lanes_do_the_scalar_operations() {
        let a = [1.5, -0.0, f64::NAN, 3.0];
        let b = [0.25, 0.0, 2.0, f64::INFINITY];
        let r = ops::<Scalar>(a, b);
        assert_eq!(r[0][0], 1.75);
        assert_eq!(r[3][3], 0.0);
        assert_eq!(r[4][1].to_bits(), 0.0f64.to_bits(), "-(-0) is +0");
        // max: the second operand when unordered or equal
        assert_eq!(r[6][2], 2.0);
        assert_eq!(r[6][1].to_bits(), 0.0f64.to_bits());
        // selects: the second value when unordered
        assert!(r[7][2].is_nan(), "NaN < 2 is false: x + y");
        assert_eq!(r[7][0], 1.5 + 0.25);
        assert_eq!(r[8][0], 1.5 * 0.25);
        assert_eq!(r[9][0], 1.5 + 0.25);
        assert_eq!(r[9][3], f64::INFINITY, "3 <= inf: x · y");
        assert!(r[9][2].is_nan(), "NaN <= 2 is false: x + y, NaN");
        assert!(r[10].iter().all(|x| x.is_nan()));
        assert_eq!(r[11], [0.25, -0.0, f64::INFINITY, 0.0]);
        // min: the second operand when unordered or equal
        assert_eq!(r[12][0], 0.25);
        assert_eq!(r[12][2], 2.0);
        assert_eq!(r[12][1].to_bits(), 0.0f64.to_bits());
        assert_eq!(r[13][0], 1.5);
        // round4: record l holds lane l of the four inputs
        assert_eq!(r[14], [1.5, 0.25, 0.375, 1.25]);
        assert_eq!(
            r[17],
            [3.0, f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY]
        );
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_and_scalar_lanes_agree_to_the_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let vals = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e-300,
            3.7e12,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            0.1,
            -7.3e-5,
            2.0f64.sqrt(),
        ];
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut pick = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            vals[(seed % vals.len() as u64) as usize]
        };
        for _ in 0..500 {
            let a: [f64; 4] = std::array::from_fn(|_| pick());
            let b: [f64; 4] = std::array::from_fn(|_| pick());
            let s = ops::<Scalar>(a, b);
            let v = ops::<Avx>(a, b);
            for (k, (x, y)) in s.iter().zip(&v).enumerate() {
                for l in 0..4 {
                    assert!(
                        x[l].to_bits() == y[l].to_bits() || (x[l].is_nan() && y[l].is_nan()),
                        "operation {k}, lane {l}: {} vs {} for {a:?}, {b:?}",
                        x[l],
                        y[l]
                    );
                }
            }
        }
    }
}
