# The RoboCup 2022 Grasping Challenge (Tschesche et al., Section 4.2): on the challenge
# layout, carry a workpiece from each machine's output to the same machine's input,
# three times per machine (a human puts a new one at the output). One chained run:
# every task starts where the previous one ended (odometry restarts from the true
# pose: detservo's simplification); the total time is the sum of the task times.
# The start pose is detservo's choice (the field centre, facing +x).
name: grasping-challenge
layout: grasping-challenge
mode: chain
starts:
  - [-2.5, 2.5, 0.0]
tasks:
  - pick:C-BS:output
  - put:C-BS:input
  - pick:C-BS:output
  - put:C-BS:input
  - pick:C-BS:output
  - put:C-BS:input
  - pick:C-CS1:output
  - put:C-CS1:input
  - pick:C-CS1:output
  - put:C-CS1:input
  - pick:C-CS1:output
  - put:C-CS1:input
  - pick:C-RS1:output
  - put:C-RS1:input
  - pick:C-RS1:output
  - put:C-RS1:input
  - pick:C-RS1:output
  - put:C-RS1:input
