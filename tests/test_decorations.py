"""The renderer's decorations (reference path, trail, markers) are geoms of no model object, whatever
the scene's free slot held before (mjv_initGeom leaves objtype, objid and category as they were)."""
from __future__ import annotations

import mujoco
import numpy as np

from ucat_twin.viz.overlays import add_line, add_sphere


def test_a_decoration_in_a_reused_slot_belongs_to_no_model_geom():
    m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=".1"/></worldbody></mujoco>')
    scn = mujoco.MjvScene(m, 8)
    for i in range(2):  # the slots hold an old geom of the model, as memory of an earlier scene may
        g = scn.geoms[i]
        g.objtype, g.objid, g.category = mujoco.mjtObj.mjOBJ_GEOM, 0, mujoco.mjtCatBit.mjCAT_DYNAMIC
    add_line(scn, np.zeros(3), np.ones(3), (1.0, 0.0, 0.0, 1.0), 2.0)
    add_sphere(scn, np.zeros(3), 0.05, (0.0, 1.0, 0.0, 1.0))
    assert scn.ngeom == 2
    for g, kind in zip(scn.geoms[:2], (mujoco.mjtGeom.mjGEOM_LINE, mujoco.mjtGeom.mjGEOM_SPHERE)):
        assert g.type == kind and g.objtype == mujoco.mjtObj.mjOBJ_UNKNOWN and g.objid == -1
        assert g.category == mujoco.mjtCatBit.mjCAT_DECOR
