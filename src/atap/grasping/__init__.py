"""Grasping: grasp generators (single-view default) and task-oriented ranking Q(g) (paper Sec. IV.D).

Never imports :mod:`atap.sim`: generators see only base-frame point clouds.
"""

from atap.grasping.antipodal import (AntipodalGraspGenerator, estimate_normals, find_opposite_points,
                                     friction_cone_cosines, friction_cone_ok, orient_normals)
from atap.grasping.config import AntipodalConfig, RankingConfig
from atap.grasping.gripper import PANDA_HAND, PandaHandGeometry, hand_min_height, points_in_gripper
from atap.grasping.ranking import (RankedGrasp, d_cen, d_near, grasp_score_Q, phi_cen, phi_near, rank_grasps,
                                   rank_grasps_with_info)
from atap.grasping.registry import GRASP_GENERATORS, make_grasp_generator
from atap.grasping.types import GraspCandidate, GraspGenerator

__all__ = [
    "AntipodalConfig", "AntipodalGraspGenerator", "GRASP_GENERATORS", "GraspCandidate", "GraspGenerator",
    "PANDA_HAND", "PandaHandGeometry", "RankedGrasp", "RankingConfig", "d_cen", "d_near", "estimate_normals",
    "find_opposite_points", "friction_cone_cosines", "friction_cone_ok", "grasp_score_Q", "hand_min_height",
    "make_grasp_generator", "orient_normals", "phi_cen", "phi_near", "points_in_gripper", "rank_grasps",
    "rank_grasps_with_info",
]
