//! Per-period telemetry of an experiment: one row per control period (spec §9 samples at t = kT).
//!
//! Rows are stored column-interleaved in one preallocated `Vec<f64>` so that recording a period
//! never allocates (the capacity is reserved for the whole run up front). The table is written as
//! `telemetry.csv` with a header whose column names carry their units, and read back by
//! [`Telemetry::read_csv`] (used by `hfpc plot` and the tests). Numbers are written with Rust's
//! shortest round-trip formatting, so a written and re-read table is bit-identical.

use nalgebra::{Vector2, Vector3};
use std::fmt::Write as _;
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Telemetry errors (I/O, malformed CSV, wrong dimensions).
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// A file could not be read or written.
    #[error("telemetry file {path}: {source}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The CSV text is not a telemetry table.
    #[error("telemetry file {path}, line {line}: {message}")]
    Format {
        /// File concerned.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A recorded sample does not match the table's layout.
    #[error("telemetry sample field `{field}` has length {got}, the table expects {expected}")]
    Dimension {
        /// Field of [`TelemetrySample`].
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}

/// Fault flag: the controller refused the measurement or failed; zero voltage was applied.
pub const FAULT_CONTROLLER: u32 = 1 << 0;
/// Fault flag: at least one demanded voltage exceeded the supply and was saturated.
pub const FAULT_SATURATED: u32 = 1 << 1;
/// Fault flag: the normal force was ≤ 0 (contact lost, spec §5/§9).
pub const FAULT_CONTACT_LOST: u32 = 1 << 2;
/// Fault flag: the plant refused the command or its state became non-finite; the run stops.
pub const FAULT_PLANT: u32 = 1 << 3;
/// Fault flag: the estimator's output was refused (non-finite); the previous estimate is kept.
pub const FAULT_ESTIMATOR: u32 = 1 << 4;

/// Shape of a telemetry table: number of joints, which of them are prismatic (for unit names),
/// and the number of base parameters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TelemetryLayout {
    /// `prismatic[j]` is true when joint j is prismatic (units m, m/s), else revolute (rad).
    pub prismatic: Vec<bool>,
    /// Number of base parameters p (columns `pi_hat1..p`).
    pub num_params: usize,
}

impl TelemetryLayout {
    /// Number of joints n.
    pub fn num_joints(&self) -> usize {
        self.prismatic.len()
    }

    /// Values per row.
    pub fn width(&self) -> usize {
        let n = self.num_joints();
        1 + 5 * n + 3 + 3 + 2 + 2 + 3 + 3 + self.num_params + 1
    }

    fn offsets(&self) -> Offsets {
        let n = self.num_joints();
        let q = 1;
        let qd = q + n;
        let current = qd + n;
        let u_dem = current + n;
        let u_app = u_dem + n;
        let tool = u_app + n;
        let reference = tool + 3;
        let tool_p = reference + 3;
        let ref_p = tool_p + 2;
        let err = ref_p + 2;
        let force = err + 3;
        let params = force + 3;
        let faults = params + self.num_params;
        Offsets {
            q,
            qd,
            current,
            u_dem,
            u_app,
            tool,
            reference,
            tool_p,
            ref_p,
            err,
            force,
            params,
            faults,
        }
    }

    /// The CSV header: one name per column, units in the names.
    pub fn header(&self) -> Vec<String> {
        let mut h = vec!["t_s".to_string()];
        let unit = |j: usize, lin: &str, rot: &str| {
            if self.prismatic[j] {
                lin.to_string()
            } else {
                rot.to_string()
            }
        };
        let n = self.num_joints();
        for j in 0..n {
            h.push(format!("q{}_{}", j + 1, unit(j, "m", "rad")));
        }
        for j in 0..n {
            h.push(format!("qd{}_{}", j + 1, unit(j, "mps", "radps")));
        }
        for j in 0..n {
            h.push(format!("i{}_a", j + 1));
        }
        for j in 0..n {
            h.push(format!("u{}_demanded_v", j + 1));
        }
        for j in 0..n {
            h.push(format!("u{}_applied_v", j + 1));
        }
        for c in ["x", "y", "z"] {
            h.push(format!("tool_{c}_m"));
        }
        for c in ["x", "y", "z"] {
            h.push(format!("ref_{c}_m"));
        }
        for c in ["t1", "t2"] {
            h.push(format!("tool_{c}_m"));
        }
        for c in ["t1", "t2"] {
            h.push(format!("ref_{c}_m"));
        }
        h.push("err_t1_m".into());
        h.push("err_t2_m".into());
        h.push("err_norm_m".into());
        h.push("force_n".into());
        h.push("force_desired_n".into());
        h.push("phi_m".into());
        for k in 0..self.num_params {
            h.push(format!("pi_hat{}", k + 1));
        }
        h.push("faults".into());
        h
    }

    /// Recover the layout from a header (inverse of [`TelemetryLayout::header`]).
    fn from_header(names: &[&str]) -> Option<TelemetryLayout> {
        let mut prismatic = Vec::new();
        for (j, name) in names.iter().skip(1).enumerate() {
            if *name == format!("q{}_m", j + 1) {
                prismatic.push(true);
            } else if *name == format!("q{}_rad", j + 1) {
                prismatic.push(false);
            } else {
                break;
            }
        }
        let num_params = names.iter().filter(|s| s.starts_with("pi_hat")).count();
        let layout = TelemetryLayout {
            prismatic,
            num_params,
        };
        let expected = layout.header();
        if expected.len() == names.len() && expected.iter().zip(names).all(|(a, b)| a == b) {
            Some(layout)
        } else {
            None
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Offsets {
    q: usize,
    qd: usize,
    current: usize,
    u_dem: usize,
    u_app: usize,
    tool: usize,
    reference: usize,
    tool_p: usize,
    ref_p: usize,
    err: usize,
    force: usize,
    params: usize,
    faults: usize,
}

/// One control period's values, borrowed from the caller (nothing is copied until
/// [`Telemetry::push`]).
#[derive(Debug, Clone, Copy)]
pub struct TelemetrySample<'a> {
    /// Sample time t = kT (s).
    pub t_s: f64,
    /// Measured joint positions (m or rad).
    pub q: &'a [f64],
    /// Measured joint velocities.
    pub qd: &'a [f64],
    /// Measured motor currents (A).
    pub current_a: &'a [f64],
    /// Voltages demanded by the controller for [t, t + T) (V, before saturation).
    pub voltage_demanded_v: &'a [f64],
    /// Voltages applied to the motors (V, after saturation / fault handling).
    pub voltage_applied_v: &'a [f64],
    /// Tool point in the world (m).
    pub tool_position_m: Vector3<f64>,
    /// Reference point in the world (m).
    pub reference_position_m: Vector3<f64>,
    /// Tool point in the compliance frame's in-plane coordinates about C0 (m).
    pub tool_in_plane_m: Vector2<f64>,
    /// Reference in the in-plane coordinates (m).
    pub reference_in_plane_m: Vector2<f64>,
    /// Measured normal force λ (N, > 0 pressing).
    pub normal_force_n: f64,
    /// Desired normal force f_d (N).
    pub desired_force_n: f64,
    /// Signed distance of the tool point to the plane φ (m, < 0 = penetration).
    pub phi_m: f64,
    /// Parameter estimate π̂_k used by the controller in this period.
    pub params: &'a [f64],
    /// Fault flags (`FAULT_*`).
    pub faults: u32,
}

/// A telemetry table (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Telemetry {
    layout: TelemetryLayout,
    off: Offsets,
    data: Vec<f64>,
}

impl Telemetry {
    /// An empty table with room for `capacity_rows` rows (reserved now, so that recording that
    /// many rows never allocates).
    pub fn with_capacity(layout: TelemetryLayout, capacity_rows: usize) -> Telemetry {
        let off = layout.offsets();
        let data = Vec::with_capacity(capacity_rows * layout.width());
        Telemetry { layout, off, data }
    }

    /// The layout.
    pub fn layout(&self) -> &TelemetryLayout {
        &self.layout
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.data.len() / self.layout.width()
    }

    /// True when no row is recorded.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Rows that still fit without reallocating.
    pub fn spare_rows(&self) -> usize {
        (self.data.capacity() - self.data.len()) / self.layout.width()
    }

    /// Append one row. Does not allocate while [`Telemetry::spare_rows`] > 0.
    pub fn push(&mut self, s: &TelemetrySample<'_>) -> Result<(), TelemetryError> {
        let w = self.layout.width();
        let at = self.data.len();
        self.data.resize(at + w, 0.0);
        let r = self.layout.fill_row(s, &mut self.data[at..]);
        if r.is_err() {
            self.data.truncate(at);
        }
        r
    }
}

impl TelemetryLayout {
    /// The values of one row, in the table's column order, into `out` (`width()` values; a
    /// streamed row is then exactly a stored one). Never allocates.
    pub fn fill_row(&self, s: &TelemetrySample<'_>, out: &mut [f64]) -> Result<(), TelemetryError> {
        let n = self.num_joints();
        let p = self.num_params;
        if out.len() != self.width() {
            return Err(TelemetryError::Dimension {
                field: "row",
                expected: self.width(),
                got: out.len(),
            });
        }
        for (field, len, expected) in [
            ("q", s.q.len(), n),
            ("qd", s.qd.len(), n),
            ("current_a", s.current_a.len(), n),
            ("voltage_demanded_v", s.voltage_demanded_v.len(), n),
            ("voltage_applied_v", s.voltage_applied_v.len(), n),
            ("params", s.params.len(), p),
        ] {
            if len != expected {
                return Err(TelemetryError::Dimension {
                    field,
                    expected,
                    got: len,
                });
            }
        }
        let err = s.tool_in_plane_m - s.reference_in_plane_m;
        let mut at = 0;
        let mut put = |v: &[f64]| {
            out[at..at + v.len()].copy_from_slice(v);
            at += v.len();
        };
        put(&[s.t_s]);
        put(s.q);
        put(s.qd);
        put(s.current_a);
        put(s.voltage_demanded_v);
        put(s.voltage_applied_v);
        put(s.tool_position_m.as_slice());
        put(s.reference_position_m.as_slice());
        put(s.tool_in_plane_m.as_slice());
        put(s.reference_in_plane_m.as_slice());
        put(&[err.x, err.y, err.norm()]);
        put(&[s.normal_force_n, s.desired_force_n, s.phi_m]);
        put(s.params);
        put(&[f64::from(s.faults)]);
        Ok(())
    }
}

/// Format one row as a CSV line (no newline) into `line`, as [`Telemetry::write_csv`] does:
/// shortest round-trip numbers, the last value (the fault word) as an integer.
pub fn csv_line(row: &[f64], line: &mut String) {
    line.clear();
    let width = row.len();
    for (i, v) in row.iter().enumerate() {
        if i > 0 {
            line.push(',');
        }
        if i + 1 == width {
            // The fault word is an integer.
            let _ = write!(line, "{}", *v as u32);
        } else {
            let _ = write!(line, "{v}");
        }
    }
}

impl Telemetry {
    /// OR `flags` into the fault word of the last row (e.g. [`FAULT_PLANT`] when the plant
    /// stopped after it was recorded).
    pub fn add_faults_to_last(&mut self, flags: u32) {
        if let Some(v) = self.data.last_mut() {
            *v = f64::from(*v as u32 | flags);
        }
    }

    /// Row `k` (panics if `k >= len()`, like slice indexing).
    pub fn row(&self, k: usize) -> Row<'_> {
        let w = self.layout.width();
        Row {
            v: &self.data[k * w..(k + 1) * w],
            n: self.layout.num_joints(),
            off: self.off,
        }
    }

    /// The last row, if any.
    pub fn last(&self) -> Option<Row<'_>> {
        if self.is_empty() {
            None
        } else {
            Some(self.row(self.len() - 1))
        }
    }

    /// Iterate over the rows.
    pub fn rows(&self) -> impl ExactSizeIterator<Item = Row<'_>> + '_ {
        (0..self.len()).map(|k| self.row(k))
    }

    /// Write the table as CSV (header line, then one line per row).
    pub fn write_csv(&self, path: &Path) -> Result<(), TelemetryError> {
        let io = |source| TelemetryError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut w = BufWriter::new(file);
        writeln!(w, "{}", self.layout.header().join(",")).map_err(io)?;
        let width = self.layout.width();
        let mut line = String::with_capacity(width * 24);
        for row in self.data.chunks_exact(width) {
            csv_line(row, &mut line);
            writeln!(w, "{line}").map_err(io)?;
        }
        w.flush().map_err(io)
    }

    /// Read a table written by [`Telemetry::write_csv`].
    pub fn read_csv(path: &Path) -> Result<Telemetry, TelemetryError> {
        let file = std::fs::File::open(path).map_err(|source| TelemetryError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let fmt = |line: usize, message: String| TelemetryError::Format {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut lines = std::io::BufReader::new(file).lines();
        let header = match lines.next() {
            Some(h) => h.map_err(|source| TelemetryError::Io {
                path: path.to_path_buf(),
                source,
            })?,
            None => return Err(fmt(1, "empty file, expected a header".into())),
        };
        let names: Vec<&str> = header.trim_end().split(',').collect();
        let layout = TelemetryLayout::from_header(&names)
            .ok_or_else(|| fmt(1, "header is not a telemetry header".into()))?;
        let width = layout.width();
        let mut t = Telemetry::with_capacity(layout, 0);
        for (i, line) in lines.enumerate() {
            let line_no = i + 2;
            let line = line.map_err(|source| TelemetryError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            if line.trim().is_empty() {
                continue;
            }
            let before = t.data.len();
            for (c, field) in line.trim_end().split(',').enumerate() {
                let v: f64 = field.parse().map_err(|_| {
                    fmt(
                        line_no,
                        format!(
                            "column {} (`{}`): `{field}` is not a number",
                            c + 1,
                            names.get(c).unwrap_or(&"?")
                        ),
                    )
                })?;
                t.data.push(v);
            }
            let got = t.data.len() - before;
            if got != width {
                return Err(fmt(
                    line_no,
                    format!("{got} columns, the header has {width}"),
                ));
            }
        }
        Ok(t)
    }
}

/// One row of a [`Telemetry`] table.
#[derive(Debug, Clone, Copy)]
pub struct Row<'a> {
    v: &'a [f64],
    n: usize,
    off: Offsets,
}

impl<'a> Row<'a> {
    /// t (s).
    pub fn t_s(&self) -> f64 {
        self.v[0]
    }
    /// Joint positions.
    pub fn q(&self) -> &'a [f64] {
        &self.v[self.off.q..self.off.q + self.n]
    }
    /// Joint velocities.
    pub fn qd(&self) -> &'a [f64] {
        &self.v[self.off.qd..self.off.qd + self.n]
    }
    /// Motor currents (A).
    pub fn current_a(&self) -> &'a [f64] {
        &self.v[self.off.current..self.off.current + self.n]
    }
    /// Demanded voltages (V).
    pub fn voltage_demanded_v(&self) -> &'a [f64] {
        &self.v[self.off.u_dem..self.off.u_dem + self.n]
    }
    /// Applied voltages (V).
    pub fn voltage_applied_v(&self) -> &'a [f64] {
        &self.v[self.off.u_app..self.off.u_app + self.n]
    }
    /// Tool point, world (m).
    pub fn tool_position_m(&self) -> Vector3<f64> {
        Vector3::from_column_slice(&self.v[self.off.tool..self.off.tool + 3])
    }
    /// Reference point, world (m).
    pub fn reference_position_m(&self) -> Vector3<f64> {
        Vector3::from_column_slice(&self.v[self.off.reference..self.off.reference + 3])
    }
    /// Tool point, in-plane (m).
    pub fn tool_in_plane_m(&self) -> Vector2<f64> {
        Vector2::from_column_slice(&self.v[self.off.tool_p..self.off.tool_p + 2])
    }
    /// Reference, in-plane (m).
    pub fn reference_in_plane_m(&self) -> Vector2<f64> {
        Vector2::from_column_slice(&self.v[self.off.ref_p..self.off.ref_p + 2])
    }
    /// In-plane error x_p − x_pd (m).
    pub fn error_in_plane_m(&self) -> Vector2<f64> {
        Vector2::from_column_slice(&self.v[self.off.err..self.off.err + 2])
    }
    /// |x_p − x_pd| (m).
    pub fn error_norm_m(&self) -> f64 {
        self.v[self.off.err + 2]
    }
    /// Normal force λ (N).
    pub fn normal_force_n(&self) -> f64 {
        self.v[self.off.force]
    }
    /// Desired force f_d (N).
    pub fn desired_force_n(&self) -> f64 {
        self.v[self.off.force + 1]
    }
    /// Signed distance φ (m).
    pub fn phi_m(&self) -> f64 {
        self.v[self.off.force + 2]
    }
    /// Parameter estimate π̂.
    pub fn params(&self) -> &'a [f64] {
        &self.v[self.off.params..self.off.faults]
    }
    /// Fault flags.
    pub fn faults(&self) -> u32 {
        self.v[self.off.faults] as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> TelemetryLayout {
        TelemetryLayout {
            prismatic: vec![true, false, false],
            num_params: 5,
        }
    }

    fn sample_table(rows: usize) -> Telemetry {
        let mut t = Telemetry::with_capacity(layout(), rows);
        push_rows(&mut t, rows);
        t
    }

    fn push_rows(t: &mut Telemetry, rows: usize) {
        for k in 0..rows {
            let x = k as f64;
            let q = [0.1 * x, -2.0 + 1e-3 * x, 0.6];
            let qd = [1.0 / 3.0, x.sin(), 0.0];
            let i = [1.86476, 0.0, -0.917286];
            let u = [21.5 + x, -1e-17, 60.0];
            let ua = [21.5 + x, -1e-17, 48.0];
            let p = [16.566, 2.37, 0.8477, 0.5528, std::f64::consts::PI];
            t.push(&TelemetrySample {
                t_s: x * 1e-3,
                q: &q,
                qd: &qd,
                current_a: &i,
                voltage_demanded_v: &u,
                voltage_applied_v: &ua,
                tool_position_m: Vector3::new(-0.3, -0.15, -0.24 + 1e-9 * x),
                reference_position_m: Vector3::new(-0.3, -0.15, -0.24),
                tool_in_plane_m: Vector2::new(3e-4, -0.1154701),
                reference_in_plane_m: Vector2::new(0.0, -0.1154701 + 4e-4),
                normal_force_n: 10.0 + 0.1 * x,
                desired_force_n: 10.0,
                phi_m: -1e-7,
                params: &p,
                faults: FAULT_SATURATED | ((k as u32 & 1) * FAULT_CONTACT_LOST),
            })
            .unwrap();
        }
    }

    #[test]
    fn push_does_not_reallocate_within_capacity() {
        let mut t = Telemetry::with_capacity(layout(), 10);
        let cap = t.data.capacity();
        let ptr = t.data.as_ptr();
        push_rows(&mut t, 10);
        assert_eq!(t.data.as_ptr(), ptr);
        assert_eq!(t.data.capacity(), cap);
        assert_eq!(t.len(), 10);
        assert_eq!(t.spare_rows(), 0);
    }

    #[test]
    fn row_accessors_return_what_was_pushed() {
        let t = sample_table(3);
        let r = t.row(2);
        assert_eq!(r.t_s(), 2e-3);
        assert_eq!(r.q(), &[0.2, -2.0 + 2e-3, 0.6]);
        assert_eq!(r.voltage_demanded_v()[2], 60.0);
        assert_eq!(r.voltage_applied_v()[2], 48.0);
        assert_eq!(r.params()[4], std::f64::consts::PI);
        assert!((r.error_norm_m() - 5e-4).abs() < 1e-12);
        assert_eq!(r.error_in_plane_m().x, 3e-4);
        assert_eq!(r.faults(), FAULT_SATURATED);
        assert_eq!(t.row(1).faults(), FAULT_SATURATED | FAULT_CONTACT_LOST);
        assert_eq!(r.normal_force_n(), 10.2);
    }

    #[test]
    fn wrong_dimension_is_refused() {
        let mut t = Telemetry::with_capacity(layout(), 1);
        let z = [0.0; 3];
        let e = t
            .push(&TelemetrySample {
                t_s: 0.0,
                q: &z,
                qd: &z,
                current_a: &z[..2],
                voltage_demanded_v: &z,
                voltage_applied_v: &z,
                tool_position_m: Vector3::zeros(),
                reference_position_m: Vector3::zeros(),
                tool_in_plane_m: Vector2::zeros(),
                reference_in_plane_m: Vector2::zeros(),
                normal_force_n: 0.0,
                desired_force_n: 0.0,
                phi_m: 0.0,
                params: &[0.0; 5],
                faults: 0,
            })
            .unwrap_err();
        assert!(e.to_string().contains("current_a"), "{e}");
        assert!(t.is_empty());
    }

    #[test]
    fn header_names_units() {
        let h = layout().header();
        assert_eq!(h.len(), layout().width());
        assert_eq!(h[1], "q1_m");
        assert_eq!(h[2], "q2_rad");
        assert!(h.contains(&"qd2_radps".to_string()));
        assert!(h.contains(&"u3_demanded_v".to_string()));
        assert_eq!(h.last().map(String::as_str), Some("faults"));
    }

    #[test]
    fn csv_round_trips_bit_exactly() {
        let t = sample_table(50);
        let dir = std::env::temp_dir().join(format!("hfpc-telemetry-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("telemetry.csv");
        t.write_csv(&path).unwrap();
        let back = Telemetry::read_csv(&path).unwrap();
        assert_eq!(back.layout(), t.layout());
        assert_eq!(back.len(), 50);
        for (a, b) in t.data.iter().zip(back.data.iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn malformed_csv_names_line_and_column() {
        let dir = std::env::temp_dir().join(format!("hfpc-telemetry-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("telemetry.csv");
        let t = sample_table(2);
        t.write_csv(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let bad = text.replacen("0.001,", "abc,", 1);
        std::fs::write(&path, bad).unwrap();
        let e = Telemetry::read_csv(&path).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("t_s"), "{e}");
        std::fs::write(&path, "a,b\n1,2\n").unwrap();
        let e = Telemetry::read_csv(&path).unwrap_err().to_string();
        assert!(e.contains("header"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
