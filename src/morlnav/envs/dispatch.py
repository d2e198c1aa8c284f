"""JAX's CPU dispatch for the single Gymnasium env.

A single env steps one small computation at a time; with JAX's asynchronous CPU dispatch
each result is waited for on another thread, which made a single env ~1.6x slower on 2
cores (docs/BENCHMARKS.md). Synchronous dispatch is a process-wide setting that JAX reads
once, when its CPU backend starts. So :class:`~morlnav.envs.nav_env.NavEnv` asks for it
when it is made, and only then: if JAX has not started yet in the process (otherwise the
setting could no longer take effect, and it is left as it is), and unless
``MORLNAV_ASYNC_DISPATCH=1`` is set. ``import morlnav`` alone changes nothing.
"""

from __future__ import annotations

import os

import jax


def backend_started() -> bool:
    """Whether JAX has started a backend in this process (its settings are fixed then)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # a JAX without it: assume started, change nothing
        return True


def prefer_synchronous_dispatch() -> bool:
    """Turn JAX's CPU async dispatch off if that can still take effect; whether it did."""
    if os.environ.get("MORLNAV_ASYNC_DISPATCH", "0") == "1" or backend_started():
        return False
    if jax.config.values.get("jax_cpu_enable_async_dispatch", True):
        jax.config.update("jax_cpu_enable_async_dispatch", False)
    return True
