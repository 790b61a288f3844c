"""Replay of ROS 1 ``.bag`` and ROS 2 (sqlite3 / mcap) bags: eye-in-hand RGB-D frames as
:class:`atap.observation.Observation`; and the live ROS 1 planner node.

``atap plan --bag FILE`` and ``atap record --from-bag FILE OUT`` (docs/ros.md). Modules:

- :mod:`atap.ros.options`: :class:`~atap.ros.options.BagSpec` (topics, frames, sync tolerance) and its CLI options;
- :mod:`atap.ros.decode`: ``sensor_msgs`` images and camera info to numpy;
- :mod:`atap.ros.tf`: a /tf + /tf_static buffer with interpolation in time;
- :mod:`atap.ros.sync`: approximate-time matching of the image streams;
- :mod:`atap.ros.bag`: reading a bag (``rosbags``) into synchronized frames;
- :mod:`atap.ros.convert`: a session over a bag's frames, and a bag to a recording folder;
- :mod:`atap.ros.node_core`: the live planner (frames + instruction in, next view / grasp + status out), no middleware;
- :mod:`atap.ros.node`: the ROS 1 node over it (``atap ros-node``; Debian's rospy, imported only when it runs).

The optional dependency ``rosbags`` (``pip install -r requirements-ros.lock``) is imported only when a bag is
read, so this package imports without it. Nothing here imports the simulator.
"""
