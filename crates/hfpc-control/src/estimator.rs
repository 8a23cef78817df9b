//! Parameter estimator: augmented error filter, gradient law and projection (spec §7.5, paper
//! eqs. 37–46), as a component with its own state (π̂, ε̂) that only needs the
//! [`AdaptationSignals`] of each period — it can run in another process.
//!
//! Per period k, in the spec's order (the controller has already produced the voltages from π̂_k):
//! 1. y = ξ − ε̂_k (eq. 38);
//! 2. dπ̂/dt = Proj(Γ[Wᵀy + γ_f W4ᵀ(λ − f_d)/(1 + k_F)]), Γ = γ·diag(π̂(0)²) (eqs. 43, 45), with
//!    W = [0; −Ĥ11⁻¹W2; −Ĥ11⁻¹W3] (eq. 37). The paper's factor 2 of (41)/(42) is dropped: with
//!    V = ½yᵀy + ½ΔpᵀΓ⁻¹Δp the gradient law is exactly dπ̂/dt = ΓWᵀy (spec §7.5 errata);
//! 3. ε̂_{k+1} = e^{A_sT}ε̂_k + A_s⁻¹(e^{A_sT} − I)[0; 0; −Ĥ11⁻¹W2 dπ̂/dt] (eq. 39 discretised
//!    exactly for an input held over the period; ε̂(0) = 0), and π̂_{k+1} = π̂_k + T·dπ̂/dt.
//!
//! Why the filter: ξ3 = Ĥ11⁻¹(F1 − α̂2) depends on π̂, so ξ̇3 carries −Ĥ11⁻¹W2 dπ̂/dt (the
//! paper's Ψ3Δṗ with Ψ3 = −W2); ε̂ absorbs it so that y obeys ẏ = A_s y + WΔp (eq. 40).

use super::backstepping::{zoh_discretise, BacksteppingGains};
use super::projection::Projection;
use super::{check_finite, AdaptationSignals, ControlError, MAX_BASE_PARAMS};
use crate::params::{AdaptationConfig, ControllerConfig};
use nalgebra::{Matrix6, Vector6};

/// The prior π̂(0) = π ∘ prior_scale (spec §7.6); the scale must have one factor per base
/// parameter.
pub fn prior_params(
    true_params: &[f64],
    adaptation: &AdaptationConfig,
) -> Result<Vec<f64>, ControlError> {
    if adaptation.prior_scale.len() != true_params.len() {
        return Err(ControlError::config(
            "adaptation.prior_scale",
            format!(
                "needs one factor per base parameter: the model has {}, the scale has {}",
                true_params.len(),
                adaptation.prior_scale.len()
            ),
        ));
    }
    for (j, s) in adaptation.prior_scale.iter().enumerate() {
        if !s.is_finite() {
            return Err(ControlError::config(
                format!("adaptation.prior_scale[{j}]"),
                format!("must be finite, got {s}"),
            ));
        }
    }
    Ok(true_params
        .iter()
        .zip(&adaptation.prior_scale)
        .map(|(p, s)| p * s)
        .collect())
}

/// The adaptive law's state and constants (spec §7.5).
#[derive(Debug, Clone)]
pub struct Estimator {
    num_params: usize,
    nominal_period_s: f64,
    /// π̂_k.
    params: Vec<f64>,
    /// π̂(0).
    initial: Vec<f64>,
    /// diag(Γ) = γ·π̂(0)².
    gamma_diag: Vec<f64>,
    /// γ_f/(1 + k_F): weight of the force row.
    force_weight: f64,
    /// γT/(2βK_min) of the normalised gradient of the ξ rows (0 = off, spec §7.5 law).
    xi_normalization: f64,
    /// γγ_f/((1 + k_F)²ω_f) of the normalised force row (0 = off, spec §7.5 law).
    force_normalization: f64,
    /// 1/γ: diag(Γ)/γ = π̂(0)², the scaling of W̃ = W·diag(π̂(0)).
    inv_gamma: f64,
    /// m² and m_f² of the last accepted update (1 when off).
    last_normalization: [f64; 2],
    projection: Projection,
    error_filter: bool,
    w3_row: bool,
    a_s: Matrix6<f64>,
    /// ε̂_k.
    eps: Vector6<f64>,
    /// e^{A_sT} and A_s⁻¹(e^{A_sT} − I) for `cached_period_s`.
    phi: Matrix6<f64>,
    gamma_int: Matrix6<f64>,
    cached_period_s: f64,
    // Scratch and last-step diagnostics.
    rate: Vec<f64>,
    next: Vec<f64>,
    last_y: Vector6<f64>,
    clamped: u64,
    rejected: u64,
}

impl Estimator {
    /// Estimator starting at π̂(0) = `prior` with the gains of `controller` (K1..K3, k_F, T) and
    /// `adaptation` (γ, γ_f, projection fractions, ablation switches). e^{A_sT} and
    /// A_s⁻¹(e^{A_sT} − I) are computed here once for T = `controller.period_s`.
    pub fn new(
        prior: &[f64],
        controller: &ControllerConfig,
        adaptation: &AdaptationConfig,
    ) -> Result<Estimator, ControlError> {
        let p = prior.len();
        if p == 0 {
            return Err(ControlError::config(
                "adaptation.prior_scale",
                "one factor per base parameter is required",
            ));
        }
        if p > MAX_BASE_PARAMS {
            return Err(ControlError::TooManyParams { got: p });
        }
        check_finite("prior", prior)?;
        let gains = BacksteppingGains::from_config(controller)?;
        let t = controller.period_s;
        if !(t.is_finite() && t > 0.0) {
            return Err(ControlError::config(
                "controller.period_s",
                format!("must be finite and > 0, got {t}"),
            ));
        }
        let kf = controller.force_gain;
        if !(kf.is_finite() && kf > 0.0) {
            return Err(ControlError::config(
                "controller.force_gain",
                format!("condition (30) requires k_F > 0 (spec §7.3), got {kf}"),
            ));
        }
        if !(adaptation.gamma.is_finite() && adaptation.gamma > 0.0) {
            return Err(ControlError::config(
                "adaptation.gamma",
                format!("must be finite and > 0, got {}", adaptation.gamma),
            ));
        }
        if !(adaptation.gamma_force.is_finite() && adaptation.gamma_force >= 0.0) {
            return Err(ControlError::config(
                "adaptation.gamma_force",
                format!("must be finite and >= 0, got {}", adaptation.gamma_force),
            ));
        }
        let beta = adaptation.normalization_margin;
        if !(beta.is_finite() && (0.0..=1.0).contains(&beta)) {
            return Err(ControlError::config(
                "adaptation.normalization_margin",
                format!("must be in [0, 1] (0 = off), got {beta}"),
            ));
        }
        let omega_f = adaptation.force_row_bandwidth_per_s;
        // The rigid-contact force row is a delayed integrator x_{k+1} = x_k − gT x_{k−1}: its
        // roots stay real (no ringing) for gT ≤ 1/4, so ω_f is capped there.
        if !(omega_f.is_finite() && omega_f >= 0.0 && omega_f * t <= 0.25) {
            return Err(ControlError::config(
                "adaptation.force_row_bandwidth_per_s",
                format!(
                    "must be in [0, 0.25/controller.period_s = {}] (0 = off), got {omega_f}",
                    0.25 / t
                ),
            ));
        }
        let k_min = gains.k1.min(gains.k2).min(gains.k3);
        let xi_normalization = if beta > 0.0 {
            adaptation.gamma * t / (2.0 * beta * k_min)
        } else {
            0.0
        };
        let force_normalization = if omega_f > 0.0 {
            adaptation.gamma * adaptation.gamma_force / ((1.0 + kf) * (1.0 + kf) * omega_f)
        } else {
            0.0
        };
        let projection = Projection::new(
            prior,
            adaptation.projection_radius_fraction,
            adaptation.projection_epsilon_fraction,
        )?;
        let a_s = gains.error_matrix();
        let (phi, gamma_int) = zoh_discretise(&a_s, t);
        Ok(Estimator {
            num_params: p,
            nominal_period_s: t,
            params: prior.to_vec(),
            initial: prior.to_vec(),
            gamma_diag: prior.iter().map(|c| adaptation.gamma * c * c).collect(),
            force_weight: adaptation.gamma_force / (1.0 + kf),
            xi_normalization,
            force_normalization,
            inv_gamma: 1.0 / adaptation.gamma,
            last_normalization: [1.0; 2],
            projection,
            error_filter: adaptation.error_filter,
            w3_row: adaptation.w3_row,
            a_s,
            eps: Vector6::zeros(),
            phi,
            gamma_int,
            cached_period_s: t,
            rate: vec![0.0; p],
            next: vec![0.0; p],
            last_y: Vector6::zeros(),
            clamped: 0,
            rejected: 0,
        })
    }

    /// Number of base parameters p.
    pub fn num_params(&self) -> usize {
        self.num_params
    }

    /// Current estimates π̂_k.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// Initial estimates π̂(0).
    pub fn initial_params(&self) -> &[f64] {
        &self.initial
    }

    /// diag(Γ) = γ·π̂(0)² (spec §7.5).
    pub fn gain_diagonal(&self) -> &[f64] {
        &self.gamma_diag
    }

    /// ε̂_k (eq. 39).
    pub fn error_augmentation(&self) -> [f64; 6] {
        self.eps.into()
    }

    /// y = ξ − ε̂ of the last accepted update (eq. 38).
    pub fn augmented_error(&self) -> [f64; 6] {
        self.last_y.into()
    }

    /// dπ̂/dt of the last accepted update.
    pub fn rate(&self) -> &[f64] {
        &self.rate
    }

    /// How many parameter entries the discrete-time safeguard moved back (see [`Projection`]).
    pub fn clamp_count(&self) -> u64 {
        self.clamped
    }

    /// How many updates [`Estimator::update`] refused (invalid signals); π̂ was held.
    pub fn rejected_updates(&self) -> u64 {
        self.rejected
    }

    /// Back to π̂(0), ε̂ = 0.
    pub fn reset(&mut self) {
        self.params.copy_from_slice(&self.initial);
        self.eps = Vector6::zeros();
        self.last_y = Vector6::zeros();
        self.rate.fill(0.0);
    }

    /// One period of the adaptive law (module doc, steps 1–3); returns π̂_{k+1}.
    /// On invalid signals (wrong count, NaN/inf, T ≤ 0) the state is left unchanged and the
    /// error returned. Allocation-free (a period different from the configured one recomputes
    /// the 6×6 transition matrices on the stack).
    pub fn try_update(&mut self, s: &AdaptationSignals) -> Result<&[f64], ControlError> {
        let p = self.num_params;
        s.validate(p)?;
        let t = s.period_s;
        if (t - self.cached_period_s).abs() > 1e-12 * self.nominal_period_s {
            let (phi, gamma_int) = zoh_discretise(&self.a_s, t);
            self.phi = phi;
            self.gamma_int = gamma_int;
            self.cached_period_s = t;
        }

        // 1. y = ξ − ε̂_k (eq. 38).
        let xi = Vector6::from(s.xi);
        let y = if self.error_filter { xi - self.eps } else { xi };

        // 2. v = Γ[Wᵀy + γ_f W4ᵀ(λ − f_d)/(1 + k_F)] (eq. 43), then Proj (eqs. 45–46).
        //    Opt-in normalised gradient (docs/improvements.md): the ξ rows divided by
        //    m² = 1 + γT‖W̃‖²/(2βK_min), the force row by m_f² = 1 + γγ_f‖W̃4‖²/((1 + k_F)²ω_f);
        //    both are exactly 1 when off (x/1 = x in IEEE arithmetic), so the spec's law is
        //    reproduced bit for bit.
        let (m2, mf2) = self.normalizations(s);
        for j in 0..p {
            let mut wty = s.neg_h11_inv_w2[0][j] * y[2] + s.neg_h11_inv_w2[1][j] * y[3];
            if self.w3_row {
                wty += s.neg_h11_inv_w3[0][j] * y[4] + s.neg_h11_inv_w3[1][j] * y[5];
            }
            self.rate[j] = self.gamma_diag[j]
                * (wty / m2 + self.force_weight * s.w4[j] * s.force_error_n / mf2);
        }
        self.projection.project_rate(&self.params, &mut self.rate);

        // π̂_{k+1} = π̂_k + T dπ̂/dt, kept in |π̂_j − c_j| ≤ r_j + ε_j (discrete safeguard); the
        // rate fed to the filter is the one actually applied.
        for j in 0..p {
            self.next[j] = self.params[j] + t * self.rate[j];
        }
        let moved = self.projection.clamp(&mut self.next);
        if moved > 0 {
            for j in 0..p {
                self.rate[j] = (self.next[j] - self.params[j]) / t;
            }
        }
        if let Err(e) = check_finite("estimator π̂_{k+1}", &self.next) {
            self.rate.fill(0.0);
            return Err(e);
        }

        // 3. ε̂_{k+1} = e^{A_sT}ε̂_k + A_s⁻¹(e^{A_sT} − I)[0; 0; −Ĥ11⁻¹W2 dπ̂/dt] (eq. 39).
        if self.error_filter {
            let mut b = Vector6::zeros();
            for j in 0..p {
                b[4] += s.neg_h11_inv_w2[0][j] * self.rate[j];
                b[5] += s.neg_h11_inv_w2[1][j] * self.rate[j];
            }
            self.eps = self.phi * self.eps + self.gamma_int * b;
        }
        self.params.copy_from_slice(&self.next);
        self.last_y = y;
        self.last_normalization = [m2, mf2];
        self.clamped += moved as u64;
        Ok(&self.params)
    }

    /// The normalisations (m², m_f²) for the signals `s`: ‖W̃‖² = Σ_j π̂_j(0)²(‖W2 col j‖² +
    /// ‖W3 col j‖²) over the rows in use, ‖W̃4‖² = Σ_j π̂_j(0)² W4_j². (1, 1) when off.
    fn normalizations(&self, s: &AdaptationSignals) -> (f64, f64) {
        if self.xi_normalization == 0.0 && self.force_normalization == 0.0 {
            return (1.0, 1.0);
        }
        let (mut w_sq, mut w4_sq) = (0.0, 0.0);
        for j in 0..self.num_params {
            let scale = self.gamma_diag[j] * self.inv_gamma;
            let mut col = s.neg_h11_inv_w2[0][j].powi(2) + s.neg_h11_inv_w2[1][j].powi(2);
            if self.w3_row {
                col += s.neg_h11_inv_w3[0][j].powi(2) + s.neg_h11_inv_w3[1][j].powi(2);
            }
            w_sq += scale * col;
            w4_sq += scale * s.w4[j] * s.w4[j];
        }
        (
            1.0 + self.xi_normalization * w_sq,
            1.0 + self.force_normalization * w4_sq,
        )
    }

    /// (m², m_f²) of the last accepted update: the normalisations of the ξ rows and the force
    /// row (both 1 with the spec's law).
    pub fn last_normalization(&self) -> [f64; 2] {
        self.last_normalization
    }

    /// [`Estimator::try_update`] that never fails: invalid signals hold π̂ (and are counted in
    /// [`Estimator::rejected_updates`]). Returns π̂_{k+1}.
    pub fn update(&mut self, s: &AdaptationSignals) -> &[f64] {
        if self.try_update(s).is_err() {
            self.rejected += 1;
        }
        &self.params
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ControllerKind;

    pub(crate) fn controller_config() -> ControllerConfig {
        ControllerConfig {
            kind: ControllerKind::Adaptive,
            period_s: 1e-3,
            k1_per_s: 40.0,
            k2_per_s: 40.0,
            k3_per_s: 40.0,
            force_gain: 4.0,
        }
    }

    fn spec_pi() -> [f64; 5] {
        [16.566, 2.3700284, 0.84770274, 0.55285782, 0.65450782]
    }

    #[test]
    fn gain_matches_spec_7_6() {
        let a = AdaptationConfig::default();
        let prior = prior_params(&spec_pi(), &a).unwrap();
        let e = Estimator::new(&prior, &controller_config(), &a).unwrap();
        let expected = [6.72359, 0.474639, 0.0176057, 0.0258276, 0.0104953];
        for (g, x) in e.gain_diagonal().iter().zip(expected) {
            assert!((g / x - 1.0).abs() < 1e-5, "{g} vs {x}");
        }
        assert!((e.force_weight - 0.02).abs() < 1e-15);
    }

    #[test]
    fn prior_scale_length_is_validated() {
        let mut a = AdaptationConfig::default();
        a.prior_scale.pop();
        let err = prior_params(&spec_pi(), &a).unwrap_err();
        assert!(err.to_string().contains("adaptation.prior_scale"), "{err}");
    }

    /// RK4 on the continuous filter ε̇ = A_s ε + b (b constant) over one period.
    fn rk4_filter(a: &Matrix6<f64>, eps: Vector6<f64>, b: &Vector6<f64>, t: f64) -> Vector6<f64> {
        let steps = 2000;
        let h = t / steps as f64;
        let f = |e: &Vector6<f64>| a * e + b;
        let mut e = eps;
        for _ in 0..steps {
            let k1 = f(&e);
            let k2 = f(&(e + k1 * (h / 2.0)));
            let k3 = f(&(e + k2 * (h / 2.0)));
            let k4 = f(&(e + k3 * h));
            e += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        e
    }

    #[test]
    fn error_filter_matches_continuous_solution() {
        // Signals with ξ = 0 except ξ2 so that the gradient is nonzero and the filter is driven;
        // compare ε̂ over 200 periods with RK4 of the continuous filter fed the same held inputs.
        let a = AdaptationConfig::default();
        let prior = prior_params(&spec_pi(), &a).unwrap();
        let c = controller_config();
        let mut est = Estimator::new(&prior, &c, &a).unwrap();
        let a_s = BacksteppingGains::from_config(&c).unwrap().error_matrix();
        let mut s = AdaptationSignals {
            num_params: 5,
            period_s: c.period_s,
            ..Default::default()
        };
        for j in 0..5 {
            s.neg_h11_inv_w2[0][j] = 0.1 * (j as f64 + 1.0);
            s.neg_h11_inv_w2[1][j] = -0.05 * j as f64;
            s.neg_h11_inv_w3[0][j] = 0.02;
            s.w4[j] = 0.3;
        }
        s.force_error_n = 0.5;
        let mut reference = Vector6::zeros();
        for k in 0..200 {
            s.xi = [1e-3, 0.0, 2e-3 * (k as f64 * 0.05).sin(), 1e-3, -1e-3, 0.0];
            let before = Vector6::from(est.error_augmentation());
            assert!((before - reference).norm() <= 1e-12 * (1.0 + reference.norm()));
            est.try_update(&s).unwrap();
            let rate = est.rate().to_vec();
            let mut b = Vector6::zeros();
            for (j, rj) in rate.iter().enumerate() {
                b[4] += s.neg_h11_inv_w2[0][j] * rj;
                b[5] += s.neg_h11_inv_w2[1][j] * rj;
            }
            reference = rk4_filter(&a_s, reference, &b, c.period_s);
        }
        let eps = Vector6::from(est.error_augmentation());
        assert!(eps.norm() > 1e-9, "the filter must have been driven: {eps}");
        assert!((eps - reference).norm() < 1e-12 * eps.norm().max(1e-9) + 1e-15);
    }

    #[test]
    fn constant_input_filter_reaches_analytic_steady_state() {
        // ε̂ with a constant input b converges to −A_s⁻¹ b; after one step it is A_s⁻¹(Φ − I)b.
        let c = controller_config();
        let a_s = BacksteppingGains::from_config(&c).unwrap().error_matrix();
        let (phi, gam) = zoh_discretise(&a_s, c.period_s);
        let b = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.3, -0.2);
        let mut e = Vector6::zeros();
        for _ in 0..5000 {
            e = phi * e + gam * b;
        }
        let inv = a_s.try_inverse().unwrap();
        assert!((e + inv * b).norm() < 1e-12, "{}", (e + inv * b).norm());
        let one = gam * b;
        assert!((one - inv * (phi - Matrix6::identity()) * b).norm() < 1e-15);
    }

    #[test]
    fn normalised_gradient_bounds_the_euler_term_and_is_off_by_default() {
        // Improvement of docs/improvements.md §2–3: with m² = 1 + γT‖W̃‖²/(2βK_min) the
        // effective gain γ/m² satisfies ½T(γ/m²)‖W̃‖² < βK_min for any γ and any regressor, and
        // the force row's loop gain γγ_f‖W̃4‖²/((1 + k_F)²m_f²) stays below ω_f.
        let c = controller_config();
        let prior = prior_params(&spec_pi(), &AdaptationConfig::default()).unwrap();
        let signals = |scale: f64| {
            let mut s = AdaptationSignals {
                num_params: 5,
                period_s: c.period_s,
                force_error_n: 2.0,
                xi: [1e-4, -2e-4, 3e-4, 1e-4, -5e-3, 2e-3],
                ..Default::default()
            };
            for j in 0..5 {
                s.neg_h11_inv_w2[0][j] = scale * (0.3 + j as f64);
                s.neg_h11_inv_w2[1][j] = -scale * 0.7;
                s.neg_h11_inv_w3[0][j] = scale * 80.0 * (1.0 - 0.2 * j as f64);
                s.neg_h11_inv_w3[1][j] = scale * 55.0;
                s.w4[j] = scale * (4.0 - j as f64);
            }
            s
        };
        let off = AdaptationConfig::default();
        let mut e = Estimator::new(&prior, &c, &off).unwrap();
        e.try_update(&signals(1.0)).unwrap();
        assert_eq!(e.last_normalization(), [1.0, 1.0]);
        let (beta, omega_f) = (0.5, 25.0);
        for gamma in [0.01, 1.0, 1e3] {
            for scale in [0.1, 1.0, 30.0] {
                let a = AdaptationConfig {
                    gamma,
                    gamma_force: 1e3,
                    normalization_margin: beta,
                    force_row_bandwidth_per_s: omega_f,
                    ..Default::default()
                };
                let mut e = Estimator::new(&prior, &c, &a).unwrap();
                let s = signals(scale);
                e.try_update(&s).unwrap();
                let (mut w_sq, mut w4_sq) = (0.0, 0.0);
                for (j, pj) in prior.iter().enumerate() {
                    let p2 = pj * pj;
                    w_sq += p2
                        * (s.neg_h11_inv_w2[0][j].powi(2)
                            + s.neg_h11_inv_w2[1][j].powi(2)
                            + s.neg_h11_inv_w3[0][j].powi(2)
                            + s.neg_h11_inv_w3[1][j].powi(2));
                    w4_sq += p2 * s.w4[j] * s.w4[j];
                }
                let [m2, mf2] = e.last_normalization();
                let k_min = c.k1_per_s.min(c.k2_per_s).min(c.k3_per_s);
                let expected = 1.0 + gamma * c.period_s * w_sq / (2.0 * beta * k_min);
                assert!((m2 / expected - 1.0).abs() < 1e-12, "{m2} vs {expected}");
                assert!(0.5 * c.period_s * gamma / m2 * w_sq < beta * k_min);
                let kf1 = 1.0 + c.force_gain;
                let loop_gain = gamma * a.gamma_force * w4_sq / (kf1 * kf1 * mf2);
                assert!(loop_gain < omega_f, "{loop_gain}");
            }
        }
    }

    #[test]
    fn projection_holds_under_adversarial_gain_and_signals() {
        let a = AdaptationConfig {
            gamma: 1e9,
            gamma_force: 1e6,
            ..Default::default()
        };
        let prior = prior_params(&spec_pi(), &a).unwrap();
        let mut est = Estimator::new(&prior, &controller_config(), &a).unwrap();
        let mut rng: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng as f64 / u64::MAX as f64) * 2.0 - 1.0
        };
        for _ in 0..5000 {
            let mut s = AdaptationSignals {
                num_params: 5,
                period_s: 1e-3,
                force_error_n: 1e3 * next(),
                ..Default::default()
            };
            for x in s.xi.iter_mut() {
                *x = 10.0 * next();
            }
            for j in 0..5 {
                s.neg_h11_inv_w2[0][j] = 1e3 * next();
                s.neg_h11_inv_w2[1][j] = 1e3 * next();
                s.neg_h11_inv_w3[0][j] = 1e3 * next();
                s.neg_h11_inv_w3[1][j] = 1e3 * next();
                s.w4[j] = 1e3 * next();
            }
            let p = est.try_update(&s).unwrap().to_vec();
            for j in 0..5 {
                let d = (p[j] - prior[j]).abs();
                assert!(
                    d <= 0.7 * prior[j].abs() * (1.0 + 1e-12),
                    "π̂_{j}: |Δ| = {d}"
                );
            }
            assert!(Vector6::from(est.error_augmentation())
                .iter()
                .all(|v| v.is_finite()));
        }
        assert!(est.clamp_count() > 0);
    }

    #[test]
    fn projection_bound_holds_for_continuous_rate_with_nominal_step() {
        // A constant outward push with a moderate gain: the continuous projection alone stops
        // π̂ inside r + ε without the safeguard.
        let a = AdaptationConfig::default();
        let prior = prior_params(&spec_pi(), &a).unwrap();
        let mut est = Estimator::new(&prior, &controller_config(), &a).unwrap();
        let mut s = AdaptationSignals {
            num_params: 5,
            period_s: 1e-3,
            force_error_n: 5.0,
            ..Default::default()
        };
        for (w, p) in s.w4.iter_mut().zip(&prior) {
            *w = 20.0 / p;
        }
        for _ in 0..20_000 {
            est.try_update(&s).unwrap();
        }
        assert_eq!(est.clamp_count(), 0);
        for (j, (&pj, &cj)) in est.params().iter().zip(&prior).enumerate() {
            let d = (pj - cj).abs();
            assert!(d > 0.6 * cj.abs(), "π̂_{j} must have reached the layer: {d}");
            assert!(d <= 0.7 * cj.abs());
        }
    }

    #[test]
    fn a_longer_period_uses_its_own_exact_transition() {
        // A missed cycle (signals for 2T): ε̂ and π̂ advance over 2T, not T.
        let a = AdaptationConfig::default();
        let prior = prior_params(&spec_pi(), &a).unwrap();
        let c = controller_config();
        let mut est = Estimator::new(&prior, &c, &a).unwrap();
        let mut s = AdaptationSignals {
            num_params: 5,
            period_s: 2.0 * c.period_s,
            xi: [0.0, 0.0, 1e-3, -2e-3, 0.0, 0.0],
            ..Default::default()
        };
        for j in 0..5 {
            s.neg_h11_inv_w2[0][j] = 0.2;
            s.neg_h11_inv_w2[1][j] = -0.1;
        }
        est.try_update(&s).unwrap();
        let rate = est.rate().to_vec();
        for j in 0..5 {
            assert!((est.params()[j] - (prior[j] + 2e-3 * rate[j])).abs() < 1e-15);
        }
        // ε̂_0 = 0, so ε̂_1 = A_s⁻¹(e^{2A_sT} − I) b.
        let a_s = BacksteppingGains::from_config(&c).unwrap().error_matrix();
        let (_, gam) = zoh_discretise(&a_s, 2e-3);
        let mut b = Vector6::zeros();
        for r in rate.iter() {
            b[4] += 0.2 * r;
            b[5] -= 0.1 * r;
        }
        let expected = gam * b;
        assert!((Vector6::from(est.error_augmentation()) - expected).norm() < 1e-15);
    }

    #[test]
    fn invalid_signals_are_refused_and_state_held() {
        let a = AdaptationConfig::default();
        let prior = prior_params(&spec_pi(), &a).unwrap();
        let mut est = Estimator::new(&prior, &controller_config(), &a).unwrap();
        let mut s = AdaptationSignals {
            num_params: 5,
            period_s: 1e-3,
            ..Default::default()
        };
        s.xi[3] = f64::NAN;
        assert!(matches!(
            est.try_update(&s),
            Err(ControlError::NonFinite { .. })
        ));
        assert_eq!(est.update(&s), &prior[..]);
        assert_eq!(est.rejected_updates(), 1);
        s.xi[3] = 0.0;
        s.num_params = 4;
        assert!(matches!(
            est.try_update(&s),
            Err(ControlError::Length { .. })
        ));
    }
}
