//! The Foxglove scene of a deployment, computed from its bus messages: the link frames
//! (`foxglove.FrameTransforms`, forward kinematics at the measured q), the robot description
//! (`foxglove.RobotDescription`, the URDF with a visual per link) and a `foxglove.SceneUpdate`
//! with the contact plane, the triangle, the desired and the actual tool path and the contact
//! force as an arrow. The same stream feeds the live viewer and the recorder's well-known
//! channels, so a recording shows what the live view showed.
//!
//! Every output carries one time, `time_ns`, given by the caller for the joint state it was
//! made from (the viewer: the simulated clock in lockstep, the wall clock in real time; the
//! recorder: the message's receive time, the file's log time), as MCAP/WebSocket log time
//! and as the `timestamp` of every transform and entity. Rates are counted on the joint
//! state's `header.stamp_ns` (simulated ns in lockstep), so a lockstep run gives the same
//! messages on every run.

use super::robot::{read_urdf, viewer_urdf, EdgePose, LinkTree};
use super::wellknown::*;
use super::ViewError;
use base64::Engine as _;
use hfpc_config::Config;
use hfpc_model::{load_urdf, FrameId, JointLock, Model};
use hfpc_record::BusRef;
use hfpc_task::{Plane, Reference, Triangle};
use nalgebra::{DVector, UnitQuaternion, Vector3};

/// How often each output is made (per second of `header.stamp_ns`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneRates {
    /// Link frames (Hz).
    pub transforms_hz: f64,
    /// Scene updates (Hz): plane, triangle, paths, force.
    pub scene_hz: f64,
    /// Tracking messages (Hz); the drawn paths take a point at these instants when the
    /// point moved [`PATH_STEP_M`] or more since the path's last one.
    pub tracking_hz: f64,
    /// Robot description repeats (Hz), so a client that joins late gets it.
    pub description_hz: f64,
}

impl Default for SceneRates {
    fn default() -> SceneRates {
        SceneRates {
            transforms_hz: 100.0,
            scene_hz: 10.0,
            tracking_hz: 100.0,
            description_hz: 1.0,
        }
    }
}

/// The well-known outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum WellKnown {
    /// `foxglove.FrameTransforms`.
    Transforms,
    /// `foxglove.SceneUpdate`.
    Scene,
    /// `foxglove.RobotDescription`.
    RobotDescription,
    /// hfpc's own `hfpc.view.Tracking.v1` (not a Foxglove schema): tool and reference
    /// positions, in-plane error, force and π̂/π, so the layout plots figures 2–7.
    Tracking,
}

impl WellKnown {
    /// All, in channel order.
    pub const ALL: [WellKnown; 4] = [
        WellKnown::Transforms,
        WellKnown::Scene,
        WellKnown::RobotDescription,
        WellKnown::Tracking,
    ];

    /// Topic under the service root.
    pub fn topic(self, root: &str) -> String {
        let leaf = match self {
            WellKnown::Transforms => "transforms",
            WellKnown::Scene => "scene",
            WellKnown::RobotDescription => "robot_description",
            WellKnown::Tracking => "tracking",
        };
        format!("{}/foxglove/{leaf}", root.trim_end_matches('/'))
    }

    /// Schema name.
    pub fn schema_name(self) -> &'static str {
        match self {
            WellKnown::Transforms => FRAME_TRANSFORMS,
            WellKnown::Scene => SCENE_UPDATE,
            WellKnown::RobotDescription => ROBOT_DESCRIPTION,
            WellKnown::Tracking => TRACKING,
        }
    }

    /// JSON Schema text.
    pub fn schema(self) -> Vec<u8> {
        let v = match self {
            WellKnown::Transforms => frame_transforms_schema(),
            WellKnown::Scene => scene_update_schema(),
            WellKnown::RobotDescription => robot_description_schema(),
            WellKnown::Tracking => tracking_schema(),
        };
        serde_json::to_vec(&v).unwrap_or_default()
    }

    /// Index in [`WellKnown::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One output message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Emitted {
    /// Which channel.
    pub kind: WellKnown,
    /// Log time (ns), also the timestamp inside.
    pub time_ns: u64,
    /// JSON.
    pub data: Vec<u8>,
}

/// Most points kept per drawn path; the oldest quarter is dropped when full.
const MAX_PATH_POINTS: usize = 4096;
/// Spacing of the drawn path's points (m): the paths grow with the distance travelled, not
/// with time, so a long run that holds still costs nothing (0.6 m lap: 300 points).
pub const PATH_STEP_M: f64 = 0.002;
/// Resolution of the drawn points (m): 0.1 mm, far below what a screen shows, keeps the
/// JSON short.
const DRAW_RESOLUTION_M: f64 = 1e-4;
/// Arrow length per newton of contact force (m/N): 10 N draws 0.1 m.
const FORCE_ARROW_M_PER_N: f64 = 0.01;
/// Side of the drawn square of the contact plane (m).
const PLANE_SIDE_M: f64 = 0.5;

/// Period of a rate in ns (0 Hz or less: never).
fn period_ns(hz: f64) -> Option<u64> {
    (hz.is_finite() && hz > 0.0).then(|| (1e9 / hz).round().max(1.0) as u64)
}

struct Gate {
    period_ns: Option<u64>,
    next_ns: Option<u64>,
}

impl Gate {
    fn new(hz: f64) -> Gate {
        Gate {
            period_ns: period_ns(hz),
            next_ns: None,
        }
    }
    /// True when `stamp_ns` reaches the next multiple of the period after the last opening.
    fn open(&mut self, stamp_ns: u64) -> bool {
        let Some(p) = self.period_ns else {
            return false;
        };
        match self.next_ns {
            Some(n) if stamp_ns < n => false,
            _ => {
                self.next_ns = Some(stamp_ns.saturating_add(p));
                true
            }
        }
    }
}

/// The scene stream of one deployment (see the module doc).
pub struct SceneStream {
    model: Model,
    tree: LinkTree,
    tool: FrameId,
    reference: Reference,
    triangle: Triangle,
    plane: Plane,
    description: Vec<u8>,
    q: DVector<f64>,
    edges: Vec<EdgePose>,
    transforms: Gate,
    scene: Gate,
    tracking: Gate,
    describe: Gate,
    desired: Vec<Vector3<f64>>,
    actual: Vec<Vector3<f64>>,
    tool_m: Option<Vector3<f64>>,
    force_n: f64,
    in_contact: bool,
    true_params: Vec<f64>,
    ratio: Vec<f64>,
    refused: u64,
}

impl std::fmt::Debug for SceneStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneStream")
            .field("model", &self.model.name)
            .field("refused", &self.refused)
            .finish_non_exhaustive()
    }
}

impl SceneStream {
    /// The scene of the deployment `cfg` (robot, locked joints, tool frame, task).
    pub fn from_config(cfg: &Config, rates: SceneRates) -> Result<SceneStream, ViewError> {
        let r = &cfg.robot;
        let urdf_path = cfg.resolve(&r.urdf);
        let locks: Vec<JointLock> = r
            .locked_joints
            .iter()
            .map(|(joint, value)| JointLock {
                joint: joint.clone(),
                value: *value,
            })
            .collect();
        let model = load_urdf(&urdf_path, &locks).map_err(|e| ViewError::Model {
            message: format!("robot.urdf {}: {e}", urdf_path.display()),
        })?;
        let tool = model
            .frame_id(&r.tool_frame)
            .map_err(|e| ViewError::Model {
                message: format!("robot.tool_frame: {e}"),
            })?;
        let robot = read_urdf(&urdf_path)?;
        let tree = LinkTree::new(&model, &robot)?;
        let urdf_text = viewer_urdf(&robot)?;
        let description = serde_json::to_vec(&RobotDescription {
            url: String::new(),
            format: "urdf".into(),
            data: base64::engine::general_purpose::STANDARD.encode(urdf_text.as_bytes()),
        })
        .unwrap_or_default();
        let reference = Reference::from_config(&cfg.task).map_err(|e| ViewError::Model {
            message: e.to_string(),
        })?;
        let (plane, _) =
            hfpc_nodes::nodes::frame_from_config(cfg).map_err(|e| ViewError::Model {
                message: e.to_string(),
            })?;
        let triangle = *reference.triangle();
        let n = model.nv();
        let true_params = {
            use hfpc_dynamics::ArmDynamics as _;
            hfpc_nodes::nodes::load_arm(cfg)
                .map_err(|e| ViewError::Model {
                    message: e.to_string(),
                })?
                .base_params()
                .to_vec()
        };
        Ok(SceneStream {
            tree,
            tool,
            reference,
            triangle,
            plane,
            description,
            q: DVector::zeros(n),
            edges: Vec::new(),
            transforms: Gate::new(rates.transforms_hz),
            scene: Gate::new(rates.scene_hz),
            tracking: Gate::new(rates.tracking_hz),
            describe: Gate::new(rates.description_hz),
            desired: Vec::new(),
            actual: Vec::new(),
            tool_m: None,
            force_n: 0.0,
            in_contact: false,
            true_params,
            ratio: Vec::new(),
            refused: 0,
            model,
        })
    }

    /// Joint states that were not used (joint count differs from the model, or a q is not
    /// finite).
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// The viewer URDF's link names and the root frame, as the transforms name them.
    pub fn root_frame(&self) -> &str {
        &self.tree.root
    }

    /// Feed one bus message seen at `time_ns`; append what it produces to `out`.
    pub fn on_message(&mut self, msg: BusRef<'_>, time_ns: u64, out: &mut Vec<Emitted>) {
        match msg {
            BusRef::ForceSensor(f) if f.normal_force_n.is_finite() => {
                self.force_n = f.normal_force_n;
                self.in_contact = f.in_contact == 1;
            }
            BusRef::JointState(js) => self.on_joint_state(js, time_ns, out),
            BusRef::ParameterEstimate(pe) => {
                let p = &pe.pi_hat[..(pe.n_params as usize).min(pe.pi_hat.len())];
                if p.len() == self.true_params.len() && p.iter().all(|v| v.is_finite()) {
                    self.ratio.clear();
                    self.ratio
                        .extend(p.iter().zip(&self.true_params).map(|(e, t)| {
                            if *t != 0.0 {
                                e / t
                            } else {
                                *e
                            }
                        }));
                }
            }
            _ => {}
        }
    }

    fn on_joint_state(&mut self, js: &hfpc_bus::JointState, time_ns: u64, out: &mut Vec<Emitted>) {
        let n = self.model.nv();
        let q = &js.q[..(js.n_joints as usize).min(js.q.len())];
        if q.len() != n || !q.iter().all(|v| v.is_finite()) {
            self.refused += 1;
            return;
        }
        let stamp = js.header.stamp_ns;
        let want_tf = self.transforms.open(stamp);
        let want_path = self.tracking.open(stamp);
        let want_scene = self.scene.open(stamp);
        if !(want_tf || want_path || want_scene) {
            if self.describe.open(stamp) {
                self.emit_description(time_ns, out);
            }
            return;
        }
        self.q.copy_from_slice(q);
        let tool = self
            .tree
            .poses(&self.model, &self.q, self.tool, &mut self.edges);
        self.tool_m = Some(tool.trans);
        let t = Time::from_ns(time_ns);
        if want_tf {
            let transforms = self
                .tree
                .edges
                .iter()
                .zip(&self.edges)
                .map(|(e, p)| FrameTransform {
                    timestamp: t,
                    parent_frame_id: e.parent.clone(),
                    child_frame_id: e.child.clone(),
                    translation: p.trans.into(),
                    rotation: Quaternion::from_matrix(&p.rot),
                })
                .collect();
            out.push(Emitted {
                kind: WellKnown::Transforms,
                time_ns,
                data: serde_json::to_vec(&FrameTransforms { transforms }).unwrap_or_default(),
            });
        }
        if want_path {
            let r = self.reference.sample(js.header.sim_time_s);
            let f = &self.triangle.frame;
            let desired = f.to_world(&r.position_m);
            push_bounded(&mut self.desired, desired);
            push_bounded(&mut self.actual, tool.trans);
            let tool_p = f.in_plane(&tool.trans);
            let e = tool_p - r.position_m;
            let tracking = Tracking {
                timestamp: t,
                sim_time_s: js.header.sim_time_s,
                tool_position_m: tool.trans.into(),
                desired_position_m: desired.into(),
                tool_in_plane_m: InPlane::from(tool_p),
                desired_in_plane_m: InPlane::from(r.position_m),
                error_in_plane_m: InPlane::from(e),
                error_norm_m: e.norm(),
                normal_force_n: self.force_n,
                estimate_ratio: self.ratio.clone(),
            };
            out.push(Emitted {
                kind: WellKnown::Tracking,
                time_ns,
                data: serde_json::to_vec(&tracking).unwrap_or_default(),
            });
        }
        if want_scene {
            out.push(Emitted {
                kind: WellKnown::Scene,
                time_ns,
                data: serde_json::to_vec(&self.scene_update(t)).unwrap_or_default(),
            });
        }
        if self.describe.open(stamp) {
            self.emit_description(time_ns, out);
        }
    }

    fn emit_description(&self, time_ns: u64, out: &mut Vec<Emitted>) {
        out.push(Emitted {
            kind: WellKnown::RobotDescription,
            time_ns,
            data: self.description.clone(),
        });
    }

    fn scene_update(&self, t: Time) -> SceneUpdate {
        let root = self.tree.root.as_str();
        let line = |kind, thickness, points: &[Vector3<f64>], color| LinePrimitive {
            kind,
            pose: Pose::IDENTITY,
            thickness,
            scale_invariant: false,
            points: points.iter().map(rounded).collect(),
            color,
            colors: Vec::new(),
            indices: Vec::new(),
        };
        let f = &self.triangle.frame;
        let (t1, t2) = (f.t1(), f.t2());
        let h = PLANE_SIDE_M / 2.0;
        let c = |a: f64, b: f64| -> Vector3<f64> { f.origin + t1 * a + t2 * b };
        let corners = [c(-h, -h), c(h, -h), c(h, h), c(-h, -h), c(h, h), c(-h, h)];
        let mut plane = SceneEntity::new("plane", root, t);
        plane.triangles.push(TriangleListPrimitive {
            pose: Pose::IDENTITY,
            points: corners.iter().map(|p| (*p).into()).collect(),
            color: Color {
                r: 0.35,
                g: 0.6,
                b: 0.95,
                a: 0.35,
            },
            colors: Vec::new(),
            indices: Vec::new(),
        });
        let mut triangle = SceneEntity::new("triangle", root, t);
        triangle.lines.push(line(
            LINE_LOOP,
            0.003,
            &self.triangle.vertices_world_m,
            Color {
                r: 0.1,
                g: 0.1,
                b: 0.1,
                a: 1.0,
            },
        ));
        let mut desired = SceneEntity::new("desired_path", root, t);
        desired.lines.push(line(
            LINE_STRIP,
            0.004,
            &self.desired,
            Color {
                r: 0.1,
                g: 0.7,
                b: 0.2,
                a: 1.0,
            },
        ));
        let mut actual = SceneEntity::new("actual_path", root, t);
        actual.lines.push(line(
            LINE_STRIP,
            0.004,
            &self.actual,
            Color {
                r: 0.9,
                g: 0.15,
                b: 0.1,
                a: 1.0,
            },
        ));
        let mut force = SceneEntity::new("contact_force", root, t);
        if let (Some(tool), true) = (self.tool_m, self.force_n > 0.0) {
            // The plane pushes the tool along its normal, which points to the robot side
            // (spec §4): the reaction λ·n on the tool.
            let n = self.plane.normal;
            let dir = UnitQuaternion::rotation_between(&Vector3::x(), &n)
                .unwrap_or_else(UnitQuaternion::identity);
            let len = self.force_n * FORCE_ARROW_M_PER_N;
            force.arrows.push(ArrowPrimitive {
                pose: Pose {
                    position: tool.into(),
                    orientation: Quaternion {
                        x: dir.i,
                        y: dir.j,
                        z: dir.k,
                        w: dir.w,
                    },
                },
                shaft_length: len * 0.8,
                shaft_diameter: 0.008,
                head_length: len * 0.2,
                head_diameter: 0.02,
                color: if self.in_contact {
                    Color {
                        r: 1.0,
                        g: 0.8,
                        b: 0.0,
                        a: 1.0,
                    }
                } else {
                    Color {
                        r: 0.6,
                        g: 0.6,
                        b: 0.6,
                        a: 1.0,
                    }
                },
            });
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities: vec![plane, triangle, desired, actual, force],
        }
    }
}

fn rounded(p: &Vector3<f64>) -> super::wellknown::Vector3 {
    let r = |v: f64| (v / DRAW_RESOLUTION_M).round() * DRAW_RESOLUTION_M;
    super::wellknown::Vector3 {
        x: r(p.x),
        y: r(p.y),
        z: r(p.z),
    }
}

fn push_bounded(v: &mut Vec<Vector3<f64>>, p: Vector3<f64>) {
    if v.last().is_some_and(|l| (l - p).norm() < PATH_STEP_M) {
        return;
    }
    if v.len() >= MAX_PATH_POINTS {
        v.drain(..MAX_PATH_POINTS / 4);
    }
    v.push(p);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gates_open_once_per_period_of_the_stamp() {
        let mut g = Gate::new(100.0);
        let opened: Vec<u64> = (0..50)
            .map(|k| k * 1_000_000)
            .filter(|&s| g.open(s))
            .collect();
        assert_eq!(
            opened,
            vec![0, 10_000_000, 20_000_000, 30_000_000, 40_000_000]
        );
        assert!(!Gate::new(0.0).open(0));
    }

    #[test]
    fn topics_sit_under_the_root() {
        assert_eq!(
            WellKnown::Transforms.topic("hfpc/x/"),
            "hfpc/x/foxglove/transforms"
        );
        for k in WellKnown::ALL {
            assert_eq!(WellKnown::ALL[k.index()], k);
        }
    }
}
