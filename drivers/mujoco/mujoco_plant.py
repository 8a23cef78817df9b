"""The hfpc plant in MuJoCo: arm from the URDF, DC motors (spec §2), contact plane (spec §5).

An independent second implementation of the physics of `src/plant` (the Rust RK4 plant),
written against the spec and the deployment config only; it shares no code with the Rust side.

Model (built with MuJoCo's own URDF importer, then edited through `mujoco.MjSpec`):
- The URDF of `robot.urdf`, imported with `fusestatic="false"` so the tool frame keeps its own
  body; every joint of `robot.locked_joints` is removed and its child body is placed at the
  locked value (revolute: rotation about the axis, prismatic: shift along it), so a locked
  joint is exactly rigid (no soft equality constraint). Joint limits are switched off, as in the
  Rust plant (the task stays far from them). Gravity from `robot.gravity_mps2`.
- A site `tool` at the origin of `robot.tool_frame`; a visual-only plane geom (no collisions:
  MuJoCo's collision detection is off, the contact is one of the laws below).
- One MuJoCo `motor` actuator per configured motor, gear = N·K_T, control = armature current
  (so actuator force = joint torque τ = N K_T i, eq. 6); rotor inertia as `armature` (N² J_m),
  viscous friction as joint `damping`, Coulomb friction as `frictionloss` (MuJoCo's dry
  friction constraint; the Rust plant uses a smooth tanh instead; both are 0 in the paper).
- Integrator: MuJoCo RK4 at `plant.step_s` (100 µs, spec §6).

Motors (spec §2, eqs. 4-6): L di/dt + R i + K_e N q̇ = u, u saturated at ±supply. The current is
integrated here, alongside MuJoCo's step: over a step h with u and q̇ held at their values at
the start of the step, the armature ODE has the exact solution
i(h) = i_ss + (i0 − i_ss) a, a = exp(−R h / L), i_ss = (u − K_e N q̇)/R; the torque applied over
the step (MuJoCo holds controls constant over an RK4 step) is N K_T times the mean current of
that solution, ī = i_ss + (i0 − i_ss)(1 − a) L/(R h). An |i| beyond `current_limit_a` faults the
drive to open circuit (i = 0 for good), as the Rust plant does.

Contact with the plane n·p + d = 0 (unit n towards the robot, φ = n·p + d):
- compliant: λ = max(0, −kφ − cφ̇) (k = 1e5 N/m, c = 1000 N·s/m), φ and φ̇ from the `tool` site's
  position and velocity (MuJoCo kinematics + site Jacobian) at the start of each step, applied as
  the external force λn at the tool point with `mj_applyFT` (held over the step).
- rigid (bilateral, as the spec's): a MuJoCo `connect` equality between the `tool` site and a
  site on a light slider body (2 slide joints along t1, t2 of the plane, `SLIDER_MASS_KG`,
  gravity compensated): the tool point is held on the plane, free to slide in it
  (frictionless). solref = (1/ω, 1) with ω = `contact.baumgarte_omega_rad_s` and solimp ≈ 1
  (0.9999, MuJoCo's maximum impedance) make MuJoCo's reference dynamics of the constraint
  φ̈ + 2ωφ̇ + ω²φ = 0 up to a 1e-4 softness — the spec's Baumgarte-stabilised rigid contact,
  solved by MuJoCo's constraint solver (which, unlike the spec's λ, leaves the J̇q̇ drift to
  the Baumgarte feedback). λ is the normal component of the constraint force on the tool
  (`efc_force`); λ < 0 means the tool would pull on the surface (counted as contact loss by
  the metrics). (A MuJoCo sphere-plane contact — unilateral, active only at negative
  distance — chatters at the nanometre level with such a hard setting and reads λ = 0 at
  ~15 % of the samples; hence the equality.)
- none: free motion.
The force sensor reads λ (> 0 pressing), penetration = −φ, in_contact = λ > 0.

Start (spec §4): at vertex A (compliant: pressed in by f_d/k along −n), q̇ = 0, currents at the
static equilibrium N K_T i(0) = g(q0) − J_vᵀ n f_d (g from MuJoCo's bias forces at rest, J_v the
tool site's Jacobian), q0 by damped least squares on MuJoCo's kinematics from `plant.ik_seed`.
"""

from __future__ import annotations

import math
import os
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

#: Mass of the rigid contact's slider (kg), gravity compensated: the tool carries 1 g along the
#: plane (the arm: 16.6 kg). Its inverse weight is excluded from the constraint's regularisation
#: (see `MujocoPlant.__init__`), so it does not soften the contact.
SLIDER_MASS_KG = 1e-3
SLIDER_INERTIA_KG_M2 = 1e-9
#: MuJoCo's maximum constraint impedance (mjMAXIMP): the rigid contact is as hard as MuJoCo
#: allows, its residual softness (1 − d)/d = 1e-4.
MAX_IMPEDANCE = 0.9999


class ConfigError(ValueError):
    """A configuration value is missing or unusable (the message names the key)."""


# ---------------------------------------------------------------------------------------------
# Configuration (the same TOML file the Rust services read; only what the plant needs)
# ---------------------------------------------------------------------------------------------


def _set_dotted(tree: dict, key: str, value) -> None:
    parts = key.split(".")
    node = tree
    for p in parts[:-1]:
        if p not in node or not isinstance(node[p], dict):
            raise ConfigError(f"--set {key}: no section `{p}`")
        node = node[p]
    node[parts[-1]] = value


def load_config_tree(path: str, overrides: list[str] | None = None) -> dict:
    """Read the deployment TOML and apply `dotted.key=value` overrides (values in TOML syntax;
    a bare word is taken as a string), like the Rust side's `--set`."""
    try:
        with open(path, "rb") as f:
            tree = tomllib.load(f)
    except OSError as e:
        raise ConfigError(f"config {path}: {e}") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"config {path}: {e}") from e
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected dotted.key=value")
        key, text = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        _set_dotted(tree, key.strip(), value)
    tree["_base_dir"] = os.path.dirname(os.path.abspath(path))
    return tree


def _get(tree: dict, key: str, default=None, required=True):
    node = tree
    for p in key.split("."):
        if not isinstance(node, dict) or p not in node:
            if required and default is None:
                raise ConfigError(f"config key `{key}` is missing")
            return default
        node = node[p]
    return node


def _finite(key: str, v, positive=False, non_negative=False) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"config key `{key}`: {v!r} is not a number") from e
    if not math.isfinite(x):
        raise ConfigError(f"config key `{key}`: {x} is not finite")
    if positive and x <= 0.0:
        raise ConfigError(f"config key `{key}`: must be > 0, got {x}")
    if non_negative and x < 0.0:
        raise ConfigError(f"config key `{key}`: must be >= 0, got {x}")
    return x


@dataclass
class MotorParams:
    """One DC motor with its gear (spec §2)."""

    joint: str
    inductance_h: float
    resistance_ohm: float
    torque_constant_nm_per_a: float
    back_emf_v_per_rad_s: float
    gear_ratio: float
    supply_voltage_v: float
    rotor_inertia_kg_m2: float = 0.0
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    current_limit_a: float = 10.0


@dataclass
class PlantParams:
    """What the MuJoCo plant takes from the deployment config."""

    urdf: str
    tool_frame: str
    locked_joints: dict
    gravity_mps2: list
    motors: list
    plane_normal: np.ndarray  # unit
    plane_offset_m: float  # φ = n·p + offset
    centroid_m: np.ndarray
    side_m: float
    first_vertex_angle_rad: float
    desired_force_n: float
    contact_model: str
    baumgarte_omega_rad_s: float
    stiffness_n_per_m: float
    damping_n_s_per_m: float
    step_s: float
    ik_seed: list | None
    period_s: float
    raw: dict = field(repr=False, default_factory=dict)

    @staticmethod
    def from_tree(tree: dict, contact_override: str | None = None) -> "PlantParams":
        base = tree.get("_base_dir", ".")
        motors = []
        for k, m in enumerate(_get(tree, "motors")):
            key = f"motors[{k}]"
            motors.append(MotorParams(
                joint=str(m.get("joint", "")),
                inductance_h=_finite(f"{key}.inductance_h", m.get("inductance_h"), positive=True),
                resistance_ohm=_finite(f"{key}.resistance_ohm", m.get("resistance_ohm"),
                                       positive=True),
                torque_constant_nm_per_a=_finite(f"{key}.torque_constant_nm_per_a",
                                                 m.get("torque_constant_nm_per_a"), positive=True),
                back_emf_v_per_rad_s=_finite(f"{key}.back_emf_v_per_rad_s",
                                             m.get("back_emf_v_per_rad_s"), non_negative=True),
                gear_ratio=_finite(f"{key}.gear_ratio", m.get("gear_ratio"), positive=True),
                supply_voltage_v=_finite(f"{key}.supply_voltage_v", m.get("supply_voltage_v"),
                                         positive=True),
                rotor_inertia_kg_m2=_finite(f"{key}.rotor_inertia_kg_m2",
                                            m.get("rotor_inertia_kg_m2", 0.0), non_negative=True),
                viscous_friction=_finite(f"{key}.viscous_friction", m.get("viscous_friction", 0.0),
                                         non_negative=True),
                coulomb_friction=_finite(f"{key}.coulomb_friction", m.get("coulomb_friction", 0.0),
                                         non_negative=True),
                current_limit_a=_finite(f"{key}.current_limit_a", m.get("current_limit_a", 10.0),
                                        positive=True),
            ))
        a = np.array([_finite("task.plane_normal", x) for x in _get(tree, "task.plane_normal")])
        norm = float(np.linalg.norm(a))
        if a.shape != (3,) or norm <= 1e-12:
            raise ConfigError("config key `task.plane_normal`: must be a nonzero 3-vector")
        d = _finite("task.plane_offset", _get(tree, "task.plane_offset"))
        contact = contact_override or str(_get(tree, "contact.model"))
        if contact not in ("rigid", "compliant", "none"):
            raise ConfigError(f"config key `contact.model`: unknown model {contact!r}")
        seed = _get(tree, "plant.ik_seed", required=False)
        return PlantParams(
            urdf=os.path.join(base, str(_get(tree, "robot.urdf"))),
            tool_frame=str(_get(tree, "robot.tool_frame")),
            locked_joints=dict(_get(tree, "robot.locked_joints", default={}, required=False)),
            gravity_mps2=[_finite("robot.gravity_mps2", g)
                          for g in _get(tree, "robot.gravity_mps2", default=[0.0, 0.0, -9.81])],
            motors=motors,
            plane_normal=a / norm,
            plane_offset_m=d / norm,
            centroid_m=np.array([_finite("task.triangle_centroid_m", x)
                                 for x in _get(tree, "task.triangle_centroid_m")]),
            side_m=_finite("task.triangle_side_m", _get(tree, "task.triangle_side_m"),
                           positive=True),
            first_vertex_angle_rad=math.radians(_finite(
                "task.first_vertex_angle_deg", _get(tree, "task.first_vertex_angle_deg"))),
            desired_force_n=_finite("task.desired_force_n", _get(tree, "task.desired_force_n")),
            contact_model=contact,
            baumgarte_omega_rad_s=_finite("contact.baumgarte_omega_rad_s",
                                          _get(tree, "contact.baumgarte_omega_rad_s"),
                                          positive=True),
            stiffness_n_per_m=_finite("contact.stiffness_n_per_m",
                                      _get(tree, "contact.stiffness_n_per_m"), positive=True),
            damping_n_s_per_m=_finite("contact.damping_n_s_per_m",
                                      _get(tree, "contact.damping_n_s_per_m"), non_negative=True),
            step_s=_finite("plant.step_s", _get(tree, "plant.step_s"), positive=True),
            ik_seed=None if seed is None else [float(x) for x in seed],
            period_s=_finite("controller.period_s", _get(tree, "controller.period_s"),
                             positive=True),
            raw=tree,
        )


def compliance_frame(n: np.ndarray) -> np.ndarray:
    """Rows t1, t2, n (spec §4): t1 = normalise(n × ẑ) (x̂ − n n_x if n ∥ ẑ), t2 = n × t1."""
    t1 = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(t1) < 1e-9:
        t1 = np.array([1.0, 0.0, 0.0]) - n * n[0]
    t1 = t1 / np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    return np.vstack([t1, t2, n])


def reference_duration_s(tree: dict) -> float:
    """Length of the reference (spec §4): holds plus 3·laps edges (stop-and-go: side/V + Ta
    each, rounded: side/V)."""
    side = _finite("task.triangle_side_m", _get(tree, "task.triangle_side_m"), positive=True)
    v = _finite("task.speed_mps", _get(tree, "task.speed_mps"), positive=True)
    ramp = _finite("task.ramp_time_s", _get(tree, "task.ramp_time_s"), non_negative=True)
    laps = int(_get(tree, "task.laps"))
    edge = side / v + (ramp if _get(tree, "task.profile") == "stop_and_go" else 0.0)
    return (_finite("task.hold_start_s", _get(tree, "task.hold_start_s"))
            + 3 * laps * edge + _finite("task.hold_end_s", _get(tree, "task.hold_end_s")))


def _quat_axis_angle(axis, angle) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    s = math.sin(0.5 * angle)
    return np.array([math.cos(0.5 * angle), a[0] * s, a[1] * s, a[2] * s])


def _quat_mul(p, q) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(p, dtype=float), np.asarray(q, dtype=float))
    return out


def _quat_of_rows(r: np.ndarray) -> np.ndarray:
    """Quaternion of the frame whose axes (in world) are the rows of r."""
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(r.T).reshape(9))
    return out


# ---------------------------------------------------------------------------------------------
# The plant
# ---------------------------------------------------------------------------------------------


class PlantFault(RuntimeError):
    """The simulation cannot go on (non-finite state)."""


class MujocoPlant:
    """Arm + DC motors + contact in MuJoCo; `step(u)` advances one `plant.step_s`."""

    def __init__(self, p: PlantParams):
        self.p = p
        self.n = len(p.motors)
        self.spec = self._build_spec()
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.tool_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool")
        self.tool_body = int(m.site_bodyid[self.tool_site])
        self.qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT,
                                                              mo.joint)] for mo in p.motors])
        self.dadr = np.array([m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT,
                                                             mo.joint)] for mo in p.motors])
        self.n_rows = compliance_frame(p.plane_normal)
        self.normal = p.plane_normal.copy()
        # Per-motor constants (python floats: the step loop avoids small numpy ops).
        self.gain = [mo.gear_ratio * mo.torque_constant_nm_per_a for mo in p.motors]
        self.emf = [mo.back_emf_v_per_rad_s * mo.gear_ratio for mo in p.motors]
        self.r_ohm = [mo.resistance_ohm for mo in p.motors]
        self.decay = [math.exp(-mo.resistance_ohm * p.step_s / mo.inductance_h) for mo in p.motors]
        self.mean_factor = [(1.0 - a) * mo.inductance_h / (mo.resistance_ohm * p.step_s)
                            for a, mo in zip(self.decay, p.motors)]
        self.supply = [mo.supply_voltage_v for mo in p.motors]
        self.i_limit = [mo.current_limit_a for mo in p.motors]
        self.current_a = [0.0] * self.n
        self._qd_prev = [0.0] * self.n
        self._phid_prev = 0.0
        self.drive_enabled = [True] * self.n
        self.current_faults = 0
        self.saturated_commands = 0
        self.steps = 0
        self.t_s = 0.0
        self._jacp = np.zeros((3, m.nv))
        self._force = np.zeros(3)
        self._zero3 = np.zeros(3)
        self._point = np.zeros(3)
        if p.contact_model == "rigid":
            self.eq_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "plane_contact")
            slider = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "contact_slider")
            self.slider_body = slider
            self.slider_qadr = [int(m.jnt_qposadr[mujoco.mj_name2id(
                m, mujoco.mjtObj.mjOBJ_JOINT, nm)]) for nm in ("slider_t1", "slider_t2")]
            # MuJoCo scales a constraint's regularisation R = (1 − d)/d · (inverse weights of
            # the two bodies); the 1 g slider's 1000 kg⁻¹ would make R comparable to the arm's
            # own inverse inertia at the tool and soften the contact ~3×. The slider's inverse
            # weight is a regularisation scale only (its mass stays in the dynamics): set it to
            # zero so R is that of the arm at the tool, 1e-4 relative.
            m.body_invweight0[slider, :] = 0.0

    # -- model -----------------------------------------------------------------------------

    def _urdf_xml(self) -> str:
        try:
            tree = ET.parse(self.p.urdf)
        except (OSError, ET.ParseError) as e:
            raise ConfigError(f"config key `robot.urdf`: {self.p.urdf}: {e}") from e
        root = tree.getroot()
        mj = root.find("mujoco")
        if mj is None:
            mj = ET.Element("mujoco")
            root.insert(0, mj)
        comp = mj.find("compiler")
        if comp is None:
            comp = ET.SubElement(mj, "compiler")
        comp.set("fusestatic", "false")
        comp.set("discardvisual", "true")
        comp.set("balanceinertia", "false")
        comp.set("strippath", "false")
        return ET.tostring(root, encoding="unicode")

    def _build_spec(self) -> mujoco.MjSpec:
        p = self.p
        spec = mujoco.MjSpec.from_string(self._urdf_xml())
        spec.modelname = "hfpc_mujoco_plant"
        spec.compiler.discardvisual = False  # keep the visual plane added below
        joints = {j.name: j for j in spec.joints}
        for name, value in p.locked_joints.items():
            j = joints.get(name)
            if j is None:
                raise ConfigError(f"config key `robot.locked_joints.{name}`: no such joint")
            body = j.parent
            value = float(value)
            if j.type == mujoco.mjtJoint.mjJNT_HINGE:
                body.quat = _quat_mul(body.quat, _quat_axis_angle(j.axis, value))
            elif j.type == mujoco.mjtJoint.mjJNT_SLIDE:
                rot = np.zeros(9)
                mujoco.mju_quat2Mat(rot, np.asarray(body.quat, dtype=float))
                body.pos = np.asarray(body.pos) + rot.reshape(3, 3) @ (np.asarray(j.axis) * value)
            else:
                raise ConfigError(f"robot.locked_joints.{name}: only revolute/prismatic")
            spec.delete(j)
        joints = {j.name: j for j in spec.joints}
        for k, mo in enumerate(p.motors):
            j = joints.get(mo.joint)
            if j is None:
                raise ConfigError(f"config key `motors[{k}].joint`: no active joint {mo.joint!r}")
            j.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            j.armature = mo.gear_ratio ** 2 * mo.rotor_inertia_kg_m2
            j.damping = mo.viscous_friction
            j.frictionloss = mo.coulomb_friction
            act = spec.add_actuator()
            act.name = f"motor_{mo.joint}"
            act.target = mo.joint
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.gear = [mo.gear_ratio * mo.torque_constant_nm_per_a, 0, 0, 0, 0, 0]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if len(spec.joints) != self.n:
            extra = sorted(set(joints) - {mo.joint for mo in p.motors})
            raise ConfigError(f"config `motors`: joints {extra} have no motor and are not locked")
        tool = spec.body(p.tool_frame)
        if tool is None:
            raise ConfigError(f"config key `robot.tool_frame`: no link {p.tool_frame!r}")
        tool.add_site(name="tool", pos=[0.0, 0.0, 0.0], size=[0.01, 0, 0],
                      rgba=[1, 0, 0, 1])
        rows = compliance_frame(p.plane_normal)
        c0 = p.centroid_m
        # The plane through the point closest to C0 (C0 lies on it for a valid task).
        on_plane = c0 - (p.plane_normal @ c0 + p.plane_offset_m) * p.plane_normal
        spec.worldbody.add_geom(name="plane", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                pos=on_plane, quat=_quat_of_rows(rows), size=[0.3, 0.3, 0.01],
                                contype=0, conaffinity=0, rgba=[0.6, 0.6, 0.7, 0.5])
        if p.contact_model == "rigid":
            # Bilateral: a light slider body moves in the plane (2 slide joints along t1, t2)
            # and a `connect` equality holds the tool site on the slider's site.
            slider = spec.worldbody.add_body(name="contact_slider", pos=on_plane,
                                             quat=_quat_of_rows(rows))
            slider.mass = SLIDER_MASS_KG
            slider.inertia = [SLIDER_INERTIA_KG_M2] * 3
            slider.explicitinertial = True
            slider.gravcomp = 1.0
            for name, axis in (("slider_t1", [1.0, 0.0, 0.0]), ("slider_t2", [0.0, 1.0, 0.0])):
                sj = slider.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
                sj.limited = mujoco.mjtLimited.mjLIMITED_FALSE
            slider.add_site(name="slider_point", pos=[0.0, 0.0, 0.0])
            eq = spec.add_equality(name="plane_contact")
            eq.type = mujoco.mjtEq.mjEQ_CONNECT
            eq.objtype = mujoco.mjtObj.mjOBJ_SITE
            eq.name1 = "tool"
            eq.name2 = "slider_point"
            eq.solref = [1.0 / p.baumgarte_omega_rad_s, 1.0]
            eq.solimp = [MAX_IMPEDANCE, MAX_IMPEDANCE, 0.001, 0.5, 2.0]
        spec.option.timestep = p.step_s
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
        spec.option.gravity = p.gravity_mps2
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        return spec

    # -- kinematics ---------------------------------------------------------------------------

    def _kinematics(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def tool_point(self) -> np.ndarray:
        """Tool point (world, m) at the current qpos."""
        self._kinematics()
        return self.data.site_xpos[self.tool_site].copy()

    def _tool_jacobian(self) -> np.ndarray:
        mujoco.mj_jacSite(self.model, self.data, self._jacp, None, self.tool_site)
        return self._jacp[:, self.dadr]

    def signed_distance(self, point: np.ndarray) -> float:
        """φ = n·p + d (m), > 0 on the robot side."""
        return float(self.normal @ point) + self.p.plane_offset_m

    def vertex(self, k: int = 0) -> np.ndarray:
        """Triangle vertex k (world): C0 + ρ(cos a_k t1 + sin a_k t2), ρ = side/√3 (spec §4)."""
        a = self.p.first_vertex_angle_rad + k * 2.0 * math.pi / 3.0
        rho = self.p.side_m / math.sqrt(3.0)
        return self.p.centroid_m + rho * (math.cos(a) * self.n_rows[0]
                                          + math.sin(a) * self.n_rows[1])

    def solve_ik(self, target: np.ndarray, seed: list[float], tol_m=1e-15, max_iter=200):
        """Damped least squares on MuJoCo's tool site: Δq = J_vᵀ(J_vJ_vᵀ + μ²I)⁻¹ r,
        μ² = 0.1|r|², each step scaled to |Δq|∞ ≤ 0.2; stops at `tol_m` or when the residual
        no longer decreases below 1e-12 m. Returns (q, |r|)."""
        d = self.data
        q = np.array(seed, dtype=float)
        best = math.inf
        for _ in range(max_iter):
            d.qpos[self.qadr] = q
            self._kinematics()
            r = target - d.site_xpos[self.tool_site]
            err = float(np.linalg.norm(r))
            if err <= tol_m or (err < 1e-12 and err >= best):
                break
            best = min(best, err)
            jv = self._tool_jacobian()
            mu2 = 0.1 * err * err
            dq = jv.T @ np.linalg.solve(jv @ jv.T + mu2 * np.eye(3), r)
            s = float(np.max(np.abs(dq)))
            if s > 0.2:
                dq *= 0.2 / s
            q = q + dq
        d.qpos[self.qadr] = q
        self._kinematics()
        err = float(np.linalg.norm(target - d.site_xpos[self.tool_site]))
        return q, err

    # -- state --------------------------------------------------------------------------------

    def reset_to_start(self) -> dict:
        """Spec §4 start: at vertex A (compliant: pressed in by f_d/k along −n), at rest,
        equilibrium currents N K_T i(0) = g(q0) − J_vᵀ n f (f = f_d in contact, 0 without).
        Returns q0, i0 and the IK residual."""
        p, m, d = self.p, self.model, self.data
        mujoco.mj_resetData(m, d)
        target = self.vertex(0)
        f = 0.0 if p.contact_model == "none" else p.desired_force_n
        if p.contact_model == "compliant":
            target = target - (p.desired_force_n / p.stiffness_n_per_m) * self.normal
        seed = p.ik_seed
        if seed is None:
            seed = [0.0] * self.n
        if len(seed) != self.n:
            raise ConfigError(f"config key `plant.ik_seed`: {len(seed)} values, {self.n} joints")
        q0, err = self.solve_ik(target, seed)
        if not err < 1e-9:
            raise ConfigError(f"the start point {target} is unreachable (IK residual {err:.3e} m)")
        d.qvel[:] = 0.0
        self._kinematics()
        if p.contact_model == "rigid":
            # The slider under the tool point.
            d.qpos[self.slider_qadr] = self.n_rows[:2] @ (d.site_xpos[self.tool_site]
                                                          - m.body_pos[self.slider_body])
        # Gravity at rest: the bias forces with q̇ = 0.
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        g = d.qfrc_bias[self.dadr].copy()
        jv = self._tool_jacobian()
        tau = g - jv.T @ self.normal * f
        self.current_a = [float(tau[j] / self.gain[j]) for j in range(self.n)]
        self.drive_enabled = [True] * self.n
        self.t_s = 0.0
        self.steps = 0
        self._qd_prev = [0.0] * self.n
        self._phid_prev = 0.0
        d.ctrl[:] = self.current_a
        mujoco.mj_forward(m, d)
        return {"q0": q0.tolist(), "i0": list(self.current_a), "ik_residual_m": err,
                "u0": [self.r_ohm[j] * self.current_a[j] for j in range(self.n)]}

    def step(self, voltages_v) -> None:
        """One step of `plant.step_s` with the voltages held (saturated at the supply)."""
        m, d, n = self.model, self.data, self.n
        qd = d.qvel
        # q̇ at mid-step, extrapolated from the last step (second order; after a reset the
        # previous velocity is the present one).
        qd_mid = [0.0] * n
        for j in range(n):
            v = float(qd[self.dadr[j]])
            qd_mid[j] = 1.5 * v - 0.5 * self._qd_prev[j]
            self._qd_prev[j] = v
        mean = [0.0] * n
        nxt = [0.0] * n
        for j in range(n):
            if not self.drive_enabled[j]:
                continue
            u = float(voltages_v[j])
            s = self.supply[j]
            if u > s:
                u = s
                self.saturated_commands += 1
            elif u < -s:
                u = -s
                self.saturated_commands += 1
            i0 = self.current_a[j]
            i_ss = (u - self.emf[j] * qd_mid[j]) / self.r_ohm[j]
            mean[j] = i_ss + (i0 - i_ss) * self.mean_factor[j]
            nxt[j] = i_ss + (i0 - i_ss) * self.decay[j]
        d.ctrl[:] = mean
        d.qfrc_applied[:] = 0.0
        if self.p.contact_model == "compliant":
            self._apply_compliant()
        mujoco.mj_step(m, d)
        for j in range(n):
            if not self.drive_enabled[j]:
                nxt[j] = 0.0
            elif abs(nxt[j]) > self.i_limit[j]:
                # Over-current protection: the drive faults to open circuit (latched).
                self.drive_enabled[j] = False
                nxt[j] = 0.0
                self.current_faults += 1
        self.current_a = nxt
        self.steps += 1
        self.t_s = self.steps * self.p.step_s
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise PlantFault(f"MuJoCo state not finite at t = {self.t_s:.6f} s")

    def _compliant_force(self) -> tuple[float, float, float]:
        """(λ, φ, φ̇) of the spring-damper at the current state (kinematics must be fresh)."""
        d = self.data
        pt = d.site_xpos[self.tool_site]
        mujoco.mj_jacSite(self.model, d, self._jacp, None, self.tool_site)
        v = self._jacp @ d.qvel
        phi = float(self.normal @ pt) + self.p.plane_offset_m
        phid = float(self.normal @ v)
        lam = -self.p.stiffness_n_per_m * phi - self.p.damping_n_s_per_m * phid
        return (lam if lam > 0.0 else 0.0), phi, phid

    def _apply_compliant(self) -> None:
        # The force over the step is the law at mid-step, φ and φ̇ extrapolated from this and the
        # last step (second order, like the back-EMF).
        self._kinematics()
        _, phi, phid = self._compliant_force()
        phid_mid = 1.5 * phid - 0.5 * self._phid_prev
        self._phid_prev = phid
        phi_mid = phi + 0.5 * self.p.step_s * phid_mid
        lam = -self.p.stiffness_n_per_m * phi_mid - self.p.damping_n_s_per_m * phid_mid
        if lam > 0.0:
            self._force[:] = self.normal * lam
            self._point[:] = self.data.site_xpos[self.tool_site]
            mujoco.mj_applyFT(self.model, self.data, self._force, self._zero3, self._point,
                              self.tool_body, self.data.qfrc_applied)

    def sense(self) -> dict:
        """Sensor sample at the current state: q, q̇, i, λ, penetration, in_contact."""
        m, d = self.model, self.data
        out = {"q": [float(x) for x in d.qpos[self.qadr]],
               "qd": [float(x) for x in d.qvel[self.dadr]],
               "current_a": list(self.current_a)}
        if self.p.contact_model == "compliant":
            self._kinematics()
            lam, phi, _ = self._compliant_force()
        elif self.p.contact_model == "rigid":
            # The constraint force at this state with the present (instantaneous) currents.
            d.ctrl[:] = self.current_a
            d.qfrc_applied[:] = 0.0
            mujoco.mj_forward(m, d)
            lam = self._rigid_force()
            phi = self.signed_distance(d.site_xpos[self.tool_site])
        else:
            phi = self.signed_distance(self.tool_point())
            lam = 0.0
        out["normal_force_n"] = lam
        out["penetration_m"] = -phi
        out["in_contact"] = lam > 0.0
        return out

    def _rigid_force(self) -> float:
        """Normal component of the connect constraint's force on the tool (N): its 3 rows are
        the world components of the force on the first site (the tool), qfrc = Jᵀ f."""
        d = self.data
        rows = np.nonzero((d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
                          & (d.efc_id[:d.nefc] == self.eq_id))[0]
        if len(rows) != 3:
            raise PlantFault(f"rigid contact: expected 3 constraint rows, got {len(rows)}")
        return float(self.normal @ d.efc_force[rows])
