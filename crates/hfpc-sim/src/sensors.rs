//! What the plant's sensors report: encoders (q, q̇), motor currents, the normal force.
//! Optional seeded Gaussian noise and quantisation (both off by default, as in the paper).

use crate::params::SensorConfig;
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// One sensor reading.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorReading {
    /// Plant time (s).
    pub t_s: f64,
    /// Joint positions (rad or m).
    pub q: DVector<f64>,
    /// Joint velocities (rad/s or m/s).
    pub qd: DVector<f64>,
    /// Motor currents (A).
    pub current_a: DVector<f64>,
    /// Measured normal force λ on the tool (N, > 0 pressing) (spec §5).
    pub normal_force_n: f64,
    /// Penetration −φ of the tool into the plane (m, > 0 inside the surface; ideal).
    pub penetration_m: f64,
    /// λ > 0 (from the true force).
    pub in_contact: bool,
}

impl SensorReading {
    /// A zero reading for `n` joints (to preallocate).
    pub fn zeros(n: usize) -> SensorReading {
        SensorReading {
            t_s: 0.0,
            q: DVector::zeros(n),
            qd: DVector::zeros(n),
            current_a: DVector::zeros(n),
            normal_force_n: 0.0,
            penetration_m: 0.0,
            in_contact: false,
        }
    }
}

/// Noise and quantisation applied to the true values. Deterministic: the noise stream is a
/// ChaCha8 generator seeded from `plant.sensors.seed`, drawn in a fixed order
/// (q, q̇, i per joint, then force) and only for channels whose σ > 0.
#[derive(Debug, Clone)]
pub struct SensorModel {
    config: SensorConfig,
    rng: ChaCha8Rng,
}

fn noise(rng: &mut ChaCha8Rng, std: f64) -> f64 {
    if std > 0.0 {
        let z: f64 = StandardNormal.sample(rng);
        std * z
    } else {
        0.0
    }
}

fn quantise(v: f64, quantum: f64) -> f64 {
    if quantum > 0.0 {
        (v / quantum).round() * quantum
    } else {
        v
    }
}

impl SensorModel {
    /// From the config section (`plant.sensors`).
    pub fn new(config: &SensorConfig) -> SensorModel {
        SensorModel {
            config: config.clone(),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
        }
    }

    /// Whether every channel is ideal.
    pub fn is_ideal(&self) -> bool {
        let c = &self.config;
        c.position_noise_std == 0.0
            && c.velocity_noise_std == 0.0
            && c.current_noise_std_a == 0.0
            && c.force_noise_std_n == 0.0
            && c.position_quantum == 0.0
            && c.current_quantum_a == 0.0
            && c.force_quantum_n == 0.0
    }

    /// Applies noise then quantisation to `reading` in place.
    pub fn apply(&mut self, reading: &mut SensorReading) {
        if self.is_ideal() {
            return;
        }
        let c = &self.config;
        let rng = &mut self.rng;
        for j in 0..reading.q.len() {
            let q = reading.q[j] + noise(rng, c.position_noise_std);
            reading.q[j] = quantise(q, c.position_quantum);
            reading.qd[j] += noise(rng, c.velocity_noise_std);
            let i = reading.current_a[j] + noise(rng, c.current_noise_std_a);
            reading.current_a[j] = quantise(i, c.current_quantum_a);
        }
        let f = reading.normal_force_n + noise(rng, c.force_noise_std_n);
        reading.normal_force_n = quantise(f, c.force_quantum_n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading() -> SensorReading {
        let mut r = SensorReading::zeros(3);
        r.q = DVector::from_vec(vec![0.3, -2.6, 0.6]);
        r.current_a = DVector::from_vec(vec![1.8, 0.0, -0.9]);
        r.normal_force_n = 10.0;
        r
    }

    #[test]
    fn ideal_by_default() {
        let mut m = SensorModel::new(&SensorConfig::default());
        assert!(m.is_ideal());
        let mut r = reading();
        m.apply(&mut r);
        assert_eq!(r, reading());
    }

    #[test]
    fn seeded_noise_is_reproducible_and_quantised() {
        let cfg = SensorConfig {
            seed: 7,
            position_noise_std: 1e-4,
            force_noise_std_n: 0.1,
            position_quantum: 1e-5,
            ..SensorConfig::default()
        };
        let (mut a, mut b) = (SensorModel::new(&cfg), SensorModel::new(&cfg));
        let (mut ra, mut rb) = (reading(), reading());
        a.apply(&mut ra);
        b.apply(&mut rb);
        assert_eq!(ra, rb);
        assert_ne!(ra.q, reading().q);
        for v in ra.q.iter() {
            assert!(((v / 1e-5) - (v / 1e-5).round()).abs() < 1e-6);
        }
        assert_eq!(ra.current_a, reading().current_a);
        assert!((ra.normal_force_n - 10.0).abs() < 1.0);
    }
}
