"""The single-env jitted calls keep every buffer <= 512 bytes.

XLA's CPU runtime runs a computation sequentially in the calling thread only while all
its buffers are small (<= 512 bytes); past that it spreads the work over its thread pool,
and on 2 cores a Gymnasium step became ~3x slower (docs/BENCHMARKS.md). This is the
invariant behind the single-env throughput, checked on the compiled HLO rather than by
timing.
"""

import re

import numpy as np
import pytest

import morlnav
from morlnav.envs import jitted

_BYTES = {"f64": 8, "f32": 4, "s32": 4, "u32": 4, "s64": 8, "u64": 8, "f16": 2, "bf16": 2,
          "s16": 2, "u16": 2, "s8": 1, "u8": 1, "pred": 1}
_SHAPE = re.compile(r"\b(f64|f32|s32|u32|s64|u64|f16|bf16|s16|u16|s8|u8|pred)\[([\d,]*)\]")


def entry_buffer_sizes(compiled_text: str) -> list[tuple[int, str]]:
    """Sizes in bytes of every value defined in the ENTRY computation."""
    entry = compiled_text[compiled_text.index("ENTRY"):]
    entry = entry[: entry.index("\n}")]
    sizes = []
    for line in entry.splitlines()[1:]:
        if "=" not in line:
            continue
        rhs = line.split("=", 1)[1]
        for kind, dims in _SHAPE.findall(rhs.split("(", 1)[0]):  # the result shape(s) only
            n = int(np.prod([int(d) for d in dims.split(",") if d])) if dims else 1
            sizes.append((_BYTES[kind] * n, line.strip()[:120]))
    return sizes


def test_parser_sees_a_large_buffer():
    import jax
    import jax.numpy as jnp

    text = jax.jit(lambda x: jnp.sin(x) * 2).lower(np.zeros(200, np.float32)).compile().as_text()
    assert max(size for size, _ in entry_buffer_sizes(text)) == 800


@pytest.mark.parametrize("stage", morlnav.available_stages())
def test_single_env_calls_stay_small(stage):
    env = morlnav.NavEnv(stage)
    env.reset(seed=0)
    action = np.array([0.5, 0.1], np.float32)
    calls = {
        "step": jitted.step_packed.lower(env.params, np.concatenate([env._key_bits, env._flat_state, action])),
        "reset": jitted.reset_flat.lower(env.params, env._key_bits),
    }
    for name, lowered in calls.items():
        sizes = entry_buffer_sizes(lowered.compile().as_text())
        assert sizes, name
        too_big = [(s, line) for s, line in sizes if s > 512]
        assert not too_big, f"{stage} {name}: {too_big[:3]}"
