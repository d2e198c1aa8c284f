"""Pure-JAX 2-D geometry: ray casting and exact clearance.

Shapes: the arena is the square ``|x|, |y| <= half`` seen from inside; static boxes are
axis-aligned, rows ``(cx, cy, hx, hy)``; movers are circles (centres ``(M, 2)``, radii
``(M,)``). Ray functions take one origin ``(2,)`` and unit directions ``(N, 2)`` and
return the distance to the first surface along each ray (``inf`` when nothing is hit).
Clearances are signed distances from a point to the nearest surface (negative inside).
Empty box or mover arrays are allowed: their minima are ``inf``.
"""

from __future__ import annotations

import jax.numpy as jnp

_TINY = 1e-12


def _safe_inverse(d):
    """1/d with zero components replaced by a huge value of the right sign (never NaN)."""
    d = jnp.where(jnp.abs(d) < _TINY, jnp.where(d < 0, -_TINY, _TINY), d)
    return 1.0 / d


def ray_arena(origin, dirs, half):
    """Distance from ``origin`` (inside the square) to the wall along each direction."""
    inv = _safe_inverse(dirs)  # (N, 2)
    # Exit through the face the direction points at: +half if d > 0 else -half.
    face = jnp.where(dirs >= 0, half, -half)
    t = (face - origin[None, :]) * inv
    return jnp.maximum(jnp.min(t, axis=-1), 0.0)


def ray_boxes(origin, dirs, boxes):
    """Distance to the nearest axis-aligned box along each direction (slab method).

    A ray that starts inside a box hits it at distance 0.
    """
    if boxes.shape[0] == 0:
        return jnp.full(dirs.shape[:1], jnp.inf, dtype=dirs.dtype)
    lo = boxes[:, :2] - boxes[:, 2:]  # (B, 2)
    hi = boxes[:, :2] + boxes[:, 2:]
    inv = _safe_inverse(dirs)[:, None, :]  # (N, 1, 2)
    t1 = (lo[None] - origin) * inv  # (N, B, 2)
    t2 = (hi[None] - origin) * inv
    t_near = jnp.max(jnp.minimum(t1, t2), axis=-1)  # (N, B)
    t_far = jnp.min(jnp.maximum(t1, t2), axis=-1)
    hit = (t_far >= jnp.maximum(t_near, 0.0))
    dist = jnp.where(hit, jnp.maximum(t_near, 0.0), jnp.inf)
    return jnp.min(dist, axis=-1)


def ray_circles(origin, dirs, centers, radii):
    """Distance to the nearest circle along each direction; 0 when starting inside one."""
    if centers.shape[0] == 0:
        return jnp.full(dirs.shape[:1], jnp.inf, dtype=dirs.dtype)
    oc = centers - origin  # (M, 2)
    # Projection of each centre on each ray, (N, M); elementwise, not a matmul: K = 2 is
    # far too small for a dot kernel under vmap.
    b = dirs[:, 0:1] * oc[None, :, 0] + dirs[:, 1:2] * oc[None, :, 1]
    c = jnp.sum(oc * oc, axis=-1) - radii**2  # (M,), < 0 when the origin is inside
    disc = b * b - c[None, :]
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    t = b - sq
    hit = (disc >= 0.0) & (t >= 0.0)
    dist = jnp.where(hit, t, jnp.inf)
    dist = jnp.where(c[None, :] < 0.0, 0.0, dist)
    return jnp.min(dist, axis=-1)


def clearance_arena(point, half):
    """Distance from a point to the nearest wall face (negative beyond a wall)."""
    return half - jnp.max(jnp.abs(point))


def clearance_boxes(point, boxes):
    """Signed distance from a point to the nearest axis-aligned box."""
    if boxes.shape[0] == 0:
        return jnp.asarray(jnp.inf, dtype=point.dtype)
    q = jnp.abs(point[None, :] - boxes[:, :2]) - boxes[:, 2:]  # (B, 2)
    outside = jnp.linalg.norm(jnp.maximum(q, 0.0), axis=-1)
    inside = jnp.minimum(jnp.max(q, axis=-1), 0.0)
    return jnp.min(outside + inside)


def clearance_circles(point, centers, radii):
    """Signed distance from a point to the nearest circle surface."""
    if centers.shape[0] == 0:
        return jnp.asarray(jnp.inf, dtype=point.dtype)
    return jnp.min(jnp.linalg.norm(centers - point[None, :], axis=-1) - radii)


def wrap_angle(a):
    """Wrap an angle to [-pi, pi)."""
    return (a + jnp.pi) % (2.0 * jnp.pi) - jnp.pi
