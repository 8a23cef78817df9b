//! Which base parameters a run excites: the Gramian of the adaptation's own stacked regressor
//! along the run (`hfpc simulate --identifiability`, docs/improvements.md §8).
//!
//! The gradient law (eq. 43, spec §7.5) moves the scaled parameters ρ = π̂/π̂(0) by
//! ρ̇ = γ[W̃ᵀy + γ_f W̃4ᵀ(λ − f_d)/(1 + k_F)], W̃ = W·diag(π̂(0)). The augmented error obeys
//! ẏ = A_s y + W̃Δρ (eq. 40), so for a parameter error that moves slowly against the poles of
//! A_s (−K…) y ≈ −A_s⁻¹W̃Δρ, and with λ − f_d ≈ W̃4Δρ/(1 + k_F) (spec §7.3) the error obeys
//! Δρ̇ ≈ −γ M Δρ with, per period k (T = period), the stacked rows of the run weighted by
//!
//! ```text
//! G = Σ_k T · [ Σ_a w_aᵀ S w_a + γ_f/(1 + k_F)² · W̃4ᵀW̃4 ]        (p × p)
//!     w_a = (−Ĥ11⁻¹W2, −Ĥ11⁻¹W3)_a  (the ξ2, ξ3 rows of W̃ along in-plane axis a)
//!     S   = −sym(A_s⁻¹) restricted to (ξ2, ξ3)   (positive definite: A_s + A_sᵀ < 0)
//! ```
//!
//! so that ‖Δρ‖ along an eigenvector of G shrinks by about exp(−γλ) over the segment: γλ
//! ("e-folds") is how much the law can correct that combination, whatever the sign of the
//! prior's error. Reported per segment of the reference (start hold, each lap, end hold) and
//! for the whole run:
//! - the eigenvalues of G, cond(G) = λ_max/λ_min and the e-folds γλ_min, γλ_max;
//! - per parameter j: the e-folds of its own column γG_jj and of its *independent* part
//!   γ/(G⁻¹)_jj — what is left of G_jj once the other columns explain what they can
//!   (G_jj·sin² of the angle between column j and the span of the others in the metric S):
//!   a parameter whose independent e-folds are ≲ 1 is not identified by the motion.

use hfpc_control::AdaptationSignals;
use nalgebra::DMatrix;
use serde::Serialize;

/// One time segment's accumulated Gramian (allocated at construction, filled without
/// allocation).
#[derive(Debug, Clone)]
struct Segment {
    name: String,
    from_s: f64,
    to_s: f64,
    gram: Vec<f64>,
    samples: usize,
}

/// The accumulator of the stacked adaptation regressor's Gramian along a run.
#[derive(Debug, Clone)]
pub struct Identifiability {
    p: usize,
    scale: Vec<f64>,
    force_weight: f64,
    /// S = −sym(A_s⁻¹) on (ξ2, ξ3) of one in-plane axis: [[s22, s23], [s23, s33]].
    s: [f64; 3],
    gamma: f64,
    row2: Vec<f64>,
    row3: Vec<f64>,
    segments: Vec<Segment>,
    whole: Segment,
    row: Vec<f64>,
}

/// The analysis of one segment.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SegmentReport {
    /// `hold`, `lap 1`, ..., `end`, or `whole run`.
    pub segment: String,
    /// Start (s).
    pub from_s: f64,
    /// End (s).
    pub to_s: f64,
    /// Periods with adaptation signals in the segment.
    pub samples: usize,
    /// Eigenvalues of G, ascending.
    pub eigenvalues: Vec<f64>,
    /// λ_max/λ_min (inf when λ_min ≤ 0).
    pub condition_number: f64,
    /// Unit eigenvector of λ_min (the least excited combination of the scaled parameters ρ).
    pub least_excited_direction: Vec<f64>,
    /// G_jj per parameter.
    pub excitation: Vec<f64>,
    /// 1/(G⁻¹)_jj per parameter (0 when G is singular).
    pub independent_excitation: Vec<f64>,
    /// independent / own excitation per parameter, in [0, 1].
    pub independent_fraction: Vec<f64>,
}

/// The whole analysis.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct IdentifiabilityReport {
    /// Names of the base parameters.
    pub param_names: Vec<String>,
    /// The scale π̂(0) of the columns (W̃ = W·diag(π̂(0))).
    pub column_scale: Vec<f64>,
    /// Weight γ_f/(1 + k_F)² of the force row.
    pub force_row_weight: f64,
    /// S = −sym(A_s⁻¹) on (ξ2, ξ3): s22, s23, s33.
    pub error_metric: [f64; 3],
    /// The adaptation gain γ of the e-folds.
    pub gamma: f64,
    /// Per segment, then the whole run last.
    pub segments: Vec<SegmentReport>,
}

impl Identifiability {
    /// The analysis for a run of `cfg`: column scale π̂(0) = π ∘ `adaptation.prior_scale`
    /// (`params_true` = π), force-row weight γ_f/(1 + k_F), segments start hold / lap 1 … /
    /// end from the reference's corner times, up to `end_s`.
    pub fn from_config(
        cfg: &hfpc_config::Config,
        params_true: &[f64],
        corner_times_s: &[f64],
        end_s: f64,
    ) -> Result<Identifiability, crate::nodes::NodeError> {
        let scale =
            hfpc_control::estimator::prior_params(params_true, &cfg.adaptation).map_err(|e| {
                crate::nodes::NodeError {
                    key: "adaptation.prior_scale".into(),
                    message: e.to_string(),
                }
            })?;
        let weight = cfg.adaptation.gamma_force / (1.0 + cfg.controller.force_gain).powi(2);
        let k = &cfg.controller;
        let a = nalgebra::Matrix3::new(
            -k.k1_per_s,
            1.0,
            0.0,
            -1.0,
            -k.k2_per_s,
            1.0,
            0.0,
            -1.0,
            -k.k3_per_s,
        );
        let inv = a.try_inverse().ok_or_else(|| crate::nodes::NodeError {
            key: "controller.k1_per_s".into(),
            message: "A_s is singular".into(),
        })?;
        let sym = -(inv + inv.transpose()) * 0.5;
        let metric = [sym[(1, 1)], sym[(1, 2)], sym[(2, 2)]];
        let laps = cfg.task.laps.max(1) as usize;
        let per_lap = corner_times_s.len().saturating_sub(1) / laps;
        let mut bounds = vec![0.0];
        let mut names = vec!["hold".to_string()];
        if let Some(first) = corner_times_s.first() {
            bounds.push(*first);
            for lap in 1..=laps {
                if let Some(t) = corner_times_s.get(lap * per_lap) {
                    bounds.push(*t);
                    names.push(format!("lap {lap}"));
                }
            }
            names.push("end".into());
        }
        let last = *bounds.last().unwrap_or(&0.0);
        bounds.push(end_s.max(last));
        Ok(Identifiability::new(
            &scale,
            weight,
            metric,
            cfg.adaptation.gamma,
            &bounds,
            &names,
        ))
    }

    /// For p parameters with column scale π̂(0) = `scale`, force-row weight γ_f/(1 + k_F)²,
    /// error metric S = [s22, s23, s33], gain γ, and the segment boundaries `bounds_s`
    /// (ascending; segment i is [bounds[i], bounds[i+1]), named by `names[i]`).
    pub fn new(
        scale: &[f64],
        force_weight: f64,
        metric: [f64; 3],
        gamma: f64,
        bounds_s: &[f64],
        names: &[String],
    ) -> Self {
        let p = scale.len();
        let seg = |name: &str, from_s: f64, to_s: f64| Segment {
            name: name.into(),
            from_s,
            to_s,
            gram: vec![0.0; p * p],
            samples: 0,
        };
        let segments = bounds_s
            .windows(2)
            .zip(names)
            .map(|(w, n)| seg(n, w[0], w[1]))
            .collect();
        Identifiability {
            p,
            scale: scale.to_vec(),
            force_weight,
            segments,
            whole: seg(
                "whole run",
                bounds_s.first().copied().unwrap_or(0.0),
                bounds_s.last().copied().unwrap_or(f64::INFINITY),
            ),
            row: vec![0.0; p],
            s: metric,
            gamma,
            row2: vec![0.0; p],
            row3: vec![0.0; p],
        }
    }

    /// Add period k's rows (at time `t_s`). No allocation.
    pub fn add(&mut self, t_s: f64, s: &AdaptationSignals) {
        let p = self.p.min(s.num_params);
        let period = s.period_s;
        let idx = self
            .segments
            .iter()
            .position(|g| t_s >= g.from_s && t_s < g.to_s);
        let [s22, s23, s33] = self.s;
        let wt = period;
        for axis in 0..3 {
            for j in 0..p {
                let c = self.scale[j];
                if axis < 2 {
                    self.row2[j] = s.neg_h11_inv_w2[axis][j] * c;
                    self.row3[j] = s.neg_h11_inv_w3[axis][j] * c;
                } else {
                    self.row[j] = s.w4[j] * c;
                }
            }
            for i in 0..p {
                for j in 0..p {
                    let v = if axis < 2 {
                        let (a2, a3, b2, b3) =
                            (self.row2[i], self.row3[i], self.row2[j], self.row3[j]);
                        s22 * a2 * b2 + s23 * (a2 * b3 + a3 * b2) + s33 * a3 * b3
                    } else {
                        self.force_weight * self.row[i] * self.row[j]
                    } * wt;
                    self.whole.gram[i * self.p + j] += v;
                    if let Some(k) = idx {
                        self.segments[k].gram[i * self.p + j] += v;
                    }
                }
            }
        }
        self.whole.samples += 1;
        if let Some(k) = idx {
            self.segments[k].samples += 1;
        }
    }

    fn analyse(&self, seg: &Segment) -> SegmentReport {
        let p = self.p;
        let g = DMatrix::from_row_slice(p, p, &seg.gram);
        let eig = g.clone().symmetric_eigen();
        let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
        let kmin = (0..p)
            .min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))
            .unwrap_or(0);
        let mut dir: Vec<f64> = (0..p).map(|i| eig.eigenvectors[(i, kmin)]).collect();
        // Sign: largest component positive.
        let big = dir
            .iter()
            .copied()
            .fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a });
        if big < 0.0 {
            dir.iter_mut().for_each(|v| *v = -*v);
        }
        ev.sort_by(|a, b| a.total_cmp(b));
        let (lo, hi) = (
            ev.first().copied().unwrap_or(0.0),
            ev.last().copied().unwrap_or(0.0),
        );
        let cond = if lo > 0.0 { hi / lo } else { f64::INFINITY };
        let excitation: Vec<f64> = (0..p).map(|j| g[(j, j)]).collect();
        let independent: Vec<f64> = match g.clone().try_inverse() {
            Some(inv) if lo > 0.0 => (0..p).map(|j| 1.0 / inv[(j, j)]).collect(),
            _ => vec![0.0; p],
        };
        let fraction = independent
            .iter()
            .zip(&excitation)
            .map(|(a, b)| if *b > 0.0 { a / b } else { 0.0 })
            .collect();
        SegmentReport {
            segment: seg.name.clone(),
            from_s: seg.from_s,
            to_s: seg.to_s,
            samples: seg.samples,
            eigenvalues: ev,
            condition_number: cond,
            least_excited_direction: dir,
            excitation,
            independent_excitation: independent,
            independent_fraction: fraction,
        }
    }

    /// The analysis of every segment and of the whole run.
    pub fn report(&self, param_names: &[String]) -> IdentifiabilityReport {
        let mut segments: Vec<SegmentReport> =
            self.segments.iter().map(|s| self.analyse(s)).collect();
        segments.push(self.analyse(&self.whole));
        IdentifiabilityReport {
            param_names: param_names.to_vec(),
            column_scale: self.scale.clone(),
            force_row_weight: self.force_weight,
            error_metric: self.s,
            gamma: self.gamma,
            segments,
        }
    }
}

impl IdentifiabilityReport {
    /// Markdown tables: per segment cond(G) and λ_min; per parameter (whole run) the
    /// excitation, the independent excitation and its fraction.
    pub fn markdown(&self) -> String {
        let g = self.gamma;
        let mut s = format!(
            "# Excitation of the base parameters (Gramian G of the stacked adaptation regressor)\n\n\
             e-folds = γ·(eigenvalue of G), γ = {g}: the factor exp(−e-folds) by which the law can shrink \
             a parameter error along that direction over the segment.\n\n\
             | segment | samples | cond(G) | e-folds min | e-folds max | least excited direction (ρ) |\n|---|---|---|---|---|---|\n"
        );
        for seg in &self.segments {
            let dir: Vec<String> = seg
                .least_excited_direction
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect();
            s.push_str(&format!(
                "| {} ({:.2}–{:.2} s) | {} | {:.3e} | {:.3e} | {:.3e} | ({}) |\n",
                seg.segment,
                seg.from_s,
                seg.to_s,
                seg.samples,
                seg.condition_number,
                g * seg.eigenvalues.first().copied().unwrap_or(f64::NAN),
                g * seg.eigenvalues.last().copied().unwrap_or(f64::NAN),
                dir.join(", "),
            ));
        }
        if let Some(w) = self.segments.last() {
            s.push_str(
                "\n| parameter | own e-folds γG_jj | independent e-folds γ/(G⁻¹)_jj | independent fraction |\n|---|---|---|---|\n",
            );
            for (j, name) in self.param_names.iter().enumerate() {
                s.push_str(&format!(
                    "| {} | {:.3e} | {:.3e} | {:.3e} |\n",
                    name,
                    g * w.excitation[j],
                    g * w.independent_excitation[j],
                    w.independent_fraction[j]
                ));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two parameters whose columns are parallel are not independently excited; a third
    /// orthogonal one is fully.
    #[test]
    fn parallel_columns_have_no_independent_excitation() {
        let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let mut id = Identifiability::new(
            &[1.0, 2.0, 1.0],
            0.5,
            [1.0, 0.0, 1.0],
            1.0,
            &[0.0, 1.0],
            &names[..1],
        );
        let mut s = AdaptationSignals {
            num_params: 3,
            period_s: 0.1,
            ..AdaptationSignals::default()
        };
        for k in 0..10 {
            let x = 1.0 + k as f64;
            // Column b (scaled by 2) = column a: parallel; c on its own row.
            s.neg_h11_inv_w2[0][..3].copy_from_slice(&[x, 0.5 * x, 0.0]);
            s.neg_h11_inv_w3[1][..3].copy_from_slice(&[0.0, 0.0, 3.0]);
            id.add(k as f64 * 0.1, &s);
        }
        let r = id.report(&names);
        let w = r.segments.last().unwrap();
        assert_eq!(w.samples, 10);
        assert!(w.condition_number.is_infinite() || w.condition_number > 1e12);
        assert!((w.excitation[0] - w.excitation[1]).abs() < 1e-12);
        assert!((w.excitation[2] - 10.0 * 0.1 * 9.0).abs() < 1e-12);
        assert!(w.independent_fraction[0] < 1e-6 && w.independent_fraction[1] < 1e-6);
        assert!(r.markdown().contains("| c |"));
        // The force row enters with its weight.
        let mut f =
            Identifiability::new(&[1.0], 0.25, [1.0, 0.0, 1.0], 1.0, &[0.0, 1.0], &names[..1]);
        let mut s1 = AdaptationSignals {
            num_params: 1,
            period_s: 1.0,
            ..AdaptationSignals::default()
        };
        s1.w4[0] = 2.0;
        f.add(0.5, &s1);
        let r = f.report(&names[..1]);
        assert!((r.segments[0].excitation[0] - 1.0).abs() < 1e-12);
        assert!((r.segments[0].independent_fraction[0] - 1.0).abs() < 1e-12);
    }
}
