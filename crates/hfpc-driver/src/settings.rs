//! The driver runtime's own settings: the bus it serves, the loop's timing, the validation
//! limits and the scheduling — and nothing about plant physics. A hardware driver reads them
//! from its own TOML file ([`DriverSettings::load`]); the simulated plant's service maps the
//! deployment's config onto them.
//!
//! ```toml
//! log_format = "human"            # or "json"
//! [bus]
//! service_root = "hfpc/paper4dof" # must match the controller's runtime.service_root
//! diagnostics_rate_hz = 10.0
//! [timing]
//! period_s = 1e-3                 # the controller's period T
//! realtime_actuation_delay_s = 4e-4
//! watchdog_missed_commands = 20
//! [limits]
//! n_joints = 3
//! n_base_params = 5
//! max_supply_v = 24.0
//! max_current_a = 4.0
//! [sched]                         # optional: SCHED_FIFO, CPU, mlockall, idle states
//! [drive]                         # optional: the driver's own parameters, free-form
//! ```

use hfpc_msgs::{Limits, MAX_BASE_PARAMS, MAX_JOINTS};
use hfpc_rt::process::{LogFormat, Mode};
use hfpc_rt::sched::SchedConfig;
use hfpc_settings::ConfigError;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which bus the driver serves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSettings {
    /// Service root of the deployment (`runtime.service_root` of the controller's config).
    pub service_root: String,
    /// iceoryx2 global prefix (isolates deployments on one host); none = iceoryx2's default.
    #[serde(default)]
    pub iceoryx2_prefix: Option<String>,
    /// Rate of the `<root>/diagnostics/plant` messages (Hz).
    #[serde(default = "default_diagnostics_rate")]
    pub diagnostics_rate_hz: f64,
}

fn default_diagnostics_rate() -> f64 {
    10.0
}

/// The loop's timing contract (docs/bus.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingSettings {
    /// Control period T (s): one sample per period.
    pub period_s: f64,
    /// Actuation delay d (s) in real time: the command answering the sample at t_k is latched at
    /// t_k + d (0 < d <= T); a command published later is a missed command.
    pub realtime_actuation_delay_s: f64,
    /// Consecutive missed commands after which the voltages are zeroed and the watchdog fault
    /// latched (until `hfpc enable`).
    pub watchdog_missed_commands: u32,
    /// Real time: the longest host stall (s) ridden through. A period the runtime itself
    /// served more than one period late (the whole host stopped, the controller with it) is
    /// not a missed command: up to this bound the command in force is held and the watchdog
    /// does not count it (docs/safety.md). 0 = none; at most 1 s.
    #[serde(default = "default_host_stall_ride_through")]
    pub host_stall_ride_through_s: f64,
    /// Lockstep: how long the runtime polls shared memory for the command answering a sample
    /// before it blocks on the command event (s; 0 = block at once; at most 0.01 s). A command
    /// found while polling costs no kernel wakeup.
    #[serde(default = "default_lockstep_spin")]
    pub lockstep_spin_s: f64,
    /// Run length (s); none = until SIGTERM. `--duration` overrides it.
    #[serde(default)]
    pub duration_s: Option<f64>,
}

fn default_host_stall_ride_through() -> f64 {
    0.15
}

fn default_lockstep_spin() -> f64 {
    0.0
}

/// What the bus validation accepts ([`Limits::new`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitSettings {
    /// Active joints of the drive (1 ..= MAX_JOINTS).
    pub n_joints: u32,
    /// Base parameters of the controller's model (the estimate messages carry this many).
    pub n_base_params: u32,
    /// Largest supply voltage of the drives (V).
    pub max_supply_v: f64,
    /// Largest current limit of the drives (A).
    pub max_current_a: f64,
}

/// Everything the driver runtime needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverSettings {
    /// Log output format of the process.
    #[serde(default)]
    pub log_format: LogFormat,
    /// The bus.
    pub bus: BusSettings,
    /// The loop.
    pub timing: TimingSettings,
    /// Validation limits.
    pub limits: LimitSettings,
    /// Scheduling of the loop thread.
    #[serde(default)]
    pub sched: SchedConfig,
    /// The driver's own parameters (device paths, gains, ...), handed to it as they are.
    #[serde(default)]
    pub drive: toml::Table,
}

/// The run a [`DriverSettings`] describes for one mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPlan {
    /// Lockstep or real time.
    pub mode: Mode,
    /// Control period (ns).
    pub period_ns: u64,
    /// Periods to run (samples 0 ..= periods are published).
    pub periods: u64,
    /// Actuation delay d of real time (s); lockstep leaves the latch to the driver.
    pub actuation_delay_s: f64,
    /// Lockstep: how long the answer to a sample is polled before blocking on the event (s).
    pub lockstep_spin_s: f64,
}

/// Periods of a run "until SIGTERM": far beyond any run, far below any overflow of k·T in ns.
pub const UNBOUNDED_PERIODS: u64 = 1 << 40;

impl DriverSettings {
    /// Read `path` (TOML) with `--set dotted.key=value` overrides, then [`Self::validate`].
    pub fn load(path: &Path, overrides: &[String]) -> Result<DriverSettings, ConfigError> {
        let value = hfpc_settings::load_value(path, overrides)?;
        let s: DriverSettings = hfpc_settings::deserialize(value)?;
        s.validate()?;
        Ok(s)
    }

    /// Check every value; the error names the key and the reason.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::key(
                    key,
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        if self.bus.service_root.trim_matches('/').is_empty() {
            return Err(ConfigError::key("bus.service_root", "must not be empty"));
        }
        positive("bus.diagnostics_rate_hz", self.bus.diagnostics_rate_hz)?;
        let t = &self.timing;
        positive("timing.period_s", t.period_s)?;
        let d = t.realtime_actuation_delay_s;
        if !(d.is_finite() && d > 0.0 && d <= t.period_s) {
            return Err(ConfigError::key(
                "timing.realtime_actuation_delay_s",
                format!("must be in (0, timing.period_s = {}], got {d}", t.period_s),
            ));
        }
        if t.watchdog_missed_commands == 0 {
            return Err(ConfigError::key(
                "timing.watchdog_missed_commands",
                "must be >= 1",
            ));
        }
        let stall = t.host_stall_ride_through_s;
        if !(0.0..=1.0).contains(&stall) {
            return Err(ConfigError::key(
                "timing.host_stall_ride_through_s",
                format!("must be in [0, 1] s (0 rides through no stall), got {stall}"),
            ));
        }
        let spin = t.lockstep_spin_s;
        if !(0.0..=0.01).contains(&spin) {
            return Err(ConfigError::key(
                "timing.lockstep_spin_s",
                format!("must be in [0, 0.01] s, got {spin}"),
            ));
        }
        if let Some(dur) = t.duration_s {
            positive("timing.duration_s", dur)?;
        }
        self.sched
            .check()
            .map_err(|(field, why)| ConfigError::key(format!("sched.{field}"), why))?;
        let l = &self.limits;
        if l.n_joints == 0 || l.n_joints as usize > MAX_JOINTS {
            return Err(ConfigError::key(
                "limits.n_joints",
                format!(
                    "must be 1 ..= {MAX_JOINTS} (the bus's capacity), got {}",
                    l.n_joints
                ),
            ));
        }
        if l.n_base_params as usize > MAX_BASE_PARAMS {
            return Err(ConfigError::key(
                "limits.n_base_params",
                format!("must be <= {MAX_BASE_PARAMS}, got {}", l.n_base_params),
            ));
        }
        positive("limits.max_supply_v", l.max_supply_v)?;
        positive("limits.max_current_a", l.max_current_a)?;
        Ok(())
    }

    /// The number `drive.<key>` of the driver's own section; the error names the key.
    pub fn drive_f64(&self, key: &str) -> Result<f64, ConfigError> {
        let v = self
            .drive
            .get(key)
            .ok_or_else(|| ConfigError::key(format!("drive.{key}"), "missing"))?;
        v.as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .filter(|x| x.is_finite())
            .ok_or_else(|| {
                ConfigError::key(
                    format!("drive.{key}"),
                    format!("must be a finite number, got {v}"),
                )
            })
    }

    /// The list of `n` numbers `drive.<key>` (one per joint); the error names the key.
    pub fn drive_f64s(&self, key: &str, n: usize) -> Result<Vec<f64>, ConfigError> {
        let name = format!("drive.{key}");
        let list = self
            .drive
            .get(key)
            .ok_or_else(|| ConfigError::key(name.clone(), "missing"))?
            .as_array()
            .ok_or_else(|| ConfigError::key(name.clone(), "must be a list of numbers"))?;
        if list.len() != n {
            return Err(ConfigError::key(
                name,
                format!("must have one value per joint ({n}), has {}", list.len()),
            ));
        }
        list.iter()
            .map(|v| {
                v.as_float()
                    .or_else(|| v.as_integer().map(|i| i as f64))
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        ConfigError::key(name.clone(), format!("`{v}` is not a finite number"))
                    })
            })
            .collect()
    }

    /// The bus validation limits.
    pub fn bus_limits(&self) -> Limits {
        let l = &self.limits;
        Limits::new(l.n_joints, l.n_base_params, l.max_supply_v, l.max_current_a)
    }

    /// The run in `mode`: `duration_s` (e.g. `--duration`) overrides `timing.duration_s`.
    pub fn plan(&self, mode: Mode, duration_s: Option<f64>) -> Result<RunPlan, ConfigError> {
        let period_ns = hfpc_rt::s_to_ns(self.timing.period_s);
        let periods = match duration_s.or(self.timing.duration_s) {
            Some(d) if d.is_finite() && d > 0.0 => {
                ((d / self.timing.period_s).round() as u64).clamp(1, UNBOUNDED_PERIODS)
            }
            Some(d) => {
                return Err(ConfigError::key(
                    "timing.duration_s",
                    format!("(or --duration) must be > 0 s, got {d}"),
                ))
            }
            None => UNBOUNDED_PERIODS,
        };
        Ok(RunPlan {
            mode,
            period_ns,
            periods,
            actuation_delay_s: self.timing.realtime_actuation_delay_s,
            lockstep_spin_s: self.timing.lockstep_spin_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"
        [bus]
        service_root = "hfpc/test"
        [timing]
        period_s = 1e-3
        realtime_actuation_delay_s = 8e-4
        watchdog_missed_commands = 20
        [limits]
        n_joints = 3
        n_base_params = 5
        max_supply_v = 24.0
        max_current_a = 4.0
        [drive]
        device = "/dev/ttyUSB0"
    "#;

    fn parse(overrides: &[&str]) -> Result<DriverSettings, ConfigError> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        let v = hfpc_settings::parse_value(TEXT, Path::new("driver.toml"), &o)?;
        let s: DriverSettings = hfpc_settings::deserialize(v)?;
        s.validate()?;
        Ok(s)
    }

    #[test]
    fn a_driver_file_needs_no_plant_physics_and_keeps_its_own_section() {
        let s = parse(&[]).unwrap();
        assert_eq!(s.drive["device"].as_str(), Some("/dev/ttyUSB0"));
        assert!(
            matches!(s.drive_f64("gain"), Err(ConfigError::Key { key, .. }) if key == "drive.gain")
        );
        assert_eq!(s.bus.diagnostics_rate_hz, 10.0);
        let l = s.bus_limits();
        assert_eq!((l.n_joints, l.n_params), (3, 5));
        assert_eq!(l.max_abs_voltage_v, 240.0);
        let p = s.plan(Mode::Realtime, Some(0.5)).unwrap();
        assert_eq!((p.period_ns, p.periods), (1_000_000, 500));
        assert_eq!(
            s.plan(Mode::Lockstep, None).unwrap().periods,
            UNBOUNDED_PERIODS
        );
    }

    #[test]
    fn bad_values_name_their_key() {
        let key = |o: &[&str]| match parse(o) {
            Err(ConfigError::Key { key, .. }) => key,
            other => panic!("{other:?}"),
        };
        assert_eq!(key(&["limits.n_joints=9"]), "limits.n_joints");
        assert_eq!(key(&["timing.period_s=-1"]), "timing.period_s");
        assert_eq!(
            key(&["timing.realtime_actuation_delay_s=2e-3"]),
            "timing.realtime_actuation_delay_s"
        );
        assert_eq!(
            key(&["timing.watchdog_missed_commands=0"]),
            "timing.watchdog_missed_commands"
        );
        assert_eq!(key(&["bus.colour=1"]), "bus.colour");
        assert_eq!(key(&["limits.n_joints=\"three\""]), "limits.n_joints");
        assert_eq!(key(&["sched.fifo_priority=120"]), "sched.fifo_priority");
        assert_eq!(
            key(&["sched.idle_exit_latency_max_s=-1"]),
            "sched.idle_exit_latency_max_s"
        );
    }
}
