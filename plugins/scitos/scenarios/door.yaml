# The paper's door traversal scenario (Figure 2): a 1.0 m opening between two
# 2.5 m walls. World frame as in docs/conventions.md: the door on y = 0, its
# centre at the origin, the robot approaching from y < 0 towards +y.
name: door
description: One 1.0 m opening between two 2.5 m walls (the paper's Figure 2).
doors:
  - centre: [0.0, 0.0]
    normal: [0.0, 1.0]
    width: 1.0
    wall_length: 2.5
walls: []            # extra wall segments [x1, y1, x2, y2], e.g. an arena
# Start regions (Figure 6). x, y: ranges in metres; heading: degrees ccw from +x,
# jitter: uniform +- degrees. A: training region, the door always visible and the
# robot facing the door's direction. B: further away and more oblique.
regions:
  A:
    boxes: [{x: [-1.0, 1.0], y: [-2.4, -1.4]}]
    heading: 90.0
    jitter: 10.0
  B:
    boxes: [{x: [-2.2, -1.2], y: [-2.8, -1.8]}, {x: [1.2, 2.2], y: [-2.8, -1.8]}]
    heading: 90.0
    jitter: 20.0
