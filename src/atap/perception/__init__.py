"""Perception: task parsing, masks, target cloud, occluder boxes, shape prior, registration, affordance.

Sees only :class:`atap.observation.Observation`; never imports :mod:`atap.sim`.
"""
