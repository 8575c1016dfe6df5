# Two consecutive narrow openings (the paper's Figure 15): 0.70 m, then 0.80 m,
# for a robot of 0.60 m diameter. The robot crosses the first door line (y = 0)
# and then the second (y = 2.0).
name: two_doors
description: Two consecutive openings of 0.70 m and 0.80 m, 2.0 m apart (the paper's Figure 15).
doors:
  - centre: [0.0, 0.0]
    normal: [0.0, 1.0]
    width: 0.70
    wall_length: 2.5
  - centre: [0.0, 2.0]
    normal: [0.0, 1.0]
    width: 0.80
    wall_length: 2.5
walls: []
# Starts a little further back than for the 1.0 m door: with 5 cm to spare on each side
# the robot needs the run-up to align with the normal before the first opening.
regions:
  A:
    boxes: [{x: [-0.6, 0.6], y: [-2.6, -1.8]}]
    heading: 90.0
    jitter: 10.0
  B:
    boxes: [{x: [-2.2, -1.2], y: [-2.8, -1.8]}, {x: [1.2, 2.2], y: [-2.8, -1.8]}]
    heading: 90.0
    jitter: 20.0
