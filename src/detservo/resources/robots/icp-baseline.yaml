# The open-loop baseline of `detservo bench --method open-loop`, modelled on the ICP
# pipeline the paper compares against (Tschesche et al., Sections 2 and 4.2): stop, LiDAR
# line fit for the machine pose, drive there blind; stop, depth point cloud (RANSAC plane
# + ICP) for the belt / slide / shelf pose, drive there blind, grasp blind. Every figure
# here is detservo's choice (the paper states none); each measurement costs its
# standstill time and carries its error. Loaded by detservo.sim.openloop.load_baseline
# (strict keys). SI units.
lidar:                        # simulated 2D laser scanner at the base origin, ray-cast against the machine footprints
  standstill_s: 1.0           # s, stop + scan accumulation + line fit
  fov: 4.18879                # rad (240 deg)
  angle_step: 0.00628         # rad (0.36 deg)
  max_range: 5.6              # m
  range_sigma: 0.01           # m, per beam (Gaussian)
  face_gate: 0.10             # m, beams within this of the expected face line are fitted
approach_offset: 0.15         # m, the depth measurement is taken this far behind the base target
depth:                        # measurement model of the RGB-D plane + ICP stage (stated noise, not a point cloud)
  standstill_s: 2.5           # s, stop + point cloud capture + RANSAC + ICP
  sigma_forward: 0.004        # m, error along the camera axis (depth)
  sigma_lateral: 0.003        # m, error across it
  sigma_z: 0.002              # m
  sigma_yaw: 0.015            # rad, of the face normal
  fail_prob: 0.0              # 1, ICP does not converge: the attempt fails
move_timeout_s: 20.0          # s, each blind base move
align_timeout_s: 10.0         # s, gripper to its target
