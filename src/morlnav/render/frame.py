"""Top-down RGB frames of the world, drawn with Pillow (fast enough for every step)."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw

BACKGROUND = (245, 245, 240)
WALL = (60, 60, 60)
BOX = (230, 120, 170)  # the paper draws static obstacles pink
MOVER = (250, 250, 250)
MOVER_EDGE = (90, 90, 90)
ROBOT = (40, 90, 200)
HEADING = (255, 255, 255)
RAY = (255, 140, 0)
GOAL = (220, 30, 30)
ROBOT_RADIUS = 0.105  # TurtleBot3 Burger footprint, for drawing only


class Canvas:
    """World-to-pixel mapping for a square arena of half width ``half``."""

    def __init__(self, half: float, size: int = 480, margin: float = 0.15):
        self.half = half
        self.size = size
        self.scale = size / (2.0 * (half + margin))
        self.offset = half + margin
        self.image = Image.new("RGB", (size, size), BACKGROUND)
        self.draw = ImageDraw.Draw(self.image)

    def px(self, x: float, y: float) -> tuple[float, float]:
        return ((x + self.offset) * self.scale, (self.offset - y) * self.scale)

    def circle(self, x, y, r, fill, outline=None, width=1):
        cx, cy = self.px(x, y)
        rr = r * self.scale
        self.draw.ellipse([cx - rr, cy - rr, cx + rr, cy + rr], fill=fill, outline=outline, width=width)

    def rect(self, x0, y0, x1, y1, fill=None, outline=None, width=1):
        a = self.px(x0, y1)
        b = self.px(x1, y0)
        self.draw.rectangle([a, b], fill=fill, outline=outline, width=width)

    def line(self, x0, y0, x1, y1, fill, width=1):
        self.draw.line([self.px(x0, y0), self.px(x1, y1)], fill=fill, width=width)


def draw_world(half, boxes, movers=(), mover_radius=(), size: int = 480) -> Canvas:
    """A canvas with walls, static boxes and movers drawn."""
    c = Canvas(half, size)
    wall = max(2, int(0.05 * c.scale))
    c.rect(-half, -half, half, half, outline=WALL, width=wall)
    for cx, cy, hx, hy in np.asarray(boxes).reshape(-1, 4):
        c.rect(cx - hx, cy - hy, cx + hx, cy + hy, fill=BOX, outline=WALL)
    for (x, y), r in zip(np.asarray(movers).reshape(-1, 2), np.asarray(mover_radius).reshape(-1), strict=True):
        c.circle(x, y, r, fill=MOVER, outline=MOVER_EDGE, width=2)
    return c


def draw_frame(half, boxes, movers, mover_radius, pos, heading, goal, ranges=None,
               goal_threshold: float = 0.2, size: int = 480, trail=None) -> np.ndarray:
    """One RGB frame ``(size, size, 3)`` uint8: world, LiDAR rays, goal, robot and heading."""
    c = draw_world(half, boxes, movers, mover_radius, size)
    x, y = float(pos[0]), float(pos[1])
    if ranges is not None:
        n = len(ranges)
        for i, r in enumerate(np.asarray(ranges, dtype=float)):
            a = heading + 2.0 * math.pi * i / n
            c.line(x, y, x + r * math.cos(a), y + r * math.sin(a), fill=RAY)
    if trail is not None and len(trail) > 1:
        pts = [c.px(float(px), float(py)) for px, py in trail]
        c.draw.line(pts, fill=ROBOT, width=2)
    c.circle(float(goal[0]), float(goal[1]), goal_threshold, fill=GOAL)
    c.circle(x, y, ROBOT_RADIUS, fill=ROBOT)
    c.line(x, y, x + 1.6 * ROBOT_RADIUS * math.cos(heading), y + 1.6 * ROBOT_RADIUS * math.sin(heading),
           fill=HEADING, width=max(2, int(0.03 * c.scale)))
    return np.asarray(c.image, dtype=np.uint8)
