//! The contact plane and its compliance frame (spec §4; paper eqs. 11–16).
//!
//! For a flat plane the paper's T(r) = I and L = R_cᵀ are constant (spec §7.1).

use nalgebra::{Matrix3, Vector2, Vector3};

/// A plane a·p + d = 0 with its unit normal pointing to the robot side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal n.
    pub normal: Vector3<f64>,
    /// Offset of the unit-normal form: φ(p) = n·p + offset.
    pub offset_m: f64,
}

impl Plane {
    /// Plane a·p + d = 0 (a need not be unit; it must not be zero).
    pub fn new(a: [f64; 3], d: f64) -> Option<Plane> {
        let a = Vector3::from(a);
        let norm = a.norm();
        if norm.is_nan() || norm <= 1e-12 || !d.is_finite() {
            return None;
        }
        Some(Plane {
            normal: a / norm,
            offset_m: d / norm,
        })
    }

    /// Signed distance φ = n·p + d (m), > 0 on the robot side (spec §4).
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) + self.offset_m
    }

    /// This plane rotated by `angle_rad` about the line through `point` along `axis`.
    /// Only the component of `axis` in the plane counts (a = normalise(axis − n(n·axis)));
    /// Rodrigues' formula with a ⟂ n gives n' = n cos θ + (a × n) sin θ, and the offset puts
    /// `point` on the rotated plane: d' = −n'·point. `None` when `axis` is (nearly) parallel
    /// to n or anything is not finite.
    pub fn tilted(&self, axis: Vector3<f64>, point: Vector3<f64>, angle_rad: f64) -> Option<Plane> {
        let n = self.normal;
        let a = axis - n * n.dot(&axis);
        let norm = a.norm();
        if !(norm.is_finite() && norm > 1e-9 * axis.norm()) || norm == 0.0 {
            return None;
        }
        if !(angle_rad.is_finite() && point.iter().all(|v| v.is_finite())) {
            return None;
        }
        let a = a / norm;
        let normal = n * angle_rad.cos() + a.cross(&n) * angle_rad.sin();
        Some(Plane {
            normal,
            offset_m: -normal.dot(&point),
        })
    }
}

/// Compliance frame: rows R_c = [t1; t2; n] and the in-plane origin C0 (spec §4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComplianceFrame {
    /// Rotation world → compliance frame, rows t1, t2, n.
    pub rotation: Matrix3<f64>,
    /// Origin C0 of the in-plane coordinates (on the plane).
    pub origin: Vector3<f64>,
}

impl ComplianceFrame {
    /// t1 = normalise(n × ẑ) (x̂ if n ∥ ẑ), t2 = n × t1: for the paper's plane
    /// t1 = (1, −2, 0)/√5, t2 = (2, 1, −5)/√30 (spec §4).
    pub fn new(plane: &Plane, origin: Vector3<f64>) -> ComplianceFrame {
        let n = plane.normal;
        let mut t1 = n.cross(&Vector3::z());
        if t1.norm() < 1e-9 {
            t1 = Vector3::x() - n * n.x;
        }
        let t1 = t1.normalize();
        let t2 = n.cross(&t1);
        ComplianceFrame {
            rotation: Matrix3::from_rows(&[t1.transpose(), t2.transpose(), n.transpose()]),
            origin,
        }
    }

    /// Tangent t1.
    pub fn t1(&self) -> Vector3<f64> {
        self.rotation.row(0).transpose()
    }
    /// Tangent t2.
    pub fn t2(&self) -> Vector3<f64> {
        self.rotation.row(1).transpose()
    }
    /// Normal n.
    pub fn normal(&self) -> Vector3<f64> {
        self.rotation.row(2).transpose()
    }

    /// In-plane coordinates x_p = R_c[0:2](p − C0).
    pub fn in_plane(&self, p: &Vector3<f64>) -> Vector2<f64> {
        let d = p - self.origin;
        Vector2::new(self.t1().dot(&d), self.t2().dot(&d))
    }

    /// World point of in-plane coordinates (on the plane through C0).
    pub fn to_world(&self, xp: &Vector2<f64>) -> Vector3<f64> {
        self.origin + self.t1() * xp.x + self.t2() * xp.y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_frame_matches_spec() {
        let plane = Plane::new([2.0, 1.0, 1.0], 1.0).unwrap();
        let f = ComplianceFrame::new(&plane, Vector3::new(-0.26, -0.13, -0.35));
        let t1 = Vector3::new(1.0, -2.0, 0.0) / 5f64.sqrt();
        let t2 = Vector3::new(2.0, 1.0, -5.0) / 30f64.sqrt();
        assert!((f.t1() - t1).norm() < 1e-15);
        assert!((f.t2() - t2).norm() < 1e-15);
        assert!((f.rotation * f.rotation.transpose() - Matrix3::identity()).norm() < 1e-14);
        // C0 lies on the plane; the robot base is on the positive side.
        assert!(plane.signed_distance(&f.origin).abs() < 1e-15);
        assert!((plane.signed_distance(&Vector3::zeros()) - 1.0 / 6f64.sqrt()).abs() < 1e-15);
        // Vertex A of spec §4: in-plane (0, −0.1154701).
        let a = Vector3::new(-0.30216, -0.15108, -0.24459);
        let xp = f.in_plane(&a);
        assert!((xp - Vector2::new(0.0, -0.2 / 3f64.sqrt())).norm() < 2e-5);
    }

    #[test]
    fn tilted_plane_keeps_the_axis_and_turns_the_normal_by_the_angle() {
        let plane = Plane::new([2.0, 1.0, 1.0], 1.0).unwrap();
        let f = ComplianceFrame::new(&plane, Vector3::new(-0.26, -0.13, -0.35));
        let a = f.to_world(&Vector2::new(0.0, -0.2 / 3f64.sqrt()));
        let angle = 5f64.to_radians();
        // The axis may have a normal component: only its in-plane part counts.
        let t = plane
            .tilted(f.t1() * 2.0 + f.normal() * 0.3, a, angle)
            .unwrap();
        assert!((t.normal.norm() - 1.0).abs() < 1e-15);
        assert!((t.normal.dot(&plane.normal) - angle.cos()).abs() < 1e-15);
        // Points on the axis lie on both planes; a point off the axis by s along t2 is
        // s·sin θ from the tilted plane.
        for s in [-0.1, 0.05, 0.2] {
            assert!(t.signed_distance(&(a + f.t1() * s)).abs() < 1e-15);
            let off = a + f.t2() * s;
            assert!((t.signed_distance(&off).abs() - s.abs() * angle.sin()).abs() < 1e-15);
        }
        assert!(plane.tilted(plane.normal, a, angle).is_none());
        assert!(plane.tilted(f.t1(), a, f64::NAN).is_none());
    }

    #[test]
    fn zero_normal_is_refused() {
        assert!(Plane::new([0.0; 3], 1.0).is_none());
        assert!(Plane::new([1.0, 0.0, 0.0], f64::NAN).is_none());
    }
}
