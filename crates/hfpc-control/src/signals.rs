//! What the controller hands to the estimator each period (spec §7.5), as plain fixed-capacity
//! data so that the estimator can run in another process.

use super::{check_finite, ControlError, MAX_BASE_PARAMS};

/// The adaptation signals of one period k (spec §7.5, eq. 37), computed by the controller with
/// π̂_k at q̈_est (certainty equivalence).
///
/// With Y_c = J_c⁻ᵀ Y_b(q, q̇, q̈_est), W2 = Y_c\[0:2\], W4 = Y_c\[2\] and
/// W3 = −(∂α2/∂ẋ_p)Ĥ11⁻¹W2, the regressor of the error system is W = [0; −Ĥ11⁻¹W2; −Ĥ11⁻¹W3]
/// (6×p). Only the first `num_params` columns are meaningful.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct AdaptationSignals {
    /// Number of base parameters p (≤ [`MAX_BASE_PARAMS`]).
    pub num_params: usize,
    /// ξ = (ξ1, ξ2, ξ3) ∈ R⁶ (eqs. 31, 37).
    pub xi: [f64; 6],
    /// −Ĥ11⁻¹W2 (2×p): the ξ2 rows of W, also the ε̂-filter input matrix (eq. 39).
    pub neg_h11_inv_w2: [[f64; MAX_BASE_PARAMS]; 2],
    /// −Ĥ11⁻¹W3 (2×p): the ξ3 rows of W.
    pub neg_h11_inv_w3: [[f64; MAX_BASE_PARAMS]; 2],
    /// W4 = Y_c\[2\] (1×p): the force row (eq. 36, spec §7.5).
    pub w4: [f64; MAX_BASE_PARAMS],
    /// Force error λ − f_d (N).
    pub force_error_n: f64,
    /// Control period T this step was computed for (s).
    pub period_s: f64,
}

impl Default for AdaptationSignals {
    fn default() -> Self {
        AdaptationSignals {
            num_params: 0,
            xi: [0.0; 6],
            neg_h11_inv_w2: [[0.0; MAX_BASE_PARAMS]; 2],
            neg_h11_inv_w3: [[0.0; MAX_BASE_PARAMS]; 2],
            w4: [0.0; MAX_BASE_PARAMS],
            force_error_n: 0.0,
            period_s: 0.0,
        }
    }
}

impl AdaptationSignals {
    /// Check the parameter count and refuse NaN/inf in every used entry.
    pub fn validate(&self, num_params: usize) -> Result<(), ControlError> {
        if self.num_params != num_params {
            return Err(ControlError::Length {
                what: "adaptation signals",
                expected: num_params,
                got: self.num_params,
            });
        }
        let p = num_params;
        check_finite("signals xi", &self.xi)?;
        check_finite("signals neg_h11_inv_w2[0]", &self.neg_h11_inv_w2[0][..p])?;
        check_finite("signals neg_h11_inv_w2[1]", &self.neg_h11_inv_w2[1][..p])?;
        check_finite("signals neg_h11_inv_w3[0]", &self.neg_h11_inv_w3[0][..p])?;
        check_finite("signals neg_h11_inv_w3[1]", &self.neg_h11_inv_w3[1][..p])?;
        check_finite("signals w4", &self.w4[..p])?;
        check_finite(
            "signals force_error_n",
            std::slice::from_ref(&self.force_error_n),
        )?;
        if !(self.period_s.is_finite() && self.period_s > 0.0) {
            return Err(ControlError::NonFinite {
                what: "signals period_s (must be > 0)",
                index: 0,
                value: self.period_s,
            });
        }
        Ok(())
    }
}
