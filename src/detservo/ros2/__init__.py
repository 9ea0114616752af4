"""The servo as a ROS 2 node, over DDS (``detservo ros2``; the ``ros2`` extra).

ROS 2 on ``rmw_cyclonedds_cpp`` is DDS underneath: a participant that names its topics
``rt/<name>``, its types ``<pkg>::msg::dds_::<Type>_`` and writes XCDR1 little-endian
samples is a node of the graph. :mod:`~detservo.ros2.msgs` has the messages,
:mod:`~detservo.ros2.config` the topics, frames and QoS (``resources/ros2/node.yaml``),
:mod:`~detservo.ros2.node` the node's logic (messages in, :class:`VisualServo` cycle,
messages out; transport-free), :mod:`~detservo.ros2.dds` runs it on Cyclone DDS and
:mod:`~detservo.ros2.rclpy_node` on rclpy where ROS 2 is installed.
"""
