//! The active-drive guard: a drive that was activated is disabled and deactivated however the
//! loop ends — a normal return, an error returned by a bus call, or a panic unwinding through
//! the loop (the release profile unwinds). A real power stage otherwise keeps its last set-point
//! until its own watchdog trips, if it has one.

use crate::driver::Driver;
use core::ops::{Deref, DerefMut};

/// An activated driver. Dropping it (also while unwinding) calls [`Driver::disable`] and
/// [`Driver::deactivate`] unless [`ActiveDriver::deactivate`] already did.
pub struct ActiveDriver<'a, D: Driver + ?Sized> {
    driver: &'a mut D,
    active: bool,
}

impl<'a, D: Driver + ?Sized> ActiveDriver<'a, D> {
    /// Activate `driver`; on failure it is disabled again and the error returned.
    pub fn activate(driver: &'a mut D) -> Result<ActiveDriver<'a, D>, crate::DriverError> {
        if let Err(e) = driver.activate() {
            driver.disable();
            return Err(e);
        }
        Ok(ActiveDriver {
            driver,
            active: true,
        })
    }

    /// The orderly end: disable and deactivate now (the error of `deactivate`, if any, is
    /// returned; the drive counts as released either way).
    pub fn deactivate(mut self) -> Result<(), crate::DriverError> {
        self.active = false;
        self.driver.disable();
        self.driver.deactivate()
    }
}

impl<D: Driver + ?Sized> Deref for ActiveDriver<'_, D> {
    type Target = D;
    fn deref(&self) -> &D {
        self.driver
    }
}

impl<D: Driver + ?Sized> DerefMut for ActiveDriver<'_, D> {
    fn deref_mut(&mut self) -> &mut D {
        self.driver
    }
}

impl<D: Driver + ?Sized> Drop for ActiveDriver<'_, D> {
    fn drop(&mut self) {
        if !self.active {
            return;
        }
        self.driver.disable();
        if let Err(e) = self.driver.deactivate() {
            tracing::error!(
                driver = self.driver.name(),
                "deactivate after a failed loop: {e}"
            );
        }
        tracing::warn!(
            driver = self.driver.name(),
            panicking = std::thread::panicking(),
            "the loop ended abnormally: drives disabled (0 V) and released"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driver::{CycleTime, DriverError, JointArray};
    use hfpc_msgs::{ForceSensor, JointState, MAX_JOINTS};

    /// Records the lifecycle calls; `write` panics when asked to.
    #[derive(Default)]
    struct Probe {
        applied: JointArray,
        disabled: u32,
        deactivated: u32,
        panic_on_write: bool,
    }

    impl Driver for Probe {
        fn n_joints(&self) -> usize {
            1
        }
        fn read(
            &mut self,
            _: CycleTime,
            _: &mut JointState,
            _: &mut ForceSensor,
        ) -> Result<f64, DriverError> {
            Ok(0.0)
        }
        fn write(&mut self, _: CycleTime, v: &JointArray) -> Result<(), DriverError> {
            assert!(!self.panic_on_write, "a driver bug in the loop");
            self.applied = *v;
            Ok(())
        }
        fn applied_v(&self) -> &JointArray {
            &self.applied
        }
        fn disable(&mut self) {
            self.disabled += 1;
            self.applied = [0.0; MAX_JOINTS];
        }
        fn deactivate(&mut self) -> Result<(), DriverError> {
            self.deactivated += 1;
            Ok(())
        }
    }

    const T: CycleTime = CycleTime {
        time_s: 0.0,
        period_s: 1e-3,
    };

    #[test]
    fn a_panic_in_the_loop_leaves_the_drive_disabled_at_zero_volts() {
        let mut p = Probe::default();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let mut d = ActiveDriver::activate(&mut p).unwrap();
            d.write(T, &[12.0; MAX_JOINTS]).unwrap();
            d.panic_on_write = true;
            let _ = d.write(T, &[24.0; MAX_JOINTS]);
        }));
        assert!(r.is_err(), "the loop panicked");
        assert_eq!(p.applied, [0.0; MAX_JOINTS]);
        assert_eq!((p.disabled, p.deactivated), (1, 1));
    }

    #[test]
    fn an_error_return_disables_and_an_orderly_end_deactivates_once() {
        let mut p = Probe::default();
        let run = |p: &mut Probe| -> Result<(), &'static str> {
            let mut d = ActiveDriver::activate(p).map_err(|_| "activate")?;
            d.write(T, &[5.0; MAX_JOINTS]).map_err(|_| "write")?;
            Err("bus gone")
        };
        assert_eq!(run(&mut p), Err("bus gone"));
        assert_eq!(p.applied, [0.0; MAX_JOINTS]);
        assert_eq!((p.disabled, p.deactivated), (1, 1));

        let mut q = Probe::default();
        let d = ActiveDriver::activate(&mut q).unwrap();
        d.deactivate().unwrap();
        assert_eq!((q.disabled, q.deactivated), (1, 1), "not again on drop");
    }
}
