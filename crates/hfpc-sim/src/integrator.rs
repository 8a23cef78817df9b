//! Classical 4th-order Runge–Kutta on a preallocated state (spec §6). No allocation per step.

use nalgebra::DVector;

/// An autonomous ODE ẋ = f(x) (inputs such as the held voltage live inside the system).
pub trait OdeSystem {
    /// Error the right-hand side can report (e.g. a singular mass matrix).
    type Error;
    /// Writes f(x) into `dx` (same length as `x`).
    fn derivative(&mut self, x: &DVector<f64>, dx: &mut DVector<f64>) -> Result<(), Self::Error>;
}

/// RK4 stages and scratch, sized once.
#[derive(Debug, Clone)]
pub struct Rk4 {
    k1: DVector<f64>,
    k2: DVector<f64>,
    k3: DVector<f64>,
    k4: DVector<f64>,
    stage: DVector<f64>,
}

impl Rk4 {
    /// Buffers for a state of dimension `dim`.
    pub fn new(dim: usize) -> Rk4 {
        Rk4 {
            k1: DVector::zeros(dim),
            k2: DVector::zeros(dim),
            k3: DVector::zeros(dim),
            k4: DVector::zeros(dim),
            stage: DVector::zeros(dim),
        }
    }

    /// One step x ← x + h/6 (k1 + 2k2 + 2k3 + k4). On error `x` is left unchanged.
    pub fn step<S: OdeSystem>(
        &mut self,
        sys: &mut S,
        x: &mut DVector<f64>,
        h: f64,
    ) -> Result<(), S::Error> {
        sys.derivative(x, &mut self.k1)?;
        self.stage.copy_from(x);
        self.stage.axpy(0.5 * h, &self.k1, 1.0);
        sys.derivative(&self.stage, &mut self.k2)?;
        self.stage.copy_from(x);
        self.stage.axpy(0.5 * h, &self.k2, 1.0);
        sys.derivative(&self.stage, &mut self.k3)?;
        self.stage.copy_from(x);
        self.stage.axpy(h, &self.k3, 1.0);
        sys.derivative(&self.stage, &mut self.k4)?;
        let w = h / 6.0;
        x.axpy(w, &self.k1, 1.0);
        x.axpy(2.0 * w, &self.k2, 1.0);
        x.axpy(2.0 * w, &self.k3, 1.0);
        x.axpy(w, &self.k4, 1.0);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator ẍ = −x.
    struct Osc;
    impl OdeSystem for Osc {
        type Error = ();
        fn derivative(&mut self, x: &DVector<f64>, dx: &mut DVector<f64>) -> Result<(), ()> {
            dx[0] = x[1];
            dx[1] = -x[0];
            Ok(())
        }
    }

    #[test]
    fn fourth_order_convergence() {
        let run = |h: f64| {
            let mut rk = Rk4::new(2);
            let mut x = DVector::from_vec(vec![1.0, 0.0]);
            let n = (1.0 / h).round() as usize;
            for _ in 0..n {
                rk.step(&mut Osc, &mut x, h).unwrap();
            }
            (x[0] - 1f64.cos()).abs()
        };
        let e1 = run(0.01);
        let e2 = run(0.005);
        let order = (e1 / e2).log2();
        assert!((order - 4.0).abs() < 0.1, "order {order}");
    }
}
