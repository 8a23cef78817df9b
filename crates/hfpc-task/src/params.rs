//! The task section: contact plane, triangle, reference profile and desired force (spec §4).

use serde::{Deserialize, Serialize};

/// Reference profile along the triangle (spec §4).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Stop at every corner, quintic speed ramps (the default of spec §4).
    StopAndGo,
    /// Constant speed along the polyline through a 4th-order critically damped filter.
    Rounded,
}

/// The task: plane, triangle, reference, force.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Plane a·p + d = 0: the (not necessarily unit) normal a, pointing to the robot side.
    pub plane_normal: [f64; 3],
    /// Plane a·p + d = 0: the offset d (same scale as `plane_normal`).
    pub plane_offset: f64,
    /// Triangle centroid C0 (m), on the plane.
    pub triangle_centroid_m: [f64; 3],
    /// Side of the equilateral triangle (m).
    pub triangle_side_m: f64,
    /// Angle of the first vertex A about C0 in the (t1, t2) basis (deg).
    #[serde(default = "default_first_vertex_deg")]
    pub first_vertex_angle_deg: f64,
    /// Reference profile.
    #[serde(default = "default_profile")]
    pub profile: Profile,
    /// Cruise speed V (m/s).
    pub speed_mps: f64,
    /// Speed ramp time Ta (s).
    pub ramp_time_s: f64,
    /// Hold at A before moving (s).
    pub hold_start_s: f64,
    /// Hold at the end (s).
    pub hold_end_s: f64,
    /// Number of laps A→B→C→A.
    pub laps: u32,
    /// Time constant of the rounding filter (rounded profile only, s).
    #[serde(default = "default_rounded_tau")]
    pub rounded_filter_tau_s: f64,
    /// Desired normal force f_d (N, > 0 pressing on the plane).
    pub desired_force_n: f64,
    /// An in-plane oscillation added to the reference to excite the inertia parameters
    /// (off by default; docs/improvements.md §8).
    #[serde(default)]
    pub excitation: ExcitationConfig,
}

/// Excitation motion superposed on the reference (`task.excitation`): x_e(t) =
/// a·d·e(t)·sin(2πf t), d the in-plane unit direction at `direction_deg` from t1, e(t) the
/// quintic ramp 10u³ − 15u⁴ + 6u⁵ (u = t/`ramp_s`, clamped to [0, 1]), so that position,
/// velocity and acceleration start from the spec's rest at A; it runs to the end of the run
/// (the holds included). Its acceleration amplitude is a(2πf)², its jerk a(2πf)³.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExcitationConfig {
    /// Amplitude a (m); 0 = off (default).
    #[serde(default)]
    pub amplitude_m: f64,
    /// Frequency f (Hz), default 4 Hz (below the 40 1/s ≈ 6.4 Hz position-loop gains).
    #[serde(default = "default_excitation_frequency")]
    pub frequency_hz: f64,
    /// Direction of the oscillation in the plane, angle from t1 towards t2 (deg); default
    /// 90° = along t2, the steepest in-plane direction, which moves joints 1 and 3 most.
    #[serde(default = "default_excitation_direction")]
    pub direction_deg: f64,
    /// Duration of the envelope's rise from 0 (s), > 0.
    #[serde(default = "default_excitation_ramp")]
    pub ramp_s: f64,
}

fn default_excitation_frequency() -> f64 {
    4.0
}
fn default_excitation_direction() -> f64 {
    90.0
}
fn default_excitation_ramp() -> f64 {
    0.25
}

impl Default for ExcitationConfig {
    fn default() -> Self {
        ExcitationConfig {
            amplitude_m: 0.0,
            frequency_hz: default_excitation_frequency(),
            direction_deg: default_excitation_direction(),
            ramp_s: default_excitation_ramp(),
        }
    }
}

fn default_first_vertex_deg() -> f64 {
    -90.0
}
fn default_profile() -> Profile {
    Profile::StopAndGo
}
fn default_rounded_tau() -> f64 {
    0.01
}
