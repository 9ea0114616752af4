# The RCLL dataset spec: the classes of the paper's detector, in its id order,
# with the physical sizes used to triangulate a box (metres; the widths of the paper-era
# robot configuration). width: the known width across the silhouette. height: the
# height above the support; the workpiece's is 0.025 m; for conveyor and slide the
# robot configuration gives none, and 0.02 m is the thickness of detservo's label boxes
# (the belt end and the slide's front, see detservo.scene.world).
name: rcll
classes:
  - {name: workpiece, width: 0.040, height: 0.025}
  - {name: conveyor, width: 0.030, height: 0.020}
  - {name: slide, width: 0.0585, height: 0.020}
provenance:
  source: RCLL rulebook and the paper-era robot configuration (see docs)
