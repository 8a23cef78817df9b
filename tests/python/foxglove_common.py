"""Helpers shared by the Foxglove checks: frame composition and `hfpc model eval`."""

import json
import subprocess
import sys

import numpy as np


def fail(tag, msg):
    print(f"{tag}: FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def quat_to_matrix(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def compose_to(transforms, root, frame):
    """World pose (R, p) of `frame` from one FrameTransforms message, walking child -> parent
    up to `root`; every frame has exactly one parent."""
    parent = {}
    for t in transforms:
        c = t["child_frame_id"]
        if c in parent:
            raise ValueError(f"frame {c} has two parents")
        parent[c] = t
    chain = []
    f = frame
    while f != root:
        if f not in parent:
            raise ValueError(f"no transform reaches {f} from {root}")
        chain.append(parent[f])
        f = parent[f]["parent_frame_id"]
        if len(chain) > len(transforms):
            raise ValueError("cycle in the transform tree")
    R = np.eye(3)
    p = np.zeros(3)
    for t in reversed(chain):
        tr = t["translation"]
        Rt = quat_to_matrix(t["rotation"])
        p = p + R @ np.array([tr["x"], tr["y"], tr["z"]])
        R = R @ Rt
    return R, p


def model_eval(hfpc, urdf, locks, q, frame):
    cmd = [hfpc, "model", "eval", "--robot", urdf]
    for lk in locks:
        cmd += ["--lock", lk]
    cmd += ["--q", ",".join(repr(float(v)) for v in q), "--frame", frame]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {out.stderr}")
    j = json.loads(out.stdout)
    return np.array(j["tool_rotation"]), np.array(j["tool_position"])


def check_tool_frame(tag, hfpc, urdf, locks, transforms, root, frame, q, tol=1e-9):
    """The tool frame composed from the transforms equals `hfpc model eval` at q."""
    R, p = compose_to(transforms, root, frame)
    Re, pe = model_eval(hfpc, urdf, locks, q, frame)
    dp = float(np.max(np.abs(p - pe)))
    dR = float(np.max(np.abs(R - Re)))
    if dp > tol or dR > tol:
        fail(tag, f"tool frame at q={q}: position off by {dp:.3e} m, rotation by {dR:.3e}")
    return max(dp, dR)
