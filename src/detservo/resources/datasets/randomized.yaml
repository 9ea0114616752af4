# The randomized-world dataset spec (detservo data synth --config randomized-synth): the RCLL
# classes, with the sizes and meaning of rcll.yaml, then the generic shapes of the randomized
# world. A generic shape's size varies from object to object (randomized-synth.yaml, randomize.
# shapes): its width and height here are nominal (the middle of the drawn ranges, metres), not
# a size to triangulate with.
name: randomized
classes:
  - {name: workpiece, width: 0.040, height: 0.025}
  - {name: conveyor, width: 0.030, height: 0.020}
  - {name: slide, width: 0.0585, height: 0.020}
  - {name: ball, width: 0.20, height: 0.20}         # sphere, radius 0.03-0.25 m
  - {name: box, width: 0.30, height: 0.30}          # cuboid, sides 0.05-0.6 m
  - {name: cylinder, width: 0.25, height: 0.40}     # radius 0.04-0.25 m, height 0.08-0.8 m
  - {name: post, width: 0.07, height: 1.60}         # cylinder or square prism, 1.0-2.2 m tall
  - {name: person, width: 0.45, height: 1.72}       # capsule, radius 0.17-0.28 m, 1.5-1.95 m tall
provenance:
  source: RCLL rulebook and the paper-era robot configuration (RCLL classes); detservo's
    randomized world (generic shapes)
