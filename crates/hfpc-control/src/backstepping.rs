//! Position channel: 3rd-order backstepping in the tangent plane (spec §7.2, paper eqs. 20–23
//! and their adaptive form 31–32).
//!
//! States (eq. 20): x1 = x_p, x2 = ẋ_p, x3 = F1 (the in-plane motor force). With
//! e1 = x_p − x_pd, e2 = ẋ_p − ẋ_pd (eq. 22):
//! ξ1 = e1, ξ2 = e2 + K1 e1 (eq. 31a–b),
//! a_r = ẍ_pd − K1 e2 − K2 ξ2 − ξ1, α2 = Ĥ11 a_r + n̂1 (the virtual F1),
//! ξ3 = Ĥ11⁻¹(F1 − α2) (eq. 31c), ẍ_p,est = a_r + ξ3,
//! and the desired in-plane motor-force rate (eq. 23/32 without the actuator model, which is
//! inverted separately, spec §7.2/§7.4)
//! w1 = α̇2 + Ḣ11 ξ3 + Ĥ11(−K3 ξ3 − ξ2),
//! which makes ξ̇ = A_s ξ with A_s = [[−K1, I, 0], [−I, −K2, I], [0, −I, −K3]] (eq. 37).

use super::ControlError;
use crate::params::ControllerConfig;
use nalgebra::{Matrix2, Matrix6, SMatrix, Vector2, Vector6};

/// Backstepping gains K1, K2, K3 (1/s), scalar multiples of I₂ (spec §7.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BacksteppingGains {
    /// K1 (1/s).
    pub k1: f64,
    /// K2 (1/s).
    pub k2: f64,
    /// K3 (1/s).
    pub k3: f64,
}

impl BacksteppingGains {
    /// From `controller.k{1,2,3}_per_s`; each must be finite and > 0 (A_s Hurwitz).
    pub fn from_config(c: &ControllerConfig) -> Result<BacksteppingGains, ControlError> {
        for (key, v) in [
            ("controller.k1_per_s", c.k1_per_s),
            ("controller.k2_per_s", c.k2_per_s),
            ("controller.k3_per_s", c.k3_per_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControlError::config(
                    key,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(BacksteppingGains {
            k1: c.k1_per_s,
            k2: c.k2_per_s,
            k3: c.k3_per_s,
        })
    }

    /// The error-system matrix A_s of eq. (37) for ξ = (ξ1, ξ2, ξ3) ∈ R⁶ (without the force
    /// row, which the spec's force law handles separately, spec §7.5).
    /// A_s + A_sᵀ = −2 diag(K) < 0 (the paper's claim A_s = A_sᵀ in (44) is false, spec §7.5).
    pub fn error_matrix(&self) -> Matrix6<f64> {
        let mut a = Matrix6::zeros();
        for k in 0..2 {
            a[(k, k)] = -self.k1;
            a[(k, 2 + k)] = 1.0;
            a[(2 + k, k)] = -1.0;
            a[(2 + k, 2 + k)] = -self.k2;
            a[(2 + k, 4 + k)] = 1.0;
            a[(4 + k, 2 + k)] = -1.0;
            a[(4 + k, 4 + k)] = -self.k3;
        }
        a
    }
}

/// Tracking errors and the stabilising acceleration of the first two backstepping steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionErrors {
    /// e1 = ξ1 = x_p − x_pd (m).
    pub e1: Vector2<f64>,
    /// e2 = ẋ_p − ẋ_pd (m/s).
    pub e2: Vector2<f64>,
    /// ξ2 = e2 + K1 e1 (eq. 31b).
    pub xi2: Vector2<f64>,
    /// a_r = ẍ_pd − K1 e2 − K2 ξ2 − ξ1: the acceleration that makes ξ̇1 = −K1ξ1 + ξ2 and
    /// ξ̇2 = −ξ1 − K2ξ2 (m/s²).
    pub a_r: Vector2<f64>,
}

impl PositionErrors {
    /// e1, e2, ξ2, a_r from the measured in-plane state and the reference (spec §7.2).
    pub fn new(
        x_p: &Vector2<f64>,
        xd_p: &Vector2<f64>,
        x_pd: &Vector2<f64>,
        xd_pd: &Vector2<f64>,
        xdd_pd: &Vector2<f64>,
        g: &BacksteppingGains,
    ) -> PositionErrors {
        let e1 = x_p - x_pd;
        let e2 = xd_p - xd_pd;
        let xi2 = e2 + e1 * g.k1;
        let a_r = xdd_pd - e2 * g.k1 - xi2 * g.k2 - e1;
        PositionErrors { e1, e2, xi2, a_r }
    }

    /// ȧ_r along the estimated flow, analytic: with ė2 = ẍ_p,est − ẍ_pd,
    /// ȧ_r = x⃛_pd − K1 ė2 − K2(ė2 + K1 e2) − e2. The reference enters only through its jerk
    /// here, so no reference evaluation at t ± δ is needed.
    pub fn a_r_rate(
        &self,
        xdd_p_est: &Vector2<f64>,
        xdd_pd: &Vector2<f64>,
        xddd_pd: &Vector2<f64>,
        g: &BacksteppingGains,
    ) -> Vector2<f64> {
        let e2_dot = xdd_p_est - xdd_pd;
        let xi2_dot = e2_dot + self.e2 * g.k1;
        xddd_pd - e2_dot * g.k1 - xi2_dot * g.k2 - self.e2
    }
}

/// w1 = α̇2 + Ḣ11 ξ3 + Ĥ11(−K3 ξ3 − ξ2): the in-plane motor-force rate that gives
/// ξ̇3 = −K3ξ3 − ξ2 (spec §7.2; eq. 32 with the actuator inverted separately).
pub fn in_plane_force_rate(
    alpha2_dot: &Vector2<f64>,
    h11: &Matrix2<f64>,
    h11_dot: &Matrix2<f64>,
    xi2: &Vector2<f64>,
    xi3: &Vector2<f64>,
    g: &BacksteppingGains,
) -> Vector2<f64> {
    alpha2_dot + h11_dot * xi3 + h11 * (-xi3 * g.k3 - xi2)
}

/// Stack ξ = (ξ1, ξ2, ξ3) (eq. 37).
pub fn stack_xi(xi1: &Vector2<f64>, xi2: &Vector2<f64>, xi3: &Vector2<f64>) -> Vector6<f64> {
    Vector6::new(xi1.x, xi1.y, xi2.x, xi2.y, xi3.x, xi3.y)
}

/// Exact zero-order-hold discretisation of ẋ = A x + b (b constant over T):
/// returns (e^{AT}, A⁻¹(e^{AT} − I)) from the exponential of the augmented matrix
/// [[A, I], \[0, 0\]]·T (Padé scaling-and-squaring; no cancellation in A⁻¹(e^{AT} − I)).
pub fn zoh_discretise(a: &Matrix6<f64>, period_s: f64) -> (Matrix6<f64>, Matrix6<f64>) {
    let mut m = SMatrix::<f64, 12, 12>::zeros();
    for r in 0..6 {
        for c in 0..6 {
            m[(r, c)] = a[(r, c)] * period_s;
        }
        m[(r, 6 + r)] = period_s;
    }
    let e = m.exp();
    let phi = e.fixed_view::<6, 6>(0, 0).into_owned();
    let gamma = e.fixed_view::<6, 6>(0, 6).into_owned();
    (phi, gamma)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> BacksteppingGains {
        BacksteppingGains {
            k1: 40.0,
            k2: 40.0,
            k3: 40.0,
        }
    }

    #[test]
    fn error_matrix_is_hurwitz_with_negative_symmetric_part() {
        let a = gains().error_matrix();
        let s = a + a.transpose();
        let expected = Matrix6::from_diagonal(&Vector6::repeat(-80.0));
        assert!((s - expected).norm() < 1e-12);
        let eig = a.complex_eigenvalues();
        assert!(eig.iter().all(|l| l.re < 0.0), "{eig:?}");
    }

    #[test]
    fn backstepping_error_dynamics_follow_a_s() {
        // With ẍ_p = a_r + ξ3 and ξ̇3 given, ξ̇1, ξ̇2 must equal rows 1–2 of A_s ξ.
        let g = gains();
        let xp = Vector2::new(0.01, -0.02);
        let xdp = Vector2::new(0.3, 0.1);
        let xpd = Vector2::new(0.0, 0.001);
        let xdpd = Vector2::new(0.25, 0.05);
        let xddpd = Vector2::new(1.0, -2.0);
        let e = PositionErrors::new(&xp, &xdp, &xpd, &xdpd, &xddpd, &g);
        let xi3 = Vector2::new(0.5, -0.25);
        let xdd = e.a_r + xi3;
        let xi1_dot = e.e2;
        let xi2_dot = (xdd - xddpd) + e.e2 * g.k1;
        let xi = stack_xi(&e.e1, &e.xi2, &xi3);
        let rhs = g.error_matrix() * xi;
        assert!((xi1_dot - rhs.fixed_rows::<2>(0)).norm() < 1e-12);
        assert!((xi2_dot - rhs.fixed_rows::<2>(2)).norm() < 1e-12);
    }

    #[test]
    fn zoh_discretisation_matches_series() {
        let a = gains().error_matrix();
        let t = 1e-3;
        let (phi, gam) = zoh_discretise(&a, t);
        // Taylor series to high order (‖A T‖ ≈ 0.04: converges fast).
        let mut term = Matrix6::identity();
        let mut phi_s = Matrix6::identity();
        let mut gam_s = Matrix6::identity() * t;
        for k in 1..20 {
            term = term * a * t / k as f64;
            phi_s += term;
            gam_s += term * t / (k + 1) as f64;
        }
        assert!((phi - phi_s).norm() < 1e-14, "{}", (phi - phi_s).norm());
        assert!((gam - gam_s).norm() < 1e-17, "{}", (gam - gam_s).norm());
    }
}
