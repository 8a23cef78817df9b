//! The controller's telemetry, streamed to its CSV file while the run goes on.
//!
//! The control cycle copies one row (its values, in the table's column order) into a bounded
//! queue of preallocated slots (`std::sync::mpsc::sync_channel`: an array of slots) and goes on; a writer thread, under SCHED_OTHER, formats the rows
//! and writes them. Memory stays flat whatever the run's length (the queue's slots, one CSV
//! line, the file buffer), where keeping the whole run in memory grew by ~270 kB/s.
//!
//! The writer polls the queue (every [`POLL`]) instead of blocking on it, so the control cycle's
//! send never has a sleeping reader to wake: no system call on the real-time thread. Real time:
//! a row that finds the queue full is dropped and counted (the writer is [`CAPACITY_ROWS`]
//! periods behind; the control cycle never waits for a disk). Lockstep (simulated time, no
//! deadline): the cycle waits for a free slot, so the file has every row, byte for byte as
//! `hfpc simulate` writes it.

use crate::cores::CoreError;
use hfpc_bus::{MAX_BASE_PARAMS, MAX_JOINTS};
use hfpc_nodes::telemetry::{csv_line, TelemetryLayout};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::Duration;

/// Widest row the bus can produce: t, q, q̇, i, u demanded, u applied (n each), tool and
/// reference (3 + 3 + 2 + 2), error (3), force, desired force, φ, π̂ (p), faults.
pub const MAX_ROW: usize = 1 + 5 * MAX_JOINTS + 10 + 3 + 3 + MAX_BASE_PARAMS + 1;
/// Queue length (rows): 2 s of periods at 1 kHz.
pub const CAPACITY_ROWS: usize = 2048;
/// The writer's poll interval.
pub const POLL: Duration = Duration::from_millis(5);

/// One row in a queue slot.
#[derive(Clone, Copy)]
pub struct Row {
    len: usize,
    values: [f64; MAX_ROW],
}

impl Row {
    /// An empty row of `width` values (≤ [`MAX_ROW`]).
    pub fn new(width: usize) -> Row {
        Row {
            len: width.min(MAX_ROW),
            values: [0.0; MAX_ROW],
        }
    }
    /// The values to fill.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values[..self.len]
    }
    /// The values.
    pub fn values(&self) -> &[f64] {
        &self.values[..self.len]
    }
}

/// The sending side, owned by the control cycle.
pub struct TelemetryStream {
    tx: Option<SyncSender<Row>>,
    writer: Option<JoinHandle<Result<u64, String>>>,
    wait_when_full: bool,
    path: PathBuf,
    /// Rows sent to the writer.
    pub rows: u64,
    /// Rows dropped because the queue was full (real time only).
    pub dropped: u64,
}

impl TelemetryStream {
    /// Create `path`, write the header of `layout` and start the writer thread. The thread
    /// takes the caller's scheduling: start it before SCHED_FIFO is applied.
    /// `wait_when_full`: lockstep (every row kept) rather than real time (full → dropped).
    pub fn create(
        path: &Path,
        layout: &TelemetryLayout,
        wait_when_full: bool,
    ) -> Result<TelemetryStream, CoreError> {
        if layout.width() > MAX_ROW {
            return Err(CoreError(format!(
                "telemetry rows of {} values exceed the bus's {MAX_ROW}",
                layout.width()
            )));
        }
        let file = std::fs::File::create(path)
            .map_err(|e| CoreError(format!("telemetry file {}: {e}", path.display())))?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{}", layout.header().join(","))
            .map_err(|e| CoreError(format!("telemetry file {}: {e}", path.display())))?;
        let (tx, rx) = sync_channel::<Row>(CAPACITY_ROWS);
        let shown = path.display().to_string();
        let width = layout.width();
        let writer = std::thread::Builder::new()
            .name("telemetry".into())
            .spawn(move || write_rows(rx, out, width, &shown))
            .map_err(|e| CoreError(format!("telemetry writer thread: {e}")))?;
        Ok(TelemetryStream {
            tx: Some(tx),
            writer: Some(writer),
            wait_when_full,
            path: path.to_path_buf(),
            rows: 0,
            dropped: 0,
        })
    }

    /// Queue one row (a copy of its slot; no allocation, no system call in real time).
    pub fn push(&mut self, row: &Row) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(*row) {
            Ok(()) => self.rows += 1,
            Err(TrySendError::Full(r)) if self.wait_when_full => {
                if tx.send(r).is_ok() {
                    self.rows += 1;
                }
            }
            Err(_) => self.dropped += 1,
        }
    }

    /// Close the queue, let the writer write what is left and flush; returns the rows written.
    pub fn finish(&mut self) -> Result<u64, CoreError> {
        self.tx = None;
        let Some(w) = self.writer.take() else {
            return Ok(self.rows);
        };
        let written = w
            .join()
            .map_err(|_| CoreError("telemetry writer panicked".into()))?
            .map_err(CoreError)?;
        if self.dropped > 0 {
            tracing::warn!(
                path = %self.path.display(),
                dropped = self.dropped,
                "telemetry: rows dropped while the writer was behind"
            );
        }
        Ok(written)
    }
}

impl Drop for TelemetryStream {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

fn write_rows(
    rx: Receiver<Row>,
    mut out: BufWriter<std::fs::File>,
    width: usize,
    path: &str,
) -> Result<u64, String> {
    let err = |e: std::io::Error| format!("telemetry file {path}: {e}");
    let mut line = String::with_capacity(width * 24);
    let mut written = 0_u64;
    loop {
        match rx.try_recv() {
            Ok(row) => {
                csv_line(row.values(), &mut line);
                writeln!(out, "{line}").map_err(err)?;
                written += 1;
            }
            Err(TryRecvError::Empty) => {
                out.flush().map_err(err)?;
                std::thread::sleep(POLL);
            }
            Err(TryRecvError::Disconnected) => break,
        }
    }
    out.flush().map_err(err)?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hfpc_nodes::telemetry::{Telemetry, TelemetrySample};
    use nalgebra::{Vector2, Vector3};

    /// Row k's vectors: q, q̇, i, u demanded, u applied, π̂.
    fn vectors(k: usize) -> [Vec<f64>; 6] {
        [
            vec![k as f64, -0.5, 1.0 / 7.0],
            vec![0.1 / (k as f64 + 1.0); 3],
            vec![1.0 / 3.0; 3],
            vec![k as f64 * 0.7; 3],
            vec![2.0; 3],
            vec![1.0, 2.0, 3.0, 4.0, k as f64],
        ]
    }

    fn sample(k: usize, v: &[Vec<f64>; 6]) -> TelemetrySample<'_> {
        TelemetrySample {
            t_s: k as f64 * 1e-3,
            q: &v[0],
            qd: &v[1],
            current_a: &v[2],
            voltage_demanded_v: &v[3],
            voltage_applied_v: &v[4],
            tool_position_m: Vector3::new(0.1, 0.2, 1e-17),
            reference_position_m: Vector3::new(0.3, 0.1, 0.0),
            tool_in_plane_m: Vector2::new(0.1, 0.2),
            reference_in_plane_m: Vector2::new(0.3, 0.1),
            normal_force_n: 10.0 + k as f64,
            desired_force_n: 10.0,
            phi_m: -1e-6,
            params: &v[5],
            faults: (k % 3) as u32,
        }
    }

    #[test]
    fn a_streamed_table_is_the_stored_one_byte_for_byte() {
        let layout = TelemetryLayout {
            prismatic: vec![true, false, false],
            num_params: 5,
        };
        let dir = std::env::temp_dir().join(format!("hfpc-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows = CAPACITY_ROWS * 2 + 7;
        let mut table = Telemetry::with_capacity(layout.clone(), rows);
        let mut stream = TelemetryStream::create(&dir.join("s.csv"), &layout, true).unwrap();
        let mut row = Row::new(layout.width());
        for k in 0..rows {
            let v = vectors(k);
            let s = sample(k, &v);
            table.push(&s).unwrap();
            layout.fill_row(&s, row.values_mut()).unwrap();
            stream.push(&row);
        }
        assert_eq!(stream.finish().unwrap(), rows as u64);
        assert_eq!(stream.dropped, 0);
        table.write_csv(&dir.join("t.csv")).unwrap();
        let a = std::fs::read(dir.join("s.csv")).unwrap();
        let b = std::fs::read(dir.join("t.csv")).unwrap();
        assert_eq!(a, b);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
