//! Real-time building blocks of every hfpc service process, the plant driver included.
//!
//! - [`clock`]: `CLOCK_MONOTONIC`, absolute sleeps.
//! - [`timer`]: absolute-deadline periodic timer (clock_nanosleep) and a WaitSet-attachable
//!   timerfd.
//! - [`stats`]: deadline monitoring with HDR histograms.
//! - [`stall`]: a service's own lateness: host stalls told from dead peers, ridden through.
//! - [`sched`]: SCHED_FIFO / CPU affinity / mlockall from config, warned when refused.
//! - [`signals`]: SIGINT/SIGTERM → a polled flag (exit 0 within 1 s).
//! - [`process`]: the command line, [`process::Mode`], logging and exit codes of a service.
//! - [`report`]: per-service timing and fault names for summaries and `hfpc stats`.

pub mod clock;
pub mod sched;
pub mod signals;
pub mod stall;
pub mod stats;
pub mod timer;

pub use clock::{monotonic_ns, s_to_ns, sleep_until_ns, NS_PER_S};
pub use stall::{Lateness, StallMonitor};
pub use stats::{DeadlineMonitor, LatencyHistogram};
pub use timer::{PeriodicTimer, Tick, TimerFd};
pub mod process;
pub mod report;
