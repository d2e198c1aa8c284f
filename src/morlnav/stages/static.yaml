# Stage A's three static boxes alone, no movers: the static part of the problem.
name: static
description: stage A's three static boxes, no moving obstacles
arena_half_width: 2.35
static_boxes:
  # top wall, between the two upper quadrants (0.10 m gap to the wall: closed)
  - {center: [-0.1, 1.75], half_size: [0.6, 0.5]}
  # bottom wall, between the two lower quadrants (0.15 m gap to the wall: closed)
  - {center: [-0.05, -1.95], half_size: [0.55, 0.25]}
  # free-standing, between the two left quadrants
  - {center: [-1.2, -0.1], half_size: [0.15, 0.45]}
movers: []
