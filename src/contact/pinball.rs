//! Ellipsoidal pinballs (`contact.pinball_radius = "ellipsoid"`): the reference pinball of a
//! surface node, a sphere of radius ½ dx, mapped by the node's deformation gradient F.
//!
//! The image of the sphere |X − X_i| ≤ r under F is an ellipsoid whose extent along a unit
//! vector n (its support distance, the largest n·(x − x_i) over its points) is r |Fᵀ n|. A
//! pair's gap is taken along the line of centres with each node's extent along it:
//! g = |x_a − x_b| − r |F_aᵀ n| − r |F_bᵀ n|. It is a separating-plane test: at g ≥ 0 the
//! plane normal to n separates the two ellipsoids, so keeping g ≥ 0 keeps the pinballs
//! disjoint. Two ellipsoids of one F that touch give g = 0 exactly along the principal
//! directions of FᵀF and g < 0 along others (conservative). So a surface layer flattened to
//! λ dx across keeps pinballs ½ dx λ thick across it (two such layers meet where their
//! material ends, not a spacing apart) and as wide along it as its nodes are apart (no holes
//! in the skin); sphere pinballs keep ½ dx (volume radii) or grow (area radii) instead.
//!
//! Units: m; F is dimensionless.

use nalgebra::{Matrix3, Vector3};

/// The ellipsoids of one step's pinballs: the reference radius and each node's F.
#[derive(Clone, Copy, Debug)]
pub struct Ellipsoids<'a> {
    /// Radius of the reference pinball, m (½ dx, dx the initial lattice spacing).
    pub radius: f64,
    /// F of each node from its reference configuration (dimensionless), indexed by global
    /// node index.
    pub def_grad: &'a [Matrix3<f64>],
    /// F of the reference configuration from the initial one, once the reference was moved
    /// (`numerics.reference_update`): the pinball is the initial sphere mapped by the product.
    pub reference: Option<&'a [Matrix3<f64>]>,
    /// Nodes that keep a sphere instead, and its radius (m), both indexed by global node index:
    /// eroded particles, whose F froze when they failed (it may be any distortion).
    pub spheres: Option<(&'a [bool], &'a [f64])>,
}

impl Ellipsoids<'_> {
    /// F of node i from its initial configuration.
    #[inline]
    fn total(&self, i: usize) -> Matrix3<f64> {
        match self.reference {
            Some(r) => self.def_grad[i] * r[i],
            None => self.def_grad[i],
        }
    }

    /// The radius of node i's sphere, when it keeps one (see `spheres`).
    #[inline]
    fn sphere(&self, i: usize) -> Option<f64> {
        self.spheres.and_then(|(flag, r)| flag[i].then(|| r[i]))
    }

    /// Extent of node i's ellipsoid along the unit vector n (m): r |Fᵀ n|.
    #[inline]
    pub fn extent(&self, i: usize, n: &Vector3<f64>) -> f64 {
        self.sphere(i)
            .unwrap_or_else(|| self.radius * self.total(i).tr_mul(n).norm())
    }

    /// Gap of nodes a and b at separation d = x_a − x_b (m), along the line of centres; None
    /// for coincident nodes (no direction).
    #[inline]
    pub fn gap(&self, a: usize, b: usize, d: &Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
        let r = d.norm();
        if r.is_nan() || r <= 0.0 {
            return None;
        }
        let n = d / r;
        Some((n, r - self.extent(a, &n) - self.extent(b, &n)))
    }

    /// A bounding-sphere radius of node i's ellipsoid (m): r √(max row sum of |FᵀF|), at or
    /// above r σ_max(F) (Gershgorin: every eigenvalue of FᵀF is at most its largest absolute
    /// row sum), so at or above every extent.
    pub fn bound(&self, i: usize) -> f64 {
        if let Some(r) = self.sphere(i) {
            return r;
        }
        let f = self.total(i);
        let c = f.tr_mul(&f);
        let row = |k: usize| c[(k, 0)].abs() + c[(k, 1)].abs() + c[(k, 2)].abs();
        self.radius * row(0).max(row(1)).max(row(2)).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ellipsoids of radius `radius` with these F, no reference, no spheres.
    fn ellipsoids(radius: f64, def_grad: &[Matrix3<f64>]) -> Ellipsoids<'_> {
        Ellipsoids {
            radius,
            def_grad,
            reference: None,
            spheres: None,
        }
    }

    /// Point k of m on the unit sphere, spread evenly (a Fibonacci lattice).
    fn fibonacci(k: usize, m: usize) -> Vector3<f64> {
        let t = k as f64 * 0.618_033_988_75 * std::f64::consts::TAU;
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / m as f64;
        let s = (1.0 - z * z).sqrt();
        Vector3::new(s * t.cos(), s * t.sin(), z)
    }

    /// A lattice under a homogeneous F that stretches along the lattice axes (a flattening,
    /// a rotation, both): two nodes one spacing apart in the reference, along a lattice
    /// direction e, are F e dx apart, and their ellipsoids touch exactly (gap 0 to round-off),
    /// where spheres of any fixed radius R would leave a gap λ dx − 2R. Along a direction that
    /// is not an eigenvector of FᵀF (a sheared lattice) the tangent plane at the touching
    /// point is oblique to the line of centres and the gap is at most 0 (the test below).
    #[test]
    fn ellipsoids_of_a_homogeneously_deformed_lattice_touch() {
        let dx = 1.5e-6;
        let rot = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let flat = Matrix3::from_diagonal(&Vector3::new(1.8, 1.8, 0.31));
        for f in [flat, rot, rot * flat] {
            let def_grad = [f, f];
            let e = ellipsoids(0.5 * dx, &def_grad);
            for dir in [Vector3::x(), Vector3::y(), Vector3::z()] {
                let d = f * dir * dx;
                let (n, g) = e.gap(0, 1, &d).unwrap();
                assert!(g.abs() < 1e-12 * dx, "F = {f}, e = {dir}: gap {g}");
                assert!((n.norm() - 1.0).abs() < 1e-14);
            }
        }
    }

    /// The gap is a separating-plane test: at g ≥ 0 the plane normal to the line of centres
    /// separates the two ellipsoids, so no point of one lies inside the other (sampled on
    /// one's boundary, x = x_a + F_a r u for unit u, against |F_b⁻¹ (x − x_b)| ≥ r), for any
    /// two F; and two sheared ellipsoids that touch (centres F e dx apart) have g ≤ 0: the
    /// gap never calls touching or overlapping pinballs apart.
    #[test]
    fn a_non_negative_gap_separates_the_ellipsoids() {
        let r = 1.0;
        let fa = Matrix3::new(1.2, 0.4, -0.1, 0.05, 0.9, 0.3, 0.2, -0.15, 0.6);
        let fb = Matrix3::new(0.7, -0.3, 0.0, 0.2, 1.6, 0.1, 0.0, 0.4, 0.35);
        let def_grad = [fa, fb];
        let e = ellipsoids(r, &def_grad);
        let fb_inv = fb.try_inverse().unwrap();
        for dir in 0..40 {
            let n = fibonacci(dir, 40);
            // place b along −n from a at exactly the separating distance, g = 0
            let dist = e.extent(0, &n) + e.extent(1, &n);
            let xa = Vector3::zeros();
            let xb = xa - n * dist;
            let (_, g) = e.gap(0, 1, &(xa - xb)).unwrap();
            assert!(g.abs() < 1e-12);
            for k in 0..400 {
                let x = xa + fa * fibonacci(k, 400) * r;
                let inside = (fb_inv * (x - xb)).norm();
                assert!(
                    inside >= r * (1.0 - 1e-9),
                    "n = {n}: a point at {inside} of b"
                );
            }
        }
        let same = [fa, fa];
        let sheared = ellipsoids(r, &same);
        let mut below = 0;
        for dir in [Vector3::x(), Vector3::y(), Vector3::z()] {
            let (_, g) = sheared.gap(0, 1, &(fa * dir * 2.0 * r)).unwrap();
            assert!(g <= 1e-12, "touching sheared ellipsoids called apart: {g}");
            below += usize::from(g < -1e-3);
        }
        assert!(
            below > 0,
            "the sheared F should make the gap conservative somewhere"
        );
    }

    /// After a reference update the pinball is the initial sphere mapped by F F_ref (the
    /// update moves the reference, not the pinball): the extents are those of the product.
    #[test]
    fn extents_after_a_reference_update_are_those_of_the_product() {
        let f_ref = Matrix3::new(1.5, 0.2, 0.0, 0.0, 1.4, 0.1, 0.0, 0.0, 0.45);
        let f_inc = Matrix3::new(1.1, 0.0, 0.05, -0.1, 1.0, 0.0, 0.0, 0.02, 0.8);
        let (inc, reference, total) = ([f_inc], [f_ref], [f_inc * f_ref]);
        let moved = Ellipsoids {
            radius: 0.7,
            def_grad: &inc,
            reference: Some(&reference),
            spheres: None,
        };
        let direct = ellipsoids(0.7, &total);
        for n in [Vector3::x(), Vector3::new(0.6, 0.0, 0.8), Vector3::z()] {
            let (a, b) = (moved.extent(0, &n), direct.extent(0, &n));
            assert!((a - b).abs() < 1e-15 * b, "n = {n}: {a} against {b}");
        }
    }

    /// The bound is at or above every extent (sampled directions) and tight for a diagonal F.
    #[test]
    fn bounding_radius_covers_every_extent() {
        let f = Matrix3::new(1.2, 0.4, -0.1, 0.05, 0.9, 0.3, 0.2, -0.15, 0.6);
        let def_grad = [f, Matrix3::from_diagonal(&Vector3::new(2.0, 0.5, 0.3))];
        let e = ellipsoids(1.0, &def_grad);
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let n = fibonacci(k, 2000);
            assert!(e.extent(0, &n) <= e.bound(0));
            worst = worst.max(e.extent(1, &n));
        }
        assert!((e.bound(1) - 2.0).abs() < 1e-14);
        assert!(worst > 1.99 && worst <= 2.0);
    }
}
