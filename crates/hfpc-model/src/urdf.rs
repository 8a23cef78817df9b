//! URDF → [`Model`] (spec §1): serial chains of revolute, continuous, prismatic and fixed
//! joints; locked joints become fixed; fixed children are merged into their parent body (links
//! welded to the world load nothing), as Pinocchio reads the file: point masses and massless
//! links with a rotational inertia load; a revolute/prismatic joint without `<limit>`, a
//! `<mimic>` joint and a file without links are refused, naming the element.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::spatial::{axis_angle, rpy_to_matrix, Inertia, Se3};
use super::{Frame, FrameKind, Joint, JointKind, JointLock, LinkInfo, Model, ModelError, GRAVITY};

/// Loads a URDF file and locks the given joints.
pub fn load_urdf(path: impl AsRef<Path>, locks: &[JointLock]) -> Result<Model, ModelError> {
    let path = path.as_ref();
    if !path.is_file() {
        return Err(ModelError::FileNotFound {
            path: path.to_path_buf(),
        });
    }
    let robot = urdf_rs::read_file(path).map_err(|e| ModelError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    build(&robot, locks)
}

/// Loads a URDF document from a string and locks the given joints.
pub fn load_urdf_str(text: &str, locks: &[JointLock]) -> Result<Model, ModelError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse {
        path: "<string>".into(),
        message: e.to_string(),
    })?;
    build(&robot, locks)
}

fn finite(element: impl FnOnce() -> String, values: &[f64]) -> Result<(), ModelError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(ModelError::NonFinite {
            element: element(),
            value,
        }),
        None => Ok(()),
    }
}

/// A joint after lock processing.
struct Pending {
    name: String,
    urdf_type: &'static str,
    kind: Option<JointKind>,
    axis: Vector3<f64>,
    origin: Se3,
    parent: String,
    child: String,
    lower: f64,
    upper: f64,
    velocity: f64,
    effort: f64,
}

fn joint_motion(kind: JointKind, axis: &Vector3<f64>, q: f64) -> Se3 {
    match kind {
        JointKind::Revolute => Se3::new(axis_angle(axis, q), Vector3::zeros()),
        JointKind::Prismatic => Se3::new(Matrix3::identity(), axis * q),
    }
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
    let name = &link.name;
    let ine = &link.inertial;
    let i = &ine.inertia;
    finite(
        || format!("link '{name}' <inertial>"),
        &[
            ine.mass.value,
            i.ixx,
            i.ixy,
            i.ixz,
            i.iyy,
            i.iyz,
            i.izz,
            ine.origin.xyz[0],
            ine.origin.xyz[1],
            ine.origin.xyz[2],
            ine.origin.rpy[0],
            ine.origin.rpy[1],
            ine.origin.rpy[2],
        ],
    )?;
    let mass = ine.mass.value;
    let i_local = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    if mass < 0.0 {
        return Err(ModelError::InvalidMass {
            link: name.clone(),
            mass,
            reason: "mass is negative",
        });
    }
    if mass == 0.0 && i_local.iter().all(|&v| v == 0.0) {
        return Ok(Inertia::ZERO);
    }
    // Pinocchio reads any inertia: a point mass (I = 0, sensor and tool links), a massless link
    // carrying a rotational inertia (robot bases, welded to the world, whose inertia then
    // loads nothing). Refused: a tensor with a negative principal moment, or one that violates
    // the triangle inequality (no physical body has it).
    let eig = SymmetricEigen::new(i_local);
    let mut m = [eig.eigenvalues[0], eig.eigenvalues[1], eig.eigenvalues[2]];
    m.sort_by(|a, b| a.total_cmp(b));
    let scale = m[2].abs().max(f64::MIN_POSITIVE);
    if m[0] < -1e-12 * scale {
        return Err(ModelError::InertiaNotPositiveDefinite {
            link: name.clone(),
            moments: m,
        });
    }
    if m[0] + m[1] < m[2] * (1.0 - 1e-12) {
        return Err(ModelError::TriangleInequality {
            link: name.clone(),
            moments: m,
        });
    }
    let r = rpy_to_matrix(ine.origin.rpy[0], ine.origin.rpy[1], ine.origin.rpy[2]);
    let com = Vector3::new(ine.origin.xyz[0], ine.origin.xyz[1], ine.origin.xyz[2]);
    Ok(Inertia::from_com(mass, com, r * i_local * r.transpose()))
}

fn pending_joint(j: &urdf_rs::Joint, locks: &[JointLock]) -> Result<Pending, ModelError> {
    use urdf_rs::JointType as T;
    let name = j.name.clone();
    let (urdf_type, kind) = match j.joint_type {
        T::Revolute => ("revolute", Some(JointKind::Revolute)),
        T::Continuous => ("continuous", Some(JointKind::Revolute)),
        T::Prismatic => ("prismatic", Some(JointKind::Prismatic)),
        T::Fixed => ("fixed", None),
        ref other => {
            return Err(ModelError::UnsupportedJointType {
                joint: name,
                kind: format!("{other:?}").to_lowercase(),
            })
        }
    };
    let o = &j.origin;
    finite(
        || format!("joint '{name}' <origin>"),
        &[o.xyz[0], o.xyz[1], o.xyz[2], o.rpy[0], o.rpy[1], o.rpy[2]],
    )?;
    if let Some(m) = &j.mimic {
        return Err(ModelError::Mimic {
            joint: name,
            mimicked: m.joint.clone(),
        });
    }
    // urdf-rs fills an absent <limit> with its default (all zero); a present one has a velocity
    // and effort (required attributes), so the default stands for "no <limit>".
    if matches!(urdf_type, "revolute" | "prismatic") && j.limit == urdf_rs::JointLimit::default() {
        return Err(ModelError::MissingLimit {
            joint: name,
            kind: urdf_type,
        });
    }
    let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
    finite(|| format!("joint '{name}' <axis>"), axis.as_slice())?;
    let (mut lower, mut upper) = (j.limit.lower, j.limit.upper);
    for (attr, v) in [
        ("lower", lower),
        ("upper", upper),
        ("velocity", j.limit.velocity),
        ("effort", j.limit.effort),
    ] {
        if v.is_nan() {
            return Err(ModelError::NonFinite {
                element: format!("joint '{name}' <limit {attr}>"),
                value: v,
            });
        }
    }
    if urdf_type == "continuous" {
        lower = f64::NEG_INFINITY;
        upper = f64::INFINITY;
    }
    let mut origin = Se3::from_xyz_rpy(o.xyz.0, o.rpy.0);
    let mut kind_out = kind;
    let unit_axis = if let Some(k) = kind {
        let norm = axis.norm();
        if norm == 0.0 {
            return Err(ModelError::ZeroAxis { joint: name });
        }
        let a = axis / norm;
        let mut matching = locks.iter().filter(|l| l.joint == name);
        if let Some(lock) = matching.next() {
            if matching.next().is_some() {
                return Err(ModelError::DuplicateLock { joint: name });
            }
            if lock.value < lower || lock.value > upper {
                return Err(ModelError::LockOutsideLimits {
                    joint: name,
                    value: lock.value,
                    lower,
                    upper,
                });
            }
            origin = origin.compose(&joint_motion(k, &a, lock.value));
            kind_out = None;
        }
        a
    } else {
        if locks.iter().any(|l| l.joint == name) {
            return Err(ModelError::NotLockable {
                joint: name,
                kind: urdf_type.to_string(),
            });
        }
        axis
    };
    Ok(Pending {
        name,
        urdf_type,
        kind: kind_out,
        axis: unit_axis,
        origin,
        parent: j.parent.link.clone(),
        child: j.child.link.clone(),
        lower,
        upper,
        velocity: j.limit.velocity,
        effort: j.limit.effort,
    })
}

fn build(robot: &urdf_rs::Robot, locks: &[JointLock]) -> Result<Model, ModelError> {
    if robot.links.is_empty() {
        return Err(ModelError::NoLinks {
            robot: robot.name.clone(),
        });
    }
    // Names: unique links and joints, locks refer to existing joints.
    let mut link_idx: HashMap<&str, usize> = HashMap::new();
    for (i, l) in robot.links.iter().enumerate() {
        if link_idx.insert(l.name.as_str(), i).is_some() {
            return Err(ModelError::DuplicateName {
                kind: "link",
                name: l.name.clone(),
            });
        }
    }
    let mut seen_joint: HashMap<&str, ()> = HashMap::new();
    for j in &robot.joints {
        if seen_joint.insert(j.name.as_str(), ()).is_some() {
            return Err(ModelError::DuplicateName {
                kind: "joint",
                name: j.name.clone(),
            });
        }
        for l in [&j.parent.link, &j.child.link] {
            if !link_idx.contains_key(l.as_str()) {
                return Err(ModelError::UnknownLink {
                    joint: j.name.clone(),
                    link: l.clone(),
                });
            }
        }
    }
    for l in locks {
        if !seen_joint.contains_key(l.joint.as_str()) {
            return Err(ModelError::UnknownJoint {
                name: l.joint.clone(),
            });
        }
    }
    let inertias_by_link: Vec<Inertia> = robot
        .links
        .iter()
        .map(link_inertia)
        .collect::<Result<_, _>>()?;
    let pending: Vec<Pending> = robot
        .joints
        .iter()
        .map(|j| pending_joint(j, locks))
        .collect::<Result<_, _>>()?;

    // Tree structure: every link has at most one parent joint, exactly one root.
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (ji, p) in pending.iter().enumerate() {
        let c = link_idx[p.child.as_str()];
        if let Some(other) = parent_joint[c] {
            return Err(ModelError::NotATree {
                reason: format!(
                    "link '{}' is the child of both '{}' and '{}'",
                    p.child, pending[other].name, p.name
                ),
            });
        }
        parent_joint[c] = Some(ji);
        children[link_idx[p.parent.as_str()]].push(ji);
    }
    let roots: Vec<usize> = (0..robot.links.len())
        .filter(|&i| parent_joint[i].is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(ModelError::NotATree {
                reason: "no root link (the joints form a cycle)".into(),
            })
        }
        many => {
            return Err(ModelError::NotATree {
                reason: format!(
                    "several root links: {}",
                    many.iter()
                        .map(|&i| robot.links[i].name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
        }
    };

    // Depth-first traversal from the root, creating a body per moving joint.
    let mut place: Vec<Option<(Option<usize>, Se3)>> = vec![None; robot.links.len()];
    place[root] = Some((None, Se3::IDENTITY));
    let mut joints: Vec<Joint> = Vec::new();
    let mut fixed_joints = Vec::new();
    let mut body_child: Vec<Option<usize>> = Vec::new(); // per body: its child joint
    let mut base_child: Option<usize> = None;
    let mut body_first_link: Vec<String> = Vec::new();
    let mut stack = vec![root];
    while let Some(li) = stack.pop() {
        let Some((body, placement)) = place[li] else {
            continue;
        };
        let first_pushed = stack.len();
        for &ji in children[li].iter() {
            let p = &pending[ji];
            let ci = link_idx[p.child.as_str()];
            let pl = placement.compose(&p.origin);
            match p.kind {
                None => {
                    if p.urdf_type == "fixed" {
                        fixed_joints.push(p.name.clone());
                    }
                    place[ci] = Some((body, pl));
                }
                Some(kind) => {
                    let slot = match body {
                        Some(b) => &mut body_child[b],
                        None => &mut base_child,
                    };
                    if let Some(first) = *slot {
                        return Err(ModelError::BranchingTree {
                            link: p.parent.clone(),
                            body: body
                                .map(|b| body_first_link[b].clone())
                                .unwrap_or_else(|| robot.links[root].name.clone()),
                            first: pending[first].name.clone(),
                            second: p.name.clone(),
                        });
                    }
                    *slot = Some(ji);
                    let idx = joints.len();
                    joints.push(Joint {
                        name: p.name.clone(),
                        urdf_type: p.urdf_type,
                        kind,
                        axis: p.axis,
                        aligned_axis: super::aligned_axis(&p.axis),
                        placement: pl,
                        parent: body,
                        child_link: p.child.clone(),
                        lower: p.lower,
                        upper: p.upper,
                        velocity_limit: p.velocity,
                        effort_limit: p.effort,
                    });
                    body_child.push(None);
                    body_first_link.push(p.child.clone());
                    place[ci] = Some((Some(idx), Se3::IDENTITY));
                }
            }
            stack.push(ci);
        }
        // Visit children in URDF order.
        stack[first_pushed..].reverse();
    }
    if let Some(i) = place.iter().position(|p| p.is_none()) {
        return Err(ModelError::NotATree {
            reason: format!(
                "link '{}' is not reachable from the root",
                robot.links[i].name
            ),
        });
    }
    if joints.is_empty() {
        return Err(ModelError::NoActiveJoints);
    }
    // Locked joints, in URDF order.
    let locked: Vec<JointLock> = robot
        .joints
        .iter()
        .filter_map(|j| locks.iter().find(|l| l.joint == j.name).cloned())
        .collect();
    // Merge link inertias into their bodies; build link infos and frames.
    let mut inertias = vec![Inertia::ZERO; joints.len()];
    let mut links = Vec::with_capacity(robot.links.len());
    let mut frames = Vec::with_capacity(robot.links.len() + robot.joints.len());
    for (li, l) in robot.links.iter().enumerate() {
        let Some((body, pl)) = place[li] else {
            continue;
        };
        if let Some(b) = body {
            inertias[b] += pl.act_inertia(&inertias_by_link[li]);
        }
        links.push(LinkInfo {
            name: l.name.clone(),
            body,
            placement: pl,
            inertia: inertias_by_link[li],
            parent_joint: parent_joint[li].map(|j| pending[j].name.clone()),
        });
        frames.push(Frame {
            name: l.name.clone(),
            kind: FrameKind::Link,
            body,
            placement: pl,
        });
    }
    for p in &pending {
        let ci = link_idx[p.child.as_str()];
        if let Some((body, pl)) = place[ci] {
            frames.push(Frame {
                name: p.name.clone(),
                kind: FrameKind::Joint,
                body,
                placement: pl,
            });
        }
    }
    Ok(Model {
        name: robot.name.clone(),
        root_link: robot.links[root].name.clone(),
        joints,
        inertias,
        links,
        frames,
        fixed_joints,
        locked,
        gravity: GRAVITY,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper4dof(locks: &[JointLock]) -> Model {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/robots/paper4dof.urdf"
        );
        load_urdf(path, locks).unwrap()
    }

    #[test]
    fn loads_paper4dof() {
        let m = paper4dof(&[]);
        assert_eq!(m.nv(), 4);
        assert_eq!(m.root_link, "world");
        assert_eq!(m.joints[0].kind, JointKind::Prismatic);
        assert!((m.moving_mass() - 16.566).abs() < 1e-12);
        assert!(m.frame_id("tool_tip").is_ok());
    }

    #[test]
    fn lock_merges_link4_into_link3() {
        let m = paper4dof(&["joint4=0".parse().unwrap()]);
        assert_eq!(m.nv(), 3);
        let i3 = m.inertias[2];
        assert!((i3.mass - (9.165 + 1.151)).abs() < 1e-12);
        // m3 y3 + m4 (l3 + z4) along link3's y axis (spec §3, π2).
        let pi2 = 9.165 * 0.2301 + 1.151 * (0.1769 + 0.05);
        assert!((i3.h.y - pi2).abs() < 1e-12);
        let tool = &m.frames[m.frame_id("tool_tip").unwrap()];
        assert_eq!(tool.body, Some(2));
        assert!((tool.placement.trans - Vector3::new(0.0, 0.2769, 0.0)).norm() < 1e-15);
    }
}
