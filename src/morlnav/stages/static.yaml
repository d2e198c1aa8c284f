# Stage A's three static boxes alone, no movers: the static part of the problem.
name: static
description: stage A's three static boxes, no moving obstacles
arena_half_width: 2.35
static_boxes:
  # between the two right quadrants
  - {center: [1.1, 0.6], half_size: [0.3, 0.2]}
  # at the centre, where the four quadrants meet
  - {center: [0.2, -0.1], half_size: [0.2, 0.2]}
  # between the two left quadrants
  - {center: [-1.1, -0.2], half_size: [0.2, 0.4]}
movers: []
