"""What a rendered clip draws besides the humanoid: notes with their cut arrows, bombs, walls, and
the two sabers in their colours, added to a MuJoCo ``MjvScene`` frame by frame.

Frame: the TorchSaber frame (+x forward from the player toward the incoming objects, +y left, z up,
metres). Objects fly toward the player along -x at the map's note jump speed (NJS, m/s): an object
due at song time ``t_obj`` sits at ``x = hit_x + (t_obj - t) * njs`` at song time ``t``, on the grid
of :func:`robosaber.torchsaber.geometry.lane_y` / ``layer_z`` and, for walls,
``wall_box`` (extent across and up) and ``wall_x`` (near and far faces).

Notes are 0.4 m cubes, red for colour 0 (left saber) and blue for colour 1, with a white chevron
on the face the player sees pointing the way to cut (a white dot for any-direction notes); bombs
are dark spheres; walls are translucent red-pink boxes. Runs in the render child process only
(``robosaber.tracker.render``), where ``MUJOCO_GL`` was set before mujoco was imported.
"""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np

NOTE_RGBA = {0: (0.85, 0.1, 0.1, 1.0), 1: (0.1, 0.35, 0.95, 1.0)}
SABER_RGBA = {"left_saber_blade": (1.0, 0.15, 0.15, 0.9), "right_saber_blade": (0.2, 0.5, 1.0, 0.9)}
ARROW_RGBA = (1.0, 1.0, 1.0, 1.0)
BOMB_RGBA = (0.12, 0.12, 0.14, 1.0)
WALL_RGBA = (0.95, 0.25, 0.35, 0.35)
NOTE_SIZE_M = 0.4  # edge of a note cube, as in the game
BOMB_RADIUS_M = 0.2
#: Objects are drawn from this far ahead (s) until they pass the hit plane.
SHOW_AHEAD_S = 1.5


def colour_sabers(model: mujoco.MjModel) -> None:
    """The left blade red, the right blue (the model's blades share one colour), and thicker so a
    640x480 frame shows them."""
    for name, rgba in SABER_RGBA.items():
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
        if gid >= 0:
            model.geom_rgba[gid] = rgba
            model.geom_size[gid, 0] = max(model.geom_size[gid, 0], 0.02)


def _geom(scene: mujoco.MjvScene, kind: int, size, pos, mat, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, dtype=np.float64),
                        np.asarray(pos, dtype=np.float64), np.asarray(mat, dtype=np.float64).reshape(-1),
                        np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def _bar(scene: mujoco.MjvScene, a: np.ndarray, b: np.ndarray, width: float, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1),
                        np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, width, np.asarray(a, dtype=np.float64),
                         np.asarray(b, dtype=np.float64))
    scene.ngeom += 1


def cut_vector(rot_deg: float) -> np.ndarray:
    """Unit cut direction in the note's face plane (y, z) for a note frame turned ``rot_deg``
    degrees about +x (``robosaber.torchsaber.geometry.note_rotation_deg``): local up turned."""
    r = np.radians(rot_deg)
    return np.array([0.0, -np.sin(r), np.cos(r)])


def add_note(scene: mujoco.MjvScene, pos: np.ndarray, colour: int, rot_deg: float, dot: bool) -> None:
    """A note cube at ``pos`` with its cut chevron (or dot) on the -x face."""
    h = NOTE_SIZE_M / 2
    _geom(scene, mujoco.mjtGeom.mjGEOM_BOX, [h] * 3, pos, np.eye(3), NOTE_RGBA.get(int(colour), (0.8, 0.8, 0.8, 1.0)))
    face = np.asarray(pos, dtype=np.float64) - np.array([h + 0.01, 0.0, 0.0])
    if dot:
        _geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [0.05] * 3, face, np.eye(3), ARROW_RGBA)
        return
    u = cut_vector(rot_deg)
    side = np.array([0.0, -u[2], u[1]])  # u turned 90 degrees in the face plane
    tip = face + 0.12 * u
    for s in (1.0, -1.0):
        _bar(scene, tip, face - 0.02 * u + s * 0.13 * side, 0.025, ARROW_RGBA)


def add_objects(scene: mujoco.MjvScene, objs: Mapping[str, np.ndarray], t: float, njs: float, hit_x: float) -> None:
    """Every object of ``objs`` (arrays from ``ClipNotes.arrays``) in flight at song time ``t``."""
    if "note_t" in objs:
        dt = objs["note_t"] - t
        for j in np.nonzero((dt > -0.03) & (dt < SHOW_AHEAD_S))[0]:
            pos = (hit_x + dt[j] * njs, objs["note_y"][j], objs["note_z"][j])
            add_note(scene, np.array(pos), int(objs["note_c"][j]), float(objs["note_rot"][j]), bool(objs["note_dot"][j]))
    if "bomb_t" in objs:
        dt = objs["bomb_t"] - t
        for j in np.nonzero((dt > -0.03) & (dt < SHOW_AHEAD_S))[0]:
            pos = (hit_x + dt[j] * njs, objs["bomb_y"][j], objs["bomb_z"][j])
            _geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [BOMB_RADIUS_M] * 3, pos, np.eye(3), BOMB_RGBA)
    if "wall_t" in objs:
        dt = objs["wall_t"] - t
        for j in np.nonzero((dt < SHOW_AHEAD_S) & (dt + objs["wall_d"] > -0.1))[0]:
            near, far = hit_x + dt[j] * njs, hit_x + (dt[j] + objs["wall_d"][j]) * njs
            lo = np.array([max(near, -1.0), objs["wall_y0"][j], objs["wall_z0"][j]])
            hi = np.array([far, objs["wall_y1"][j], objs["wall_z1"][j]])
            if hi[0] > lo[0]:
                _geom(scene, mujoco.mjtGeom.mjGEOM_BOX, (hi - lo) / 2, (hi + lo) / 2, np.eye(3), WALL_RGBA)
