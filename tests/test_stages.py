"""Stage files: loading by name, path and JSON; validation errors; the stage-A geometry proof;
start/goal sampling validity; make_params argument errors."""

from __future__ import annotations

import dataclasses
import json
import shutil
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from morlnav.sim import core
from morlnav.sim.params import make_params
from morlnav.sim.stage import StageError, available_stages, load_stage

SHIPPED = ("A", "B", "crowd", "empty", "static")


def _stage_file(name: str):
    return resources.files("morlnav") / "stages" / f"{name}.yaml"


def _raw(name: str) -> dict:
    return yaml.safe_load(_stage_file(name).read_text())


def _without_source(stage):
    return dataclasses.replace(stage, source="")


# ----------------------------------------------------------------------------- loading


def test_available_stages_are_the_shipped_files():
    assert available_stages() == sorted(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_stage_loads_by_name_and_by_path(name, tmp_path):
    by_name = load_stage(name)
    assert by_name.name == name
    assert by_name.arena_half_width == pytest.approx(2.35)
    raw = _raw(name)
    assert len(by_name.static_boxes) == len(raw.get("static_boxes") or [])
    assert len(by_name.movers) == len(raw.get("movers") or [])
    # every loop is closed: the last keyframe is at the period and back at the first point
    for mv in by_name.movers:
        assert mv.keyframes[0][0] == 0.0
        assert mv.keyframes[-1][0] == pytest.approx(mv.period)
        assert mv.keyframes[-1][1:] == pytest.approx(mv.keyframes[0][1:])

    path = tmp_path / f"copy_of_{name}.yaml"
    shutil.copyfile(str(_stage_file(name)), path)
    for arg in (path, str(path)):
        by_path = load_stage(arg)
        assert by_path.source == str(path)
        assert _without_source(by_path) == _without_source(by_name)

    # make_params accepts the path too and builds the same arrays
    p_name, p_path = make_params(name), make_params(path)
    for field in ("boxes", "mover_times", "mover_x", "mover_y", "mover_period", "mover_radius"):
        np.testing.assert_array_equal(np.asarray(getattr(p_name, field)), np.asarray(getattr(p_path, field)))
    assert p_path.stage_name == name


@pytest.mark.parametrize("name", ["A", "B"])
def test_json_stage_file_loads(name, tmp_path):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(_raw(name)))
    stage = load_stage(path)
    assert stage.source == str(path)
    assert _without_source(stage) == _without_source(load_stage(name))


def test_unknown_stage_name_lists_known_stages():
    with pytest.raises(StageError) as exc:
        load_stage("no_such_stage")
    msg = str(exc.value)
    assert "no_such_stage" in msg
    for name in SHIPPED:
        assert name in msg


def test_missing_stage_file_is_stage_error(tmp_path):
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(StageError, match="not found"):
        load_stage(path)


def test_stage_error_is_a_value_error():
    assert issubclass(StageError, ValueError)


# ----------------------------------------------------------------------------- malformed files


def _base() -> dict:
    return {
        "name": "t",
        "arena_half_width": 2.35,
        "static_boxes": [{"center": [0.0, 1.0], "half_size": [0.2, 0.3]}],
        "movers": [{"name": "m", "radius": 0.16, "period": 20.0,
                    "keyframes": [[0, 1.0, -1.0], [10, -1.0, -1.0]]}],
    }


def _mut_unknown_top(d):
    d["colour"] = "red"


def _mut_unknown_mover_key(d):
    d["movers"][0]["speed"] = 1.0


def _mut_missing_radius(d):
    del d["movers"][0]["radius"]


def _mut_period_text(d):
    d["movers"][0]["period"] = "fast"


def _mut_not_increasing(d):
    d["movers"][0]["keyframes"] = [[0, 1.0, -1.0], [10, -1.0, -1.0], [10, 0.0, 0.0]]


def _mut_decreasing(d):
    d["movers"][0]["keyframes"] = [[0, 1.0, -1.0], [10, -1.0, -1.0], [5, 0.0, 0.0]]


def _mut_first_not_zero(d):
    d["movers"][0]["keyframes"] = [[1, 1.0, -1.0], [10, -1.0, -1.0]]


def _mut_box_outside(d):
    d["static_boxes"][0] = {"center": [2.2, 0.0], "half_size": [0.2, 0.2]}


def _mut_box_missing_half_size(d):
    del d["static_boxes"][0]["half_size"]


def _mut_mover_outside(d):
    d["movers"][0]["keyframes"] = [[0, 1.0, -1.0], [10, 2.3, -1.0]]


def _mut_keyframes_past_period(d):
    d["movers"][0]["keyframes"] = [[0, 1.0, -1.0], [25, -1.0, -1.0]]


def _mut_negative_radius(d):
    d["movers"][0]["radius"] = -0.1


MALFORMED = [
    # (mutation, substrings the message must contain besides the file path)
    (_mut_unknown_top, ["colour"]),
    (_mut_unknown_mover_key, ["movers[0].speed"]),
    (_mut_missing_radius, ["movers[0].radius", "missing"]),
    (_mut_period_text, ["movers[0].period", "number"]),
    (_mut_not_increasing, ["movers[0].keyframes[2]"]),
    (_mut_decreasing, ["movers[0].keyframes[2]"]),
    (_mut_first_not_zero, ["movers[0].keyframes[0]", "t = 0"]),
    (_mut_box_outside, ["static_boxes[0]", "outside the arena"]),
    (_mut_box_missing_half_size, ["static_boxes[0].half_size"]),
    (_mut_mover_outside, ["movers[0].keyframes[1]", "outside the arena"]),
    (_mut_keyframes_past_period, ["movers[0].keyframes", "period"]),
    (_mut_negative_radius, ["movers[0].radius", "> 0"]),
]


def test_base_stage_for_mutations_is_valid(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text(yaml.safe_dump(_base()))
    stage = load_stage(path)
    assert len(stage.movers) == 1 and len(stage.static_boxes) == 1


@pytest.mark.parametrize("mutate,needles", MALFORMED, ids=[m.__name__[5:] for m, _ in MALFORMED])
@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_malformed_stage_names_field_and_file(mutate, needles, fmt, tmp_path):
    data = _base()
    mutate(data)
    path = tmp_path / f"bad_{mutate.__name__}.{fmt}"
    path.write_text(yaml.safe_dump(data) if fmt == "yaml" else json.dumps(data))
    with pytest.raises(StageError) as exc:
        load_stage(path)
    msg = str(exc.value)
    assert str(path) in msg
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"


@pytest.mark.parametrize("text", ["name: x\nmovers: [unclosed\n", "name: [x\n  : :\n"])
def test_invalid_yaml_names_file(text, tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text(text)
    with pytest.raises(StageError) as exc:
        load_stage(path)
    assert str(path) in str(exc.value)
    assert "parse" in str(exc.value)


def test_invalid_json_names_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"name": "x", "movers": [')
    with pytest.raises(StageError) as exc:
        load_stage(path)
    assert str(path) in str(exc.value)


def test_non_mapping_file_is_stage_error(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(StageError) as exc:
        load_stage(path)
    assert str(path) in str(exc.value)
    assert "mapping" in str(exc.value)


# ----------------------------------------------------------------------------- stage A proof


def _point_box_distance(p, box):
    (cx, cy), (hx, hy) = box.center, box.half_size
    dx = max(abs(p[0] - cx) - hx, 0.0)
    dy = max(abs(p[1] - cy) - hy, 0.0)
    return float(np.hypot(dx, dy))


def _point_segment_distance(q, a, b):
    q, a, b = (np.asarray(v, np.float64) for v in (q, a, b))
    ab = b - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else float(np.clip((q - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(q - (a + s * ab)))


def _segment_hits_box(a, b, box):
    """Liang-Barsky: does the closed segment a-b meet the closed box?"""
    (cx, cy), (hx, hy) = box.center, box.half_size
    lo, hi = 0.0, 1.0
    for p0, d, bmin, bmax in ((a[0], b[0] - a[0], cx - hx, cx + hx), (a[1], b[1] - a[1], cy - hy, cy + hy)):
        if d == 0.0:
            if p0 < bmin or p0 > bmax:
                return False
            continue
        t0, t1 = sorted(((bmin - p0) / d, (bmax - p0) / d))
        lo, hi = max(lo, t0), min(hi, t1)
        if lo > hi:
            return False
    return True


def _segment_box_distance(a, b, box):
    """Exact distance between a segment and an axis-aligned box: 0 if they meet, otherwise
    attained at a vertex of one of the two convex sets."""
    if _segment_hits_box(a, b, box):
        return 0.0
    (cx, cy), (hx, hy) = box.center, box.half_size
    corners = [(cx + sx * hx, cy + sy * hy) for sx in (-1, 1) for sy in (-1, 1)]
    return min([_point_box_distance(a, box), _point_box_distance(b, box)]
               + [_point_segment_distance(c, a, b) for c in corners])


def test_segment_box_distance_helper():
    from morlnav.sim.stage import Box

    box = Box((0.0, 0.0), (1.0, 0.5))
    assert _segment_box_distance((-2, 0), (2, 0), box) == 0.0  # straight through
    assert _segment_box_distance((0, 0), (0.1, 0.1), box) == 0.0  # inside
    assert _segment_box_distance((-2, 0.8), (2, 0.8), box) == pytest.approx(0.3)  # parallel above
    assert _segment_box_distance((2, 0), (3, 0), box) == pytest.approx(1.0)  # endpoint nearest
    # diagonal passing a corner: the corner (1, 0.5) is nearest to the line x + y = 2
    assert _segment_box_distance((2, 0), (0, 2), box) == pytest.approx(0.5 / np.sqrt(2))
    # diagonal that clips the corner region
    assert _segment_box_distance((1.2, 0), (0, 1.2), box) == 0.0


def _loop_samples(mover, dt=0.005):
    kf = np.asarray(mover.keyframes, np.float64)
    t = np.union1d(np.arange(0.0, mover.period, dt), kf[:, 0])
    return t, np.stack([np.interp(t, kf[:, 0], kf[:, 1]), np.interp(t, kf[:, 0], kf[:, 2])], axis=1)


def _sampled_box_distance(xy, box):
    (cx, cy), (hx, hy) = box.center, box.half_size
    dx = np.maximum(np.abs(xy[:, 0] - cx) - hx, 0.0)
    dy = np.maximum(np.abs(xy[:, 1] - cy) - hy, 0.0)
    return np.hypot(dx, dy)


def test_stage_a_movers_never_overlap_a_box():
    stage = load_stage("A")
    assert len(stage.static_boxes) == 3
    assert len(stage.movers) == 4
    for mv in stage.movers:
        kf = np.asarray(mv.keyframes, np.float64)
        assert kf[-1, 0] == pytest.approx(mv.period) and np.allclose(kf[-1, 1:], kf[0, 1:])  # closed loop
        max_speed = max(np.linalg.norm(kf[j + 1, 1:] - kf[j, 1:]) / (kf[j + 1, 0] - kf[j, 0])
                        for j in range(len(kf) - 1))
        _, xy = _loop_samples(mv)
        for b, box in enumerate(stage.static_boxes):
            exact = min(_segment_box_distance(kf[j, 1:], kf[j + 1, 1:], box) for j in range(len(kf) - 1))
            sampled = float(_sampled_box_distance(xy, box).min())
            # the exact minimum over the continuous path is a lower bound of every sample
            # and the samples (every 5 ms) come within the distance travelled in 5 ms of it
            assert sampled >= exact - 1e-9
            assert sampled <= exact + max_speed * 0.005 + 1e-9
            assert exact >= mv.radius + 0.02 - 1e-6, f"{mv.name} comes {exact:.3f} m from box {b}"
            assert sampled > mv.radius


def test_stage_a_proof_detects_overlaps():
    # the two B loops left out of A do cross A's boxes: the check above can fail
    a, b = load_stage("A"), load_stage("B")
    left_out = [m for m in b.movers if m.name not in {mv.name for mv in a.movers}]
    assert len(left_out) == 2
    for mv in left_out:
        kf = np.asarray(mv.keyframes, np.float64)
        exact = min(_segment_box_distance(kf[j, 1:], kf[j + 1, 1:], box)
                    for box in a.static_boxes for j in range(len(kf) - 1))
        _, xy = _loop_samples(mv)
        sampled = min(float(_sampled_box_distance(xy, box).min()) for box in a.static_boxes)
        assert exact < mv.radius and sampled < mv.radius


def test_stage_a_movers_are_four_stage_b_loops():
    a, b = load_stage("A"), load_stage("B")
    b_by_name = {m.name: m for m in b.movers}
    names = [m.name for m in a.movers]
    assert len(names) == 4 and len(set(names)) == 4
    for mv in a.movers:
        assert mv.name in b_by_name
        ref = b_by_name[mv.name]
        assert mv.radius == ref.radius
        assert mv.period == ref.period
        assert mv.keyframes == ref.keyframes
    # and the raw YAML keyframes are the same too (not just after loop closing)
    raw_a = {m["name"]: m for m in _raw("A")["movers"]}
    raw_b = {m["name"]: m for m in _raw("B")["movers"]}
    for name, m in raw_a.items():
        assert m == raw_b[name]


def test_simulator_moves_stage_a_movers_along_the_proved_paths():
    stage = load_stage("A")
    params = make_params("A")
    times = np.linspace(0.0, 400.0, 997).astype(np.float32)
    phase = jnp.zeros(params.n_movers, jnp.float32)
    sim = np.asarray(jax.jit(jax.vmap(lambda t: core.mover_positions(params, phase, t)))(times))
    for i, mv in enumerate(stage.movers):
        ref = np.array([mv.position(float(t)) for t in times])
        np.testing.assert_allclose(sim[:, i], ref, atol=2e-3)


# ----------------------------------------------------------------------------- start / goal sampling


def _np_static_clearance(stage, pts):
    half = stage.arena_half_width
    c = half - np.max(np.abs(pts), axis=1)
    for box in stage.static_boxes:
        (cx, cy), (hx, hy) = box.center, box.half_size
        ox, oy = np.abs(pts[:, 0] - cx) - hx, np.abs(pts[:, 1] - cy) - hy
        outside = np.hypot(np.maximum(ox, 0), np.maximum(oy, 0))
        inside = np.minimum(np.maximum(ox, oy), 0.0)
        c = np.minimum(c, outside + inside)
    return c


N_RESETS = 2000


@pytest.mark.parametrize("name", ["A", "B", "crowd", "static"])
def test_reset_starts_and_goals_are_valid(name):
    stage = load_stage(name)
    params = make_params(name)
    keys = jax.random.split(jax.random.key(1234), N_RESETS)
    obs, state = jax.jit(jax.vmap(lambda k: core.reset(k, params)))(keys)
    start = np.asarray(state.pos, np.float64)
    goal = np.asarray(state.goal, np.float64)
    phase = np.asarray(state.mover_phase, np.float64)
    assert np.isfinite(np.asarray(obs)).all()
    assert obs.shape == (N_RESETS, core.OBS_SIZE)

    half = stage.arena_half_width
    assert (np.abs(start) < half).all() and (np.abs(goal) < half).all()
    tol = 1e-5
    assert _np_static_clearance(stage, start).min() >= 0.35 - tol
    assert _np_static_clearance(stage, goal).min() >= 0.35 - tol
    assert np.linalg.norm(goal - start, axis=1).min() >= 1.0 - tol
    np.testing.assert_allclose(np.asarray(state.initial_goal_distance), np.linalg.norm(goal - start, axis=1),
                               atol=1e-5)
    assert np.asarray(state.time).max() == 0.0 and np.asarray(state.steps).max() == 0

    # movers at t = 0 with the sampled phase
    assert phase.shape == (N_RESETS, len(stage.movers))
    for i, mv in enumerate(stage.movers):
        assert (phase[:, i] >= 0).all() and (phase[:, i] < mv.period).all()
        kf = np.asarray(mv.keyframes, np.float64)
        tau = np.mod(phase[:, i], mv.period)
        centre = np.stack([np.interp(tau, kf[:, 0], kf[:, 1]), np.interp(tau, kf[:, 0], kf[:, 2])], axis=1)
        clearance = np.linalg.norm(start - centre, axis=1) - mv.radius
        assert clearance.min() >= 0.5 - 1e-4, f"start {clearance.min():.3f} m from {mv.name}"
    if stage.movers:
        # phases really are random over the loop, not all zero
        assert phase.std(axis=0).min() > 10.0
    # starts and goals spread over the arena (not a constant fallback)
    assert start.std(axis=0).min() > 0.5 and goal.std(axis=0).min() > 0.5


# ----------------------------------------------------------------------------- make_params errors


@pytest.mark.parametrize(
    "kwargs,needles",
    [
        ({"dt": 0}, ["dt", "> 0"]),
        ({"dt": -0.1}, ["dt", "> 0"]),
        ({"dt": float("nan")}, ["dt", "> 0"]),
        ({"timeout": 0}, ["timeout", "> 0"]),
        ({"timeout": -5.0}, ["timeout", "> 0"]),
        ({"lidar_noise": -0.01}, ["lidar_noise", ">= 0"]),
        ({"lidar_noise": float("inf")}, ["lidar_noise", ">= 0"]),
        ({"reward": "dense"}, ["reward", "paper", "reference", "dense"]),
    ],
)
def test_make_params_rejects_bad_arguments(kwargs, needles):
    with pytest.raises(ValueError) as exc:
        make_params("empty", **kwargs)
    for needle in needles:
        assert needle in str(exc.value)


def test_make_params_rejects_unknown_stage():
    with pytest.raises(StageError):
        make_params("no_such_stage")


def test_make_params_timeout_steps():
    assert make_params("empty", dt=0.2, timeout=10).timeout_steps == 50
    assert make_params("empty").timeout_steps == 500


def test_make_params_accepts_numpy_scalars():
    p = make_params("empty", dt=np.float32(0.1), timeout=np.int64(10), lidar_noise=np.float32(0.0))
    assert p.timeout_steps == 100


# ----------------------------------------------------------------------------- geometry no engine can hold


def _geometry_stage(tmp_path, boxes, movers=()):
    path = tmp_path / "overlap.yaml"
    path.write_text(yaml.safe_dump({"name": "overlap", "static_boxes": boxes, "movers": list(movers)}))
    return path


def test_overlapping_static_boxes_are_refused_touching_ones_load(tmp_path):
    touching = [{"center": [0.0, 0.0], "half_size": [0.3, 0.3]}, {"center": [0.6, 0.0], "half_size": [0.3, 0.3]}]
    assert len(load_stage(_geometry_stage(tmp_path, touching)).static_boxes) == 2
    overlapping = [touching[0], {"center": [0.59, 0.1], "half_size": [0.3, 0.3]}]
    path = _geometry_stage(tmp_path, overlapping)
    with pytest.raises(StageError, match=r"overlap\.yaml: field 'static_boxes\[1\]' overlaps static_boxes\[0\]"):
        load_stage(path)


def test_a_mover_loop_through_a_box_is_refused(tmp_path):
    box = {"center": [0.0, 0.0], "half_size": [0.2, 0.2]}
    past = {"radius": 0.15, "period": 20.0, "keyframes": [[0.0, -1.5, 0.36], [10.0, 1.5, 0.36]]}
    assert load_stage(_geometry_stage(tmp_path, [box], [past])).movers  # 1 mm clear of the box
    through = dict(past, keyframes=[[0.0, -1.5, 0.34], [10.0, 1.5, 0.34]])
    with pytest.raises(StageError, match=r"field 'movers\[0\]\.keyframes\[0\]' moves the mover \(radius 0\.15 m\) "
                                         r"through static_boxes\[0\]"):
        load_stage(_geometry_stage(tmp_path, [box], [through]))
    # the loop's way back (keyframes[1] -> the first keyframe, added by the loader) counts too
    back = dict(past, keyframes=[[0.0, -1.5, 0.5], [5.0, 1.5, 0.5], [10.0, 1.5, -0.5]])
    with pytest.raises(StageError, match=r"movers\[0\]\.keyframes\[2\]' moves the mover"):
        load_stage(_geometry_stage(tmp_path, [box], [back]))


def test_stage_b_loops_left_out_of_a_are_refused_on_a_boxes(tmp_path):
    a, b = load_stage("A"), load_stage("B")
    left_out = [m for m in b.movers if m.name not in {mv.name for mv in a.movers}]
    boxes = [{"center": list(x.center), "half_size": list(x.half_size)} for x in a.static_boxes]
    movers = [{"radius": m.radius, "period": m.period, "keyframes": [list(k) for k in m.keyframes[:-1]]}
              for m in left_out]
    with pytest.raises(StageError, match="through static_boxes"):
        load_stage(_geometry_stage(tmp_path, boxes, movers))


def test_the_loaders_segment_distance_is_the_exact_one():
    from morlnav.sim.stage import Box
    from morlnav.sim.stage import _segment_box_distance as loader_distance

    rng = np.random.default_rng(0)
    for _ in range(300):
        box = Box(tuple(rng.uniform(-1, 1, 2)), tuple(rng.uniform(0.05, 0.6, 2)))
        p, q = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        assert loader_distance(p, q, box) == pytest.approx(_segment_box_distance(p, q, box), abs=1e-7)
