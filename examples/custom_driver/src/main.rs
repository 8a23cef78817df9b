//! A plant driver written against the driver SDK alone (docs/driver.md §9).
//!
//! `ResistiveDrive` stands for a real drive: each motor is an armature at standstill (i = u/R,
//! the joints do not move), the set-points go to a (here: simulated) power stage. Replace the
//! bodies of `configure`/`activate`/`write`/`read`/`disable` with your fieldbus I/O. The SDK's
//! runtime gives it the bus, the 1 kHz loop, the latch at t_k + d, deadline monitoring, the
//! command watchdog, the e-stop, the diagnostics, and disables it however the loop ends:
//!
//! ```sh
//! cargo run --release -p hfpc-custom-driver -- --config examples/custom_driver/driver.toml
//! ```
//! It then plays the role `plant` for `hfpc run --plant external` (or the systemd units). It
//! also runs in lockstep (`--mode lockstep`): its time advances one period per command.

use hfpc_driver::msgs::{ForceSensor, JointState, MAX_JOINTS};
use hfpc_driver::{
    CycleTime, Driver, DriverError, DriverSettings, FaultKind, JointArray, ServeError,
};

struct ResistiveDrive {
    n: usize,
    resistance_ohm: JointArray,
    supply_v: JointArray,
    current_limit_a: JointArray,
    hold_q: JointArray,
    force_n: f64,
    setpoint_v: JointArray,
    powered: bool,
    trip: Option<usize>,
    t_s: f64,
}

impl ResistiveDrive {
    /// From the settings' `[drive]` section; a bad value names its key.
    fn new(s: &DriverSettings) -> Result<ResistiveDrive, ServeError> {
        let n = s.limits.n_joints as usize;
        let per_joint = |key: &str| -> Result<JointArray, ServeError> {
            let mut a = [0.0; MAX_JOINTS];
            a[..n].copy_from_slice(&s.drive_f64s(key, n)?);
            Ok(a)
        };
        let d = ResistiveDrive {
            n,
            resistance_ohm: per_joint("resistance_ohm")?,
            supply_v: per_joint("supply_voltage_v")?,
            current_limit_a: per_joint("current_limit_a")?,
            hold_q: per_joint("hold_position")?,
            force_n: s.drive_f64("contact_force_n")?,
            setpoint_v: [0.0; MAX_JOINTS],
            powered: false,
            trip: None,
            t_s: 0.0,
        };
        if d.resistance_ohm[..n].iter().any(|&r| r <= 0.0) {
            return Err(
                DriverError::new(FaultKind::Config, "drive.resistance_ohm must be > 0").into(),
            );
        }
        Ok(d)
    }

    /// Send the set-points (saturated at the supply) to the power stages.
    fn set(&mut self, voltages_v: &JointArray) {
        for (j, &u) in voltages_v.iter().enumerate().take(self.n) {
            let s = self.supply_v[j];
            self.setpoint_v[j] = if self.powered && self.trip.is_none() {
                u.clamp(-s, s)
            } else {
                0.0
            };
            if (self.setpoint_v[j] / self.resistance_ohm[j]).abs() > self.current_limit_a[j] {
                self.trip = Some(j);
                self.setpoint_v[j] = 0.0;
            }
        }
    }
}

impl Driver for ResistiveDrive {
    fn name(&self) -> &'static str {
        "resistive-example"
    }
    fn n_joints(&self) -> usize {
        self.n
    }
    fn configure(&mut self) -> Result<(), DriverError> {
        // Open the fieldbus / serial port here; fail with FaultKind::Config naming the device.
        Ok(())
    }
    fn activate(&mut self) -> Result<(), DriverError> {
        self.powered = true; // enable the power stages
        Ok(())
    }
    fn read(
        &mut self,
        _time: CycleTime,
        js: &mut JointState,
        fs: &mut ForceSensor,
    ) -> Result<f64, DriverError> {
        // Read encoders, current sensors and the force sensor at the sample instant.
        js.n_joints = self.n as u32;
        for j in 0..self.n {
            js.q[j] = self.hold_q[j];
            js.qd[j] = 0.0;
            js.current_a[j] = self.setpoint_v[j] / self.resistance_ohm[j];
        }
        fs.normal_force_n = self.force_n;
        fs.penetration_m = 0.0;
        fs.in_contact = 1;
        Ok(self.t_s)
    }
    fn write(&mut self, time: CycleTime, voltages_v: &JointArray) -> Result<(), DriverError> {
        self.set(voltages_v);
        self.t_s = time.time_s + time.period_s;
        Ok(())
    }
    fn advance_period(
        &mut self,
        time: CycleTime,
        voltages_v: &JointArray,
    ) -> Result<(), DriverError> {
        // Lockstep: the drive holds the command over the period it answers.
        self.write(time, voltages_v)
    }
    fn applied_v(&self) -> &JointArray {
        &self.setpoint_v
    }
    fn poll_fault(&mut self) -> Option<DriverError> {
        // Poll the drives' status words; report a new trip once.
        let j = self.trip.take()?;
        self.powered = false;
        Some(DriverError::new(FaultKind::OverCurrent, "the drive reports over-current").at_joint(j))
    }
    fn disable(&mut self) {
        self.powered = false; // open the power stages (STO)
        self.setpoint_v = [0.0; MAX_JOINTS];
    }
    fn enable(&mut self) -> Result<(), DriverError> {
        self.powered = true; // acknowledge the drive faults, power again
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    hfpc_driver::main("custom-driver", ResistiveDrive::new)
}
