//! Validation of received messages: a message with a non-finite value, a wrong count or an
//! out-of-range value is refused with a typed [`Refusal`] and counted by the receiver
//! (`refused_inputs` in the diagnostics). Nothing a peer sends is trusted: another process may
//! be buggy, stale or hostile, and a NaN that reached the control law would reach the motors.

use super::messages::*;

/// Why a message was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// A value is NaN or infinite.
    #[error("`{field}[{index}]` is not finite")]
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Element index (0 for scalars).
        index: usize,
    },
    /// The joint count differs from the model's.
    #[error("joint count {got}, expected {expected}")]
    JointCount {
        /// Received count.
        got: u32,
        /// The model's count.
        expected: u32,
    },
    /// The base-parameter count differs from the model's.
    #[error("parameter count {got}, expected {expected}")]
    ParamCount {
        /// Received count.
        got: u32,
        /// The model's count.
        expected: u32,
    },
    /// A value is outside its physical range.
    #[error("`{field}[{index}]` = {value} is outside ±{limit}")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// Element index.
        index: usize,
        /// Received value.
        value: f64,
        /// The bound.
        limit: f64,
    },
    /// A flag has a value other than 0 or 1.
    #[error("flag `{field}` = {value}, expected 0 or 1")]
    BadFlag {
        /// Field name.
        field: &'static str,
        /// Received value.
        value: u32,
    },
    /// Sequence number 0 (never a real message).
    #[error("sequence number 0")]
    NoSequence,
}

impl Refusal {
    /// Stable numeric code (published in [`NodeDiagnostics::last_refusal`]).
    pub fn code(&self) -> u32 {
        match self {
            Refusal::NonFinite { .. } => 1,
            Refusal::JointCount { .. } => 2,
            Refusal::ParamCount { .. } => 3,
            Refusal::OutOfRange { .. } => 4,
            Refusal::BadFlag { .. } => 5,
            Refusal::NoSequence => 6,
        }
    }

    /// Name of a refusal code (for `hfpc stats`).
    pub fn code_name(code: u32) -> &'static str {
        match code {
            0 => "none",
            1 => "non_finite",
            2 => "joint_count",
            3 => "param_count",
            4 => "out_of_range",
            5 => "bad_flag",
            6 => "no_sequence",
            _ => "unknown",
        }
    }
}

/// Bounds a receiver checks. Generous sanity bounds: they catch corrupt or broken peers, not
/// controller saturation (the plant saturates demanded voltages at the supply itself).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Active joints of the model.
    pub n_joints: u32,
    /// Base parameters of the model.
    pub n_params: u32,
    /// |q| bound (rad or m).
    pub max_abs_position: f64,
    /// |q̇| bound (rad/s or m/s).
    pub max_abs_velocity: f64,
    /// |i| bound (A).
    pub max_abs_current_a: f64,
    /// |u| bound of a demanded voltage (V).
    pub max_abs_voltage_v: f64,
    /// |λ| bound (N).
    pub max_abs_force_n: f64,
    /// |value| bound of any regressor / estimate entry.
    pub max_abs_signal: f64,
}

impl Limits {
    /// Bounds for a deployment of `n_joints` motors and `n_params` base parameters whose
    /// largest supply voltage is `max_supply_v` and largest current limit `max_current_a`:
    /// 10× those, 10³ rad (m) and rad/s (m/s), 10⁶ N, 10¹² for regressor entries and estimates.
    /// The factors are wide on purpose: they refuse corrupt or runaway values (NaN aside), not
    /// a demanding but physical operating point.
    pub fn new(n_joints: u32, n_params: u32, max_supply_v: f64, max_current_a: f64) -> Limits {
        Limits {
            n_joints,
            n_params,
            max_abs_position: 1e3,
            max_abs_velocity: 1e3,
            max_abs_current_a: 10.0 * max_current_a,
            max_abs_voltage_v: 10.0 * max_supply_v,
            max_abs_force_n: 1e6,
            max_abs_signal: 1e12,
        }
    }
}

fn check(field: &'static str, values: &[f64], limit: f64) -> Result<(), Refusal> {
    for (index, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(Refusal::NonFinite { field, index });
        }
        if value.abs() > limit {
            return Err(Refusal::OutOfRange {
                field,
                index,
                value,
                limit,
            });
        }
    }
    Ok(())
}

fn flag(field: &'static str, value: u32) -> Result<(), Refusal> {
    if value > 1 {
        Err(Refusal::BadFlag { field, value })
    } else {
        Ok(())
    }
}

fn joints(got: u32, l: &Limits) -> Result<usize, Refusal> {
    if got != l.n_joints || got as usize > MAX_JOINTS {
        return Err(Refusal::JointCount {
            got,
            expected: l.n_joints,
        });
    }
    Ok(got as usize)
}

fn params(got: u32, l: &Limits) -> Result<usize, Refusal> {
    if got != l.n_params || got as usize > MAX_BASE_PARAMS {
        return Err(Refusal::ParamCount {
            got,
            expected: l.n_params,
        });
    }
    Ok(got as usize)
}

fn seq(h: &Header) -> Result<(), Refusal> {
    if h.seq == 0 {
        Err(Refusal::NoSequence)
    } else {
        Ok(())
    }
}

impl JointState {
    /// Refuse NaN, a wrong joint count or out-of-range values.
    pub fn validate(&self, l: &Limits) -> Result<(), Refusal> {
        seq(&self.header)?;
        let n = joints(self.n_joints, l)?;
        check("q", &self.q[..n], l.max_abs_position)?;
        check("qd", &self.qd[..n], l.max_abs_velocity)?;
        check("current_a", &self.current_a[..n], l.max_abs_current_a)
    }
}

impl ForceSensor {
    /// Refuse NaN or out-of-range values.
    pub fn validate(&self, l: &Limits) -> Result<(), Refusal> {
        seq(&self.header)?;
        check("normal_force_n", &[self.normal_force_n], l.max_abs_force_n)?;
        check("penetration_m", &[self.penetration_m], l.max_abs_position)?;
        flag("in_contact", self.in_contact)
    }
}

impl MotorCommand {
    /// Refuse NaN, a wrong joint count or out-of-range voltages.
    pub fn validate(&self, l: &Limits) -> Result<(), Refusal> {
        seq(&self.header)?;
        let n = joints(self.n_joints, l)?;
        flag("enable", self.enable)?;
        check("voltage_v", &self.voltage_v[..n], l.max_abs_voltage_v)
    }
}

impl AdaptationSignals {
    /// Refuse NaN, a wrong parameter count or out-of-range values.
    pub fn validate(&self, l: &Limits) -> Result<(), Refusal> {
        seq(&self.header)?;
        let p = params(self.n_params, l)?;
        check("xi", &self.xi, l.max_abs_signal)?;
        for r in 0..2 {
            let row = r * MAX_BASE_PARAMS;
            check(
                "neg_h11inv_w2",
                &self.neg_h11inv_w2[row..row + p],
                l.max_abs_signal,
            )?;
            check(
                "neg_h11inv_w3",
                &self.neg_h11inv_w3[row..row + p],
                l.max_abs_signal,
            )?;
        }
        check("w4", &self.w4[..p], l.max_abs_signal)?;
        check("force_error_n", &[self.force_error_n], l.max_abs_force_n)?;
        let period_ok = self.period_s.is_finite() && self.period_s > 0.0 && self.period_s < 1.0;
        if !period_ok {
            return Err(Refusal::OutOfRange {
                field: "period_s",
                index: 0,
                value: self.period_s,
                limit: 1.0,
            });
        }
        Ok(())
    }
}

impl ParameterEstimate {
    /// Refuse NaN, a wrong parameter count or out-of-range values.
    pub fn validate(&self, l: &Limits) -> Result<(), Refusal> {
        seq(&self.header)?;
        let p = params(self.n_params, l)?;
        check("pi_hat", &self.pi_hat[..p], l.max_abs_signal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            n_joints: 3,
            n_params: 5,
            max_abs_position: 1e3,
            max_abs_velocity: 1e3,
            max_abs_current_a: 100.0,
            max_abs_voltage_v: 480.0,
            max_abs_force_n: 1e6,
            max_abs_signal: 1e12,
        }
    }

    fn state() -> JointState {
        let mut s = JointState::zeroed();
        s.header.seq = 1;
        s.n_joints = 3;
        s.q[..3].copy_from_slice(&[0.3, -2.6, 0.6]);
        s
    }

    #[test]
    fn good_state_passes() {
        assert_eq!(state().validate(&limits()), Ok(()));
    }

    #[test]
    fn nan_is_refused_with_field_and_index() {
        let mut s = state();
        s.qd[2] = f64::NAN;
        assert_eq!(
            s.validate(&limits()),
            Err(Refusal::NonFinite {
                field: "qd",
                index: 2
            })
        );
    }

    #[test]
    fn wrong_joint_count_is_refused() {
        let mut s = state();
        s.n_joints = 9;
        assert_eq!(
            s.validate(&limits()),
            Err(Refusal::JointCount {
                got: 9,
                expected: 3
            })
        );
    }

    #[test]
    fn out_of_range_voltage_is_refused() {
        let mut c = MotorCommand::zeroed();
        c.header.seq = 4;
        c.n_joints = 3;
        c.enable = 1;
        c.voltage_v[1] = 1e4;
        let e = c.validate(&limits()).unwrap_err();
        assert_eq!(e.code(), 4);
        assert!(e.to_string().contains("voltage_v[1]"), "{e}");
    }

    #[test]
    fn bad_flag_and_missing_sequence_are_refused() {
        let mut f = ForceSensor::zeroed();
        assert_eq!(f.validate(&limits()), Err(Refusal::NoSequence));
        f.header.seq = 1;
        f.in_contact = 7;
        assert!(matches!(
            f.validate(&limits()),
            Err(Refusal::BadFlag { value: 7, .. })
        ));
    }

    #[test]
    fn estimate_and_signals_check_their_counts() {
        let mut e = ParameterEstimate::zeroed();
        e.header.seq = 1;
        e.n_params = 4;
        assert!(matches!(
            e.validate(&limits()),
            Err(Refusal::ParamCount { .. })
        ));
        e.n_params = 5;
        e.pi_hat[4] = f64::INFINITY;
        assert!(matches!(
            e.validate(&limits()),
            Err(Refusal::NonFinite {
                field: "pi_hat",
                ..
            })
        ));
        let mut s = AdaptationSignals::zeroed();
        s.header.seq = 1;
        s.n_params = 5;
        s.period_s = 1e-3;
        assert_eq!(s.validate(&limits()), Ok(()));
        s.neg_h11inv_w3[MAX_BASE_PARAMS + 2] = f64::NAN;
        assert!(s.validate(&limits()).is_err());
    }
}
