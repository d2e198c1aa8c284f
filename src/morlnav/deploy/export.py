"""``morlnav export``: a trained policy as a folder the robot can run without morlnav.

The folder holds ``policy.npz`` (the network's weights, one seed), ``policy.json`` (how to
act with them: layers and activations, the observation's layout and normalisation, the
action mapping, the preference of a multi-objective policy, the robot's limits, what it
was trained on, a format version), ``morlnav_runtime.py`` (NumPy only, see
:mod:`morlnav.deploy.runtime`), the ROS 2 and ROS 1 node scripts, and with ``onnx=True``
``policy.onnx`` (:mod:`morlnav.deploy.onnx_export`).
"""

from __future__ import annotations

import json
import shutil
from importlib import resources
from pathlib import Path

import jax
import numpy as np

from morlnav.agents import multi_objective_names
from morlnav.agents.preferences import NAMED_PREFERENCES, PreferenceError, check_weights
from morlnav.files import atomic_write, write_text
from morlnav.runs import env_params, load_policy
from morlnav.runs.checkpoint import CheckpointError
from morlnav.runs.config import ConfigError
from morlnav.settings import as_dict
from morlnav.sim.core import DISCRETE_ACTIONS, REST_ACTION
from morlnav.sim.params import CHANGE_RANGE, SURFACE_GAP
from morlnav.sim.rewards import OBJECTIVES

FORMAT = 1
RUNTIME = "morlnav_runtime.py"
NODES = ("ros2_node.py", "ros1_node.py")
FILES = ("policy.npz", "policy.json", RUNTIME, *NODES, "policy.onnx")


class ExportError(ValueError):
    """An export that cannot be made; the message names the run, file or option."""


def _layers(net) -> list[dict]:
    """The dense layers ``[{"w", "b"}, ...]`` of a policy network (an MLP's parameter list)."""
    if not isinstance(net, (list, tuple)) or not all(isinstance(x, dict) and set(x) == {"w", "b"} for x in net):
        raise ExportError("the policy network is not a plain MLP (a list of dense layers); this algorithm "
                          "cannot be exported yet")
    return [{"w": np.asarray(x["w"], np.float32), "b": np.asarray(x["b"], np.float32)} for x in net]


def _motion_fields(params) -> dict:
    """What the past scans of a history show, and the constants the runtime needs to compute
    the ``"changes"`` (its file imports nothing of morlnav)."""
    if params.scan_history < 2:
        return {}
    if params.scan_motion == "scans":
        return {"scan_motion": "scans"}
    return {"scan_motion": params.scan_motion, "change_range": CHANGE_RANGE, "surface_gap": SURFACE_GAP}


def policy_description(cfg, agent, layers, seed_index: int, preference) -> dict:
    """``policy.json``: everything the runtime needs to act, and where the policy came from."""
    params = env_params(cfg)
    multi = agent.objectives > 1
    sizes = [int(layers[0]["w"].shape[0])] + [int(x["w"].shape[1]) for x in layers]
    actions = {"kind": "discrete" if agent.discrete else "continuous", "v_max": params.v_max, "w_max": params.w_max,
               "mapping": "v = (a0 + 1) / 2 * v_max, omega = a1 * w_max"}
    if agent.discrete:
        actions["table"] = np.asarray(DISCRETE_ACTIONS).tolist()
        actions["mapping"] = "action i -> normalised (a0, a1) = table[i] -> " + actions["mapping"]
    pref = {"dim": 0}
    if multi:
        pref = {"dim": len(OBJECTIVES), "objectives": list(OBJECTIVES), "default": [float(x) for x in preference],
                "input": "appended to the observation (the network takes observation + preference)"}
        if agent.discrete:  # Q-values per (action, objective), scalarised (w / component_scale) . Q
            pref["component_scale"] = [float(x) for x in cfg.agent.component_scale]
            pref["q_layout"] = "outputs reshaped to (actions, objectives)"
    return {
        "format": FORMAT,
        "producer": "morlnav export",
        "algo": cfg.algo,
        "stage": cfg.env.stage,
        "preset": cfg.preset,
        "episodes_trained": cfg.episodes,
        "seed": int(cfg.seeds[seed_index]),
        "network": {"sizes": sizes, "hidden_activation": "relu", "output": "linear" if agent.discrete else "tanh",
                    "layers": [{"w": f"layer{i}_w", "b": f"layer{i}_b"} for i in range(len(layers))]},
        "observation": {
            "size": params.observation_size, "scan_history": params.scan_history, "scan_stride": params.scan_stride,
            **_motion_fields(params),
            "beams": params.n_beams,
            "beam_angles": "beam k at k * 360 / beams degrees, beam 0 straight ahead, counter-clockwise",
            "range_min": params.lidar_min, "range_max": params.lidar_max,
            "goal_distance_norm": params.goal_distance_norm, "goal_angle_norm": float(np.pi),
            "layout": [f"beams[0..{params.n_beams - 1}] / range_max (clipped to [range_min, range_max] first)",
                       "min(goal distance / goal_distance_norm, 1)", "goal angle in the robot frame / pi",
                       "previous normalised action a0", "previous normalised action a1"]
            + [(f"beams[0..{params.n_beams - 1}] / range_max of the observation {i * params.scan_stride} control "
                "step(s) before" if params.scan_motion == "scans" else
                f"beams[0..{params.n_beams - 1}]: each beam's change since the observation {i * params.scan_stride} "
                "control step(s) before, that scan seen from today's pose (odometry), / change_range, in [-1, 1]")
               + " (before a start or a standstill: the first observation's own)"
               for i in range(1, params.scan_history)],
            "rest_action": list(REST_ACTION)},
        "actions": actions,
        "preference": pref,
        "robot": {"collision_distance": params.collision_threshold, "goal_tolerance": params.goal_threshold,
                  "control_period": params.dt, "timeout": params.timeout_steps * params.dt},
        "world": as_dict(cfg.env),
    }


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ExportError(f"--out {out} is a file, not a folder")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in FILES and p.name != "__pycache__")
        if foreign:
            raise ExportError(f"--out {out} holds files that are not an export ({', '.join(foreign[:5])}); "
                              "choose an empty or new folder")


def export_policy(run_dir: str | Path, out: str | Path, *, seed_index: int = 0, weights=None,
                  onnx: bool = False) -> Path:
    """Export seed ``seed_index`` of the run's newest policy to the folder ``out``; a
    multi-objective policy's default preference is ``weights`` (balanced if not given).
    Returns ``out``."""
    run_dir, out = Path(run_dir), Path(out)
    _check_out(out)
    if onnx:
        from morlnav.deploy.onnx_export import require_onnx

        try:
            require_onnx()  # before anything is written
        except ImportError as exc:
            raise ExportError(str(exc)) from exc
    try:
        cfg, agent, policy_params = load_policy(run_dir)
    except (CheckpointError, ConfigError, FileNotFoundError) as exc:
        raise ExportError(f"{run_dir} has no policy to export ({exc}); train it first") from exc
    if isinstance(seed_index, bool) or not isinstance(seed_index, int) or not 0 <= seed_index < len(cfg.seeds):
        raise ExportError(f"--seed-index must be in [0, {len(cfg.seeds)}) (the run has seeds {list(cfg.seeds)}); "
                          f"got {seed_index!r}")
    if agent.objectives == 1 and weights is not None:
        raise PreferenceError(f"{run_dir} is a single-objective run ({agent.name}): it takes no --weights; "
                              f"train {', '.join(multi_objective_names())} for a preference-conditioned policy")
    preference = None
    if agent.objectives > 1:
        preference = check_weights(NAMED_PREFERENCES["balanced"] if weights is None else weights)
    if getattr(cfg.agent, "conditioning", "concat") == "film":
        raise ExportError(f"{run_dir} was trained with agent.conditioning film: the exported runtime runs plain "
                          "MLPs only; train with agent.conditioning concat (the default) to export")
    one = jax.tree.map(lambda x: np.asarray(x[seed_index]), policy_params)
    layers = _layers(one["net"] if agent.objectives > 1 else one)
    meta = policy_description(cfg, agent, layers, seed_index, preference)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {f"layer{i}_{k}": x[k] for i, x in enumerate(layers) for k in ("w", "b")}
    atomic_write(out / "policy.npz", lambda f: np.savez(f, **arrays))
    write_text(out / "policy.json", json.dumps(meta, indent=2) + "\n")
    package = resources.files("morlnav.deploy")
    for name in (RUNTIME, *NODES):
        source = "runtime.py" if name == RUNTIME else name
        with resources.as_file(package / source) as src:
            shutil.copyfile(src, out / name)
    if onnx:
        from morlnav.deploy.onnx_export import write_onnx

        write_onnx(out / "policy.onnx", meta, layers)
    elif (out / "policy.onnx").exists():
        (out / "policy.onnx").unlink()  # an older export's: it would not match these weights
    return out
