//! The plant driver SDK (ros2_control style; docs/driver.md §9).
//!
//! A drive — the simulated arm, a mock, or real hardware — implements [`Driver`]: a lifecycle
//! (`configure` → `activate` → `deactivate`), `read` of the sensors, `write` of the voltages
//! (one physics sub-step for a simulation), `enable`/`disable` and its protections
//! ([`Driver::faults`]). The runtime ([`serve`], the `hfpc-plant` service) gives it the bus
//! (every service of docs/bus.md), the fixed-period loop on absolute `CLOCK_MONOTONIC`
//! deadlines (or lockstep), deadline monitoring, the command watchdog, the e-stop and the
//! diagnostics. `[plant] driver = "simulated" | "mock"` selects one by configuration alone
//! ([`from_config`]); an out-of-tree driver is a small binary calling [`serve`] with its own
//! factory (`examples/custom_driver.rs`).

use crate::cores::CoreError;
use crate::{ServiceArgs, ServiceError};
use hfpc_bus::{ForceSensor, JointState, FAULT_OVERCURRENT, MAX_JOINTS};
use hfpc_config::{Config, DriverKind};

/// What a drive implements. Every per-period method is called from the runtime's real-time
/// loop: no allocation, no blocking beyond the hardware's own I/O.
///
/// Call order: [`Driver::configure`] (before the bus is opened: a failure exits with code 2,
/// nothing started), [`Driver::activate`] once the controller is there, then per period
/// `write` ×[`Driver::steps_per_period`] and `read`; [`Driver::disable`] when a stopping fault
/// latches (watchdog, e-stop, protection), [`Driver::enable`] on `hfpc enable`,
/// [`Driver::deactivate`] at the end.
pub trait Driver {
    /// Short name for the logs (`simulated`, `mock`, ...).
    fn name(&self) -> &'static str {
        "driver"
    }
    /// Open the hardware (fieldbus, serial port, ...); the drives stay disabled.
    fn configure(&mut self) -> Result<(), CoreError> {
        Ok(())
    }
    /// Power the drives (the first command follows at once).
    fn activate(&mut self) -> Result<(), CoreError> {
        Ok(())
    }
    /// Disable the drives and release the hardware (end of the run, SIGTERM).
    fn deactivate(&mut self) -> Result<(), CoreError> {
        Ok(())
    }
    /// Active joints (≤ [`MAX_JOINTS`]), in the order of the config's `[[motors]]`.
    fn n_joints(&self) -> usize;
    /// Sub-steps per control period: a simulation integrates T/h steps, hardware has 1.
    fn steps_per_period(&self) -> usize;
    /// Read the sensors at the sample instant into the message bodies (q, q̇, i; force; the
    /// headers are the runtime's) and return the drive's time of the sample (s).
    fn sense(&mut self, js: &mut JointState, fs: &mut ForceSensor) -> f64;
    /// Write `voltages_v` (demanded; the drive saturates at its supply) and hold them for one
    /// sub-step: a simulation integrates it, hardware writes the set-point and returns.
    fn step(&mut self, voltages_v: &[f64]) -> Result<(), CoreError>;
    /// Lockstep (simulated time): integrate one control period with `voltages_v`, latched at
    /// t_k + d (`plant.actuation_delay_s`). Hardware cannot: the default refuses.
    fn advance_period(&mut self, voltages_v: &[f64]) -> Result<(), CoreError> {
        let _ = voltages_v;
        Err(CoreError(format!(
            "the {} driver has no lockstep mode (simulated time); use --mode realtime",
            self.name()
        )))
    }
    /// The voltages held before the first command, `n_joints` values (V).
    fn holding_voltages(&self, out: &mut [f64]) {
        out.fill(0.0);
    }
    /// The voltages the drives hold now (after saturation; V).
    fn applied_v(&self) -> &[f64];
    /// A protection that tripped since the last call (over-current, joint limit, a drive's
    /// own fault): its `FAULT_*` bit and the reason, else `None` (no allocation then). The
    /// runtime latches it, zeroes the voltages and calls [`Driver::disable`].
    fn faults(&mut self) -> Option<(u32, String)>;
    /// Zero the output (e-stop, watchdog, protection): a drive opens its power stage here.
    fn disable(&mut self) {}
    /// Re-arm after `hfpc enable`: clear the drive's own fault latches.
    fn enable(&mut self) -> Result<(), CoreError>;
}

/// The driver of `[plant] driver`.
pub fn from_config(cfg: &Config) -> Result<Box<dyn Driver>, CoreError> {
    match cfg.plant.driver {
        DriverKind::Simulated => crate::wiring::plant_core(cfg),
        DriverKind::Mock => Ok(Box::new(MockDriver::from_config(cfg)?)),
    }
}

/// Serve `driver` as the role `plant` (what `hfpc-plant` does with [`from_config`]): the
/// bus, the loop, deadline monitoring, watchdog, e-stop, diagnostics. Returns the exit code.
pub fn serve(
    args: ServiceArgs,
    factory: impl FnOnce(&Config) -> Result<Box<dyn Driver>, CoreError>,
) -> Result<u8, ServiceError> {
    crate::plant::serve(args, factory)
}

/// A bring-up driver without physics: the joints stand still at `plant.ik_seed` (or 0), the
/// armature current is the stalled motor's u/R, the force sensor reads the desired force in
/// contact. It exercises the bus, the timing, the watchdog and the current protection without a
/// robot (like ros2_control's mock components); real time and lockstep.
pub struct MockDriver {
    n: usize,
    q: [f64; MAX_JOINTS],
    resistance_ohm: [f64; MAX_JOINTS],
    supply_v: [f64; MAX_JOINTS],
    current_limit_a: [f64; MAX_JOINTS],
    applied_v: [f64; MAX_JOINTS],
    force_n: f64,
    step_s: f64,
    steps: usize,
    t_s: f64,
    tripped: bool,
    reported: bool,
}

impl MockDriver {
    /// From the config's motors, `plant.ik_seed` and `task.desired_force_n`.
    pub fn from_config(cfg: &Config) -> Result<MockDriver, CoreError> {
        let n = cfg.motors.len();
        if n > MAX_JOINTS {
            return Err(CoreError(format!(
                "config key `motors`: {n} motors, the bus carries at most {MAX_JOINTS}"
            )));
        }
        let mut d = MockDriver {
            n,
            q: [0.0; MAX_JOINTS],
            resistance_ohm: [1.0; MAX_JOINTS],
            supply_v: [0.0; MAX_JOINTS],
            current_limit_a: [0.0; MAX_JOINTS],
            applied_v: [0.0; MAX_JOINTS],
            force_n: cfg.task.desired_force_n,
            step_s: cfg.plant.step_s,
            steps: (cfg.controller.period_s / cfg.plant.step_s).round() as usize,
            t_s: 0.0,
            tripped: false,
            reported: false,
        };
        if let Some(seed) = &cfg.plant.ik_seed {
            d.q[..n].copy_from_slice(seed);
        }
        for (j, m) in cfg.motors.iter().enumerate() {
            d.resistance_ohm[j] = m.resistance_ohm;
            d.supply_v[j] = m.supply_voltage_v;
            d.current_limit_a[j] = m.current_limit_a;
        }
        Ok(d)
    }

    fn hold(&mut self, voltages_v: &[f64]) {
        for (j, &u) in voltages_v.iter().enumerate().take(self.n) {
            let s = self.supply_v[j];
            self.applied_v[j] = if self.tripped || !u.is_finite() {
                0.0
            } else {
                u.clamp(-s, s)
            };
        }
        for j in 0..self.n {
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
    fn sense(&mut self, js: &mut JointState, fs: &mut ForceSensor) -> f64 {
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
        self.t_s
    }
    fn step(&mut self, voltages_v: &[f64]) -> Result<(), CoreError> {
        self.hold(voltages_v);
        self.t_s += self.step_s;
        Ok(())
    }
    fn advance_period(&mut self, voltages_v: &[f64]) -> Result<(), CoreError> {
        self.hold(voltages_v);
        self.t_s += self.step_s * self.steps as f64;
        Ok(())
    }
    fn applied_v(&self) -> &[f64] {
        &self.applied_v[..self.n]
    }
    fn faults(&mut self) -> Option<(u32, String)> {
        if self.tripped && !self.reported {
            self.reported = true;
            self.applied_v = [0.0; MAX_JOINTS];
            return Some((
                FAULT_OVERCURRENT,
                "mock drive: u/R beyond motors[j].current_limit_a".to_string(),
            ));
        }
        None
    }
    fn disable(&mut self) {
        self.applied_v = [0.0; MAX_JOINTS];
    }
    fn enable(&mut self) -> Result<(), CoreError> {
        self.tripped = false;
        self.reported = false;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(set: &[&str]) -> Config {
        let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        Config::load(
            std::path::Path::new(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../config/paper.toml"
            )),
            &o,
        )
        .unwrap()
    }

    #[test]
    fn mock_driver_reports_stalled_currents_and_trips_over_current() {
        let c = cfg(&["plant.driver=mock", "motors[0].current_limit_a=2.0"]);
        let mut d = from_config(&c).unwrap();
        assert_eq!(d.name(), "mock");
        let (mut js, mut fs) = (JointState::zeroed(), ForceSensor::zeroed());
        d.step(&[11.5, -23.0, 100.0]).unwrap();
        let t = d.sense(&mut js, &mut fs);
        assert!((t - 1e-4).abs() < 1e-12);
        assert_eq!(&js.current_a[..3], &[1.0, -2.0, 48.0 / 11.5]);
        assert_eq!(&js.q[..3], &[0.35, -2.7, 0.6]);
        assert!(d.faults().is_none());
        d.step(&[40.0, 0.0, 0.0]).unwrap(); // 3.5 A > 2 A
        let (bit, _) = d.faults().unwrap();
        assert_eq!(bit, FAULT_OVERCURRENT);
        assert!(d.faults().is_none(), "reported once");
        d.step(&[1.0, 1.0, 1.0]).unwrap();
        assert_eq!(d.applied_v(), &[0.0, 0.0, 0.0], "tripped: 0 V");
        d.enable().unwrap();
        d.step(&[1.0, 1.0, 1.0]).unwrap();
        assert_eq!(d.applied_v(), &[1.0, 1.0, 1.0]);
    }

    #[test]
    fn the_simulated_driver_is_the_default() {
        let d = from_config(&cfg(&[])).unwrap();
        assert_eq!(d.name(), "simulated");
        assert_eq!(d.steps_per_period(), 10);
    }
}
