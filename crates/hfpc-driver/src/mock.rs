//! A bring-up driver without physics (like ros2_control's mock components): the joints stand
//! still at a start posture, each armature current is the stalled motor's u/R, the force
//! sensor reads a constant force in contact. It exercises the bus, the timing, the watchdog and
//! the current protection without a robot, in real time and in lockstep.

use crate::driver::{CycleTime, Driver, DriverError, FaultKind, JointArray};
use hfpc_msgs::{ForceSensor, JointState, MAX_JOINTS};
use serde::{Deserialize, Serialize};

/// One mock drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MockMotor {
    /// Joint position it holds (rad or m).
    pub q0: f64,
    /// Armature resistance R (Ω): the stalled current is u/R.
    pub resistance_ohm: f64,
    /// Supply voltage (V): the demanded voltage is saturated at ±supply.
    pub supply_voltage_v: f64,
    /// Current limit (A): |u/R| beyond it trips the over-current protection.
    pub current_limit_a: f64,
}

/// The mock's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MockSettings {
    /// One entry per joint.
    pub motors: Vec<MockMotor>,
    /// The constant contact force the sensor reads (N).
    pub force_n: f64,
    /// Sub-steps per control period (the mock's time advances T / steps per write).
    pub steps_per_period: usize,
}

/// The mock drive.
pub struct MockDriver {
    n: usize,
    q: JointArray,
    resistance_ohm: JointArray,
    supply_v: JointArray,
    current_limit_a: JointArray,
    applied_v: JointArray,
    force_n: f64,
    steps: usize,
    t_s: f64,
    tripped: bool,
    reported: bool,
}

impl MockDriver {
    /// A mock of `settings` (1 ..= MAX_JOINTS motors, positive resistances).
    pub fn new(settings: &MockSettings) -> Result<MockDriver, DriverError> {
        let n = settings.motors.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(DriverError::new(
                FaultKind::Config,
                "the mock needs 1 ..= MAX_JOINTS motors",
            )
            .with_value(n as f64));
        }
        let mut d = MockDriver {
            n,
            q: [0.0; MAX_JOINTS],
            resistance_ohm: [1.0; MAX_JOINTS],
            supply_v: [0.0; MAX_JOINTS],
            current_limit_a: [0.0; MAX_JOINTS],
            applied_v: [0.0; MAX_JOINTS],
            force_n: settings.force_n,
            steps: settings.steps_per_period.max(1),
            t_s: 0.0,
            tripped: false,
            reported: false,
        };
        for (j, m) in settings.motors.iter().enumerate() {
            if !(m.resistance_ohm.is_finite() && m.resistance_ohm > 0.0) {
                return Err(
                    DriverError::new(FaultKind::Config, "resistance_ohm must be > 0")
                        .at_joint(j)
                        .with_value(m.resistance_ohm),
                );
            }
            d.q[j] = m.q0;
            d.resistance_ohm[j] = m.resistance_ohm;
            d.supply_v[j] = m.supply_voltage_v;
            d.current_limit_a[j] = m.current_limit_a;
        }
        Ok(d)
    }

    fn hold(&mut self, voltages_v: &JointArray) {
        for (j, &u) in voltages_v.iter().enumerate().take(self.n) {
            let s = self.supply_v[j];
            self.applied_v[j] = if self.tripped || !u.is_finite() {
                0.0
            } else {
                u.clamp(-s, s)
            };
            if (self.applied_v[j] / self.resistance_ohm[j]).abs() > self.current_limit_a[j] {
                self.tripped = true;
            }
        }
    }
}

impl Driver for MockDriver {
    fn name(&self) -> &'static str {
        "mock"
    }
    fn n_joints(&self) -> usize {
        self.n
    }
    fn steps_per_period(&self) -> usize {
        self.steps
    }
    fn read(
        &mut self,
        _time: CycleTime,
        js: &mut JointState,
        fs: &mut ForceSensor,
    ) -> Result<f64, DriverError> {
        let n = self.n;
        js.n_joints = n as u32;
        js.q[..n].copy_from_slice(&self.q[..n]);
        js.qd[..n].fill(0.0);
        for j in 0..n {
            js.current_a[j] = self.applied_v[j] / self.resistance_ohm[j];
        }
        fs.normal_force_n = self.force_n;
        fs.penetration_m = 0.0;
        fs.in_contact = 1;
        Ok(self.t_s)
    }
    fn write(&mut self, time: CycleTime, voltages_v: &JointArray) -> Result<(), DriverError> {
        self.hold(voltages_v);
        self.t_s += time.period_s;
        Ok(())
    }
    fn advance_period(
        &mut self,
        time: CycleTime,
        voltages_v: &JointArray,
    ) -> Result<(), DriverError> {
        self.hold(voltages_v);
        self.t_s += time.period_s;
        Ok(())
    }
    fn applied_v(&self) -> &JointArray {
        &self.applied_v
    }
    fn poll_fault(&mut self) -> Option<DriverError> {
        if self.tripped && !self.reported {
            self.reported = true;
            self.applied_v = [0.0; MAX_JOINTS];
            return Some(DriverError::new(
                FaultKind::OverCurrent,
                "mock drive: u/R beyond the current limit",
            ));
        }
        None
    }
    fn disable(&mut self) {
        self.applied_v = [0.0; MAX_JOINTS];
    }
    fn enable(&mut self) -> Result<(), DriverError> {
        self.tripped = false;
        self.reported = false;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mock() -> MockDriver {
        let m = |q0| MockMotor {
            q0,
            resistance_ohm: 11.5,
            supply_voltage_v: 48.0,
            current_limit_a: 2.0,
        };
        MockDriver::new(&MockSettings {
            motors: vec![m(0.35), m(-2.7), m(0.6)],
            force_n: 10.0,
            steps_per_period: 10,
        })
        .unwrap()
    }

    fn v(a: [f64; 3]) -> JointArray {
        let mut out = [0.0; MAX_JOINTS];
        out[..3].copy_from_slice(&a);
        out
    }

    const STEP: CycleTime = CycleTime {
        time_s: 0.0,
        period_s: 1e-4,
    };

    #[test]
    fn reports_stalled_currents_and_trips_over_current_once() {
        let mut d = mock();
        let (mut js, mut fs) = (JointState::zeroed(), ForceSensor::zeroed());
        d.write(STEP, &v([11.5, -23.0, 100.0])).unwrap();
        let t = d.read(STEP, &mut js, &mut fs).unwrap();
        assert!((t - 1e-4).abs() < 1e-12);
        assert_eq!(&js.current_a[..2], &[1.0, -2.0]);
        assert_eq!(&js.q[..3], &[0.35, -2.7, 0.6]);
        // 48 V / 11.5 Ω = 4.17 A > 2 A: tripped at the saturated supply.
        let e = d.poll_fault().unwrap();
        assert_eq!(e.kind, FaultKind::OverCurrent);
        assert!(d.poll_fault().is_none(), "reported once");
        d.write(STEP, &v([1.0, 1.0, 1.0])).unwrap();
        assert_eq!(&d.applied_v()[..3], &[0.0, 0.0, 0.0], "tripped: 0 V");
        d.enable().unwrap();
        d.write(STEP, &v([1.0, 1.0, 1.0])).unwrap();
        assert_eq!(&d.applied_v()[..3], &[1.0, 1.0, 1.0]);
    }

    #[test]
    fn refuses_settings_it_cannot_serve() {
        let s = MockSettings {
            motors: vec![],
            force_n: 0.0,
            steps_per_period: 1,
        };
        assert_eq!(
            MockDriver::new(&s).err().map(|e| e.kind),
            Some(FaultKind::Config)
        );
    }
}
