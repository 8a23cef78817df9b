//! Online estimate of the contact normal n̂ of a flat surface whose orientation is not known
//! exactly (`[normal_estimate]`, opt-in), feeding the compliance frame.
//!
//! **What is measured.** The bus's force sensor reports the scalar normal force λ only (spec §5,
//! `hfpc.ForceSensor`), not its direction, so the force-direction estimate of the literature
//! (n̂ = f/‖f‖, low-pass filtered) is not available here. What is available without any
//! parameter of the arm is the tool velocity v = J_v(q)q̇ (kinematics only). On a frictionless
//! rigid plane the tool slides in the plane, so the true normal n satisfies nᵀv = 0 at every
//! instant of contact: the velocity-orthogonality condition Yoshikawa & Sudou use to identify an
//! unknown constraint online (T. Yoshikawa, A. Sudou, "Dynamic hybrid position/force control of
//! robot manipulators — on-line estimation of unknown constraint", IEEE Trans. Robotics and
//! Automation 9(2), 1993: the constraint's normal from the measured motion, since the velocity
//! lies in the constraint's tangent space), in its least-squares form for a plane, and the
//! signal n̂ᵀv that drives the surface-normal estimate of Karayiannidis & Doulgeri
//! (Y. Karayiannidis, Z. Doulgeri, "Adaptive control of robot contact tasks with on-line
//! learning of planar surfaces", Automatica 45(10), 2009).
//!
//! **The law** (discrete, one update per control period T while λ > 0; v the measured tool
//! velocity, n_0 the nominal normal):
//!
//! ```text
//! w_k     = ‖v_k‖²/(‖v_k‖² + v0²)                          (information of this sample, < 1)
//! S_{k+1} = (1 − (T/τ) w_k) S_k + (T/τ) v_k v_kᵀ/(‖v_k‖² + v0²)   (low-passed information)
//! A       = S_{k+1} + μ (I − n_0 n_0ᵀ)                       (prior: stay at n_0 where unexcited)
//! n*      = unit eigenvector of A of the smallest eigenvalue, n*ᵀn̂_k ≥ 0
//!           (= argmin over unit n of nᵀS n + μ(1 − (n_0ᵀn)²): the weighted least squares of
//!            the orthogonality residuals n̂ᵀv_j over the remembered samples)
//! n̂_{k+1} = cone(normalise(n̂_k + ω_n T (n* − n̂_k)))         (first-order filter, ω_n T < 1)
//! ```
//!
//! Samples slower than v0 are not used at all (‖v_k‖ < v0: no update): at rest and in the
//! corners the velocity is the position loop's transient and, on a compliant contact, the
//! normal motion of the indentation (measured: without this gate the start transient of the
//! 30 %-wrong prior on the compliant contact turned n̂ to the cone's edge within 0.25 s and the
//! adaptive run diverged). S forgets only as fast as new information arrives, so the holds and
//! the corners keep what the edges taught; with memory τ longer than one edge the directions of
//! two edges are remembered together and span the plane, and then n* = n up to the prior's
//! bias ≈ (μ/s_min)·tilt (s_min the smaller in-plane eigenvalue of S). Along one straight edge
//! only the tilt about the axis across the edge is observable; n* then is the normal closest to
//! n_0 that is orthogonal to the edge. The cone n̂ᵀn_0 ≥ cos θ_max bounds the estimate. The
//! filter's rate is ≤ ω_n‖n* − n̂‖; the frame's rate Ṙ_c is neglected in J̇_c (quasi-static).
//!
//! **The frame.** The controller's compliance frame keeps the nominal tangents and takes n̂ as
//! its third row, R̂_c = [t1; t2; n̂] (non-orthogonal unless n̂ = n_0; the model of eq. 14 only
//! needs J_c = R̂_c J_v invertible): x_c = R̂_c(p − C0) keeps the reference's in-plane
//! coordinates (the triangle's projection on the nominal plane), and the third coordinate
//! n̂ᵀ(p − C0) is constant on the real plane when n̂ = n, as the model's ẋ_c = (ẋ_p, 0) (eq. 16a)
//! assumes. With f = R̂_cᵀF_ce the force dual to these coordinates, the contact force λn is
//! F_cint = (0, 0, λ) exactly when n̂ = n (eq. 16b); with the nominal n_0 a tilt θ leaves
//! ≈ λ sin θ in the in-plane channel and a normal tool velocity the model takes as zero.

use super::ControlError;
use crate::params::NormalEstimateConfig;
use nalgebra::{Matrix3, Vector3};

/// The online normal estimate (module doc). Fixed-size state: no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalEstimator {
    nominal: Vector3<f64>,
    n_hat: Vector3<f64>,
    info: Matrix3<f64>,
    prior: Matrix3<f64>,
    /// T/τ.
    alpha: f64,
    /// ω_n T.
    beta: f64,
    /// v0² (m²/s²).
    v0_sq: f64,
    cos_max: f64,
    sin_max: f64,
    updates: u64,
}

impl NormalEstimator {
    /// An estimate starting at the nominal normal `nominal`, updated every `period_s`.
    pub fn new(
        cfg: &NormalEstimateConfig,
        nominal: Vector3<f64>,
        period_s: f64,
    ) -> Result<NormalEstimator, ControlError> {
        let bad = |key: &str, message: String| Err(ControlError::config(key, message));
        if !(cfg.memory_s.is_finite() && cfg.memory_s >= period_s) {
            return bad(
                "normal_estimate.memory_s",
                format!(
                    "must be finite and >= T = {period_s} s, got {}",
                    cfg.memory_s
                ),
            );
        }
        let beta = cfg.bandwidth_per_s * period_s;
        if !(beta.is_finite() && beta > 0.0 && beta < 1.0) {
            return bad(
                "normal_estimate.bandwidth_per_s",
                format!(
                    "ω_n·T must be in (0, 1), got {} 1/s × {period_s} s",
                    cfg.bandwidth_per_s
                ),
            );
        }
        if !(cfg.min_speed_mps.is_finite() && cfg.min_speed_mps > 0.0) {
            return bad(
                "normal_estimate.min_speed_mps",
                format!("must be finite and > 0, got {}", cfg.min_speed_mps),
            );
        }
        if !(cfg.prior_weight.is_finite() && cfg.prior_weight > 0.0) {
            return bad(
                "normal_estimate.prior_weight",
                format!("must be finite and > 0, got {}", cfg.prior_weight),
            );
        }
        if !(cfg.max_tilt_deg > 0.0 && cfg.max_tilt_deg < 90.0) {
            return bad(
                "normal_estimate.max_tilt_deg",
                format!("must be in (0, 90), got {}", cfg.max_tilt_deg),
            );
        }
        let norm = nominal.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return bad("task.plane_normal", "must be finite and non-zero".into());
        }
        let n0 = nominal / norm;
        let theta = cfg.max_tilt_deg.to_radians();
        Ok(NormalEstimator {
            nominal: n0,
            n_hat: n0,
            info: Matrix3::zeros(),
            prior: (Matrix3::identity() - n0 * n0.transpose()) * cfg.prior_weight,
            alpha: period_s / cfg.memory_s,
            beta,
            v0_sq: cfg.min_speed_mps * cfg.min_speed_mps,
            cos_max: theta.cos(),
            sin_max: theta.sin(),
            updates: 0,
        })
    }

    /// The current estimate n̂ (unit).
    pub fn normal(&self) -> Vector3<f64> {
        self.n_hat
    }

    /// The nominal normal n_0 it started from.
    pub fn nominal(&self) -> Vector3<f64> {
        self.nominal
    }

    /// Angle between n̂ and the nominal normal (rad).
    pub fn tilt_rad(&self) -> f64 {
        self.n_hat.dot(&self.nominal).clamp(-1.0, 1.0).acos()
    }

    /// Updates taken (periods in contact with a finite velocity).
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// One period's update from the measured tool velocity v = J_v q̇ (world, m/s) and the
    /// measured normal force λ (N): only in contact (λ > 0) and with finite inputs; otherwise
    /// n̂ is held. Returns whether an update was taken. No allocation (3×3 on the stack).
    pub fn update(&mut self, tool_velocity_mps: &Vector3<f64>, normal_force_n: f64) -> bool {
        if !(normal_force_n > 0.0 && tool_velocity_mps.iter().all(|v| v.is_finite())) {
            return false;
        }
        let v = tool_velocity_mps;
        // Below v0 the velocity is the controller's transient (and, on a compliant contact,
        // the normal motion of the indentation), not sliding along the surface: no update.
        if v.norm_squared() < self.v0_sq {
            return false;
        }
        let denom = v.norm_squared() + self.v0_sq;
        let w = v.norm_squared() / denom;
        let info = self.info * (1.0 - self.alpha * w) + (v * v.transpose()) * (self.alpha / denom);
        let eig = nalgebra::SymmetricEigen::new(info + self.prior);
        let mut k = 0;
        for j in 1..3 {
            if eig.eigenvalues[j] < eig.eigenvalues[k] {
                k = j;
            }
        }
        let mut target: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        if target.dot(&self.n_hat) < 0.0 {
            target = -target;
        }
        let next = self.n_hat + (target - self.n_hat) * self.beta;
        let norm = next.norm();
        if !(norm.is_finite() && norm > 0.0 && info.iter().all(|x| x.is_finite())) {
            return false;
        }
        self.info = info;
        self.n_hat = self.project_into_cone(next / norm);
        self.updates += 1;
        true
    }

    /// Projection of a unit vector into the cone uᵀn_0 ≥ cos θ_max (onto its boundary along
    /// the great circle through n_0 when outside).
    fn project_into_cone(&self, u: Vector3<f64>) -> Vector3<f64> {
        let c = u.dot(&self.nominal);
        if c >= self.cos_max {
            return u;
        }
        let across = u - self.nominal * c;
        let s = across.norm();
        if s > 1e-12 {
            self.nominal * self.cos_max + across * (self.sin_max / s)
        } else {
            self.nominal
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(bandwidth: f64) -> NormalEstimateConfig {
        NormalEstimateConfig {
            enabled: true,
            bandwidth_per_s: bandwidth,
            ..NormalEstimateConfig::default()
        }
    }

    /// Velocities along the three edges of a triangle on a plane tilted by 5° from n_0: the
    /// estimate converges to the true normal, not to something only orthogonal to one edge.
    #[test]
    fn converges_to_the_tilted_normal_from_edges_in_two_directions() {
        let n0 = Vector3::new(2.0, 1.0, 1.0).normalize();
        let t1 = Vector3::new(1.0, -2.0, 0.0).normalize();
        let t2 = n0.cross(&t1);
        let th = 5f64.to_radians();
        let n = n0 * th.cos() + t1.cross(&n0) * th.sin();
        // True tangents of the tilted plane.
        let u1 = t1;
        let u2 = n.cross(&u1);
        let mut est = NormalEstimator::new(&cfg(20.0), n0, 1e-3).unwrap();
        let angle = |e: &NormalEstimator| e.normal().dot(&n).clamp(-1.0, 1.0).acos();
        assert!((angle(&est) - th).abs() < 1e-12);
        // Along the edge parallel to the tilt axis nothing can be learned.
        for _ in 0..800 {
            assert!(est.update(&(u1 * 0.25), 10.0));
        }
        assert!((angle(&est) - th).abs() < 1e-9, "{}", angle(&est));
        // One edge across the axis (60° from it) removes most of the error.
        let dir = u1 * 0.5 + u2 * (3f64.sqrt() / 2.0);
        for _ in 0..800 {
            est.update(&(dir * 0.25), 10.0);
        }
        let a = angle(&est);
        // The prior's bias is ≈ μ/s_min·θ with s_min ≈ 0.25 here: 0.02°.
        assert!(a < 1e-3, "after one crossing edge: {a}");
        assert!((est.normal().norm() - 1.0).abs() < 1e-12);
        let _ = t2;
    }

    #[test]
    fn holds_out_of_contact_at_rest_and_on_bad_input() {
        let n0 = Vector3::new(0.0, 0.0, 1.0);
        let mut est = NormalEstimator::new(&cfg(20.0), n0, 1e-3).unwrap();
        let v = Vector3::new(0.2, 0.0, 0.05);
        assert!(!est.update(&v, 0.0));
        assert!(!est.update(&Vector3::new(f64::NAN, 0.0, 0.0), 10.0));
        assert_eq!(est.normal(), n0);
        // Slower than v0 (the transients, the indentation of a compliant contact): held.
        assert!(!est.update(&Vector3::new(0.01, 0.0, 0.02), 10.0));
        assert_eq!(est.normal(), n0);
    }

    #[test]
    fn stays_in_the_cone() {
        let n0 = Vector3::new(0.0, 0.0, 1.0);
        let mut est = NormalEstimator::new(&cfg(900.0), n0, 1e-3).unwrap();
        // A velocity that asks for a normal 60° away.
        let v = Vector3::new(3f64.sqrt() / 2.0, 0.0, 0.5) * 0.3;
        for _ in 0..5000 {
            est.update(&v, 10.0);
        }
        assert!(est.tilt_rad() <= 20f64.to_radians() + 1e-12);
        assert!(est.tilt_rad() > 19.9f64.to_radians());
    }

    #[test]
    fn bad_settings_name_the_key() {
        let n0 = Vector3::new(0.0, 0.0, 1.0);
        for (c, key) in [
            (cfg(1000.0), "normal_estimate.bandwidth_per_s"),
            (
                NormalEstimateConfig {
                    min_speed_mps: 0.0,
                    ..cfg(1.0)
                },
                "normal_estimate.min_speed_mps",
            ),
            (
                NormalEstimateConfig {
                    max_tilt_deg: 90.0,
                    ..cfg(1.0)
                },
                "normal_estimate.max_tilt_deg",
            ),
        ] {
            let e = NormalEstimator::new(&c, n0, 1e-3).unwrap_err();
            assert!(e.to_string().contains(key), "{e}");
        }
    }
}
