# The paper's benchmark (Tschesche et al., Section 4.2; the start poses and the task
# order are those of the team's evaluation skills, fawkes-robotino evaluate_vs.lua /
# evaluate_icp.lua): 10 start poses x 10 tasks (7 picks, 3 puts) on C-BS, C-CS1 and
# C-RS1 of the evaluation layout. Attempt k is start k // 10, task k % 10, so
# `--attempts N` takes the first N. Each attempt is independent: a put starts with the
# workpiece in the gripper (detservo's simplification of "a successful pick is followed
# by the next put"); the drive back to the start pose and the 2 s pause after a pick
# are not timed, as in the paper. Poses: map frame, x, y in m, yaw in rad.
name: paper-100
layout: paper-evaluation
mode: attempts
starts:
  - [-0.5, 4.5, 3.141592653589793]
  - [-0.5, 4.5, -1.5707963267948966]
  - [-3.5, 3.5, 3.141592653589793]
  - [-3.5, 3.5, 0.0]
  - [-4.5, 1.5, -1.5707963267948966]
  - [-2.5, 1.5, 1.5707963267948966]
  - [-2.5, 1.5, 0.0]
  - [-2.5, 1.5, -1.5707963267948966]
  - [-0.5, 0.5, 3.141592653589793]
  - [-0.5, 0.5, 1.5707963267948966]
tasks:
  - pick:C-CS1:shelf-left
  - put:C-CS1:input
  - pick:C-RS1:output
  - put:C-RS1:input
  - pick:C-BS:input
  - put:C-RS1:slide
  - pick:C-CS1:shelf-middle
  - pick:C-BS:output
  - pick:C-CS1:shelf-right
  - pick:C-CS1:output
