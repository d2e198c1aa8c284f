"""Aggregate scores over seeds the way Agarwal et al. (2021, "Deep RL at the edge of the
statistical precipice"; the ``rliable`` library) recommend: the interquartile mean (IQM)
with a percentile confidence interval from a stratified bootstrap.

- :func:`iqm`: the mean of the middle half of the scores, pooled over tasks: sorted, the
  lowest and highest ``floor(n / 4)`` of the ``n`` scores dropped (``scipy.stats.trim_mean``
  with 0.25, which rliable uses). Less sensitive to one outlying seed than the mean, less
  wasteful than the median.
- :func:`stratified_bootstrap_ci`: each bootstrap sample resamples the runs (seeds) *within*
  each task (here a stage) with replacement, so every task keeps its number of runs; the
  interval is the ``(1 - level) / 2`` and ``(1 + level) / 2`` percentiles of the statistic
  over the samples (rliable's default, "percentile").

rliable itself is not a dependency (it pulls in arch, pandas and seaborn for these few
lines); ``tests/test_statistics.py`` checks these functions against an example worked out by
hand, the bootstrap distribution enumerated exactly.
"""

from __future__ import annotations

import numpy as np

BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


def _tasks(scores) -> list[np.ndarray]:
    """Scores as one 1-D array per task: a 1-D sequence is one task; a 2-D array is runs x
    tasks (rliable's layout); a list of sequences may have a different number of runs each."""
    if isinstance(scores, np.ndarray) and scores.ndim == 2:
        tasks = [scores[:, j] for j in range(scores.shape[1])]
    elif len(scores) and all(np.ndim(s) == 1 for s in scores):
        tasks = [np.asarray(s, np.float64) for s in scores]
    else:
        tasks = [np.asarray(scores, np.float64)]
    tasks = [np.asarray(t, np.float64) for t in tasks]
    if not tasks or any(t.ndim != 1 or t.size == 0 for t in tasks):
        raise ValueError("scores must be a non-empty list of runs, or of tasks each with at least one run")
    if not all(np.all(np.isfinite(t)) for t in tasks):
        raise ValueError("scores must be finite")
    return tasks


def _trimmed_rows(pooled: np.ndarray) -> np.ndarray:
    """The IQM of each row of ``pooled`` (samples x scores)."""
    pooled = np.sort(pooled, axis=-1)
    cut = int(0.25 * pooled.shape[-1])
    return pooled[..., cut:pooled.shape[-1] - cut].mean(axis=-1)


def iqm(scores) -> float:
    """The interquartile mean of ``scores`` (all tasks' runs pooled): the mean of the sorted
    scores without the lowest and highest ``floor(n / 4)``."""
    return float(_trimmed_rows(np.concatenate(_tasks(scores))))


def stratified_bootstrap(scores, *, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """The IQM of ``reps`` stratified bootstrap samples of ``scores`` (runs resampled with
    replacement within each task, the tasks then pooled)."""
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps must be an integer >= 1; got {reps!r}")
    tasks = _tasks(scores)
    rng = np.random.default_rng(seed)
    pooled = np.concatenate([t[rng.integers(0, t.size, (reps, t.size))] for t in tasks], axis=1)
    return _trimmed_rows(pooled)


def percentile_interval(samples, level: float) -> tuple[float, float]:
    """The ``(1 - level) / 2`` and ``(1 + level) / 2`` percentiles of bootstrap ``samples``:
    the percentile interval at confidence ``level`` (which the caller has checked)."""
    low, high = np.percentile(samples, [50 * (1 - level), 50 * (1 + level)])
    return float(low), float(high)


def stratified_bootstrap_ci(scores, *, level: float = 0.95, reps: int = BOOTSTRAP_REPS,
                            seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """The percentile interval ``(low, high)`` of the IQM at confidence ``level``."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1); got {level}")
    return percentile_interval(stratified_bootstrap(scores, reps=reps, seed=seed), level)


def iqm_ci(scores, *, level: float = 0.95, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED) -> dict:
    """``{"iqm", "low", "high", "n"}``: the IQM of ``scores`` and its stratified-bootstrap
    interval (``n`` runs in all). With one run the interval is that run's score."""
    tasks = _tasks(scores)
    low, high = stratified_bootstrap_ci(tasks, level=level, reps=reps, seed=seed)
    return {"iqm": iqm(tasks), "low": low, "high": high, "n": int(sum(t.size for t in tasks))}


def format_iqm_ci(agg: dict, percent: bool = False, digits: int = 1) -> str:
    """``"IQM [low, high]"`` (percentages with ``percent``)."""
    scale, unit = (100.0, "%") if percent else (1.0, "")
    return (f"{agg['iqm'] * scale:.{digits}f}{unit} [{agg['low'] * scale:.{digits}f}, "
            f"{agg['high'] * scale:.{digits}f}]")


__all__ = ["BOOTSTRAP_REPS", "format_iqm_ci", "iqm", "iqm_ci", "percentile_interval", "stratified_bootstrap",
           "stratified_bootstrap_ci"]
