"""``policy.onnx``: the exported policy as an ONNX graph (the ``onnx`` package builds it).

Inputs ``observation`` ``(N, size)`` float32 (policy.json's ``observation.size``, 44 by
default) and, for a multi-objective policy, ``preference`` ``(N, 4)`` (normalised to sum 1);
output ``action`` ``(N, 2)``, the normalised action (``v = (a0 + 1) / 2 * v_max``, ``omega =
a1 * w_max``): an actor's tanh output, or a Q-network's best action looked up in the
discrete action table (a multi-objective Q-network's values scalarised with ``preference /
component_scale``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

OPSET = 17


def require_onnx():
    """The ``onnx`` module, or an error naming the extra that installs it."""
    try:
        import onnx
    except ImportError as exc:
        raise ImportError("--onnx needs the onnx package: pip install -e '.[deploy]'") from exc
    return onnx


def build_model(meta: dict, layers: list[dict]):
    """The ONNX model of a policy (``meta``: its ``policy.json``; ``layers``: ``[{"w", "b"}]``)."""
    onnx = require_onnx()
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits = [], []

    def const(name, value):
        inits.append(numpy_helper.from_array(np.asarray(value), name))
        return name

    obs_size = meta["observation"]["size"]
    dim = meta["preference"]["dim"]
    inputs = [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["N", obs_size])]
    x = "observation"
    if dim:
        inputs.append(helper.make_tensor_value_info("preference", TensorProto.FLOAT, ["N", dim]))
        nodes.append(helper.make_node("Concat", ["observation", "preference"], ["input"], axis=1))
        x = "input"
    for i, layer in enumerate(layers):
        nodes.append(helper.make_node("MatMul", [x, const(f"w{i}", layer["w"])], [f"mm{i}"]))
        nodes.append(helper.make_node("Add", [f"mm{i}", const(f"b{i}", layer["b"])], [f"z{i}"]))
        x = f"z{i}"
        if i < len(layers) - 1:
            nodes.append(helper.make_node("Relu", [x], [f"h{i}"]))
            x = f"h{i}"
    if meta["actions"]["kind"] == "continuous":
        nodes.append(helper.make_node("Tanh", [x], ["action"]))
    else:
        table = np.asarray(meta["actions"]["table"], np.float32)
        if dim:  # (N, A * K) -> (N, A, K), times (w / c) as (N, 1, K), summed over K
            scale = np.asarray(meta["preference"]["component_scale"], np.float32)
            nodes += [
                helper.make_node("Reshape", [x, const("q_shape", np.array([0, len(table), dim], np.int64))], ["q"]),
                helper.make_node("Div", ["preference", const("scale", scale)], ["w_raw"]),
                helper.make_node("Unsqueeze", ["w_raw", const("axis1", np.array([1], np.int64))], ["w_row"]),
                helper.make_node("Mul", ["q", "w_row"], ["qw"]),
                helper.make_node("ReduceSum", ["qw", const("axis2", np.array([2], np.int64))], ["utility"],
                                 keepdims=0),
            ]
            x = "utility"
        nodes += [helper.make_node("ArgMax", [x], ["best"], axis=1, keepdims=0),
                  helper.make_node("Gather", [const("table", table), "best"], ["action"], axis=0)]
    outputs = [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", 2])]
    graph = helper.make_graph(nodes, f"morlnav-{meta['algo']}", inputs, outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="morlnav")
    model.ir_version = 8  # readable by onnxruntime releases back to 1.10
    onnx.checker.check_model(model)
    return model


def write_onnx(path: str | Path, meta: dict, layers: list[dict]) -> Path:
    from morlnav.files import atomic_write

    model = build_model(meta, layers)
    return atomic_write(path, lambda f: f.write(model.SerializeToString()))
