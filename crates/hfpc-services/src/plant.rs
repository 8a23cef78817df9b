//! `hfpc-plant`: the simulated arm + motors + contact (or the mock drive, `plant.driver =
//! "mock"`) served by the driver SDK's runtime ([`hfpc_driver::serve`]: the loop, the latch at
//! t_k + d, the watchdog, the e-stop, the diagnostics). This is where the deployment's config
//! meets the SDK: [`driver_settings`] maps it onto the runtime's own settings and
//! [`crate::wiring::driver_from_config`] builds the drive it names.

use crate::{core_err, run_duration_s, Context, ServiceArgs, ServiceError};
use hfpc_bus::Role;
use hfpc_config::Config;
use hfpc_driver::settings::{BusSettings, LimitSettings, TimingSettings};
use hfpc_driver::DriverSettings;

/// The `hfpc-plant` process.
pub fn main() -> std::process::ExitCode {
    crate::service_main(Role::Plant, run)
}

/// Run the plant service with the driver of `[plant] driver`; returns the exit code.
pub fn run(args: ServiceArgs) -> Result<u8, ServiceError> {
    let cfg = Context::load(&args)?;
    let duration_s = run_duration_s(&cfg, args.duration)?;
    let settings = driver_settings(&cfg, duration_s);
    let mut driver = crate::wiring::driver_from_config(&cfg).map_err(core_err(Role::Plant))?;
    Ok(hfpc_driver::serve(
        driver.as_mut(),
        &settings,
        args.mode,
        None,
    )?)
}

/// The driver runtime's settings of a deployment: its bus root, the controller's period, the
/// real-time actuation delay, the watchdog, the bus limits and the plant's scheduling.
pub fn driver_settings(cfg: &Config, duration_s: f64) -> DriverSettings {
    let limits = cfg.bus_limits();
    DriverSettings {
        log_format: cfg.runtime.log_format,
        bus: BusSettings {
            service_root: cfg.runtime.service_root.clone(),
            iceoryx2_prefix: cfg.runtime.iceoryx2_prefix.clone(),
            diagnostics_rate_hz: cfg.runtime.diagnostics_rate_hz,
        },
        timing: TimingSettings {
            period_s: cfg.controller.period_s,
            realtime_actuation_delay_s: cfg.runtime.realtime_actuation_delay_s,
            watchdog_missed_commands: cfg.runtime.watchdog_missed_commands,
            host_stall_ride_through_s: cfg.runtime.host_stall_ride_through_s,
            lockstep_spin_s: cfg.runtime.lockstep_spin_s,
            duration_s: Some(duration_s),
        },
        limits: LimitSettings {
            n_joints: limits.n_joints,
            n_base_params: limits.n_params,
            max_supply_v: cfg
                .motors
                .iter()
                .map(|m| m.supply_voltage_v)
                .fold(0.0, f64::max),
            max_current_a: cfg
                .motors
                .iter()
                .map(|m| m.current_limit_a)
                .fold(0.0, f64::max),
        },
        sched: cfg.runtime.plant.clone(),
        drive: toml::Table::new(),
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
    fn the_simulated_driver_is_the_default_and_the_mock_is_one_key_away() {
        use crate::wiring::driver_from_config;
        let d = driver_from_config(&cfg(&[])).unwrap();
        assert_eq!((d.name(), d.steps_per_period()), ("simulated", 10));
        let m = driver_from_config(&cfg(&["plant.driver=mock"])).unwrap();
        assert_eq!((m.name(), m.n_joints()), ("mock", 3));
    }

    #[test]
    fn the_deployment_maps_onto_valid_driver_settings() {
        let c = cfg(&[]);
        let s = driver_settings(&c, 4.8);
        s.validate().unwrap();
        assert_eq!(s.bus_limits(), c.bus_limits());
        assert_eq!(s.timing.period_s, c.controller.period_s);
    }
}
