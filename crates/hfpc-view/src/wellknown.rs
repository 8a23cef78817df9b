//! Foxglove's well-known schemas that the viewer writes, in their JSON encoding
//! (`jsonschema` schema, `json` messages: Foxglove reads every well-known type this way),
//! with the subset of their JSON Schemas that hfpc fills. Field names and meanings are
//! Foxglove's (`foxglove.FrameTransforms`, `foxglove.SceneUpdate`, `foxglove.RobotDescription`).

use serde::Serialize;
use serde_json::{json, Value};

/// Schema name of the link frames.
pub const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
/// Schema name of the task geometry, paths and force arrow.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of the robot description (URDF).
pub const ROBOT_DESCRIPTION: &str = "foxglove.RobotDescription";
/// Schema name of hfpc's tracking channel (tool vs reference, for the layout's plots).
pub const TRACKING: &str = "hfpc.view.Tracking.v1";

/// A time: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds, 0 ≤ nsec < 10⁹.
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds.
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A vector or point (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// z (m).
    pub z: f64,
}

impl From<nalgebra::Vector3<f64>> for Vector3 {
    fn from(v: nalgebra::Vector3<f64>) -> Vector3 {
        Vector3 {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

/// A unit quaternion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// Identity rotation.
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// From a rotation matrix.
    pub fn from_matrix(r: &nalgebra::Matrix3<f64>) -> Quaternion {
        let rot = nalgebra::Rotation3::from_matrix_unchecked(*r);
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&rot);
        Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
}

/// Position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position (m).
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Pose = Pose {
        position: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        orientation: Quaternion::IDENTITY,
    };
}

/// RGBA colour, components in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// The pose of `child_frame_id` in `parent_frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation of the child origin in the parent frame (m).
    pub translation: Vector3,
    /// Rotation child → parent.
    pub rotation: Quaternion,
}

/// Several transforms of one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameTransforms {
    /// The transforms.
    pub transforms: Vec<FrameTransform>,
}

/// Line primitive kinds (`foxglove.LineType`).
pub const LINE_STRIP: u32 = 0;
/// Closed line.
pub const LINE_LOOP: u32 = 1;

/// A polyline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinePrimitive {
    /// [`LINE_STRIP`], [`LINE_LOOP`] (2 = line list).
    #[serde(rename = "type")]
    pub kind: u32,
    /// Pose of the points' frame in the entity frame.
    pub pose: Pose,
    /// Line width (m, or pixels when `scale_invariant`).
    pub thickness: f64,
    /// Thickness in pixels.
    pub scale_invariant: bool,
    /// Points (m).
    pub points: Vec<Vector3>,
    /// Colour of every point.
    pub color: Color,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Point indices (empty: in order).
    pub indices: Vec<u32>,
}

/// Filled triangles (every three points one triangle).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TriangleListPrimitive {
    /// Pose of the points' frame in the entity frame.
    pub pose: Pose,
    /// Vertices (m).
    pub points: Vec<Vector3>,
    /// Colour.
    pub color: Color,
    /// Per-vertex colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Indices (empty: in order).
    pub indices: Vec<u32>,
}

/// An arrow along its pose's +x axis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArrowPrimitive {
    /// Tail position and orientation (+x = direction).
    pub pose: Pose,
    /// Shaft length (m).
    pub shaft_length: f64,
    /// Shaft diameter (m).
    pub shaft_diameter: f64,
    /// Head length (m).
    pub head_length: f64,
    /// Head diameter (m).
    pub head_diameter: f64,
    /// Colour.
    pub color: Color,
}

/// A scene entity: primitives in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// Frame of the primitives.
    pub frame_id: String,
    /// Identifier (an entity replaces the previous one of the same id).
    pub id: String,
    /// Lifetime (0: until replaced).
    pub lifetime: Time,
    /// Follow `frame_id` when it moves.
    pub frame_locked: bool,
    /// Key/value pairs (none).
    pub metadata: Vec<Value>,
    /// Arrows.
    pub arrows: Vec<ArrowPrimitive>,
    /// Cubes (none).
    pub cubes: Vec<Value>,
    /// Spheres (none).
    pub spheres: Vec<Value>,
    /// Cylinders (none).
    pub cylinders: Vec<Value>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Triangles.
    pub triangles: Vec<TriangleListPrimitive>,
    /// Texts (none).
    pub texts: Vec<Value>,
    /// Models (none).
    pub models: Vec<Value>,
}

impl SceneEntity {
    /// An empty entity.
    pub fn new(id: &str, frame_id: &str, timestamp: Time) -> SceneEntity {
        SceneEntity {
            timestamp,
            frame_id: frame_id.to_string(),
            id: id.to_string(),
            lifetime: Time { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// Entities to show (deletions: none).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneUpdate {
    /// Deletions (none).
    pub deletions: Vec<Value>,
    /// Entities.
    pub entities: Vec<SceneEntity>,
}

/// A robot description: URDF text, embedded (base64).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RobotDescription {
    /// URL of the description ("" when embedded).
    pub url: String,
    /// `urdf`.
    pub format: String,
    /// The URDF text, base64.
    pub data: String,
}

/// A point in the compliance frame's plane coordinates (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InPlane {
    /// Along t1 (m).
    pub t1: f64,
    /// Along t2 (m).
    pub t2: f64,
}

impl From<nalgebra::Vector2<f64>> for InPlane {
    fn from(v: nalgebra::Vector2<f64>) -> InPlane {
        InPlane { t1: v.x, t2: v.y }
    }
}

/// The tool against its reference at one joint state (spec §9 quantities).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tracking {
    /// Time (as the log time).
    pub timestamp: Time,
    /// Experiment time of the joint state (s).
    pub sim_time_s: f64,
    /// Tool point, forward kinematics at the measured q (m, world).
    pub tool_position_m: Vector3,
    /// Reference point x_d(t) on the plane (m, world).
    pub desired_position_m: Vector3,
    /// Tool point in the plane coordinates about the centroid C0 (m).
    pub tool_in_plane_m: InPlane,
    /// Reference in the plane coordinates (m).
    pub desired_in_plane_m: InPlane,
    /// In-plane error x_p − x_pd (m).
    pub error_in_plane_m: InPlane,
    /// |x_p − x_pd| (m).
    pub error_norm_m: f64,
    /// Latest measured normal force λ (N, > 0 pressing).
    pub normal_force_n: f64,
    /// Latest estimate over the model's true base parameters, π̂/π (empty before the first).
    pub estimate_ratio: Vec<f64>,
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn object(title: &str, description: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
    })
}

fn vector3(description: &str) -> Value {
    object(
        "foxglove.Vector3",
        description,
        json!({"x": number("x (m)"), "y": number("y (m)"), "z": number("z (m)")}),
    )
}

fn quaternion(description: &str) -> Value {
    object(
        "foxglove.Quaternion",
        description,
        json!({"x": number("x"), "y": number("y"), "z": number("z"), "w": number("w")}),
    )
}

fn pose(description: &str) -> Value {
    object(
        "foxglove.Pose",
        description,
        json!({"position": vector3("position (m)"), "orientation": quaternion("orientation")}),
    )
}

fn color(description: &str) -> Value {
    object(
        "foxglove.Color",
        description,
        json!({"r": number("red, 0–1"), "g": number("green, 0–1"), "b": number("blue, 0–1"), "a": number("alpha, 0–1")}),
    )
}

fn array(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

fn schema_doc(mut v: Value) -> Value {
    if let Some(m) = v.as_object_mut() {
        m.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
    }
    v
}

/// JSON Schema of `foxglove.FrameTransforms`.
pub fn frame_transforms_schema() -> Value {
    let transform = object(
        "foxglove.FrameTransform",
        "Pose of the child frame in the parent frame",
        json!({
            "timestamp": time("time of the transform"),
            "parent_frame_id": {"type": "string", "description": "parent frame"},
            "child_frame_id": {"type": "string", "description": "child frame"},
            "translation": vector3("child origin in the parent frame (m)"),
            "rotation": quaternion("rotation child to parent"),
        }),
    );
    schema_doc(object(
        FRAME_TRANSFORMS,
        "Link frames of the arm at the measured joint positions (forward kinematics)",
        json!({"transforms": array(transform, "one per URDF joint, parent link to child link")}),
    ))
}

/// JSON Schema of `foxglove.SceneUpdate` (the primitives hfpc fills; the others are empty).
pub fn scene_update_schema() -> Value {
    let line = object(
        "foxglove.LinePrimitive",
        "A polyline",
        json!({
            "type": {"type": "integer", "description": "0 line strip, 1 line loop, 2 line list"},
            "pose": pose("pose of the points' frame"),
            "thickness": number("width (m, or px when scale_invariant)"),
            "scale_invariant": {"type": "boolean", "description": "thickness in pixels"},
            "points": array(vector3("point (m)"), "points"),
            "color": color("colour"),
            "colors": array(color("colour"), "per-point colours"),
            "indices": array(json!({"type": "integer", "minimum": 0}), "point indices"),
        }),
    );
    let triangles = object(
        "foxglove.TriangleListPrimitive",
        "Filled triangles",
        json!({
            "pose": pose("pose of the points' frame"),
            "points": array(vector3("vertex (m)"), "vertices, three per triangle"),
            "color": color("colour"),
            "colors": array(color("colour"), "per-vertex colours"),
            "indices": array(json!({"type": "integer", "minimum": 0}), "indices"),
        }),
    );
    let arrow = object(
        "foxglove.ArrowPrimitive",
        "An arrow along the pose's +x axis",
        json!({
            "pose": pose("tail and direction"),
            "shaft_length": number("shaft length (m)"),
            "shaft_diameter": number("shaft diameter (m)"),
            "head_length": number("head length (m)"),
            "head_diameter": number("head diameter (m)"),
            "color": color("colour"),
        }),
    );
    let any = array(json!({"type": "object"}), "not used by hfpc (empty)");
    let entity = object(
        "foxglove.SceneEntity",
        "Primitives in one frame",
        json!({
            "timestamp": time("time of the entity"),
            "frame_id": {"type": "string", "description": "frame of the primitives"},
            "id": {"type": "string", "description": "identifier; replaces the entity of the same id"},
            "lifetime": time("lifetime (0: until replaced)"),
            "frame_locked": {"type": "boolean", "description": "follow frame_id"},
            "metadata": any.clone(),
            "arrows": array(arrow, "arrows"),
            "cubes": any.clone(),
            "spheres": any.clone(),
            "cylinders": any.clone(),
            "lines": array(line, "lines"),
            "triangles": array(triangles, "triangles"),
            "texts": any.clone(),
            "models": any.clone(),
        }),
    );
    schema_doc(object(
        SCENE_UPDATE,
        "The contact plane, the triangle, the desired and the actual tool path and the contact force",
        json!({"deletions": any, "entities": array(entity, "entities")}),
    ))
}

/// JSON Schema of `foxglove.RobotDescription`.
pub fn robot_description_schema() -> Value {
    schema_doc(object(
        ROBOT_DESCRIPTION,
        "The arm's URDF with a visual per link, embedded",
        json!({
            "url": {"type": "string", "description": "URL of the description (empty: embedded)"},
            "format": {"type": "string", "description": "urdf"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "the URDF text"},
        }),
    ))
}

/// JSON Schema of [`Tracking`].
pub fn tracking_schema() -> Value {
    let in_plane = |d: &str| {
        object(
            "hfpc.view.InPlane",
            d,
            json!({"t1": number("along t1 (m)"), "t2": number("along t2 (m)")}),
        )
    };
    schema_doc(object(
        TRACKING,
        "The tool against its reference at one joint state (forward kinematics at the measured q)",
        json!({
            "timestamp": time("time (as the log time)"),
            "sim_time_s": number("experiment time of the joint state (s)"),
            "tool_position_m": vector3("tool point (m, world)"),
            "desired_position_m": vector3("reference point on the plane (m, world)"),
            "tool_in_plane_m": in_plane("tool in the plane coordinates about the centroid (m)"),
            "desired_in_plane_m": in_plane("reference in the plane coordinates (m)"),
            "error_in_plane_m": in_plane("in-plane error x_p - x_pd (m)"),
            "error_norm_m": number("|x_p - x_pd| (m)"),
            "normal_force_n": number("latest measured normal force (N, > 0 pressing)"),
            "estimate_ratio": array(number("estimate / true"), "latest pi_hat / pi, per base parameter"),
        }),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_split_at_the_second() {
        assert_eq!(Time::from_ns(3_000_000_007), Time { sec: 3, nsec: 7 });
    }

    #[test]
    fn quaternions_come_from_rotation_matrices() {
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.5);
        let q = Quaternion::from_matrix(r.matrix());
        assert!((q.z - (0.25f64).sin()).abs() < 1e-15 && (q.w - (0.25f64).cos()).abs() < 1e-15);
    }

    #[test]
    fn schemas_list_every_field_the_messages_carry() {
        let t = Time::from_ns(1);
        let e = SceneEntity::new("a", "world", t);
        let v = serde_json::to_value(&e).unwrap();
        let s = scene_update_schema();
        let props = &s["properties"]["entities"]["items"]["properties"];
        for k in v.as_object().unwrap().keys() {
            assert!(props.get(k).is_some(), "{k}");
        }
        assert_eq!(frame_transforms_schema()["title"], FRAME_TRANSFORMS);
    }
}
