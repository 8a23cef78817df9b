//! Parameter projection (spec §7.5, paper eqs. 45–46, Remark 2), per parameter.
//!
//! Each π̂_j is kept near its centre c_j = π̂_j(0) with radius r_j = r_frac·|π̂_j(0)| and boundary
//! layer ε_j = ε_frac·|π̂_j(0)|. The boundary function (the paper's denominator read as
//! ε² + 2εθ_max, spec §7.5) is
//! f_j = ((π̂_j − c_j)² − r_j²)/(ε_j² + 2ε_j r_j),
//! which is 0 on |π̂_j − c_j| = r_j and 1 on |π̂_j − c_j| = r_j + ε_j. For the update direction v:
//! if f_j > 0 and (π̂_j − c_j)v_j > 0 then v_j ← v_j(1 − f_j), else v_j is unchanged (eq. 46
//! in one dimension: ∂f/∂π̂_j ∝ (π̂_j − c_j)). In continuous time the bound held is
//! |π̂_j − c_j| ≤ r_j + ε_j.
//!
//! Discrete time: an Euler step T·v can cross that bound in one period when the gain or the
//! signals are large (the continuous argument no longer applies). [`Projection::clamp`] then
//! puts π̂_j back on the same closed set |π̂_j − c_j| ≤ r_j + ε_j, so the bound holds for every
//! gain and signal; with the nominal settings it never activates.

use super::ControlError;

/// Per-parameter projection sets |π̂_j − c_j| ≤ r_j (+ ε_j boundary layer).
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    center: Vec<f64>,
    radius: Vec<f64>,
    epsilon: Vec<f64>,
}

impl Projection {
    /// c = π̂(0), r = radius_fraction·|π̂(0)|, ε = epsilon_fraction·|π̂(0)| (spec §7.5).
    /// A zero π̂_j(0) (a base combination whose prior value is 0, as the numeric base parameters
    /// of a generic model can have) gives r_j = ε_j = 0: that parameter is frozen at 0 (its
    /// gain γπ̂_j(0)² is 0 as well).
    pub fn new(
        prior: &[f64],
        radius_fraction: f64,
        epsilon_fraction: f64,
    ) -> Result<Projection, ControlError> {
        if !(radius_fraction.is_finite() && radius_fraction > 0.0) {
            return Err(ControlError::config(
                "adaptation.projection_radius_fraction",
                format!("must be finite and > 0, got {radius_fraction}"),
            ));
        }
        if !(epsilon_fraction.is_finite() && epsilon_fraction > 0.0) {
            return Err(ControlError::config(
                "adaptation.projection_epsilon_fraction",
                format!("must be finite and > 0, got {epsilon_fraction}"),
            ));
        }
        for (j, &c) in prior.iter().enumerate() {
            if !c.is_finite() {
                return Err(ControlError::config(
                    format!("adaptation.prior_scale[{j}]"),
                    format!("the prior π̂_{j}(0) = {c} must be finite"),
                ));
            }
        }
        Ok(Projection {
            center: prior.to_vec(),
            radius: prior.iter().map(|c| radius_fraction * c.abs()).collect(),
            epsilon: prior.iter().map(|c| epsilon_fraction * c.abs()).collect(),
        })
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.center.len()
    }

    /// True when there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.center.is_empty()
    }

    /// Centre c_j.
    pub fn center(&self, j: usize) -> f64 {
        self.center[j]
    }

    /// The bound actually held, r_j + ε_j.
    pub fn bound(&self, j: usize) -> f64 {
        self.radius[j] + self.epsilon[j]
    }

    /// Boundary function f_j(π̂_j) = ((π̂_j − c_j)² − r_j²)/(ε_j² + 2ε_j r_j).
    pub fn boundary(&self, j: usize, value: f64) -> f64 {
        let d = value - self.center[j];
        let (r, e) = (self.radius[j], self.epsilon[j]);
        (d * d - r * r) / (e * e + 2.0 * e * r)
    }

    /// Apply eq. (45)–(46) per parameter to the update direction `rate` at `params` in place.
    pub fn project_rate(&self, params: &[f64], rate: &mut [f64]) {
        for (j, v) in rate.iter_mut().enumerate() {
            if self.bound(j) == 0.0 {
                // Degenerate set {c_j}: frozen parameter.
                *v = 0.0;
                continue;
            }
            let f = self.boundary(j, params[j]);
            if f > 0.0 && (params[j] - self.center[j]) * *v > 0.0 {
                *v *= 1.0 - f;
            }
        }
    }

    /// Put every π̂_j back into |π̂_j − c_j| ≤ r_j + ε_j (discrete-time safeguard, see the module
    /// doc). Returns how many entries were moved.
    pub fn clamp(&self, params: &mut [f64]) -> usize {
        let mut moved = 0;
        for (j, p) in params.iter_mut().enumerate() {
            let b = self.bound(j);
            let lo = self.center[j] - b;
            let hi = self.center[j] + b;
            if *p < lo {
                *p = lo;
                moved += 1;
            } else if *p > hi {
                *p = hi;
                moved += 1;
            }
        }
        moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_function_levels() {
        let p = Projection::new(&[2.0, -3.0], 0.6, 0.1).unwrap();
        assert!(p.boundary(0, 2.0 + 1.2).abs() < 1e-12);
        assert!((p.boundary(0, 2.0 - 1.4) - 1.0).abs() < 1e-12);
        assert!(p.boundary(1, -3.0 + 1.8).abs() < 1e-12);
        assert!((p.boundary(1, -3.0 - 2.1) - 1.0).abs() < 1e-12);
        assert!(p.boundary(0, 2.0) < 0.0);
    }

    #[test]
    fn rate_unchanged_inside_or_inward_scaled_outward() {
        let p = Projection::new(&[1.0], 0.6, 0.1).unwrap();
        // Inside: unchanged.
        let mut v = [5.0];
        p.project_rate(&[1.3], &mut v);
        assert_eq!(v[0], 5.0);
        // In the layer, moving outward: scaled by (1 − f).
        let x = 1.65;
        let f = p.boundary(0, x);
        assert!(f > 0.0 && f < 1.0);
        let mut v = [5.0];
        p.project_rate(&[x], &mut v);
        assert!((v[0] - 5.0 * (1.0 - f)).abs() < 1e-12);
        // In the layer, moving inward: unchanged.
        let mut v = [-5.0];
        p.project_rate(&[x], &mut v);
        assert_eq!(v[0], -5.0);
        // On the outer bound the outward rate vanishes.
        let mut v = [5.0];
        p.project_rate(&[1.7], &mut v);
        assert!(v[0].abs() < 1e-12);
    }

    #[test]
    fn zero_prior_freezes_and_non_finite_prior_is_refused() {
        let p = Projection::new(&[1.0, 0.0], 0.6, 0.1).unwrap();
        let mut v = [1.0, 3.0];
        p.project_rate(&[1.0, 0.0], &mut v);
        assert_eq!(v, [1.0, 0.0]);
        let mut x = [1.0, 0.2];
        assert_eq!(p.clamp(&mut x), 1);
        assert_eq!(x, [1.0, 0.0]);
        let e = Projection::new(&[1.0, f64::NAN], 0.6, 0.1).unwrap_err();
        assert!(e.to_string().contains("prior_scale[1]"), "{e}");
    }
}
