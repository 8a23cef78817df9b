//! Preallocated workspace of the algorithms (Pinocchio's `Data`): per-body spatial quantities
//! on the stack in fixed-size types, joint-space buffers allocated once here. After
//! [`Data::new`] no algorithm allocates.

use nalgebra::{DMatrix, DVector, Matrix6, Vector6};

use hfpc_model::{Force, Inertia, JointKind, Model, Motion, Se3};

/// Workspace for one [`Model`]. Fields hold the results of the last call of each algorithm.
#[derive(Debug, Clone)]
pub struct Data {
    /// Placement of body `i` in its parent body (`joints[i].placement · exp(S q_i)`).
    pub li_m_i: Vec<Se3>,
    /// Placement of body `i` in the world (from forward kinematics and the algorithms that run
    /// it; [`super::crba`] and [`super::joint_torque_regressor`] need and update `li_m_i` only).
    pub o_m_i: Vec<Se3>,
    /// Body spatial velocities, body frame.
    pub v: Vec<Motion>,
    /// Body spatial accelerations, body frame (include −gravity after RNEA/ABA).
    pub a: Vec<Motion>,
    /// Body forces (RNEA), body frame.
    pub f: Vec<Force>,
    /// Joint motion axes in the world (spatial, Plücker at the world origin).
    pub s_w: Vec<Motion>,
    /// Time derivatives of `s_w`.
    pub sdot_w: Vec<Motion>,
    /// Body spatial velocities in the world (at the world origin).
    pub v_w: Vec<Motion>,
    /// Rates İ of the composite world inertias in `ycrb` ([`super::mass_coriolis_gravity`],
    /// [`super::compute_coriolis_matrix`]).
    pub ycrb_rate: Vec<Inertia>,
    /// Composite world momenta Σ I_i v_i of each subtree (same algorithms).
    pub hcrb: Vec<Force>,
    /// Composite-rigid-body inertias, body and subtree: about the body origin in body axes
    /// ([`super::crba`]), or about the world origin in world axes
    /// ([`super::mass_coriolis_gravity`]).
    pub ycrb: Vec<Inertia>,
    /// ABA: articulated inertias (body frame).
    pub ia: Vec<Matrix6<f64>>,
    /// ABA: bias forces.
    pub pa: Vec<Vector6<f64>>,
    /// ABA: `U = IA S`.
    pub u: Vec<Vector6<f64>>,
    /// ABA: `D = Sᵀ U`.
    pub d: Vec<f64>,
    /// ABA: `u = τ − Sᵀ pA`.
    pub uu: Vec<f64>,
    /// ABA: velocity-product accelerations `v × S q̇`.
    pub c: Vec<Motion>,
    /// Directional derivatives ([`super::rnea_directional_derivative`],
    /// [`super::frame_acceleration_directional_derivative`]): tangents of `v`, `a`, `f`, and the
    /// body motions along δq.
    pub dv: Vec<Motion>,
    /// Tangent of `a`.
    pub da: Vec<Motion>,
    /// Tangent of `f`.
    pub df: Vec<Force>,
    /// Body twists for the joint motion δq.
    pub vf: Vec<Motion>,
    /// Body accelerations at w = 0 without gravity and their tangents, beside RNEA's in `a`,
    /// `da` ([`super::rnea_frame_acceleration_directional_derivative`]).
    pub a0: Vec<Motion>,
    /// Tangent of `a0`.
    pub da0: Vec<Motion>,
    /// Regressor scratch: ten force columns.
    pub reg_cols: [Force; 10],
    /// Regressor scratch: the mass and first-moment force columns, component-wise (6 × 4n).
    pub(crate) reg_full: Vec<f64>,
    /// Regressor scratch: the rotational-inertia moment columns, component-wise (3 × 6n).
    pub(crate) reg_moment: Vec<f64>,
    /// Joint torques from [`super::rnea`] (n).
    pub tau: DVector<f64>,
    /// Joint accelerations from [`super::aba`] (n).
    pub ddq: DVector<f64>,
    /// Joint-space inertia matrix from [`super::crba`] (n×n, full symmetric).
    pub m: DMatrix<f64>,
    /// Coriolis matrix from [`super::compute_coriolis_matrix`] (n×n).
    pub coriolis: DMatrix<f64>,
    /// Standard regressor from [`super::joint_torque_regressor`] (n × 10n).
    pub regressor: DMatrix<f64>,
    /// A zero vector of length n (q̈ = 0 for nonlinear effects).
    pub zeros: DVector<f64>,
    /// Bit patterns of the q that `li_m_i`/`o_m_i` were last computed for
    /// ([`super::kinematics::update_placements`]); valid only while `placements_valid`.
    placements_q: Vec<u64>,
    placements_valid: bool,
    /// Whether `o_m_i` also holds the placements of `placements_q` (CRBA and the regressor
    /// need only `li_m_i`, as Pinocchio's LOCAL `crba`, and leave `o_m_i` stale).
    world_valid: bool,
}

impl Data {
    /// Allocates every buffer for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.nv();
        Self {
            li_m_i: vec![Se3::IDENTITY; n],
            o_m_i: vec![Se3::IDENTITY; n],
            v: vec![Motion::ZERO; n],
            a: vec![Motion::ZERO; n],
            f: vec![Force::ZERO; n],
            s_w: vec![Motion::ZERO; n],
            sdot_w: vec![Motion::ZERO; n],
            v_w: vec![Motion::ZERO; n],
            ycrb_rate: vec![Inertia::ZERO; n],
            hcrb: vec![Force::ZERO; n],
            ycrb: vec![Inertia::ZERO; n],
            ia: vec![Matrix6::zeros(); n],
            pa: vec![Vector6::zeros(); n],
            u: vec![Vector6::zeros(); n],
            d: vec![0.0; n],
            uu: vec![0.0; n],
            c: vec![Motion::ZERO; n],
            dv: vec![Motion::ZERO; n],
            da: vec![Motion::ZERO; n],
            df: vec![Force::ZERO; n],
            vf: vec![Motion::ZERO; n],
            a0: vec![Motion::ZERO; n],
            da0: vec![Motion::ZERO; n],
            reg_cols: [Force::ZERO; 10],
            reg_full: vec![0.0; 24 * n],
            reg_moment: vec![0.0; 18 * n],
            tau: DVector::zeros(n),
            ddq: DVector::zeros(n),
            m: DMatrix::zeros(n, n),
            coriolis: DMatrix::zeros(n, n),
            regressor: DMatrix::zeros(n, 10 * n),
            zeros: DVector::zeros(n),
            placements_q: vec![0; n],
            placements_valid: false,
            world_valid: false,
        }
    }

    /// Forget the cached placements: call after writing `li_m_i` or `o_m_i` by hand, so that
    /// the next algorithm recomputes them from its q.
    pub fn invalidate_placements(&mut self) {
        self.placements_valid = false;
    }

    /// True when `li_m_i` holds the placements of exactly (bit for bit) this `q`.
    #[inline]
    pub(crate) fn placements_are_for(&self, q: &DVector<f64>) -> bool {
        self.placements_valid
            && q.iter()
                .zip(&self.placements_q)
                .all(|(a, b)| a.to_bits() == *b)
    }

    /// Record that `li_m_i` (and `o_m_i` when `world`) now hold the placements of `q`.
    #[inline]
    pub(crate) fn set_placements_for(&mut self, q: &DVector<f64>, world: bool) {
        for (k, a) in self.placements_q.iter_mut().zip(q.iter()) {
            *k = a.to_bits();
        }
        self.placements_valid = true;
        self.world_valid = world;
    }

    /// True when `o_m_i` holds the world placements of the q that `li_m_i` is for.
    #[inline]
    pub(crate) fn world_placements_valid(&self) -> bool {
        self.world_valid
    }

    /// Record that `o_m_i` now holds the world placements of the cached q.
    #[inline]
    pub(crate) fn set_world_placements_valid(&mut self) {
        self.world_valid = true;
    }
}

/// Motion subspace `S_i` of joint `i` in its body frame: `(0, a)` revolute, `(a, 0)` prismatic.
#[inline]
pub fn motion_subspace(model: &Model, i: usize) -> Motion {
    let j = &model.joints[i];
    match j.kind {
        JointKind::Revolute => Motion {
            lin: nalgebra::Vector3::zeros(),
            ang: j.axis,
        },
        JointKind::Prismatic => Motion {
            lin: j.axis,
            ang: nalgebra::Vector3::zeros(),
        },
    }
}

/// Sets every entry of `m` to 0 through its contiguous storage: nalgebra's `fill` walks a
/// strided iterator (≈ 11 instructions per entry under callgrind, 1 000 of the 3-joint
/// regressor's 6 500), the slice is one `memset`. The same +0.0 in every entry.
#[inline]
pub(crate) fn zero(m: &mut DMatrix<f64>) {
    m.as_mut_slice().fill(0.0);
}

/// Checks that a joint-space vector has length n (programming error otherwise).
#[inline]
pub(crate) fn check_len(model: &Model, v: &DVector<f64>, what: &str) {
    assert_eq!(
        v.len(),
        model.nv(),
        "{what} has length {} but the model has {} joints",
        v.len(),
        model.nv()
    );
}
