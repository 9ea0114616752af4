# Laid over detservo's shipped node.yaml (detservo ros2 --print-config): a robot whose
# drivers publish under their own names. Only what differs is written.
topics:
  image: {name: robotino/camera/image_raw}
  compressed_image: {name: ""}          # the robot sends raw frames only
  detections_in: {name: ""}             # the node runs the model itself
  odometry: {name: robotino/odom}
  joint_states: {name: robotino/gripper/joint_states}
  cmd_vel: {name: robotino/cmd_vel}
  gripper_command: {name: robotino/gripper/command}
frames:
  odom: robotino/odom
  camera: robotino/camera_optical
