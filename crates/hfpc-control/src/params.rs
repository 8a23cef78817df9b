//! The controller's own parameters: law selection, gains (spec §7.6), adaptation (spec §7.5)
//! and the hybrid baseline (spec §8c).

use serde::{Deserialize, Serialize};

/// Which control law runs.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's adaptive hybrid force-position law (spec §7).
    Adaptive,
    /// Same law with the true parameters, no adaptation (spec §8a).
    Known,
    /// Same law with the prior, no adaptation (spec §8b).
    Fixed,
    /// Classic Raibert–Craig hybrid force/position with a PI current loop (spec §8c).
    Hybrid,
}

/// Controller settings (spec §7.6).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Control law.
    pub kind: ControllerKind,
    /// Control period T (s).
    pub period_s: f64,
    /// Backstepping gain K1 (1/s).
    pub k1_per_s: f64,
    /// Backstepping gain K2 (1/s).
    pub k2_per_s: f64,
    /// Backstepping gain K3 (1/s).
    pub k3_per_s: f64,
    /// Force gain k_F (the paper's K_p, eq. 28), dimensionless, > 0 (condition 30).
    pub force_gain: f64,
}

/// Parameter adaptation (spec §7.5).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AdaptationConfig {
    /// Scalar adaptation gain γ: Γ = γ·diag(π̂(0)²).
    pub gamma: f64,
    /// Weight γ_f of the force row of the gradient law (eq. 43).
    pub gamma_force: f64,
    /// Prior π̂(0) = π ∘ prior_scale (one factor per base parameter).
    pub prior_scale: Vec<f64>,
    /// Projection radius r_j = fraction·|π̂_j(0)| (eq. 45).
    pub projection_radius_fraction: f64,
    /// Projection boundary layer ε_j = fraction·|π̂_j(0)| (eq. 45).
    pub projection_epsilon_fraction: f64,
    /// Use the augmented-error filter ε̂ (eq. 39). Off only for ablation studies.
    #[serde(default = "yes")]
    pub error_filter: bool,
    /// Use the W3 row of the regressor (eq. 37). Off only for ablation studies.
    #[serde(default = "yes")]
    pub w3_row: bool,
    /// Improvement (opt-in, docs/improvements.md §2; 0 = off = the spec's plain gradient):
    /// margin β ∈ (0, 1] of the normalised gradient of the ξ rows. The Euler step
    /// π̂_{k+1} = π̂_k + T·dπ̂/dt adds ½T²γ‖W̃ᵀy‖² to the Lyapunov function V = ½yᵀy +
    /// ½Δρᵀ Δρ/γ per period, against the continuous decrease T·K_min‖y‖²; dividing the ξ-row
    /// rate by m² = 1 + γT‖W̃‖²/(2βK_min) (W̃ = W·diag(π̂(0)), K_min = min(K1, K2, K3)) keeps
    /// that term below β times the decrease for any γ and any regressor size.
    #[serde(default)]
    pub normalization_margin: f64,
    /// Improvement (opt-in, docs/improvements.md §3; 0 = off = the spec's force row): bandwidth
    /// ω_f (1/s) of the normalised force row. With λ − f_d ≈ W4Δπ/(1 + k_F) the force row is an
    /// integral loop of gain g = γγ_f‖W̃4‖²/(1 + k_F)² (1/s); dividing the force-row rate by
    /// m_f² = 1 + g/ω_f bounds it by ω_f whatever ‖W̃4‖² is along the path.
    #[serde(default)]
    pub force_row_bandwidth_per_s: f64,
}

fn yes() -> bool {
    true
}

impl Default for AdaptationConfig {
    fn default() -> Self {
        AdaptationConfig {
            gamma: 0.05,
            gamma_force: 0.1,
            prior_scale: vec![0.7, 1.3, 0.7, 1.3, 0.7],
            projection_radius_fraction: 0.6,
            projection_epsilon_fraction: 0.1,
            error_filter: true,
            w3_row: true,
            normalization_margin: 0.0,
            force_row_bandwidth_per_s: 0.0,
        }
    }
}

/// Gains of the classic hybrid baseline (spec §8c).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HybridConfig {
    /// In-plane stiffness K_P (N/m).
    pub kp_n_per_m: f64,
    /// In-plane damping K_D (N·s/m).
    pub kd_n_s_per_m: f64,
    /// Force proportional gain k_pf (dimensionless).
    pub kpf: f64,
    /// Force integral gain k_if (1/s).
    pub kif_per_s: f64,
    /// Current-loop proportional gain as a fraction of R (k_pc = fraction·R).
    pub kpc_fraction_of_r: f64,
    /// Current-loop integral gain k_ic (V/(A·s)).
    pub kic_v_per_a_s: f64,
}

impl Default for HybridConfig {
    fn default() -> Self {
        HybridConfig {
            kp_n_per_m: 2e4,
            kd_n_s_per_m: 600.0,
            kpf: 0.3,
            kif_per_s: 20.0,
            kpc_fraction_of_r: 0.2,
            kic_v_per_a_s: 500.0,
        }
    }
}

/// Online estimate of the contact normal (`[normal_estimate]`, opt-in; `crate::normal_estimate`
/// has the equations). Off (default): the compliance frame is the nominal plane's (spec §4).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NormalEstimateConfig {
    /// Estimate the normal online and use it as the third row of the compliance frame.
    #[serde(default)]
    pub enabled: bool,
    /// Memory τ (s) of the low-passed velocity information matrix S: new directions of motion
    /// replace old ones with this time constant (forgetting only as fast as information
    /// arrives, so S is held at rest). Longer than one edge (0.9 s) so that two edge
    /// directions are remembered together. τ ≥ controller.period_s.
    #[serde(default = "default_normal_memory")]
    pub memory_s: f64,
    /// Bandwidth ω_n (1/s) of the first-order filter between the instantaneous
    /// least-squares normal and the n̂ the controller uses (the frame then turns smoothly
    /// and slowly against the 40 1/s position loop; its rate is neglected in J̇_c).
    /// ω_n·T < 1.
    #[serde(default = "default_normal_bandwidth")]
    pub bandwidth_per_s: f64,
    /// Speed v0 (m/s): samples slower than v0 are not used (at rest and in the corners the
    /// velocity is the loop's transient or a compliant contact's indentation, not sliding),
    /// and faster ones are weighted by vvᵀ/(‖v‖² + v0²). Default 0.05 m/s (a fifth of the
    /// cruise speed).
    #[serde(default = "default_normal_speed")]
    pub min_speed_mps: f64,
    /// Weight μ of the prior μ(1 − (n̂ᵀn_0)²) that pulls n̂ to the nominal normal n_0 in the
    /// directions the motion has not yet excited (dimensionless, relative to S whose
    /// eigenvalues are ≤ 1); the bias it leaves is ≈ μ/s_min of the tilt.
    #[serde(default = "default_normal_prior")]
    pub prior_weight: f64,
    /// n̂ is kept within this angle of the nominal normal (deg), in (0, 90): the frame
    /// [t1; t2; n̂] stays invertible and a wrong estimate cannot turn the force direction away.
    #[serde(default = "default_normal_cone")]
    pub max_tilt_deg: f64,
}

fn default_normal_memory() -> f64 {
    1.0
}
fn default_normal_bandwidth() -> f64 {
    10.0
}
fn default_normal_speed() -> f64 {
    0.05
}
fn default_normal_prior() -> f64 {
    1e-3
}
fn default_normal_cone() -> f64 {
    20.0
}

impl Default for NormalEstimateConfig {
    fn default() -> Self {
        NormalEstimateConfig {
            enabled: false,
            memory_s: default_normal_memory(),
            bandwidth_per_s: default_normal_bandwidth(),
            min_speed_mps: default_normal_speed(),
            prior_weight: default_normal_prior(),
            max_tilt_deg: default_normal_cone(),
        }
    }
}
