# detservo ros2: the node's topics, frames and QoS. A file given with --config is laid
# over this one (mappings merge key by key); every key must be one of these.
#
# qos: sensor   = best effort, keep last 5, volatile (ROS 2's sensor-data profile)
#      reliable = reliable, keep last 10, volatile (ROS 2's default profile)
# A name "" turns an optional input off (image, compressed_image, detections_in,
# nav_status). Each topic's type is fixed by its role: it is stated here so that the
# file says what is on the wire, and a file naming another type is refused.
topics:
  # inputs
  image: {name: camera/image_raw, type: sensor_msgs/msg/Image, qos: sensor}
  compressed_image:
    {name: camera/image_raw/compressed, type: sensor_msgs/msg/CompressedImage, qos: sensor}
  detections_in: {name: detections_in, type: vision_msgs/msg/Detection2DArray, qos: sensor}
  odometry: {name: odom, type: nav_msgs/msg/Odometry, qos: sensor}
  joint_states: {name: gripper/joint_states, type: sensor_msgs/msg/JointState, qos: sensor}
  nav_status: {name: servo/nav_status, type: std_msgs/msg/String, qos: reliable}
  task: {name: servo/task, type: std_msgs/msg/String, qos: reliable}
  # outputs
  cmd_vel: {name: cmd_vel, type: geometry_msgs/msg/Twist, qos: reliable}
  nav_goal: {name: goal_pose, type: geometry_msgs/msg/PoseStamped, qos: reliable}
  gripper_command: {name: gripper/command, type: sensor_msgs/msg/JointState, qos: reliable}
  fingers: {name: gripper/fingers, type: std_msgs/msg/String, qos: reliable}
  detections: {name: servo/detections, type: vision_msgs/msg/Detection2DArray, qos: sensor}
  target_pose: {name: servo/target_pose, type: geometry_msgs/msg/PoseStamped, qos: sensor}
  state: {name: servo/state, type: std_msgs/msg/String, qos: reliable}
  result: {name: servo/result, type: std_msgs/msg/String, qos: reliable}
frames:
  odom: odom          # odometry frame: goal_pose, target_pose
  camera: camera      # the camera's optical frame: detections
# the gripper's three axes (x, y, z; m) in joint_states and gripper_command
gripper_joints: [gripper_x, gripper_y, gripper_z]
