//! Base inertial parameters (paper eq. 2, spec §3).
//!
//! [`BaseParameters`]: the numeric reduction of the standard regressor — a Householder QR with
//! column pivoting (Businger–Golub, by remaining column norm) of regressors stacked over random
//! states drawn from a fixed seed. It yields the independent columns of Y, the grouping matrix
//! `K_d` (`Y_dep = Y_ind K_d`, hence `π_b = φ_ind + K_d φ_dep`) and the base values π_b.
//!
//! [`NamedBaseParameters`]: user-named base parameters from a robot-side file
//! ([`hfpc_model::NamedBaseParamsSpec`]) as combinations of the links' own standard parameters.
//! Loading checks that each combination is identifiable (lies in the row space of the base map),
//! that they are independent and span the base space; then `π_named = T π_b` and
//! `Y_named = Y_b T⁻¹`.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::data::Data;
use super::regressor::{joint_torque_regressor, standard_parameters};
use hfpc_model::{Inertia, Model, ModelError, NamedBaseParamsSpec, PARAM_FIELDS};

/// Seed of the random states used by [`BaseParameters::compute`].
pub const DEFAULT_SEED: u64 = 0x0bad_5eed_2024;

/// Relative threshold on |R_kk| / |R_00| below which a pivot counts as zero.
pub const RANK_TOLERANCE: f64 = 1e-9;

/// A standard parameter with |φ_k| ≤ this · max(1, max|φ|) counts as a known zero.
pub const ZERO_PARAM_TOLERANCE: f64 = 1e-12;

/// Indices of the parameters of `phi` that are not known zeros.
fn nonzero_mask(phi: &DVector<f64>) -> Vec<bool> {
    let scale = phi.amax().max(1.0);
    phi.iter()
        .map(|v| v.abs() > ZERO_PARAM_TOLERANCE * scale)
        .collect()
}

/// Options of the numeric reduction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReductionOptions {
    /// Seed of the random states.
    pub seed: u64,
    /// Number of random states stacked.
    pub samples: usize,
    /// Treat standard parameters that are zero in the model (e.g. products of inertia of a
    /// diagonal inertia, COM offsets off the COM axis) as known zeros (spec §3: for paper4dof
    /// this gives the five base parameters; without it the structural rank is 9).
    pub known_zeros: bool,
}

impl ReductionOptions {
    /// Defaults for `model`: [`DEFAULT_SEED`], 10n + 20 states, known zeros on.
    pub fn for_model(model: &Model) -> Self {
        Self {
            seed: DEFAULT_SEED,
            samples: 10 * model.nv() + 20,
            known_zeros: true,
        }
    }
}

/// Numeric base parameters of a model.
#[derive(Debug, Clone)]
pub struct BaseParameters {
    /// Independent regressor columns (ascending); Y_b = Y[:, independent].
    pub independent: Vec<usize>,
    /// The other columns (ascending).
    pub dependent: Vec<usize>,
    /// Columns whose parameter is a known zero of the model (a subset of `dependent`, with zero
    /// grouping); empty when [`ReductionOptions::known_zeros`] is off.
    pub known_zeros: Vec<usize>,
    /// Grouping matrix (r × (10n − r)): Y[:, dependent] = Y_b K_d for the dependent columns
    /// that are not known zeros (the columns of known zeros are zero).
    pub k_d: DMatrix<f64>,
    /// π_b = base_map φ (r × 10n).
    pub base_map: DMatrix<f64>,
    /// π_b of the model.
    pub values: DVector<f64>,
    /// Names `"<body link>.<field>"` of the independent columns (each is that parameter plus
    /// the dependent ones grouped into it).
    pub names: Vec<String>,
    /// |R_kk| of the pivoted QR (diagnostic: the gap at the rank).
    pub pivots: Vec<f64>,
}

/// Householder QR with column pivoting on a copy of `a`; returns (permutation, |R_kk|).
fn pivoted_qr(mut a: DMatrix<f64>) -> (Vec<usize>, Vec<f64>) {
    let (m, c) = a.shape();
    let mut perm: Vec<usize> = (0..c).collect();
    let mut diag = Vec::with_capacity(m.min(c));
    for k in 0..m.min(c) {
        let (mut best, mut best_norm) = (k, -1.0);
        for j in k..c {
            let nrm = a.view((k, j), (m - k, 1)).norm_squared();
            if nrm > best_norm {
                best = j;
                best_norm = nrm;
            }
        }
        a.swap_columns(k, best);
        perm.swap(k, best);
        let norm = best_norm.sqrt();
        diag.push(norm);
        if norm == 0.0 {
            break;
        }
        let x0 = a[(k, k)];
        let alpha = if x0 >= 0.0 { -norm } else { norm };
        let mut v = a.view((k, k), (m - k, 1)).into_owned();
        v[0] -= alpha;
        let vn = v.norm();
        if vn == 0.0 {
            continue;
        }
        v /= vn;
        for j in k..c {
            let mut col = a.view_mut((k, j), (m - k, 1));
            let d = 2.0 * v.dot(&col);
            col -= &v * d;
        }
    }
    (perm, diag)
}

impl BaseParameters {
    /// Reduction with [`ReductionOptions::for_model`].
    pub fn compute_default(model: &Model) -> Self {
        Self::compute(model, &ReductionOptions::for_model(model))
    }

    /// Reduction over `samples` random states drawn with `seed`: q uniform in the joint limits
    /// (±π where unlimited), q̇ and q̈ uniform in [−2, 2]. Known-zero parameters (option) are
    /// removed before the pivoted QR and end up as dependent columns with zero grouping.
    pub fn compute(model: &Model, options: &ReductionOptions) -> Self {
        let (seed, samples) = (options.seed, options.samples.max(1));
        let n = model.nv();
        let np = 10 * n;
        let mut data = Data::new(model);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut w = DMatrix::zeros(samples * n, np);
        let mut q = DVector::zeros(n);
        let mut qd = DVector::zeros(n);
        let mut qdd = DVector::zeros(n);
        for s in 0..samples {
            for (i, j) in model.joints.iter().enumerate() {
                let (lo, hi) = if j.lower.is_finite() && j.upper.is_finite() && j.upper > j.lower {
                    (j.lower, j.upper)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                q[i] = rng.gen_range(lo..=hi);
                qd[i] = rng.gen_range(-2.0..=2.0);
                qdd[i] = rng.gen_range(-2.0..=2.0);
            }
            let y = joint_torque_regressor(model, &mut data, &q, &qd, &qdd);
            w.view_mut((s * n, 0), (n, np)).copy_from(y);
        }
        let phi = standard_parameters(model);
        let mut known_zeros = Vec::new();
        if options.known_zeros {
            for (c, keep) in nonzero_mask(&phi).into_iter().enumerate() {
                if !keep {
                    w.column_mut(c).fill(0.0);
                    known_zeros.push(c);
                }
            }
        }
        let (perm, pivots) = pivoted_qr(w.clone());
        let r00 = pivots.first().copied().unwrap_or(0.0);
        let rank = pivots
            .iter()
            .take_while(|&&d| d > RANK_TOLERANCE * r00)
            .count();
        let mut independent: Vec<usize> = perm[..rank].to_vec();
        independent.sort_unstable();
        let dependent: Vec<usize> = (0..np).filter(|c| !independent.contains(c)).collect();
        let y_ind = w.select_columns(independent.iter());
        let y_dep = w.select_columns(dependent.iter());
        let mut k_d = if dependent.is_empty() {
            DMatrix::zeros(rank, 0)
        } else {
            y_ind
                .clone()
                .svd(true, true)
                .solve(&y_dep, 1e-14)
                .unwrap_or_else(|_| DMatrix::zeros(rank, dependent.len()))
        };
        // Round-off below 1e-12 is noise of the least-squares solve.
        k_d.apply(|x| {
            if x.abs() < 1e-12 {
                *x = 0.0
            }
        });
        let mut base_map = DMatrix::zeros(rank, np);
        for (k, &c) in independent.iter().enumerate() {
            base_map[(k, c)] = 1.0;
        }
        for (d, &c) in dependent.iter().enumerate() {
            base_map.column_mut(c).copy_from(&k_d.column(d));
        }
        let values = &base_map * phi;
        let names = independent
            .iter()
            .map(|&c| {
                format!(
                    "{}.{}",
                    model.joints[c / 10].child_link,
                    PARAM_FIELDS[c % 10]
                )
            })
            .collect();
        Self {
            independent,
            dependent,
            known_zeros,
            k_d,
            base_map,
            values,
            names,
            pivots,
        }
    }

    /// Number of base parameters r.
    pub fn len(&self) -> usize {
        self.independent.len()
    }

    /// True when the model has no identifiable parameter.
    pub fn is_empty(&self) -> bool {
        self.independent.is_empty()
    }
}

/// The linear map from the links' own standard parameters (10 per URDF link, link frame) to the
/// bodies' standard parameters (10 per moving body, body frame): φ_body = P φ_link.
pub fn link_to_body_map(model: &Model) -> DMatrix<f64> {
    let mut p = DMatrix::zeros(10 * model.nv(), 10 * model.links.len());
    for (l, link) in model.links.iter().enumerate() {
        let Some(b) = link.body else { continue };
        for k in 0..10 {
            let mut e = [0.0; 10];
            e[k] = 1.0;
            let mapped = link
                .placement
                .act_inertia(&Inertia::from_params(&e))
                .to_params();
            for (r, v) in mapped.iter().enumerate() {
                p[(10 * b + r, 10 * l + k)] = *v;
            }
        }
    }
    p
}

/// The links' own standard parameters (10 per URDF link), matching [`link_to_body_map`].
pub fn link_parameters(model: &Model) -> DVector<f64> {
    let mut phi = DVector::zeros(10 * model.links.len());
    for (l, link) in model.links.iter().enumerate() {
        phi.rows_mut(10 * l, 10)
            .copy_from_slice(&link.inertia.to_params());
    }
    phi
}

/// Named base parameters: π_named = T π_b, Y_named = Y_b T⁻¹.
#[derive(Debug, Clone)]
pub struct NamedBaseParameters {
    /// Names in order.
    pub names: Vec<String>,
    /// Descriptions in order.
    pub descriptions: Vec<String>,
    /// Rows over the links' standard parameters (p × 10·links).
    pub link_rows: DMatrix<f64>,
    /// π_named = T π_b (r × r).
    pub t: DMatrix<f64>,
    /// T⁻¹.
    pub t_inv: DMatrix<f64>,
    /// π_named of the model, computed exactly from the link parameters.
    pub values: DVector<f64>,
}

/// Relative residual above which a named combination is not identifiable.
pub const IDENTIFIABILITY_TOLERANCE: f64 = 1e-8;

impl NamedBaseParameters {
    /// Checks `spec` against the numeric reduction `base` of `model`.
    pub fn new(
        model: &Model,
        spec: &NamedBaseParamsSpec,
        base: &BaseParameters,
    ) -> Result<Self, ModelError> {
        let nl = model.links.len();
        let p = spec.params.len();
        let mut link_rows = DMatrix::zeros(p, 10 * nl);
        for (k, par) in spec.params.iter().enumerate() {
            for &(l, f, c) in &par.terms {
                link_rows[(k, 10 * l + f)] += c;
            }
        }
        // Only the links' parameters that are not known zeros are free: a combination must be a
        // function of π_b for every value of those (its terms on known zeros do not matter).
        let phi_link = link_parameters(model);
        let free: Vec<usize> = nonzero_mask(&phi_link)
            .into_iter()
            .enumerate()
            .filter_map(|(k, keep)| keep.then_some(k))
            .collect();
        let g = (&base.base_map * link_to_body_map(model)).select_columns(free.iter()); // r × free
        let r = g.nrows();
        let gt_svd = g.transpose().svd(true, true);
        let mut t = DMatrix::zeros(p, r);
        for (k, par) in spec.params.iter().enumerate() {
            let row = link_rows.row(k).transpose().select_rows(free.iter());
            let c = gt_svd
                .solve(&row, 1e-12)
                .map_err(|e| ModelError::NamedParam {
                    param: par.name.clone(),
                    reason: format!("least-squares failed: {e}"),
                })?;
            let residual = (g.transpose() * &c - &row).norm();
            let scale = row.norm().max(1.0);
            if residual > IDENTIFIABILITY_TOLERANCE * scale {
                return Err(ModelError::NamedParam {
                    param: par.name.clone(),
                    reason: format!(
                        "not identifiable: its combination is {residual:.3e} away from the \
                         row space of the base-parameter map"
                    ),
                });
            }
            t.row_mut(k).copy_from(&c.transpose());
        }
        if p != r {
            return Err(ModelError::NamedParamsBasis {
                reason: format!(
                    "the file defines {p} parameters, the model has {r} base parameters"
                ),
            });
        }
        let sv = t.clone().svd(false, false).singular_values;
        let (smax, smin) = (sv.max(), sv.min());
        if smin.is_nan() || smin <= 1e-10 * smax {
            return Err(ModelError::NamedParamsBasis {
                reason: format!(
                    "the combinations are linearly dependent (singular values of T from \
                     {smax:.3e} down to {smin:.3e})"
                ),
            });
        }
        let t_inv = t
            .clone()
            .try_inverse()
            .ok_or_else(|| ModelError::NamedParamsBasis {
                reason: "T is not invertible".into(),
            })?;
        let values = &link_rows * phi_link;
        Ok(Self {
            names: spec.names(),
            descriptions: spec.params.iter().map(|p| p.description.clone()).collect(),
            link_rows,
            t,
            t_inv,
            values,
        })
    }
}
