"""Where MuJoCo draws a robot's meshes: the world vertices of each mesh geom of a scene."""

from __future__ import annotations

import mujoco
import numpy as np


def drawn_vertices(scene: mujoco.MjModel, data: mujoco.MjData, index: int) -> np.ndarray:
    """
    Return the world vertices (n, 3) [m] of mesh ``link_mesh_<index>`` as `data` places it.

    The one mesh geom of that mesh: its vertices in MuJoCo's mesh frame, rotated and moved by
    the geom's pose in `data` (after ``mj_kinematics``).
    """
    mesh_id = scene.mesh(f'link_mesh_{index}').id
    geom = int(np.flatnonzero((scene.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
                              & (scene.geom_dataid == mesh_id))[0])
    start, count = scene.mesh_vertadr[mesh_id], scene.mesh_vertnum[mesh_id]
    return (data.geom_xpos[geom]
            + scene.mesh_vert[start:start + count] @ data.geom_xmat[geom].reshape(3, 3).T)
