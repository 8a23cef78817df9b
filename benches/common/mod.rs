//! Timing helpers shared by the hand-written benchmark harnesses (benches/*.rs, harness =
//! false). Criterion cannot print a figure next to an anchor measured in the same run.

#![allow(dead_code)] // each bench uses a subset

use std::time::Instant;

/// Median time per call of `f` (µs): batches sized to ≈ 20 ms after a warm-up, 11 batches.
pub fn time_per_call(mut f: impl FnMut()) -> f64 {
    // Warm up and size the batch.
    let mut iters = 1usize;
    loop {
        let t = Instant::now();
        for _ in 0..iters {
            f();
        }
        if t.elapsed().as_secs_f64() > 0.02 {
            break;
        }
        iters *= 2;
    }
    let mut samples: Vec<f64> = (0..11)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..iters {
                f();
            }
            t.elapsed().as_secs_f64() / iters as f64
        })
        .collect();
    samples.sort_by(|a, b| a.total_cmp(b));
    samples[samples.len() / 2] * 1e6
}

/// Latency distribution of individually timed calls (µs).
#[derive(Debug, Clone, Copy)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest sample.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// Time each of `calls` calls of `f(k)` separately (k = 0..calls) and return the
/// distribution. `f` is called 1000 extra times first to warm caches and branch predictors.
/// The clock overhead (two `Instant::now()`, tens of ns) is included in every sample.
pub fn time_each(calls: usize, mut f: impl FnMut(usize)) -> Percentiles {
    for k in 0..1000 {
        f(k);
    }
    let mut s = Vec::with_capacity(calls);
    for k in 0..calls {
        let t = Instant::now();
        f(k);
        s.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Percentiles::of(s)
}

/// [`time_each`] for two calls at once, alternated call by call (f(k), g(k), f(k + 1), …), so
/// that both distributions see the same host: a preemption or a noisy neighbour lands on either
/// with the same probability per µs. Returns (f's, g's).
pub fn time_each_interleaved(
    calls: usize,
    mut f: impl FnMut(usize),
    mut g: impl FnMut(usize),
) -> (Percentiles, Percentiles) {
    for k in 0..1000 {
        f(k);
        g(k);
    }
    let (mut sf, mut sg) = (Vec::with_capacity(calls), Vec::with_capacity(calls));
    for k in 0..calls {
        let t = Instant::now();
        f(k);
        sf.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        g(k);
        sg.push(t.elapsed().as_secs_f64() * 1e6);
    }
    (Percentiles::of(sf), Percentiles::of(sg))
}

impl Percentiles {
    /// The distribution of `samples` (µs; at least one).
    pub fn of(mut s: Vec<f64>) -> Percentiles {
        let mean = s.iter().sum::<f64>() / s.len() as f64;
        s.sort_by(|a, b| a.total_cmp(b));
        let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize];
        Percentiles {
            p50: at(0.5),
            p99: at(0.99),
            max: s[s.len() - 1],
            mean,
        }
    }
}
