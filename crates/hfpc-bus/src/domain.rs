//! The lifetime of an iceoryx2 domain (a `global.prefix`): releasing what iceoryx2 keeps of it
//! once no process uses it, and sweeping the domains of runs that crashed.
//!
//! iceoryx2 0.10 keeps, per prefix, a global management segment (`/dev/shm/<prefix>…global_mgmt`,
//! a node counter) after every node ended, and a process killed with SIGKILL leaves its node and
//! the services it owned (shared memory in /dev/shm, files in /tmp/iceoryx2) until another node
//! cleans the dead nodes up. A tool that gives every run its own prefix (the benchmarks) must
//! release it, or /dev/shm fills with one segment per run.

use crate::ports::{cleanup_dead_nodes, iceoryx_config};
use crate::service_type::PooledIpc;
use crate::BusError;
use iceoryx2::prelude::*;
use std::path::Path;

/// What [`release_domain`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DomainRelease {
    /// Dead nodes whose stale resources were removed.
    pub dead_nodes_removed: usize,
    /// Nodes still alive (or not identifiable): then nothing else is removed.
    pub live_nodes: usize,
    /// The global management segment was removed.
    pub segment_removed: bool,
}

/// Remove the stale resources of the dead nodes of `prefix` and, when no live node remains,
/// its global management segment. The caller owns the prefix: no process may start a node in
/// it concurrently (a unique per-run prefix whose processes have all ended).
pub fn release_domain(prefix: &str) -> Result<DomainRelease, BusError> {
    let dead_nodes_removed = cleanup_dead_nodes(Some(prefix))?;
    let cfg = iceoryx_config(Some(prefix))?;
    let mut live_nodes = 0;
    Node::<PooledIpc>::list(&cfg, |state| {
        if !matches!(state, NodeState::Dead(_)) {
            live_nodes += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::iox("list nodes", prefix, e))?;
    let mut segment_removed = false;
    if live_nodes == 0 {
        // SAFETY: no node of the domain is alive and the caller owns the prefix, so no process
        // uses the segment (iceoryx2's condition for removing it).
        segment_removed =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<PooledIpc>(&cfg) }
                .map_err(|e| BusError::iox("remove the global management segment", prefix, e))?;
    }
    Ok(DomainRelease {
        dead_nodes_removed,
        live_nodes,
        segment_removed,
    })
}

/// The prefixes of the domains in /dev/shm whose name starts with `family` and whose owner —
/// the pid that `owner_pid` reads from the prefix — is no longer running, or is `finished`.
/// `prefix_of` cuts the prefix out of a file name (None: not one of the family).
pub fn abandoned_domains(
    family: &str,
    prefix_of: impl Fn(&str) -> Option<(String, u32)>,
    finished: Option<u32>,
) -> Vec<String> {
    let mut found = Vec::new();
    for dir in [Path::new("/dev/shm"), Path::new("/tmp/iceoryx2")] {
        collect(dir, family, &prefix_of, finished, &mut found);
    }
    found.sort();
    found.dedup();
    found
}

fn collect(
    dir: &Path,
    family: &str,
    prefix_of: &impl Fn(&str) -> Option<(String, u32)>,
    finished: Option<u32>,
    found: &mut Vec<String>,
) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if e.path().is_dir() {
            collect(&e.path(), family, prefix_of, finished, found);
            continue;
        }
        if !name.starts_with(family) {
            continue;
        }
        if let Some((prefix, pid)) = prefix_of(&name) {
            if Some(pid) == finished || !process_exists(pid) {
                found.push(prefix);
            }
        }
    }
}

/// Whether a process `pid` exists (kill(pid, 0); EPERM: it exists under another user).
fn process_exists(pid: u32) -> bool {
    let Ok(p) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if p <= 0 {
        return false;
    }
    // SAFETY: signal 0 only checks for existence.
    let r = unsafe { libc::kill(p, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}
