//! Fixed-size spatial algebra (Featherstone / Pinocchio conventions, linear part first).
//!
//! - [`Motion`] `(v, ω)`: a twist or spatial acceleration, `v` the velocity of the frame origin.
//! - [`Force`] `(f, n)`: a wrench, `n` the moment about the frame origin.
//! - [`Se3`] `(R, p)`: the placement of a child frame in its parent, `x_parent = R x_child + p`.
//! - [`Inertia`] `(m, h = m c, I_O)`: a rigid body's inertia about the frame origin; this is the
//!   representation in which the ten standard inertial parameters appear linearly.
//!
//! Everything lives on the stack (nalgebra `Matrix3`/`Vector3`), nothing allocates.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Skew-symmetric cross-product matrix `[a]×` (`[a]× b = a × b`).
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation matrix of the URDF `rpy` convention: fixed-axis roll (x), pitch (y), yaw (z),
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy_to_matrix(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Rotation by `angle` about the unit vector `axis` (Rodrigues).
#[inline]
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    let k = skew(axis);
    Matrix3::identity() + k * s + (k * k) * (1.0 - c)
}

/// A spatial motion vector (twist or acceleration): linear part first.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Velocity (or acceleration) of the frame origin.
    pub lin: Vector3<f64>,
    /// Angular velocity (or acceleration).
    pub ang: Vector3<f64>,
}

/// A spatial force vector (wrench): force first, then the moment about the frame origin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Force.
    pub lin: Vector3<f64>,
    /// Moment about the frame origin.
    pub ang: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub const ZERO: Motion = Motion {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a motion from its linear and angular parts.
    #[inline]
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// Motion cross product `self × m` (the derivative of `m` moving with twist `self`).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
            ang: self.ang.cross(&m.ang),
        }
    }

    /// Force cross product `self ×* f`.
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            lin: self.ang.cross(&f.lin),
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
        }
    }

    /// Power pairing `selfᵀ f`.
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.lin.dot(&f.lin) + self.ang.dot(&f.ang)
    }

    /// `self · s` for a scalar `s`.
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            lin: self.lin * s,
            ang: self.ang * s,
        }
    }

    /// As a 6-vector `[lin; ang]`.
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z,
        )
    }

    /// From a 6-vector `[lin; ang]`.
    #[inline]
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Motion {
            lin: Vector3::new(v[0], v[1], v[2]),
            ang: Vector3::new(v[3], v[4], v[5]),
        }
    }

    /// Velocity of the point `p` (same coordinates as the frame origin) of a body moving with
    /// this twist: `v + ω × p`.
    #[inline]
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.lin + self.ang.cross(p)
    }
}

impl std::ops::Add for Motion {
    type Output = Motion;
    #[inline]
    fn add(self, o: Motion) -> Motion {
        Motion {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }
}

impl std::ops::Sub for Motion {
    type Output = Motion;
    #[inline]
    fn sub(self, o: Motion) -> Motion {
        Motion {
            lin: self.lin - o.lin,
            ang: self.ang - o.ang,
        }
    }
}

impl Force {
    /// The zero force.
    pub const ZERO: Force = Force {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    /// As a 6-vector `[lin; ang]`.
    #[inline]
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z,
        )
    }

    /// From a 6-vector `[lin; ang]`.
    #[inline]
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Force {
            lin: Vector3::new(v[0], v[1], v[2]),
            ang: Vector3::new(v[3], v[4], v[5]),
        }
    }
}

impl std::ops::Add for Force {
    type Output = Force;
    #[inline]
    fn add(self, o: Force) -> Force {
        Force {
            lin: self.lin + o.lin,
            ang: self.ang + o.ang,
        }
    }
}

impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.lin += o.lin;
        self.ang += o.ang;
    }
}

impl std::ops::Sub for Force {
    type Output = Force;
    #[inline]
    fn sub(self, o: Force) -> Force {
        Force {
            lin: self.lin - o.lin,
            ang: self.ang - o.ang,
        }
    }
}

/// A rigid transform: the placement of a child frame in its parent (`x_parent = R x_child + p`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    /// Rotation (columns: child axes in parent coordinates).
    pub rot: Matrix3<f64>,
    /// Position of the child origin in the parent.
    pub trans: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Se3 {
    /// The identity placement.
    pub const IDENTITY: Se3 = Se3 {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        trans: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Builds a placement from rotation and translation.
    #[inline]
    pub fn new(rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        Self { rot, trans }
    }

    /// URDF `<origin xyz rpy>`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Self {
            rot: rpy_to_matrix(rpy[0], rpy[1], rpy[2]),
            trans: Vector3::new(xyz[0], xyz[1], xyz[2]),
        }
    }

    /// Composition `self * other` (placement of `other`'s child in `self`'s parent).
    #[inline]
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 {
            rot: self.rot * other.rot,
            trans: self.rot * other.trans + self.trans,
        }
    }

    /// Inverse placement.
    #[inline]
    pub fn inverse(&self) -> Se3 {
        let rt = self.rot.transpose();
        Se3 {
            rot: rt,
            trans: -(rt * self.trans),
        }
    }

    /// A point of the child frame expressed in the parent frame.
    #[inline]
    pub fn act_point(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.rot * x + self.trans
    }

    /// Motion of the child frame expressed in the parent frame.
    #[inline]
    pub fn act_motion(&self, m: &Motion) -> Motion {
        let ang = self.rot * m.ang;
        Motion {
            lin: self.rot * m.lin + self.trans.cross(&ang),
            ang,
        }
    }

    /// Motion of the parent frame expressed in the child frame.
    #[inline]
    pub fn act_inv_motion(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion {
            lin: rt * (m.lin - self.trans.cross(&m.ang)),
            ang: rt * m.ang,
        }
    }

    /// Force of the child frame expressed in the parent frame.
    #[inline]
    pub fn act_force(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        Force {
            lin,
            ang: self.rot * f.ang + self.trans.cross(&lin),
        }
    }

    /// Inertia of the child frame expressed about the parent origin, in parent axes.
    #[inline]
    pub fn act_inertia(&self, i: &Inertia) -> Inertia {
        let rh = self.rot * i.h;
        let px = skew(&self.trans);
        let rhx = skew(&rh);
        Inertia {
            mass: i.mass,
            h: rh + self.trans * i.mass,
            i_o: self.rot * i.i_o * self.rot.transpose() - px * rhx - rhx * px - (px * px) * i.mass,
        }
    }

    /// The inertia of [`Se3::act_inertia`], with fewer operations: `h' = R h + m p` and, from
    /// `[u]×[v]× = v uᵀ − (u·v)E` with `b = R h + (m/2) p`,
    /// `I_O' = R I_O Rᵀ + 2(p·b)E − (b pᵀ + p bᵀ)`, computing only the six entries of the
    /// symmetric results. Equal to `act_inertia` up to rounding (the composite inertias of the
    /// CRBA use it). Always inlined: out of line (the compiler's choice when several algorithms
    /// call it) its 104-byte result goes through memory before the caller's `+=` reads it
    /// back, measured as a 10 % slower CRBA at 7 dof for 3 % more instructions.
    #[inline(always)]
    pub fn act_inertia_compact(&self, i: &Inertia) -> Inertia {
        let r = &self.rot;
        let p = &self.trans;
        let a = r * i.h;
        let b = a + p * (0.5 * i.mass);
        let t = r * i.i_o;
        let two_pb = 2.0 * p.dot(&b);
        let e = |x: usize, y: usize| -> f64 {
            t[(x, 0)] * r[(y, 0)] + t[(x, 1)] * r[(y, 1)] + t[(x, 2)] * r[(y, 2)]
                - (b[x] * p[y] + p[x] * b[y])
        };
        let (xx, yy, zz) = (e(0, 0) + two_pb, e(1, 1) + two_pb, e(2, 2) + two_pb);
        let (xy, xz, yz) = (e(0, 1), e(0, 2), e(1, 2));
        Inertia {
            mass: i.mass,
            h: a + p * i.mass,
            i_o: Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz),
        }
    }

    /// Force transform `X*` (6×6) from child to parent coordinates, `[[R, 0], [[p]×R, R]]`.
    /// Its transpose maps motions from parent to child.
    #[inline]
    pub fn force_matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let pr = skew(&self.trans) * self.rot;
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&pr);
        x
    }
}

/// Rigid-body inertia about a frame origin: mass `m`, first moment `h = m c`, rotational inertia
/// `I_O` about the origin. Linear in the ten standard parameters (Pinocchio order
/// `m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass (kg).
    pub mass: f64,
    /// First moment of mass `m c` (kg·m).
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin (kg·m²).
    pub i_o: Matrix3<f64>,
}

impl Default for Inertia {
    fn default() -> Self {
        Self::ZERO
    }
}

impl Inertia {
    /// A massless body.
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass, centre of mass `com` and rotational inertia about the COM (frame axes).
    pub fn from_com(mass: f64, com: Vector3<f64>, i_com: Matrix3<f64>) -> Self {
        let cx = skew(&com);
        Inertia {
            mass,
            h: com * mass,
            i_o: i_com - (cx * cx) * mass,
        }
    }

    /// From the ten standard parameters (Pinocchio order).
    pub fn from_params(p: &[f64; 10]) -> Self {
        Inertia {
            mass: p[0],
            h: Vector3::new(p[1], p[2], p[3]),
            i_o: Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]),
        }
    }

    /// The ten standard parameters (Pinocchio order `m, mc_x, mc_y, mc_z, Ixx, Ixy, Iyy, Ixz,
    /// Iyz, Izz`, inertia about the frame origin).
    pub fn to_params(&self) -> [f64; 10] {
        let i = &self.i_o;
        [
            self.mass,
            self.h.x,
            self.h.y,
            self.h.z,
            i[(0, 0)],
            i[(0, 1)],
            i[(1, 1)],
            i[(0, 2)],
            i[(1, 2)],
            i[(2, 2)],
        ]
    }

    /// Centre of mass (zero for a massless body).
    pub fn com(&self) -> Vector3<f64> {
        if self.mass > 0.0 {
            self.h / self.mass
        } else {
            Vector3::zeros()
        }
    }

    /// Rotational inertia about the centre of mass.
    pub fn i_com(&self) -> Matrix3<f64> {
        let c = self.com();
        let cx = skew(&c);
        self.i_o + (cx * cx) * self.mass
    }

    /// Spatial momentum `I v`: `(m v − h × ω, I_O ω + h × v)`.
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force {
            lin: v.lin * self.mass - self.h.cross(&v.ang),
            ang: self.i_o * v.ang + self.h.cross(&v.lin),
        }
    }

    /// Rate of change `İ = v ×* I − I (v ×)` of this inertia (about a fixed origin, in fixed
    /// axes) when its body moves with the twist `v = (a, ω)` (linear part at that origin):
    /// the mass is constant, so `İ` is again of this form, with mass 0,
    /// `ḣ = m a + ω × h` and `İ_O = [ω]× I_O − I_O [ω]× − ([a]×[h]× + [h]×[a]×)`, where
    /// `[a]×[h]× + [h]×[a]× = h aᵀ + a hᵀ − 2(a·h)E`. Rates of several bodies add like their
    /// inertias (composite inertia rates).
    #[inline]
    pub fn rate(&self, v: &Motion) -> Inertia {
        let (a, w) = (&v.lin, &v.ang);
        let h = &self.h;
        // [ω]× I_O − I_O [ω]× = W + Wᵀ with W = [ω]× I_O (I_O symmetric, [ω]× skew).
        let wi = skew(w) * self.i_o;
        let ah = a.dot(h);
        let mut i_o = wi + wi.transpose() - (h * a.transpose() + a * h.transpose());
        for d in 0..3 {
            i_o[(d, d)] += 2.0 * ah;
        }
        Inertia {
            mass: 0.0,
            h: a * self.mass + w.cross(h),
            i_o,
        }
    }

    /// The 6×6 spatial inertia matrix `[[m E, −[h]×], [[h]×, I_O]]`.
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let hx = skew(&self.h);
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * self.mass));
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-hx));
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.i_o);
        m
    }
}

impl std::ops::Add for Inertia {
    type Output = Inertia;
    #[inline]
    fn add(self, o: Inertia) -> Inertia {
        Inertia {
            mass: self.mass + o.mass,
            h: self.h + o.h,
            i_o: self.i_o + o.i_o,
        }
    }
}

impl std::ops::AddAssign for Inertia {
    #[inline]
    fn add_assign(&mut self, o: Inertia) {
        self.mass += o.mass;
        self.h += o.h;
        self.i_o += o.i_o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Inertia::rate` applied to a motion equals `v ×* (I x) − I (v × x)`.
    #[test]
    fn inertia_rate_is_the_commutator_with_the_twist() {
        let i = Inertia::from_com(
            2.5,
            Vector3::new(0.3, -0.2, 0.7),
            Matrix3::new(0.4, 0.01, -0.02, 0.01, 0.5, 0.03, -0.02, 0.03, 0.6),
        );
        let v = Motion::new(Vector3::new(0.9, -1.1, 0.4), Vector3::new(-0.3, 0.8, 1.7));
        let rate = i.rate(&v);
        for k in 0..6 {
            let mut e = Vector6::zeros();
            e[k] = 1.0;
            let x = Motion::from_vector(&e);
            let want = v.cross_force(&i.mul_motion(&x)) - i.mul_motion(&v.cross_motion(&x));
            let got = rate.mul_motion(&x);
            assert!(
                (got.to_vector() - want.to_vector()).norm() < 1e-14,
                "column {k}"
            );
        }
        assert_eq!(rate.i_o, rate.i_o.transpose());
    }

    #[test]
    fn act_inertia_matches_parallel_axis() {
        let x = Se3::new(
            axis_angle(&Vector3::new(0.6, 0.0, 0.8), 0.7),
            Vector3::new(0.3, -0.2, 0.5),
        );
        let i = Inertia::from_com(
            2.0,
            Vector3::new(0.1, 0.2, -0.3),
            Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.4, 0.03, 0.02, 0.03, 0.5),
        );
        let j = x.act_inertia(&i);
        let k = x.act_inertia_compact(&i);
        assert_eq!(k.mass, j.mass);
        assert!((k.h - j.h).norm() < 1e-15);
        assert!((k.i_o - j.i_o).norm() < 1e-14);
        assert_eq!(k.i_o, k.i_o.transpose());
        let c = x.act_point(&i.com());
        let expect = Inertia::from_com(2.0, c, x.rot * i.i_com() * x.rot.transpose());
        assert!((j.h - expect.h).norm() < 1e-14);
        assert!((j.i_o - expect.i_o).norm() < 1e-14);
        // Spatial matrices: X* I X*ᵀ.
        let xm = x.force_matrix();
        let m = xm * i.to_matrix() * xm.transpose();
        assert!((m - j.to_matrix()).norm() < 1e-13);
    }

    #[test]
    fn motion_force_transforms_are_dual() {
        let x = Se3::from_xyz_rpy([0.1, 0.2, 0.3], [0.4, -0.5, 0.6]);
        let m = Motion::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.0, 0.5, 0.2));
        let f = Force {
            lin: Vector3::new(0.3, -0.1, 0.7),
            ang: Vector3::new(0.2, 0.9, -0.4),
        };
        // Power is frame independent.
        let p_child = m.dot(&f);
        let p_parent = x.act_motion(&m).dot(&x.act_force(&f));
        assert!((p_child - p_parent).abs() < 1e-14);
        let back = x.act_inv_motion(&x.act_motion(&m));
        assert!((back.lin - m.lin).norm() < 1e-14 && (back.ang - m.ang).norm() < 1e-14);
    }
}
