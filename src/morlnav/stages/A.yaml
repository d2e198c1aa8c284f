# Stage A of the paper: three non-moving obstacles that block key pathways, plus four
# moving ones. The paper ships no world for it; this is our design (docs/STAGES.md):
# three free-standing boxes on the crossings between the quadrants, and stage B's loops
# mover1-mover4, which never come within 0.02 m of a box (tests/test_stages.py proves it).
name: A
description: three static boxes between the quadrants and four moving cylinders (paper stage A)
arena_half_width: 2.35
static_boxes:
  # between the two right quadrants
  - {center: [1.1, 0.6], half_size: [0.3, 0.2]}
  # at the centre, where the four quadrants meet
  - {center: [0.2, -0.1], half_size: [0.2, 0.2]}
  # between the two left quadrants
  - {center: [-1.1, -0.2], half_size: [0.2, 0.4]}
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
  - name: mover2
    radius: 0.16
    period: 140.0
    keyframes:
      [[0, -2, -2],
      [10, -1.3, -1.8],
      [40, 0.5, 1.5],
      [55, -1.7, 1.5],
      [85, 1.5, -0.2],
      [100, 1.5, -2],
      [110, 0, -1.5],
      [115, -0.5, -1],
      [120, -1, -1.5],
      [125, -1.5, -1.9],
      [130, -2, -2],
      [140, -2, -2]]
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
