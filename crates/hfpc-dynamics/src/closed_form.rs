//! Closed-form dynamics of the locked 3-joint `paper4dof` (spec §1, §3): an independent
//! cross-check of the generic algorithms and of the named base parameters.

use nalgebra::{Matrix3, SMatrix, Vector3};

/// Constants of spec §1 (SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paper4dof {
    /// Joint-2 height above joint 1's frame, l1 (m).
    pub l1: f64,
    /// Joint-3 offset along link 2's x, l2 (m).
    pub l2: f64,
    /// Joint-4 offset along link 3's y, l3 (m).
    pub l3: f64,
    /// Tool offset along link 4's z (m).
    pub tool: f64,
    /// Base height of joint 1's origin (m, negative: below the world origin).
    pub z0: f64,
    /// Masses m1..m4 (kg).
    pub m: [f64; 4],
    /// COM of link 2 along x, x2 (m).
    pub x2: f64,
    /// COM of link 3 along y, y3 (m).
    pub y3: f64,
    /// COM of link 4 along z, z4 (m).
    pub z4: f64,
    /// Link 2 COM inertia diagonal (kg·m²).
    pub i2: [f64; 3],
    /// Link 3 COM inertia diagonal (kg·m²).
    pub i3: [f64; 3],
    /// Link 4 COM inertia diagonal (kg·m²).
    pub i4: [f64; 3],
    /// Gravity magnitude g0 (m/s²).
    pub g0: f64,
}

impl Default for Paper4dof {
    fn default() -> Self {
        Self::SPEC
    }
}

impl Paper4dof {
    /// The values of spec §1.
    pub const SPEC: Paper4dof = Paper4dof {
        l1: 0.1731,
        l2: 0.11229,
        l3: 0.1769,
        tool: 0.10,
        z0: -0.60,
        m: [3.75, 2.5, 9.165, 1.151],
        x2: 0.1151,
        y3: 0.2301,
        z4: 0.05,
        i2: [0.005, 0.028, 0.03],
        i3: [0.04, 0.01, 0.04],
        i4: [0.07, 0.07, 0.09165],
        g0: 9.81,
    };

    /// The five base parameters π of spec §3 computed from the constants.
    pub fn pi(&self) -> [f64; 5] {
        let [m1, m2, m3, m4] = self.m;
        let a4 = self.l3 + self.z4;
        let (ix3, iy3, iz3) = (self.i3[0], self.i3[1], self.i3[2]);
        let (ix4, iy4, iz4) = (self.i4[0], self.i4[1], self.i4[2]);
        let iz2 = self.i2[2];
        let pi1 = m1 + m2 + m3 + m4;
        let pi2 = m3 * self.y3 + m4 * a4;
        let common = m3 * self.y3 * self.y3 + m4 * a4 * a4;
        let pi3 = iz2 + m2 * self.x2 * self.x2 + (m3 + m4) * self.l2 * self.l2 + common + ix3 + ix4;
        let pi4 = common + ix3 + ix4 - iy3 - iz4;
        let pi5 = iz3 + iy4 + common;
        [pi1, pi2, pi3, pi4, pi5]
    }

    /// Tool tip p(q) (spec §1).
    pub fn tool_point(&self, q: &Vector3<f64>) -> Vector3<f64> {
        let l = self.l3 + self.tool;
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        let r = self.l2 + l * c3;
        Vector3::new(r * c2, r * s2, self.z0 + q[0] + self.l1 - l * s3)
    }

    /// D(q) (spec §3).
    pub fn mass_matrix(&self, pi: &[f64; 5], q: &Vector3<f64>) -> Matrix3<f64> {
        let (s3, c3) = q[2].sin_cos();
        Matrix3::new(
            pi[0],
            0.0,
            -pi[1] * c3,
            0.0,
            pi[2] + 2.0 * self.l2 * pi[1] * c3 - pi[3] * s3 * s3,
            0.0,
            -pi[1] * c3,
            0.0,
            pi[4],
        )
    }

    /// C(q, q̇) q̇ (spec §3).
    pub fn coriolis_qd(&self, pi: &[f64; 5], q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector3<f64> {
        let (s3, c3) = q[2].sin_cos();
        let k = self.l2 * pi[1] + pi[3] * c3;
        Vector3::new(
            pi[1] * s3 * qd[2] * qd[2],
            -2.0 * s3 * k * qd[1] * qd[2],
            s3 * k * qd[1] * qd[1],
        )
    }

    /// g(q) (spec §3).
    pub fn gravity(&self, pi: &[f64; 5], q: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(pi[0] * self.g0, 0.0, -pi[1] * self.g0 * q[2].cos())
    }

    /// Regressor Y(q, q̇, q̈) (3×5): D q̈ + C q̇ + g = Y π, columns in the spec's π order.
    pub fn regressor(
        &self,
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
    ) -> SMatrix<f64, 3, 5> {
        let (s3, c3) = q[2].sin_cos();
        let l2 = self.l2;
        let g0 = self.g0;
        SMatrix::<f64, 3, 5>::from_row_slice(&[
            qdd[0] + g0,
            -c3 * qdd[2] + s3 * qd[2] * qd[2],
            0.0,
            0.0,
            0.0,
            0.0,
            2.0 * l2 * c3 * qdd[1] - 2.0 * s3 * l2 * qd[1] * qd[2],
            qdd[1],
            -s3 * s3 * qdd[1] - 2.0 * s3 * c3 * qd[1] * qd[2],
            0.0,
            0.0,
            -c3 * qdd[0] + s3 * l2 * qd[1] * qd[1] - g0 * c3,
            0.0,
            s3 * c3 * qd[1] * qd[1],
            qdd[2],
        ])
    }

    /// τ = D q̈ + C q̇ + g.
    pub fn inverse_dynamics(
        &self,
        pi: &[f64; 5],
        q: &Vector3<f64>,
        qd: &Vector3<f64>,
        qdd: &Vector3<f64>,
    ) -> Vector3<f64> {
        self.mass_matrix(pi, q) * qdd + self.coriolis_qd(pi, q, qd) + self.gravity(pi, q)
    }
}
