//! A plant driver written against the Rust driver SDK (docs/driver.md §9).
//!
//! `ResistiveDrive` stands for a real drive: each motor is an armature at standstill (i = u/R,
//! the joints do not move), the set-points go to a (here: simulated) power stage. Replace the
//! bodies of `configure`/`activate`/`step`/`sense`/`disable` with your fieldbus I/O. The SDK's
//! runtime gives it the bus, the 1 kHz loop, deadline monitoring, the command watchdog, the
//! e-stop and the diagnostics:
//!
//! ```sh
//! cargo run --release --example custom_driver -- --config config/paper.toml --mode realtime
//! ```
//! It then plays the role `plant` for `hfpc run --plant external` (or the systemd units).

use hfpc_bus::{ForceSensor, JointState, Role, FAULT_OVERCURRENT, MAX_JOINTS};
use hfpc_config::Config;
use hfpc_services::cores::CoreError;
use hfpc_services::driver::{serve, Driver};

struct ResistiveDrive {
    n: usize,
    resistance_ohm: Vec<f64>,
    supply_v: Vec<f64>,
    current_limit_a: Vec<f64>,
    q0: Vec<f64>,
    force_n: f64,
    setpoint_v: [f64; MAX_JOINTS],
    powered: bool,
    trip: Option<usize>,
    t_s: f64,
    period_s: f64,
}

impl ResistiveDrive {
    fn boxed(cfg: &Config) -> Result<Box<dyn Driver>, CoreError> {
        let n = cfg.motors.len();
        Ok(Box::new(ResistiveDrive {
            n,
            resistance_ohm: cfg.motors.iter().map(|m| m.resistance_ohm).collect(),
            supply_v: cfg.motors.iter().map(|m| m.supply_voltage_v).collect(),
            current_limit_a: cfg.motors.iter().map(|m| m.current_limit_a).collect(),
            q0: cfg.plant.ik_seed.clone().unwrap_or_else(|| vec![0.0; n]),
            force_n: cfg.task.desired_force_n,
            setpoint_v: [0.0; MAX_JOINTS],
            powered: false,
            trip: None,
            t_s: 0.0,
            period_s: cfg.controller.period_s,
        }))
    }
}

impl Driver for ResistiveDrive {
    fn name(&self) -> &'static str {
        "resistive-example"
    }
    fn configure(&mut self) -> Result<(), CoreError> {
        // Open the fieldbus / serial port here; fail with a message naming the device.
        Ok(())
    }
    fn activate(&mut self) -> Result<(), CoreError> {
        self.powered = true; // enable the power stages
        Ok(())
    }
    fn deactivate(&mut self) -> Result<(), CoreError> {
        self.disable();
        Ok(())
    }
    fn n_joints(&self) -> usize {
        self.n
    }
    fn steps_per_period(&self) -> usize {
        1 // hardware: one write per control period
    }
    fn sense(&mut self, js: &mut JointState, fs: &mut ForceSensor) -> f64 {
        // Read encoders, current sensors and the force sensor at the sample instant.
        js.n_joints = self.n as u32;
        for j in 0..self.n {
            js.q[j] = self.q0[j];
            js.qd[j] = 0.0;
            js.current_a[j] = self.setpoint_v[j] / self.resistance_ohm[j];
        }
        fs.normal_force_n = self.force_n; // a force sensor reading f_d
        fs.penetration_m = 0.0;
        fs.in_contact = 1;
        self.t_s
    }
    fn step(&mut self, voltages_v: &[f64]) -> Result<(), CoreError> {
        // Write the set-points (saturated at the supply) to the drives.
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
        self.t_s += self.period_s;
        Ok(())
    }
    fn applied_v(&self) -> &[f64] {
        &self.setpoint_v[..self.n]
    }
    fn faults(&mut self) -> Option<(u32, String)> {
        // Poll the drives' status words; report a new trip once.
        let j = self.trip.take()?;
        self.powered = false;
        Some((FAULT_OVERCURRENT, format!("drive {j} reports over-current")))
    }
    fn disable(&mut self) {
        self.powered = false; // open the power stages (STO)
        self.setpoint_v = [0.0; MAX_JOINTS];
    }
    fn enable(&mut self) -> Result<(), CoreError> {
        self.powered = true; // acknowledge the drive faults, power again
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    hfpc_services::main_with(Role::Plant, |args| serve(args, ResistiveDrive::boxed))
}
