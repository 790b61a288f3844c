"""Fixed layout of the simulated workspace (base frame = world frame, metres).

The Panda's base sits at the origin on the table-top plane (z = 0), at the table's near edge;
+x points away from the robot across the table, +z up.
"""

import numpy as np

TABLE_SIZE = (0.8, 1.0)              #: table top extent along x and y (paper: 0.8 x 1.0 m)
TABLE_CENTER_XY = (0.45, 0.0)        #: table top centre; spans x in [0.05, 0.85], y in [-0.5, 0.5]
TABLE_THICKNESS = 0.05               #: slab thickness below z = 0
WORKSPACE_MIN = np.array([0.30, -0.25, 0.0])   #: where scene objects are placed (xy box)
WORKSPACE_MAX = np.array([0.65, 0.25, 0.0])
SUPPORT_HEIGHT = 0.05                #: knives and scissors rest on a support this high (paper, after OSTG)
INITIAL_CAMERA_EYE = np.array([0.45, 0.0, 0.50])   #: top-down initial view over the workspace
INITIAL_CAMERA_TARGET = np.array([0.45, 0.0, 0.0])
