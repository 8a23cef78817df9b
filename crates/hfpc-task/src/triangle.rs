//! The equilateral triangle the tool traces on the plane (spec §4).

use super::{ComplianceFrame, Plane, TaskError};
use crate::params::TaskConfig;
use nalgebra::{Vector2, Vector3};

/// An equilateral triangle on the contact plane, vertices A, B, C counter-clockwise in the
/// (t1, t2) basis of the compliance frame (spec §4).
///
/// Vertex k is C0 + ρ(cos a_k·t1 + sin a_k·t2), ρ = side/√3, a_k = a + k·120°; with the paper's
/// task (a = −90°, side 0.2 m) the in-plane vertices are A = (0, −0.1154701),
/// B = (0.1, 0.0577350), C = (−0.1, 0.0577350).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// The contact plane.
    pub plane: Plane,
    /// The compliance frame, origin at the centroid C0.
    pub frame: ComplianceFrame,
    /// Side length (m).
    pub side_m: f64,
    /// Vertices A, B, C in in-plane coordinates about C0 (m).
    pub vertices_in_plane_m: [Vector2<f64>; 3],
    /// Vertices A, B, C in the world frame (m).
    pub vertices_world_m: [Vector3<f64>; 3],
}

impl Triangle {
    /// Triangle of the given side about `centroid_m` (which must lie on the plane, within 1 µm),
    /// first vertex at `first_vertex_angle_rad` in the (t1, t2) basis.
    pub fn new(
        plane: Plane,
        centroid_m: Vector3<f64>,
        side_m: f64,
        first_vertex_angle_rad: f64,
    ) -> Result<Triangle, TaskError> {
        if !(side_m.is_finite() && side_m > 0.0) {
            return Err(TaskError::invalid(
                "task.triangle_side_m",
                format!("must be finite and > 0, got {side_m}"),
            ));
        }
        if !first_vertex_angle_rad.is_finite() {
            return Err(TaskError::invalid(
                "task.first_vertex_angle_deg",
                format!("must be finite, got {first_vertex_angle_rad}"),
            ));
        }
        if !centroid_m.iter().all(|v| v.is_finite()) {
            return Err(TaskError::invalid(
                "task.triangle_centroid_m",
                "must be finite",
            ));
        }
        let dist = plane.signed_distance(&centroid_m);
        if dist.abs() > 1e-6 {
            return Err(TaskError::invalid(
                "task.triangle_centroid_m",
                format!("must lie on the plane (distance {dist:.3e} m)"),
            ));
        }
        let frame = ComplianceFrame::new(&plane, centroid_m);
        let rho = side_m / 3f64.sqrt();
        let step = 2.0 * std::f64::consts::PI / 3.0;
        let mut vertices_in_plane_m = [Vector2::zeros(); 3];
        let mut vertices_world_m = [Vector3::zeros(); 3];
        for k in 0..3 {
            let a = first_vertex_angle_rad + step * k as f64;
            let (s, c) = a.sin_cos();
            vertices_in_plane_m[k] = Vector2::new(rho * c, rho * s);
            vertices_world_m[k] = frame.to_world(&vertices_in_plane_m[k]);
        }
        Ok(Triangle {
            plane,
            frame,
            side_m,
            vertices_in_plane_m,
            vertices_world_m,
        })
    }

    /// The triangle of the task section (spec §4).
    pub fn from_config(task: &TaskConfig) -> Result<Triangle, TaskError> {
        let plane = Plane::new(task.plane_normal, task.plane_offset).ok_or_else(|| {
            TaskError::invalid(
                "task.plane_normal",
                "must be finite and non-zero (with a finite task.plane_offset)",
            )
        })?;
        Triangle::new(
            plane,
            Vector3::from(task.triangle_centroid_m),
            task.triangle_side_m,
            task.first_vertex_angle_deg.to_radians(),
        )
    }

    /// Vertex `k mod 3` in in-plane coordinates (0 = A, 1 = B, 2 = C).
    pub fn vertex_in_plane(&self, k: usize) -> Vector2<f64> {
        self.vertices_in_plane_m[k % 3]
    }

    /// Vertex `k mod 3` in the world frame.
    pub fn vertex_world(&self, k: usize) -> Vector3<f64> {
        self.vertices_world_m[k % 3]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_triangle() -> Triangle {
        let plane = Plane::new([2.0, 1.0, 1.0], 1.0).unwrap();
        Triangle::new(
            plane,
            Vector3::new(-0.26, -0.13, -0.35),
            0.2,
            (-90f64).to_radians(),
        )
        .unwrap()
    }

    #[test]
    fn paper_vertices_match_spec() {
        let t = paper_triangle();
        let h = 0.2 / 3f64.sqrt();
        let expect_in_plane = [
            Vector2::new(0.0, -h),
            Vector2::new(0.1, 0.5 * h),
            Vector2::new(-0.1, 0.5 * h),
        ];
        for (v, e) in t.vertices_in_plane_m.iter().zip(expect_in_plane) {
            assert!((v - e).norm() < 1e-15);
        }
        assert!((t.vertices_in_plane_m[0] - Vector2::new(0.0, -0.1154701)).norm() < 1e-7);
        assert!((t.vertices_in_plane_m[1] - Vector2::new(0.1, 0.0577350)).norm() < 1e-7);
        let world = [
            Vector3::new(-0.30216, -0.15108, -0.24459),
            Vector3::new(-0.19420, -0.20890, -0.40270),
            Vector3::new(-0.28364, -0.03002, -0.40270),
        ];
        for (k, w) in world.iter().enumerate() {
            let v = t.vertices_world_m[k];
            assert!((v - w).norm() < 1e-5, "{k}: {v}");
            assert!(t.plane.signed_distance(&v).abs() < 1e-15);
            let e = t.vertex_world(k + 1) - t.vertex_world(k);
            assert!((e.norm() - 0.2).abs() < 1e-15);
        }
    }

    #[test]
    fn off_plane_centroid_and_bad_side_are_refused() {
        let plane = Plane::new([2.0, 1.0, 1.0], 1.0).unwrap();
        let e = Triangle::new(plane, Vector3::zeros(), 0.2, 0.0).unwrap_err();
        assert!(e.to_string().contains("task.triangle_centroid_m"), "{e}");
        let c = Vector3::new(-0.26, -0.13, -0.35);
        let e = Triangle::new(plane, c, -0.2, 0.0).unwrap_err();
        assert!(e.to_string().contains("task.triangle_side_m"), "{e}");
    }
}
