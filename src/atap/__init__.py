"""atap: task-oriented grasping with affordance-targeted active perception (ATAP).

Layers (imports point downward only): cli → eval / episode → planning, grasping → perception
→ geometry. ``atap.sim`` (PyBullet world) is imported only by ``eval``, ``episode``, ``cli`` (``atap scene show``) and tests.
"""

__version__ = "0.2.0"
