# Stage A of the paper: three non-moving obstacles that block key pathways, plus four
# moving ones. The paper ships no world for it; this is our design (docs/STAGES.md):
# two boxes close the passages along the top and bottom walls between the quadrants, a
# third stands between the left quadrants, and the movers are the stage-B loops mover1,
# mover3, mover4 and mover6, which never come within 0.05 m of a box (tests prove it).
name: A
description: three static boxes between the quadrants and four moving cylinders (paper stage A)
arena_half_width: 2.35
static_boxes:
  # top wall, between the two upper quadrants (0.10 m gap to the wall: closed)
  - {center: [-0.1, 1.75], half_size: [0.6, 0.5]}
  # bottom wall, between the two lower quadrants (0.15 m gap to the wall: closed)
  - {center: [-0.05, -1.95], half_size: [0.55, 0.25]}
  # free-standing, between the two left quadrants
  - {center: [-1.2, -0.1], half_size: [0.15, 0.45]}
movers:
  - name: mover1
    radius: 0.16
    period: 160.0
    keyframes:
      [[0, 2, 2],
      [10, 1.5, 1],
      [50, -1.5, 1],
      [70, -1.7, -1],
      [90, -1.5, 1],
      [130, 1.5, 1],
      [140, 2, 2],
      [160, 2, 2]]
  - name: mover3
    radius: 0.16
    period: 165.0
    keyframes:
      [[0, 2, -2],
      [10, 1, -1.8],
      [40, 0, -1],
      [55, -1.5, -2],
      [85, -0.5, -0.5],
      [110, 2, -2],
      [130, 1, 0],
      [145, 0, -1],
      [165, 2, -2]]
  - name: mover4
    radius: 0.16
    period: 170.0
    keyframes:
      [[0, -2, 2],
      [10, -2, -1.2],
      [30, 0, -0.7],
      [40, -2, 2],
      [60, -2, -1.2],
      [80, 0, -0.7],
      [110, -2, 2],
      [130, -2, -1.2],
      [150, 0, -0.7],
      [170, -2, 2]]
  - name: mover6
    radius: 0.16
    period: 170.0
    keyframes:
      [[0, 2, 0],
      [10, 1, 0],
      [40, 1, 2],
      [55, 0.5, 0],
      [85, 2, 2],
      [120, -2, -1.8],
      [130, -1, -1.8],
      [145, -0.5, 1],
      [170, 2, 0]]
