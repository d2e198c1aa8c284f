# Stage B of the paper: six moving cylinders, no static obstacles.
# The loops are the reference Gazebo world 'stage 6' (TurtleBot3 DRL navigation).
name: B
description: six moving cylinders on looping paths, no static obstacles (paper stage B)
arena_half_width: 2.35
static_boxes: []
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
  - name: mover5
    radius: 0.16
    period: 205.0
    keyframes:
      [[0, -2, 0],
      [10, -1.3, 1],
      [40, 0.5, 2],
      [55, -2, 2],
      [85, -2, -1],
      [110, 0, 0],
      [125, 2, 0],
      [145, 1, -2],
      [170, 0, 0],
      [185, 0, 2],
      [205, -2, 0]]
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
