"""MJCF generator for the Robo-Saber humanoid: an SMPL-like tree of 24 bodies with a saber in each hand.

Frame: the TorchSaber frame (+x forward, +y left, +z up, metres), so 3p targets need no conversion.
The character stands at the origin facing +x in a T-pose (arms along +/-y, palms down).

Tree (SMPL joint order, PHC names)::

    Pelvis (free root)
      L_Hip - L_Knee - L_Ankle - L_Toe            (and R_ ...)
      Torso - Spine - Chest
        Neck - Head
        L_Thorax - L_Shoulder - L_Elbow - L_Wrist - L_Hand   (and R_ ...)

Every non-root body hangs on three hinges about its local x, y, z axes (23 x 3 = 69 actuated DoF),
each driven by a MuJoCo ``position`` actuator (PD: ``kp`` stiffness, ``kv`` damping, torque clamped
by ``forcerange``). Collision shapes are capsules (limbs, trunk), a sphere (head) and boxes (feet,
hands); a plane is the floor. Segment masses follow PHC's neutral SMPL asset (docs/reference-systems.md
s3), 74.2 kg in all by default.

Tracked points (sites): ``head_track`` at the Head body origin, and ``left_saber``/``right_saber``
at the grip of each hand. A saber site's local +x runs along the fingers (the blade), +z along the
thumb, so an identity controller quaternion (blade forward, thumb up) is reached with the arm
forward and the palm facing inward. The blade is a visual capsule of ``saber_length_m`` that never
collides and weighs nothing; its tip is ``site_pos + R_site @ (L, 0, 0)`` as in ``Motion3p.blade``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from typing import Iterable

import mujoco
import numpy as np

from robosaber.errors import InputError
from robosaber.motion.types import REFERENCE_HEIGHT_M

#: Body names in SMPL order; index 0 is the root.
BODY_NAMES: tuple[str, ...] = (
    "Pelvis", "L_Hip", "L_Knee", "L_Ankle", "L_Toe", "R_Hip", "R_Knee", "R_Ankle", "R_Toe",
    "Torso", "Spine", "Chest", "Neck", "Head", "L_Thorax", "L_Shoulder", "L_Elbow", "L_Wrist",
    "L_Hand", "R_Thorax", "R_Shoulder", "R_Elbow", "R_Wrist", "R_Hand",
)
PARENT: dict[str, str] = {
    "L_Hip": "Pelvis", "L_Knee": "L_Hip", "L_Ankle": "L_Knee", "L_Toe": "L_Ankle",
    "R_Hip": "Pelvis", "R_Knee": "R_Hip", "R_Ankle": "R_Knee", "R_Toe": "R_Ankle",
    "Torso": "Pelvis", "Spine": "Torso", "Chest": "Spine", "Neck": "Chest", "Head": "Neck",
    "L_Thorax": "Chest", "L_Shoulder": "L_Thorax", "L_Elbow": "L_Shoulder", "L_Wrist": "L_Elbow",
    "L_Hand": "L_Wrist",
    "R_Thorax": "Chest", "R_Shoulder": "R_Thorax", "R_Elbow": "R_Shoulder", "R_Wrist": "R_Elbow",
    "R_Hand": "R_Wrist",
}
#: Site names of the tracked points, in Motion3p device order (head, left, right).
TRACK_SITES: tuple[str, ...] = ("head_track", "left_saber", "right_saber")
TRACK_BODIES: tuple[str, ...] = ("Head", "L_Hand", "R_Hand")

# Joint offsets from the parent (metres, TorchSaber frame) of the SMPL neutral template, made
# left/right symmetric; right-side bodies mirror y. Before scaling, the Head origin stands 1.548 m up.
_OFFSETS_LEFT: dict[str, tuple[float, float, float]] = {
    "L_Hip": (-0.005, 0.069, -0.091), "L_Knee": (-0.006, 0.036, -0.378),
    "L_Ankle": (-0.042, -0.015, -0.398), "L_Toe": (0.125, 0.038, -0.062),
    "L_Thorax": (-0.004, 0.079, 0.118), "L_Shoulder": (-0.014, 0.118, 0.047),
    "L_Elbow": (-0.022, 0.258, -0.015), "L_Wrist": (-0.006, 0.268, 0.009),
    "L_Hand": (-0.013, 0.088, -0.010),
}
_OFFSETS_MID: dict[str, tuple[float, float, float]] = {
    "Torso": (-0.027, 0.0, 0.109), "Spine": (0.001, 0.0, 0.132), "Chest": (0.024, 0.0, 0.053),
    "Neck": (-0.033, 0.0, 0.214), "Head": (0.051, 0.0, 0.089),
}
_PELVIS_HEIGHT = 0.9645  # metres above the floor before scaling (soles touch z = 0)
_RAW_HEAD_HEIGHT = _PELVIS_HEIGHT + sum(_OFFSETS_MID[k][2] for k in ("Torso", "Spine", "Chest", "Neck", "Head"))

#: PHC neutral SMPL segment masses (kg); the trunk and legs are PHC's, the rest fill it to ~74 kg.
DEFAULT_MASSES: dict[str, float] = {
    "Pelvis": 16.21, "L_Hip": 7.47, "R_Hip": 7.34, "L_Knee": 3.55, "R_Knee": 3.55,
    "L_Ankle": 1.20, "R_Ankle": 1.20, "L_Toe": 0.25, "R_Toe": 0.25, "Torso": 4.40, "Spine": 3.90,
    "Chest": 9.60, "Neck": 1.00, "Head": 4.33, "L_Thorax": 1.20, "R_Thorax": 1.20,
    "L_Shoulder": 2.00, "R_Shoulder": 2.00, "L_Elbow": 1.20, "R_Elbow": 1.20,
    "L_Wrist": 0.40, "R_Wrist": 0.40, "L_Hand": 0.160, "R_Hand": 0.165,
}

# Per-joint-group PD gains (kp N m/rad, kd N m s/rad), torque limit (N m) and hinge range (deg, per
# local axis x, y, z, for the left side; the right side mirrors the x and z ranges). PhysX gains are
# not portable: these are PHC's PhysX kp doubled, kd kept, which in MuJoCo (implicitfast, 240 Hz)
# halved the PD-tracked retarget's error on swing motions; 4-8x stiffer gave no further gain.
_GROUPS: dict[str, dict] = {
    "Hip": dict(kp=1600, kd=80, tau=900, rng=((-30, 70), (-120, 45), (-60, 60))),
    "Knee": dict(kp=1600, kd=80, tau=900, rng=((-10, 10), (-5, 150), (-10, 10))),
    "Ankle": dict(kp=1600, kd=80, tau=600, rng=((-30, 30), (-50, 50), (-30, 30))),
    "Toe": dict(kp=1000, kd=50, tau=300, rng=((-10, 10), (-45, 45), (-10, 10))),
    "Torso": dict(kp=2000, kd=100, tau=1200, rng=((-40, 40), (-40, 60), (-40, 40))),
    "Spine": dict(kp=2000, kd=100, tau=1200, rng=((-40, 40), (-40, 60), (-40, 40))),
    "Chest": dict(kp=2000, kd=100, tau=1200, rng=((-40, 40), (-40, 60), (-40, 40))),
    "Neck": dict(kp=1000, kd=50, tau=300, rng=((-45, 45), (-45, 60), (-60, 60))),
    "Head": dict(kp=1000, kd=50, tau=300, rng=((-45, 45), (-45, 60), (-60, 60))),
    "Thorax": dict(kp=1000, kd=50, tau=450, rng=((-30, 30), (-30, 30), (-30, 30))),
    "Shoulder": dict(kp=1000, kd=50, tau=450, rng=((-180, 180), (-180, 180), (-180, 180))),
    "Elbow": dict(kp=600, kd=30, tau=300, rng=((-90, 90), (-10, 10), (-160, 5))),
    "Wrist": dict(kp=200, kd=10, tau=120, rng=((-90, 90), (-80, 80), (-80, 80))),
    "Hand": dict(kp=200, kd=10, tau=120, rng=((-30, 30), (-30, 30), (-30, 30))),
}


def body_group(name: str) -> str:
    """The joint group (``_GROUPS`` key) of a body name: the name without its ``L_`` / ``R_`` side."""
    return name[2:] if name[:2] in ("L_", "R_") else name


@dataclass(frozen=True)
class BodyParams:
    """Parameters of one simulated player body.

    ``height_m``: standing height of the Head body origin (the tracked head point), metres; the
    paper normalises every player to 1.5044 m. ``masses``: per-body masses (kg) at the reference
    height; they scale with ``(height_m / 1.5044) ** 3``. ``hand_mass_scale``: multiplies both hand
    masses after that (the paper's heavy-hands variant uses 20). ``saber_length_m``: blade length.
    """

    height_m: float = REFERENCE_HEIGHT_M
    hand_mass_scale: float = 1.0
    saber_length_m: float = 1.0
    masses: tuple[tuple[str, float], ...] = field(default_factory=lambda: tuple(DEFAULT_MASSES.items()))

    def __post_init__(self) -> None:
        if not (0.8 <= self.height_m <= 2.2):
            raise InputError("BodyParams", f"height_m must be in [0.8, 2.2] m, got {self.height_m}")
        if not (0.0 < self.hand_mass_scale <= 100.0):
            raise InputError("BodyParams", f"hand_mass_scale must be in (0, 100], got {self.hand_mass_scale}")
        if not (0.0 < self.saber_length_m <= 3.0):
            raise InputError("BodyParams", f"saber_length_m must be in (0, 3] m, got {self.saber_length_m}")
        names = {k for k, _ in self.masses}
        if names != set(BODY_NAMES):
            raise InputError("BodyParams", f"masses must name exactly the 24 bodies, got {sorted(names)}")
        if any(v <= 0 for _, v in self.masses):
            raise InputError("BodyParams", "every segment mass must be positive")

    @property
    def scale(self) -> float:
        """Uniform length scale from the template to this height."""
        return self.height_m / _RAW_HEAD_HEIGHT

    def mass_of(self, body: str) -> float:
        m = dict(self.masses)[body] * (self.height_m / REFERENCE_HEIGHT_M) ** 3
        return m * self.hand_mass_scale if body_group(body) == "Hand" else m

    def to_dict(self) -> dict:
        d = asdict(self)
        d["masses"] = dict(self.masses)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "BodyParams":
        """Inverse of :meth:`to_dict` (``masses`` as a name -> kg mapping)."""
        d = dict(d)
        if isinstance(d.get("masses"), dict):
            d["masses"] = tuple(d["masses"].items())
        return cls(**d)

    def geometry_key(self) -> tuple[float, float]:
        """Parameters that change the model's geometry (not just masses): worlds sharing this key
        can share one batched mujoco_warp model."""
        return (round(self.height_m, 6), round(self.saber_length_m, 6))

    def with_(self, **kw) -> "BodyParams":
        return replace(self, **kw)


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings: physics step ``timestep_s`` (s) and ``control_hz`` (policy rate)."""

    timestep_s: float = 1.0 / 240.0
    control_hz: float = 30.0
    iterations: int = 8
    ls_iterations: int = 8

    def __post_init__(self) -> None:
        ratio = 1.0 / (self.timestep_s * self.control_hz)
        if self.timestep_s <= 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise InputError("SimConfig", f"1/(timestep*control_hz) must be a positive integer, got {ratio}")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(1.0 / (self.timestep_s * self.control_hz)))


def _offset(name: str) -> np.ndarray:
    if name in _OFFSETS_MID:
        return np.array(_OFFSETS_MID[name])
    left = "L_" + name[2:]
    o = np.array(_OFFSETS_LEFT[left])
    return o if name.startswith("L_") else o * np.array([1.0, -1.0, 1.0])


def _children(name: str) -> list[str]:
    return [b for b in BODY_NAMES if PARENT.get(b) == name]


def _f(v: Iterable[float]) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _geom(name: str, s: float, mass: float) -> str:
    """Collision geometry of a body, in its local frame (template lengths times ``s``)."""
    g = body_group(name)
    side = 1.0 if name.startswith("L_") else -1.0
    common = f'name="{name}_geom" mass="{mass:.6g}"'
    if g in ("Hip", "Knee"):
        child = _offset(_children(name)[0]) * s
        r = (0.070 if g == "Hip" else 0.052) * s
        return f'<geom {common} type="capsule" fromto="{_f(0.12 * child)} {_f(0.88 * child)}" size="{r:.6g}"/>'
    if g == "Ankle":
        return (f'<geom {common} type="box" pos="{_f(np.array([0.035, 0.01 * side, -0.062]) * s)}" '
                f'size="{_f(np.array([0.085, 0.045, 0.035]) * s)}"/>')
    if g == "Toe":
        return (f'<geom {common} type="box" pos="{_f(np.array([0.025, 0.0, -0.0095]) * s)}" '
                f'size="{_f(np.array([0.03, 0.045, 0.0255]) * s)}"/>')
    if g in ("Shoulder", "Elbow", "Thorax"):
        child = _offset(_children(name)[0]) * s
        r = {"Shoulder": 0.048, "Elbow": 0.040, "Thorax": 0.050}[g] * s
        a, b = (0.15, 0.85) if g != "Thorax" else (0.2, 0.7)
        return f'<geom {common} type="capsule" fromto="{_f(a * child)} {_f(b * child)}" size="{r:.6g}"/>'
    if g == "Wrist":
        child = _offset(_children(name)[0]) * s
        return f'<geom {common} type="capsule" fromto="{_f(0.1 * child)} {_f(0.6 * child)}" size="{0.033 * s:.6g}"/>'
    if g == "Hand":
        return (f'<geom {common} type="box" pos="{_f(np.array([0.0, 0.045 * side, 0.0]) * s)}" '
                f'size="{_f(np.array([0.045, 0.05, 0.015]) * s)}"/>')
    if name == "Pelvis":
        a, b = np.array([-0.01, 0.07, -0.03]) * s, np.array([-0.01, -0.07, -0.03]) * s
        return f'<geom {common} type="capsule" fromto="{_f(a)} {_f(b)}" size="{0.09 * s:.6g}"/>'
    if g in ("Torso", "Spine", "Chest"):
        r, half = {"Torso": (0.085, 0.06), "Spine": (0.085, 0.065), "Chest": (0.095, 0.075)}[g]
        z = {"Torso": 0.06, "Spine": 0.03, "Chest": 0.10}[g]
        return (f'<geom {common} type="capsule" fromto="{_f(np.array([0.0, half, z]) * s)} '
                f'{_f(np.array([0.0, -half, z]) * s)}" size="{r * s:.6g}"/>')
    if g == "Neck":
        child = _offset("Head") * s
        return f'<geom {common} type="capsule" fromto="{_f(0.1 * child)} {_f(0.6 * child)}" size="{0.045 * s:.6g}"/>'
    if g == "Head":
        return f'<geom {common} type="sphere" pos="{_f(np.array([0.01, 0.0, 0.075]) * s)}" size="{0.10 * s:.6g}"/>'
    raise AssertionError(name)


# Saber site frames in the hand bodies: columns are the site's x (fingers/blade), y, z (thumb).
_SABER_ROT = {
    "L_Hand": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "R_Hand": np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
}


def saber_site_quat_wxyz(hand: str) -> np.ndarray:
    """MuJoCo ``(w, x, y, z)`` quaternion of a saber site in its hand body."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, _SABER_ROT[hand].reshape(-1))
    return q


def _body_xml(name: str, p: BodyParams, depth: int) -> str:
    s = p.scale
    ind = "  " * depth
    pos = np.array([0.0, 0.0, _PELVIS_HEIGHT * s]) if name == "Pelvis" else _offset(name) * s
    out = [f'{ind}<body name="{name}" pos="{_f(pos)}">']
    if name == "Pelvis":
        out.append(f'{ind}  <freejoint name="root"/>')
    else:
        grp = _GROUPS[body_group(name)]
        for axis, (lo, hi) in zip("xyz", grp["rng"]):
            if name.startswith("R_") and axis != "y":
                lo, hi = -hi, -lo
            ax = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}[axis]
            out.append(f'{ind}  <joint name="{name}_{axis}" class="hinge" axis="{ax}" range="{lo} {hi}"/>')
    out.append(f"{ind}  {_geom(name, s, p.mass_of(name))}")
    if name == "Head":
        out.append(f'{ind}  <site name="head_track" pos="0 0 0" size="0.02"/>')
    if name in _SABER_ROT:
        side = 1.0 if name == "L_Hand" else -1.0
        q = saber_site_quat_wxyz(name)
        site = "left_saber" if name == "L_Hand" else "right_saber"
        out.append(f'{ind}  <site name="{site}" pos="{_f(np.array([0.0, 0.045 * side, 0.0]) * s)}" '
                   f'quat="{_f(q)}" size="0.02"/>')
        blade = np.array([0.0, side * p.saber_length_m, 0.0])
        grip = np.array([0.0, 0.045 * side * s, 0.0])
        out.append(f'{ind}  <geom name="{site}_blade" class="saber" fromto="{_f(grip)} {_f(grip + blade)}"/>')
    for c in _children(name):
        out.append(_body_xml(c, p, depth + 1))
    out.append(f"{ind}</body>")
    return "\n".join(out)


def _actuators_xml() -> str:
    lines = []
    for name in BODY_NAMES[1:]:
        g = _GROUPS[body_group(name)]
        for axis in "xyz":
            lines.append(f'    <position name="{name}_{axis}" joint="{name}_{axis}" kp="{g["kp"]}" '
                         f'kv="{g["kd"]}" forcerange="{-g["tau"]} {g["tau"]}" inheritrange="1.2"/>')
    return "\n".join(lines)


def humanoid_xml(params: BodyParams | None = None, sim: SimConfig | None = None) -> str:
    """MJCF text of the humanoid for ``params`` and ``sim`` (defaults: paper height, 240 Hz)."""
    p = params or BodyParams()
    c = sim or SimConfig()
    return f"""<mujoco model="robosaber_humanoid">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{c.timestep_s:.8g}" integrator="implicitfast" iterations="{c.iterations}"
          ls_iterations="{c.ls_iterations}" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="4M"/>
  <default>
    <geom contype="1" conaffinity="1" condim="3" friction="1.0 0.05 0.01" solref="0.02 1"/>
    <default class="hinge">
      <joint type="hinge" armature="0.02" damping="1" limited="true"/>
    </default>
    <default class="saber">
      <geom type="capsule" size="0.012" contype="0" conaffinity="0" density="0" group="3" rgba="0.2 0.4 1 0.6"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 0" contype="1" conaffinity="1"/>
{_body_xml("Pelvis", p, 2)}
  </worldbody>
  <contact>
{_excludes_xml()}
  </contact>
  <actuator>
{_actuators_xml()}
  </actuator>
</mujoco>
"""


def _excludes_xml() -> str:
    # Body-body contacts only matter with the floor; self-collision between limbs would need more
    # solver iterations per world (mujoco_warp sizes nconmax by it) for little benefit here.
    lines = []
    for i, a in enumerate(BODY_NAMES):
        for b in BODY_NAMES[i + 1:]:
            lines.append(f'    <exclude body1="{a}" body2="{b}"/>')
    return "\n".join(lines)


@lru_cache(maxsize=32)
def _build_cached(params: BodyParams, sim: SimConfig) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(humanoid_xml(params, sim))


def build_model(params: BodyParams | None = None, sim: SimConfig | None = None) -> mujoco.MjModel:
    """Compiled ``MjModel`` of the humanoid (a fresh copy each call: callers may edit it)."""
    return _copy(_build_cached(params or BodyParams(), sim or SimConfig()))


def _copy(m: mujoco.MjModel) -> mujoco.MjModel:
    import copy

    return copy.copy(m)


def total_mass(model: mujoco.MjModel) -> float:
    """Mass of all bodies (kg)."""
    return float(model.body_mass.sum())


def set_hand_mass_scale(model: mujoco.MjModel, base: BodyParams, scale: float) -> None:
    """Rescale both hands of ``model`` (built from ``base``) in place to ``scale`` times the
    reference hand mass, inertia along with it; for per-world variants of one geometry."""
    for hand in ("L_Hand", "R_Hand"):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, hand)
        ratio = scale / base.hand_mass_scale
        model.body_mass[bid] = base.mass_of(hand) * ratio
        model.body_inertia[bid] = _build_cached(base, SimConfig()).body_inertia[bid] * ratio


def ids(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Index arrays: ``bodies`` (24 body ids in BODY_NAMES order), ``track_sites`` (3),
    ``track_bodies`` (3), ``feet`` (ankle and toe bodies)."""
    bid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
    sid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n)  # noqa: E731
    return {
        "bodies": np.array([bid(n) for n in BODY_NAMES]),
        "track_sites": np.array([sid(n) for n in TRACK_SITES]),
        "track_bodies": np.array([bid(n) for n in TRACK_BODIES]),
        "feet": np.array([bid(n) for n in ("L_Ankle", "L_Toe", "R_Ankle", "R_Toe")]),
    }
