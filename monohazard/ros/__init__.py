"""The live ROS node: a ROS-free core plus thin front ends (docs/ROS.md).

- :mod:`monohazard.ros.fields` -- ROS message fields <-> numpy (images, poses, camera_info,
  OccupancyGrid fields), no ROS imports;
- :mod:`monohazard.ros.core` -- :class:`~monohazard.ros.core.HazardNodeCore`: decoded frames
  and poses in, OccupancyGrid field data out, no ROS imports;
- :mod:`monohazard.ros.ros1` -- the rospy front end (``monohazard ros``).
"""
