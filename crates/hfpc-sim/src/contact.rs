//! Contact of the tool point with the task plane (spec §5). Frictionless: the contact force is
//! λn on the tool (λ > 0 pressing, n the plane's unit normal towards the robot), i.e. the joint
//! torque J_nᵀλ with J_n = nᵀJ_v.

use super::PlantError;
use crate::params::{ContactConfig, ContactModel};
use hfpc_task::Plane;
use hfpc_task::TaskConfig;

/// The contact law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactLaw {
    /// Free motion: λ = 0.
    None,
    /// Bilateral constraint φ = 0 with Baumgarte stabilisation φ̈ + 2ωφ̇ + ω²φ = 0 (spec §5).
    Rigid {
        /// ω (rad/s).
        omega_rad_s: f64,
    },
    /// Unilateral spring-damper λ = max(0, −kφ − cφ̇) (spec §5).
    Compliant {
        /// k (N/m).
        stiffness_n_per_m: f64,
        /// c (N·s/m).
        damping_n_s_per_m: f64,
    },
}

/// The plane and the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// The contact plane; φ(p) = n·p + d.
    pub plane: Plane,
    /// The law.
    pub law: ContactLaw,
}

/// The contact state at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactEval {
    /// λ (N): normal force on the tool, > 0 pressing. Rigid: the constraint multiplier (may be
    /// negative: the tool would pull on the surface).
    pub force_n: f64,
    /// Signed distance φ of the tool point (m), > 0 on the robot side, < 0 penetrating.
    pub signed_distance_m: f64,
    /// φ̇ (m/s).
    pub distance_rate_mps: f64,
    /// λ > 0.
    pub in_contact: bool,
    /// Rigid: λ < 0 (the constraint pulls). Compliant: −kφ − cφ̇ ≤ 0 (no force). None: false.
    pub lost: bool,
}

impl Contact {
    /// The plane of `task` with the law of `contact`.
    pub fn from_config(contact: &ContactConfig, task: &TaskConfig) -> Result<Contact, PlantError> {
        Contact::with_model(contact.model, contact, task)
    }

    /// Like [`Contact::from_config`] but with the law `model` (e.g. a CLI override).
    pub fn with_model(
        model: ContactModel,
        contact: &ContactConfig,
        task: &TaskConfig,
    ) -> Result<Contact, PlantError> {
        let plane = Plane::new(task.plane_normal, task.plane_offset).ok_or_else(|| {
            PlantError::config("task.plane_normal", "must be finite and non-zero")
        })?;
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(PlantError::config(
                    key,
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
        let law = match model {
            ContactModel::None => ContactLaw::None,
            ContactModel::Rigid => ContactLaw::Rigid {
                omega_rad_s: positive(
                    "contact.baumgarte_omega_rad_s",
                    contact.baumgarte_omega_rad_s,
                )?,
            },
            ContactModel::Compliant => {
                let c = contact.damping_n_s_per_m;
                if !(c.is_finite() && c >= 0.0) {
                    return Err(PlantError::config(
                        "contact.damping_n_s_per_m",
                        format!("must be finite and >= 0, got {c}"),
                    ));
                }
                ContactLaw::Compliant {
                    stiffness_n_per_m: positive(
                        "contact.stiffness_n_per_m",
                        contact.stiffness_n_per_m,
                    )?,
                    damping_n_s_per_m: c,
                }
            }
        };
        Ok(Contact { plane, law })
    }

    /// Which model this is.
    pub fn model(&self) -> ContactModel {
        match self.law {
            ContactLaw::None => ContactModel::None,
            ContactLaw::Rigid { .. } => ContactModel::Rigid,
            ContactLaw::Compliant { .. } => ContactModel::Compliant,
        }
    }

    /// Compliant law λ = max(0, −kφ − cφ̇) (spec §5); the raw value −kφ − cφ̇ is returned second.
    #[inline]
    pub fn compliant_force(k: f64, c: f64, phi_m: f64, phi_dot_mps: f64) -> (f64, f64) {
        let raw = -k * phi_m - c * phi_dot_mps;
        (raw.max(0.0), raw)
    }

    /// Rigid-contact multiplier (spec §5):
    /// λ = (−2ωφ̇ − ω²φ − nᵀJ̇q̇ − J_n q̈_free)/(J_n D⁻¹ J_nᵀ), so that with
    /// q̈ = q̈_free + D⁻¹J_nᵀλ the constraint obeys φ̈ + 2ωφ̇ + ω²φ = 0.
    #[inline]
    pub fn rigid_multiplier(
        omega: f64,
        phi_m: f64,
        phi_dot_mps: f64,
        n_jdot_qd: f64,
        jn_qdd_free: f64,
        jn_dinv_jnt: f64,
    ) -> f64 {
        (-2.0 * omega * phi_dot_mps - omega * omega * phi_m - n_jdot_qd - jn_qdd_free) / jn_dinv_jnt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compliant_law_is_unilateral() {
        let (l, raw) = Contact::compliant_force(1e5, 1000.0, -1e-4, 0.0);
        assert!((l - 10.0).abs() < 1e-12 && raw == l);
        let (l, raw) = Contact::compliant_force(1e5, 1000.0, 1e-4, 0.0);
        assert_eq!(l, 0.0);
        assert!(raw < 0.0);
        // Separating fast while still penetrating: the damper would pull, λ clamps to 0.
        let (l, _) = Contact::compliant_force(1e5, 1000.0, -1e-5, 0.1);
        assert_eq!(l, 0.0);
    }

    #[test]
    fn rigid_multiplier_cancels_the_constraint_acceleration() {
        // 1-D: φ = q, J_n = 1, D = m. φ̈ = q̈_free + λ/m must equal −2ωφ̇ − ω²φ.
        let (m, w, phi, phid, qdd_free) = (2.0, 200.0, 1e-6, -1e-3, 3.0);
        let l = Contact::rigid_multiplier(w, phi, phid, 0.0, qdd_free, 1.0 / m);
        let phidd = qdd_free + l / m;
        assert!((phidd - (-2.0 * w * phid - w * w * phi)).abs() < 1e-12);
    }
}
