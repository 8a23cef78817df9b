//! Robot description: a serial kinematic chain with inertias, loaded from URDF (spec §1).
//!
//! The model follows Pinocchio's conventions: each moving joint `i` owns a body whose frame is
//! the joint frame (the URDF child link frame), placed in its parent body's frame by
//! `joints[i].placement · exp(S_i q_i)`. Fixed and locked joints do not create bodies: their
//! child links are merged into the parent body (inertias combined by the parallel-axis theorem,
//! like Pinocchio's `buildReducedModel`) and remain available as [`Frame`]s.

mod error;
pub mod motor;
pub mod named_params;
pub mod spatial;
mod urdf;

use nalgebra::Vector3;

pub use error::ModelError;
pub use motor::MotorConfig;
pub use named_params::{NamedBaseParamsSpec, NamedParamSpec, PARAM_FIELDS};
pub use spatial::{Force, Inertia, Motion, Se3};
pub use urdf::{load_urdf, load_urdf_str};

/// Standard gravity used by every model (m/s², world frame, z up; spec §1).
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Kind of a moving joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about `axis` (URDF `revolute` or `continuous`).
    Revolute,
    /// Translation along `axis` (URDF `prismatic`).
    Prismatic,
}

/// `Some((k, s))` when the unit vector `axis` is exactly `s e_k` with s = ±1, else `None`.
///
/// ```
/// use hfpc_model::aligned_axis;
/// use nalgebra::Vector3;
/// assert_eq!(aligned_axis(&Vector3::new(0.0, -1.0, 0.0)), Some((1, -1.0)));
/// assert_eq!(aligned_axis(&Vector3::new(0.6, 0.8, 0.0)), None);
/// ```
pub fn aligned_axis(axis: &Vector3<f64>) -> Option<(usize, f64)> {
    let mut found = None;
    for k in 0..3 {
        if axis[k] != 0.0 {
            if found.is_some() {
                return None;
            }
            found = Some(k);
        }
    }
    found
        .filter(|&k| axis[k].abs() == 1.0)
        .map(|k| (k, axis[k]))
}

/// A moving joint and the body it carries.
#[derive(Debug, Clone)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// URDF joint type as written (`revolute`, `continuous`, `prismatic`).
    pub urdf_type: &'static str,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// `Some((k, s))` when `axis = s e_k` (s = ±1), a coordinate axis of the joint frame, as
    /// Pinocchio's `JointModelRX/RY/RZ` and `PX/PY/PZ`: products with the motion subspace are
    /// then a pick of component k ([`aligned_axis`]).
    pub aligned_axis: Option<(usize, f64)>,
    /// Placement of the joint frame (at q = 0) in the parent body's frame.
    pub placement: Se3,
    /// Parent body (`None`: the fixed base / world).
    pub parent: Option<usize>,
    /// Name of the child link (the body's own frame).
    pub child_link: String,
    /// Position limits (m or rad); `±inf` when unlimited (continuous joints).
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Velocity limit (m/s or rad/s) from the URDF.
    pub velocity_limit: f64,
    /// Effort limit (N or N·m) from the URDF.
    pub effort_limit: f64,
}

/// A URDF link: where it sits and its own inertia.
#[derive(Debug, Clone)]
pub struct LinkInfo {
    /// URDF link name.
    pub name: String,
    /// Body it belongs to (`None`: rigidly attached to the base).
    pub body: Option<usize>,
    /// Placement of the link frame in the body frame (in the world frame when `body` is `None`).
    pub placement: Se3,
    /// The link's own inertia, about the link frame origin in link axes.
    pub inertia: Inertia,
    /// The joint whose child this link is (`None` for the root link).
    pub parent_joint: Option<String>,
}

/// What a [`Frame`] was made from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// A URDF link frame.
    Link,
    /// A URDF joint frame (equal to its child link's frame).
    Joint,
}

/// A named frame rigidly attached to a body.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Link or joint name.
    pub name: String,
    /// Link or joint.
    pub kind: FrameKind,
    /// Body it is attached to (`None`: the base).
    pub body: Option<usize>,
    /// Placement in the body frame (world frame when `body` is `None`).
    pub placement: Se3,
}

/// A joint locked at a value (`--lock joint4=0`).
#[derive(Debug, Clone, PartialEq)]
pub struct JointLock {
    /// Joint name.
    pub joint: String,
    /// Position it is locked at (m or rad).
    pub value: f64,
}

impl std::str::FromStr for JointLock {
    type Err = ModelError;

    /// Parses `NAME=VALUE`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ModelError::InvalidLock {
            text: s.to_string(),
        };
        let (name, value) = s.split_once('=').ok_or_else(bad)?;
        let name = name.trim();
        let value: f64 = value.trim().parse().map_err(|_| bad())?;
        if name.is_empty() {
            return Err(bad());
        }
        if !value.is_finite() {
            return Err(ModelError::NonFinite {
                element: format!("lock value of joint '{name}'"),
                value,
            });
        }
        Ok(JointLock {
            joint: name.to_string(),
            value,
        })
    }
}

/// Index of a frame in [`Model::frames`].
pub type FrameId = usize;

/// A serial-chain robot model with `n = joints.len()` moving joints.
#[derive(Debug, Clone)]
pub struct Model {
    /// URDF robot name.
    pub name: String,
    /// Root link name.
    pub root_link: String,
    /// Moving joints in chain order (joint `i` moves body `i`).
    pub joints: Vec<Joint>,
    /// Body inertias about the body (joint) frame origins, merged links included.
    pub inertias: Vec<Inertia>,
    /// All URDF links.
    pub links: Vec<LinkInfo>,
    /// All frames (links first, then joints).
    pub frames: Vec<Frame>,
    /// Fixed joints of the URDF (names).
    pub fixed_joints: Vec<String>,
    /// Joints locked at construction.
    pub locked: Vec<JointLock>,
    /// Gravity in the world frame (m/s²).
    pub gravity: Vector3<f64>,
}

impl Model {
    /// Number of moving joints (degrees of freedom).
    pub fn nv(&self) -> usize {
        self.joints.len()
    }

    /// Looks a frame up by name (links first, then joints).
    pub fn frame_id(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frames
            .iter()
            .position(|f| f.name == name && f.kind == FrameKind::Link)
            .or_else(|| self.frames.iter().position(|f| f.name == name))
            .ok_or_else(|| ModelError::UnknownFrame {
                name: name.to_string(),
            })
    }

    /// Index of a URDF link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// The default tool frame: `tool_tip` if present, else the last link of the chain.
    pub fn default_tool_frame(&self) -> Result<FrameId, ModelError> {
        if let Ok(id) = self.frame_id("tool_tip") {
            return Ok(id);
        }
        let last = self.joints.last().ok_or(ModelError::NoActiveJoints)?;
        self.frame_id(&last.child_link)
    }

    /// Total mass of the moving bodies (kg).
    pub fn moving_mass(&self) -> f64 {
        self.inertias.iter().map(|i| i.mass).sum()
    }
}
