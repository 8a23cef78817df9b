//! Typed errors of model loading (each names the offending element).

use std::path::PathBuf;

/// Why a robot model or its named base-parameter file could not be built.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ModelError {
    /// The URDF (or parameter) file does not exist.
    #[error("file not found: {path}")]
    FileNotFound {
        /// Path as given.
        path: PathBuf,
    },
    /// The file exists but could not be read or parsed.
    #[error("cannot parse {path}: {message}")]
    Parse {
        /// Path as given.
        path: PathBuf,
        /// Parser message.
        message: String,
    },
    /// A joint names a link that does not exist.
    #[error("joint '{joint}' refers to unknown link '{link}'")]
    UnknownLink {
        /// Joint name.
        joint: String,
        /// Missing link name.
        link: String,
    },
    /// A joint name (e.g. in `--lock`) that the URDF does not have.
    #[error("unknown joint '{name}'")]
    UnknownJoint {
        /// Joint name.
        name: String,
    },
    /// A frame name that is neither a link nor a joint.
    #[error("unknown frame '{name}' (not a link or joint of the model)")]
    UnknownFrame {
        /// Frame name.
        name: String,
    },
    /// Two elements share a name.
    #[error("duplicate {kind} name '{name}'")]
    DuplicateName {
        /// `link` or `joint`.
        kind: &'static str,
        /// The name.
        name: String,
    },
    /// Not exactly one root link, a link with two parents, or a cycle.
    #[error("not a tree: {reason}")]
    NotATree {
        /// What is wrong.
        reason: String,
    },
    /// The moving joints do not form a single serial chain.
    #[error("branching tree at link '{link}': moving joints '{first}' and '{second}' both descend from body '{body}' (only serial chains are supported)")]
    BranchingTree {
        /// Link where the second branch attaches.
        link: String,
        /// Body (first link name) that would have two children.
        body: String,
        /// First child joint.
        first: String,
        /// Second child joint.
        second: String,
    },
    /// A joint type other than revolute, continuous, prismatic or fixed.
    #[error("joint '{joint}' has unsupported type '{kind}' (supported: revolute, continuous, prismatic, fixed)")]
    UnsupportedJointType {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A lock on a joint that does not move.
    #[error("joint '{joint}' is {kind} and cannot be locked")]
    NotLockable {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// The same joint locked twice.
    #[error("joint '{joint}' locked twice")]
    DuplicateLock {
        /// Joint name.
        joint: String,
    },
    /// A lock value outside the joint's limits.
    #[error("lock value {value} of joint '{joint}' is outside its limits [{lower}, {upper}]")]
    LockOutsideLimits {
        /// Joint name.
        joint: String,
        /// Requested value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// `--lock` text that is not `NAME=VALUE`.
    #[error("invalid lock '{text}': expected NAME=VALUE with a finite number")]
    InvalidLock {
        /// The text.
        text: String,
    },
    /// A NaN or infinite number.
    #[error("non-finite value {value} in {element}")]
    NonFinite {
        /// Which element and attribute.
        element: String,
        /// The value.
        value: f64,
    },
    /// A zero joint axis.
    #[error("joint '{joint}' has a zero axis")]
    ZeroAxis {
        /// Joint name.
        joint: String,
    },
    /// Negative mass, or a massless link with nonzero inertia.
    #[error("link '{link}' has invalid mass {mass}: {reason}")]
    InvalidMass {
        /// Link name.
        link: String,
        /// Its mass.
        mass: f64,
        /// What is wrong.
        reason: &'static str,
    },
    /// The inertia about the COM is not symmetric positive definite.
    #[error("inertia of link '{link}' is not positive definite (principal moments {moments:?})")]
    InertiaNotPositiveDefinite {
        /// Link name.
        link: String,
        /// Principal moments (eigenvalues, ascending).
        moments: [f64; 3],
    },
    /// Principal moments violate `I1 + I2 ≥ I3`.
    #[error(
        "inertia of link '{link}' violates the triangle inequality (principal moments {moments:?})"
    )]
    TriangleInequality {
        /// Link name.
        link: String,
        /// Principal moments (ascending).
        moments: [f64; 3],
    },
    /// A revolute or prismatic joint without `<limit>` (URDF requires one; Pinocchio refuses
    /// the file).
    #[error("joint '{joint}' ({kind}) has no <limit>: URDF requires lower, upper, effort and velocity for revolute and prismatic joints (an unlimited revolute joint is type \"continuous\")")]
    MissingLimit {
        /// Joint name.
        joint: String,
        /// `revolute` or `prismatic`.
        kind: &'static str,
    },
    /// A joint coupled to another by `<mimic>`: not modelled (it would be silently free).
    #[error("joint '{joint}' mimics joint '{mimicked}' (<mimic>): coupled joints are not supported; lock it (robot.locked_joints) or remove the coupling")]
    Mimic {
        /// Joint name.
        joint: String,
        /// The joint it follows.
        mimicked: String,
    },
    /// The file declares no `<link>`.
    #[error("the robot '{robot}' has no <link> element")]
    NoLinks {
        /// Robot name.
        robot: String,
    },
    /// Every joint is fixed or locked.
    #[error("the model has no moving joint")]
    NoActiveJoints,
    /// A term or field of the named base-parameter file is wrong.
    #[error("base-parameter file, parameter '{param}': {reason}")]
    NamedParam {
        /// Parameter name.
        param: String,
        /// What is wrong.
        reason: String,
    },
    /// The named base parameters are not a basis of the identifiable space.
    #[error("named base parameters do not span the base space: {reason}")]
    NamedParamsBasis {
        /// What is wrong.
        reason: String,
    },
}
