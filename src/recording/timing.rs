//! The timing figure of a recording (`timing.png`).
//!
//! Four panels:
//! 1. wakeup-latency distribution per service from its last diagnostics message (the HDR
//!    histogram's p50 / p99 / p99.9 / max, log scale);
//! 2. wakeup latency p99 and max of every service over the run (diagnostics stream);
//! 3. deadline misses and overruns per service over the run (cumulative, diagnostics);
//! 4. a histogram of the per-cycle latencies measured from the data messages themselves:
//!    sample → command (command `sent_ns` − sample `sent_ns`), signals → estimate, and in real
//!    time the plant's publication lateness (sample `sent_ns` − scheduled `stamp_ns`).
//!
//! Time axes: seconds of receive time since the first recorded message.

use hfpc_bus::{NodeDiagnostics, Role, FLAG_LOCKSTEP};
use hfpc_plots::{
    draw_time_panel, ensure_font, render, series_color, Area, Panel, PlotError, Series, FONT,
};
use hfpc_record::reader::Recording;
use plotters::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Per-cycle latency sets measured from the data messages (ns).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MessageLatencies {
    /// Command `sent_ns` − the answered sample's `sent_ns`.
    pub sample_to_command_ns: Vec<u64>,
    /// Estimate `sent_ns` − the answered signals' `sent_ns`.
    pub signals_to_estimate_ns: Vec<u64>,
    /// Real time only: sample `sent_ns` − its scheduled instant `stamp_ns`.
    pub plant_publish_lateness_ns: Vec<u64>,
}

/// True when the recording is of a lockstep run (diagnostics flag).
pub fn is_lockstep(rec: &Recording) -> bool {
    rec.diagnostics
        .iter()
        .any(|d| d.msg.flags & FLAG_LOCKSTEP != 0)
}

/// The per-cycle latencies of a recording.
pub fn message_latencies(rec: &Recording) -> MessageLatencies {
    let samples: BTreeMap<u64, u64> = rec
        .joint_states
        .iter()
        .map(|s| (s.msg.header.seq, s.msg.header.sent_ns))
        .collect();
    let signals: BTreeMap<u64, u64> = rec
        .signals
        .iter()
        .map(|s| (s.msg.answers_seq, s.msg.header.sent_ns))
        .collect();
    let mut out = MessageLatencies::default();
    for c in &rec.commands {
        if let Some(&sent) = samples.get(&c.msg.answers_seq) {
            out.sample_to_command_ns
                .push(c.msg.header.sent_ns.saturating_sub(sent));
        }
    }
    for e in &rec.estimates {
        if let Some(&sent) = signals.get(&e.msg.answers_seq) {
            out.signals_to_estimate_ns
                .push(e.msg.header.sent_ns.saturating_sub(sent));
        }
    }
    if !is_lockstep(rec) {
        out.plant_publish_lateness_ns = rec
            .joint_states
            .iter()
            .map(|s| s.msg.header.sent_ns.saturating_sub(s.msg.header.stamp_ns))
            .collect();
    }
    out
}

fn last_diag(rec: &Recording, role: Role) -> Option<NodeDiagnostics> {
    rec.diagnostics_of(role).last().map(|d| d.msg)
}

/// Log-spaced histogram of `v` (ns) as (log10 of the bin centre in µs, count) points, 10 bins
/// per decade.
fn log_histogram(v: &[u64]) -> Vec<(f64, f64)> {
    let mut bins: BTreeMap<i64, u64> = BTreeMap::new();
    for &x in v {
        let us = (x.max(1) as f64) * 1e-3;
        *bins.entry((us.log10() * 10.0).floor() as i64).or_default() += 1;
    }
    let (Some(&lo), Some(&hi)) = (bins.keys().next(), bins.keys().next_back()) else {
        return Vec::new();
    };
    (lo - 1..=hi + 1)
        .map(|b| {
            let log_centre_us = (b as f64 + 0.5) / 10.0;
            (log_centre_us, bins.get(&b).copied().unwrap_or(0) as f64)
        })
        .collect()
}

fn draw_percentile_bars(area: &Area<'_>, rec: &Recording) -> Result<(), String> {
    const LABELS: [&str; 4] = ["p50", "p99", "p99.9", "max"];
    let mut bars: Vec<(usize, usize, f64)> = Vec::new(); // (role index, percentile, µs)
    for (ri, role) in Role::ALL.iter().enumerate() {
        if let Some(d) = last_diag(rec, *role) {
            let p = d.wakeup_latency_ns;
            if p.count == 0 {
                continue;
            }
            for (k, v) in [p.p50_ns, p.p99_ns, p.p999_ns, p.max_ns].iter().enumerate() {
                bars.push((ri, k, (*v as f64 * 1e-3).max(0.01)));
            }
        }
    }
    let floor = 0.1_f64;
    let hi = bars.iter().map(|b| b.2).fold(10.0, f64::max) * 3.0;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "wakeup latency per service (last diagnostics: HDR percentiles)",
            (FONT, 18),
        )
        .margin(8)
        .x_label_area_size(38)
        .y_label_area_size(68)
        .build_cartesian_2d(-0.8..14.6_f64, (floor..hi).log_scale())
        .map_err(|e| format!("{e:?}"))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .x_desc("plant | controller | estimator (p50, p99, p99.9, max)")
        .y_desc("latency [us]")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    // Each bar is labelled with its percentile and value.
    chart
        .draw_series(bars.iter().map(|b| {
            let x = (b.0 * 5 + b.1) as f64;
            Text::new(
                format!("{} {:.0}", LABELS[b.1], b.2),
                (x - 0.45, (b.2 * 1.6).min(hi)),
                (FONT, 11),
            )
        }))
        .map_err(|e| format!("{e:?}"))?;
    for (ri, role) in Role::ALL.iter().enumerate() {
        let color = series_color(ri);
        let mine: Vec<_> = bars.iter().filter(|b| b.0 == ri).collect();
        if mine.is_empty() {
            continue;
        }
        chart
            .draw_series(mine.iter().map(|b| {
                let x = (b.0 * 5 + b.1) as f64;
                Rectangle::new(
                    [(x - 0.4, floor), (x + 0.4, b.2.max(floor))],
                    color.filled(),
                )
            }))
            .map_err(|e| format!("{e:?}"))?
            .label(role.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| format!("{e:?}"))?;
    Ok(())
}

/// Write `dir/timing.png`; returns its path.
pub fn write_timing_plot(rec: &Recording, dir: &Path) -> Result<PathBuf, PlotError> {
    ensure_font()?;
    if rec.diagnostics.is_empty() && rec.commands.is_empty() {
        return Err(PlotError::Empty);
    }
    let t0 = rec
        .diagnostics
        .iter()
        .map(|d| d.log_time_ns)
        .chain(rec.joint_states.first().map(|s| s.log_time_ns))
        .min()
        .unwrap_or(0);
    let t = |ns: u64| ns.saturating_sub(t0) as f64 * 1e-9;
    let mut latency_series = Vec::new();
    let mut miss_series = Vec::new();
    for (ri, role) in Role::ALL.iter().enumerate() {
        let d: Vec<_> = rec.diagnostics_of(*role).collect();
        if d.is_empty() {
            continue;
        }
        let color = series_color(ri);
        latency_series.push(Series::new(
            format!("{} p99", role.name()),
            color,
            d.iter()
                .map(|x| {
                    (
                        t(x.log_time_ns),
                        x.msg.wakeup_latency_ns.p99_ns as f64 * 1e-3,
                    )
                })
                .collect(),
        ));
        latency_series.push(
            Series::new(
                format!("{} max", role.name()),
                color,
                d.iter()
                    .map(|x| {
                        (
                            t(x.log_time_ns),
                            x.msg.wakeup_latency_ns.max_ns as f64 * 1e-3,
                        )
                    })
                    .collect(),
            )
            .dashed(),
        );
        miss_series.push(Series::new(
            format!("{} misses", role.name()),
            color,
            d.iter()
                .map(|x| (t(x.log_time_ns), x.msg.deadline_misses as f64))
                .collect(),
        ));
        miss_series.push(
            Series::new(
                format!("{} overruns", role.name()),
                color,
                d.iter()
                    .map(|x| (t(x.log_time_ns), x.msg.overruns as f64))
                    .collect(),
            )
            .dashed(),
        );
    }
    let miss_max = miss_series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .fold(0.0, f64::max);
    let lat = message_latencies(rec);
    let mut hist = Vec::new();
    for (k, (label, v)) in [
        ("sample -> command", &lat.sample_to_command_ns),
        ("signals -> estimate", &lat.signals_to_estimate_ns),
        ("plant publish lateness", &lat.plant_publish_lateness_ns),
    ]
    .into_iter()
    .enumerate()
    {
        if !v.is_empty() {
            hist.push(Series::new(
                format!("{label} (n={})", v.len()),
                series_color(k + 3),
                log_histogram(v),
            ));
        }
    }
    let mode = if is_lockstep(rec) {
        "lockstep"
    } else {
        "real time"
    };
    let title = format!("timing ({mode}): {}", rec.path.display());
    let path = dir.join("timing.png");
    render(&path, (1500, 1000), Some(&title), |a| {
        let cells = a.split_evenly((2, 2));
        draw_percentile_bars(&cells[0], rec)?;
        draw_time_panel(
            &cells[1],
            &latency_series,
            &Panel {
                title: "wakeup latency over the run (p99 solid, max dashed)",
                y_label: "latency [us]",
                x_label: "receive time [s]",
                log_floor: Some(0.1),
                ..Default::default()
            },
        )?;
        draw_time_panel(
            &cells[2],
            &miss_series,
            &Panel {
                title: "deadline misses (solid) and overruns (dashed), cumulative",
                y_label: "count",
                x_label: "receive time [s]",
                y_range: Some((0.0, miss_max * 1.1 + 1.0)),
                ..Default::default()
            },
        )?;
        draw_time_panel(
            &cells[3],
            &hist,
            &Panel {
                title: "per-cycle latency from the messages (10 bins per decade)",
                y_label: "cycles",
                x_label: "latency [log10 us]: 1 = 10 us, 3 = 1 ms",
                log_floor: Some(0.5),
                ..Default::default()
            },
        )
    })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_histogram_counts_every_value_once() {
        let v: Vec<u64> = (1..=1000).map(|i| i * 1000).collect();
        let h = log_histogram(&v);
        let total: f64 = h.iter().map(|p| p.1).sum();
        assert_eq!(total, 1000.0);
        assert!(h.windows(2).all(|w| w[0].0 < w[1].0));
    }
}
