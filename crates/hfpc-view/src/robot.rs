//! The arm as the 3-D panel draws it: the URDF's link tree (one transform per URDF joint,
//! parent link → child link, from forward kinematics at the measured q) and a copy of the URDF
//! with a visual per link (hfpc's robot files carry inertias only): a cylinder from each link
//! origin to each child joint origin and a sphere at the joint, so the URDF layer of
//! Foxglove's 3-D panel draws the arm on the published frames.

use super::ViewError;
use hfpc_dynamics::{forward_kinematics, frame_placement, Data};
use hfpc_model::{FrameId, Model, Se3};
use nalgebra::{DVector, Vector3};
use std::path::Path;

/// One edge of the link tree.
#[derive(Debug, Clone)]
pub struct LinkEdge {
    /// Parent link (URDF).
    pub parent: String,
    /// Child link (URDF).
    pub child: String,
    parent_frame: FrameId,
    child_frame: FrameId,
}

/// The link tree of a model and its forward kinematics workspace.
#[derive(Debug, Clone)]
pub struct LinkTree {
    /// The URDF root link (the world frame of the scene).
    pub root: String,
    /// Edges in URDF joint order.
    pub edges: Vec<LinkEdge>,
    data: Data,
}

/// A placement of one edge: child link in parent link.
pub type EdgePose = Se3;

impl LinkTree {
    /// The tree of `urdf` (as read by hfpc-model for `model`: the same links).
    pub fn new(model: &Model, urdf: &urdf_rs::Robot) -> Result<LinkTree, ViewError> {
        let mut edges = Vec::new();
        for j in &urdf.joints {
            let frame = |name: &str| {
                model.frame_id(name).map_err(|e| ViewError::Model {
                    message: format!("URDF joint `{}`: {e}", j.name),
                })
            };
            edges.push(LinkEdge {
                parent_frame: frame(&j.parent.link)?,
                child_frame: frame(&j.child.link)?,
                parent: j.parent.link.clone(),
                child: j.child.link.clone(),
            });
        }
        Ok(LinkTree {
            root: model.root_link.clone(),
            edges,
            data: Data::new(model),
        })
    }

    /// Forward kinematics at `q`: each edge's child-in-parent placement into `out`
    /// (cleared first), and the world placement of `frame`.
    pub fn poses(
        &mut self,
        model: &Model,
        q: &DVector<f64>,
        frame: FrameId,
        out: &mut Vec<EdgePose>,
    ) -> Se3 {
        forward_kinematics(model, &mut self.data, q);
        out.clear();
        for e in &self.edges {
            let p = frame_placement(model, &self.data, e.parent_frame);
            let c = frame_placement(model, &self.data, e.child_frame);
            out.push(p.inverse().compose(&c));
        }
        frame_placement(model, &self.data, frame)
    }
}

/// Read a URDF file with urdf-rs (the structure the viewer copy is made from).
pub fn read_urdf(path: &Path) -> Result<urdf_rs::Robot, ViewError> {
    let text = std::fs::read_to_string(path).map_err(|e| ViewError::Model {
        message: format!("{}: {e}", path.display()),
    })?;
    urdf_rs::read_from_string(&text).map_err(|e| ViewError::Model {
        message: format!("{}: {e}", path.display()),
    })
}

/// Link radius of the drawn arm (m).
const LINK_RADIUS_M: f64 = 0.02;
/// Joint sphere radius (m).
const JOINT_RADIUS_M: f64 = 0.03;

/// The URDF text with a visual per link: a cylinder from the link origin to each child
/// joint's origin (skipped when shorter than 1 mm) and a sphere at the link origin.
pub fn viewer_urdf(robot: &urdf_rs::Robot) -> Result<String, ViewError> {
    let mut r = robot.clone();
    let grey = urdf_rs::Material {
        name: "hfpc_link".into(),
        color: Some(urdf_rs::Color {
            rgba: urdf_rs::Vec4([0.55, 0.6, 0.7, 1.0]),
        }),
        texture: None,
    };
    let orange = urdf_rs::Material {
        name: "hfpc_joint".into(),
        color: Some(urdf_rs::Color {
            rgba: urdf_rs::Vec4([1.0, 0.55, 0.1, 1.0]),
        }),
        texture: None,
    };
    for link in &mut r.links {
        let mut visuals = Vec::new();
        let has_parent = robot.joints.iter().any(|j| j.child.link == link.name);
        if has_parent {
            visuals.push(urdf_rs::Visual {
                name: Some(format!("{}_joint", link.name)),
                origin: urdf_rs::Pose::default(),
                geometry: urdf_rs::Geometry::Sphere {
                    radius: JOINT_RADIUS_M,
                },
                material: Some(orange.clone()),
            });
        }
        for j in robot.joints.iter().filter(|j| j.parent.link == link.name) {
            let v = Vector3::from(j.origin.xyz.0);
            let len = v.norm();
            if len < 1e-3 {
                continue;
            }
            // Rotate the cylinder's z axis onto v: yaw about z, then pitch about y
            // (URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)).
            let pitch = (v.x * v.x + v.y * v.y).sqrt().atan2(v.z);
            let yaw = v.y.atan2(v.x);
            let mid = v / 2.0;
            visuals.push(urdf_rs::Visual {
                name: Some(format!("{}_to_{}", link.name, j.child.link)),
                origin: urdf_rs::Pose {
                    xyz: urdf_rs::Vec3([mid.x, mid.y, mid.z]),
                    rpy: urdf_rs::Vec3([0.0, pitch, yaw]),
                },
                geometry: urdf_rs::Geometry::Cylinder {
                    radius: LINK_RADIUS_M,
                    length: len,
                },
                material: Some(grey.clone()),
            });
        }
        link.visual = visuals;
    }
    urdf_rs::write_to_string(&r).map_err(|e| ViewError::Model {
        message: format!("writing the viewer URDF: {e}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use hfpc_model::spatial::rpy_to_matrix;

    const URDF: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/paper4dof.urdf"
    );

    #[test]
    fn each_link_cylinder_ends_at_its_child_joint() {
        let robot = read_urdf(Path::new(URDF)).unwrap();
        let text = viewer_urdf(&robot).unwrap();
        let drawn = urdf_rs::read_from_string(&text).unwrap();
        let mut cylinders = 0;
        for j in &robot.joints {
            let v = Vector3::from(j.origin.xyz.0);
            if v.norm() < 1e-3 {
                continue;
            }
            let link = drawn
                .links
                .iter()
                .find(|l| l.name == j.parent.link)
                .unwrap();
            let vis = link
                .visual
                .iter()
                .find(|x| {
                    x.name.as_deref() == Some(&format!("{}_to_{}", j.parent.link, j.child.link))
                })
                .unwrap();
            let urdf_rs::Geometry::Cylinder { length, .. } = vis.geometry else {
                panic!("{}: not a cylinder", j.name);
            };
            let [r, p, y] = vis.origin.rpy.0;
            let axis = rpy_to_matrix(r, p, y) * Vector3::z();
            let end = Vector3::from(vis.origin.xyz.0) + axis * (length / 2.0);
            assert!((end - v).norm() < 1e-12, "{}: {end} vs {v}", j.name);
            cylinders += 1;
        }
        assert_eq!(cylinders, 5);
    }
}
