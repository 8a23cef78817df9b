//! Normal-force channel (spec §7.3, paper eqs. 24–28).
//!
//! The normal row of the compliance-frame model (eq. 19a) with ẍ_f = 0 reads
//! λ = H21 ẍ_p + n2 − F2, with λ the force sensor (> 0 when pressing, spec §5) and F2 the normal
//! component of the motor force F_ce. Eq. (24) inverts a 1×2 block and cannot be used as written;
//! its structure v2 = v21 + v22 (eq. 25) is kept:
//! - v21 (eq. 26) compensates the interaction: F2* = Ĥ21 ẍ_p,est + n̂2 − f_d (the F2 that gives
//!   λ = f_d), with the feed-forward dF2*/dt = d/dt[Ĥ21(a_r + ξ3) + n̂2] along the estimated flow
//!   with ξ3 held fixed;
//! - v22 (eq. 28) is the proportional law F2c = F2* + k_F(λ − f_d);
//!
//! and the normal motor-force rate is w2 = (F2c − F2)/τ_F + dF2*/dt with τ_F = (1 + k_F)T.
//! With an exact model λ − f_d = F2* − F2, so (λ − f_d)˙ = −(λ − f_d)/T: condition (30) becomes
//! k_F > 0.

use super::ControlError;
use crate::params::ControllerConfig;
use nalgebra::{RowVector2, Vector2};

/// Force-law constants: k_F, f_d and τ_F = (1 + k_F)T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceLaw {
    /// k_F (the paper's K_p, eq. 28), dimensionless, > 0.
    pub gain: f64,
    /// Desired normal force f_d (N), > 0 pressing.
    pub desired_force_n: f64,
    /// τ_F = (1 + k_F)T (s).
    pub time_constant_s: f64,
}

impl ForceLaw {
    /// From `controller.force_gain`, `controller.period_s` and `task.desired_force_n`.
    pub fn new(c: &ControllerConfig, desired_force_n: f64) -> Result<ForceLaw, ControlError> {
        if !(c.force_gain.is_finite() && c.force_gain > 0.0) {
            return Err(ControlError::config(
                "controller.force_gain",
                format!(
                    "condition (30) requires k_F > 0 (spec §7.3), got {}",
                    c.force_gain
                ),
            ));
        }
        if !(c.period_s.is_finite() && c.period_s > 0.0) {
            return Err(ControlError::config(
                "controller.period_s",
                format!("must be finite and > 0, got {}", c.period_s),
            ));
        }
        if !desired_force_n.is_finite() {
            return Err(ControlError::config(
                "task.desired_force_n",
                format!("must be finite, got {desired_force_n}"),
            ));
        }
        Ok(ForceLaw {
            gain: c.force_gain,
            desired_force_n,
            time_constant_s: (1.0 + c.force_gain) * c.period_s,
        })
    }

    /// F2* = Ĥ21 ẍ_p,est + n̂2 − f_d (v21 of eq. 26).
    pub fn interaction_force(
        &self,
        h21: &RowVector2<f64>,
        xdd_p_est: &Vector2<f64>,
        n2: f64,
    ) -> f64 {
        (h21 * xdd_p_est)[0] + n2 - self.desired_force_n
    }

    /// dF2*/dt = Ḣ21(a_r + ξ3) + Ĥ21 ȧ_r + ṅ2: the derivative of Ĥ21(a_r + ξ3) + n̂2 along the
    /// estimated flow with ξ3 held fixed (f_d constant), given Ḣ21, ṅ2 along the flow and ȧ_r.
    pub fn interaction_force_rate(
        h21: &RowVector2<f64>,
        h21_dot: &RowVector2<f64>,
        xdd_p_est: &Vector2<f64>,
        a_r_dot: &Vector2<f64>,
        n2_dot: f64,
    ) -> f64 {
        (h21_dot * xdd_p_est)[0] + (h21 * a_r_dot)[0] + n2_dot
    }

    /// F2c = F2* + k_F(λ − f_d) (v22 of eq. 28, sign per spec §7.3: pressing too hard raises F2,
    /// i.e. pulls the tool back along +n).
    pub fn commanded_force(&self, f2_star: f64, normal_force_n: f64) -> f64 {
        f2_star + self.gain * (normal_force_n - self.desired_force_n)
    }

    /// w2 = (F2c − F2)/τ_F + dF2*/dt: the normal motor-force rate.
    pub fn normal_force_rate(&self, f2c: f64, f2: f64, f2_star_rate: f64) -> f64 {
        (f2c - f2) / self.time_constant_s + f2_star_rate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_model_force_error_decays_with_period() {
        // λ − f_d = F2* − F2 with a perfect model; integrate Ḟ2 = w2 with dF2*/dt = 0.
        let law = ForceLaw {
            gain: 4.0,
            desired_force_n: 10.0,
            time_constant_s: 5e-3,
        };
        let f2_star = -12.0;
        let mut f2 = -5.0;
        let dt = 1e-7;
        let steps = 10_000; // 1 ms = T
        for _ in 0..steps {
            let lambda = law.desired_force_n + f2_star - f2;
            let f2c = law.commanded_force(f2_star, lambda);
            f2 += dt * law.normal_force_rate(f2c, f2, 0.0);
        }
        let err0: f64 = -12.0 + 5.0;
        let err = f2_star - f2;
        // (λ − f_d)˙ = −(1 + k_F)/τ_F (λ − f_d) = −(λ − f_d)/T.
        assert!((err - err0 * (-1.0f64).exp()).abs() < 1e-3, "{err}");
    }
}
