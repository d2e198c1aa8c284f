"""The multi-objective claims (``morlnav.evaluate.claims``) against hand-worked numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from morlnav.agents.preferences import NAMED_PREFERENCES, safety_sweep, weight_grid
from morlnav.evaluate import pareto
from morlnav.evaluate.claims import (
    SPEARMAN_MAX,
    claim_weights,
    dominance_margin_ci,
    front_claims,
    per_seed_vector_return,
    sweep_spearman,
    sweep_spearman_ci,
)
from morlnav.evaluate.suite import EPISODE_FIELDS

# Normalised units: the ranges IDEAL - REFERENCE are (3000, 2500, 1500, 3000).
P = [2000.0, -500.0, -300.0, -600.0]
WORSE = [0.0, -2000.0, -1500.0, -3000.0]
Q_MET = [1700.0, -500.0, -300.0, -600.0]  # P - Q = (300, 0, 0, 0): gaps (0.1, 0, 0, 0), margin 0
Q_BEATS = [2000.0, -250.0, -300.0, -600.0]  # P - Q = (0, -250, 0, 0): gaps (0, -0.1, 0, 0), margin -0.1


def test_the_margin_and_its_bootstrap_interval_by_hand():
    """One front seed (two points, P the best), the agent's two seeds Q_MET and Q_BEATS.
    Their mean (1850, -375, -300, -600): gaps (0.05, -0.05, 0, 0), margin -0.05. A resample
    of the agent's two seeds is (Q_MET, Q_MET) with probability 1/4 (margin 0), a mix with
    1/2 (-0.05), (Q_BEATS, Q_BEATS) with 1/4 (-0.1): the 2.5th and 97.5th percentiles fall
    inside the two quarters, so the interval is [-0.1, 0]."""
    got = dominance_margin_ci([[P, WORSE]], [Q_MET, Q_BEATS])
    assert got["margin"] == pytest.approx(-0.05)
    assert got["low"] == pytest.approx(-0.1) and got["high"] == pytest.approx(0.0)
    assert got["margin"] == pytest.approx(pareto.dominance_margin([P, WORSE], np.mean([Q_MET, Q_BEATS], axis=0)))
    same = dominance_margin_ci([[P, WORSE], [P, WORSE]], [Q_MET, Q_MET])  # no spread: a point interval
    assert same == {"margin": pytest.approx(0.0), "low": pytest.approx(0.0), "high": pytest.approx(0.0)}
    assert dominance_margin_ci([[P, WORSE]], [Q_MET, Q_BEATS]) == got  # a fixed bootstrap seed


@pytest.mark.parametrize("front, agent, match", [
    ([P, WORSE], [Q_MET], "front_points must be"),
    ([[P, WORSE]], Q_MET, "agent_points must be"),
    ([[P[:3]]], [Q_MET], "front_points must be"),
])
def test_bad_shapes_are_refused(front, agent, match):
    with pytest.raises(ValueError, match=match):
        dominance_margin_ci(front, agent)


def test_spearman_of_the_safety_sweep_by_hand():
    w = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert sweep_spearman(w, [0.3, 0.2, 0.1, 0.05, 0.02, 0.01]) == pytest.approx(-1.0)
    # MO-TD3 at 1000 episodes (docs/BENCHMARKS.md): ranks of the collisions 6, 5, 3.5, 1, 3.5, 2
    # against 1..6: sum dx dy = -13.5, sum dx^2 = 17.5, sum dy^2 = 17 -> -13.5 / sqrt(297.5)
    got = sweep_spearman(w, [0.24, 0.083, 0.043, 0.033, 0.043, 0.037])
    assert got == pytest.approx(-13.5 / math.sqrt(17.5 * 17))
    assert math.isnan(sweep_spearman(w, [0.05] * 6))  # a flat sweep shows no trade-off


def test_the_sweeps_spearman_and_its_bootstrap_interval_by_hand():
    """Two seeds over a 3-point sweep. Seed A's collisions fall (rho -1); seed B's are
    0.1, 0.3, 0.2 (ranks 1, 3, 2: rho 1 - 6 * 2 / 24 = +0.5). Their mean 0.2, 0.25, 0.15
    (ranks 2, 3, 1: rho 1 - 6 * 6 / 24 = -0.5) is the point estimate. A resample is (A, A)
    with probability 1/4 (-1), a mix with 1/2 (-0.5), (B, B) with 1/4 (+0.5): the 2.5th and
    97.5th percentiles fall inside the outer quarters, so the interval is [-1, 0.5]."""
    w = [0.0, 0.5, 1.0]
    seeds = [[0.3, 0.2, 0.1], [0.1, 0.3, 0.2]]
    got = sweep_spearman_ci(w, seeds)
    assert got["spearman"] == pytest.approx(-0.5) == sweep_spearman(w, np.mean(seeds, axis=0))
    assert got["low"] == pytest.approx(-1.0) and got["high"] == pytest.approx(0.5)
    assert sweep_spearman_ci(w, seeds) == got  # a fixed bootstrap seed
    # ties at their mean rank, as spearmanr: 0.2, 0.1, 0.1 -> ranks 3, 1.5, 1.5 against 1, 2, 3
    tied = sweep_spearman_ci(w, [[0.2, 0.1, 0.1]] * 2)
    assert tied == {"spearman": pytest.approx(-math.sqrt(3) / 2), "low": pytest.approx(-math.sqrt(3) / 2),
                    "high": pytest.approx(-math.sqrt(3) / 2)}
    # equal collision counts tie even where their means were summed in another order and
    # differ in the last bit: (0.1 + 0.2) / 2 is 0.15000000000000002, (0.3 + 0.0) / 2 is 0.15
    assert sweep_spearman(w, [0.5, 0.1 + 0.2, 0.3]) == pytest.approx(-math.sqrt(3) / 2)
    split = sweep_spearman_ci(w, [[0.5, 0.1, 0.3], [0.5, 0.2, 0.0]])
    assert split["spearman"] == pytest.approx(-math.sqrt(3) / 2)
    # resamples with a flat sweep have no correlation and are left out; all flat: no interval
    flat = sweep_spearman_ci(w, [[0.1, 0.1, 0.1]] * 3)
    assert math.isnan(flat["spearman"]) and math.isnan(flat["low"]) and math.isnan(flat["high"])
    with pytest.raises(ValueError, match=r"per_seed_collisions must be \(seeds, 3 weights\); got shape \(2, 2\)"):
        sweep_spearman_ci(w, [[0.1, 0.2], [0.2, 0.1]])


def agg(mean):
    return {"mean": mean, "ci95": 0.0, "n": 2}


def synthetic_front(safety=(0.92, 0.02), sweep_collisions=(0.1, 0.0)):
    """A Pareto evaluation at claim_weights(1, 2) (4 corners, 2 sweep points, 5 named), two
    seeds; every point P except the first corner's, WORSE."""
    weights = claim_weights(1, 2)
    prefs = []
    for i, w in enumerate(weights):
        s, c = 0.9, 0.05
        if 4 <= i < 6:
            c = sweep_collisions[i - 4]
        if i == 6 + list(NAMED_PREFERENCES).index("safety"):
            s, c = safety
        across = {"success_rate": agg(s), "collision_rate": agg(c), "timeout_rate": agg(1 - s - c)}
        prefs.append({"w": w.tolist(), "per_seed": {"collision_rate": [c, c]}, "across_seeds": across})
    points = [[WORSE] + [P] * (len(weights) - 1)] * 2
    return {"weights": weights.tolist(), "preferences": prefs, "front": {"points": points}}


def test_front_claims_met_at_their_thresholds_and_missed_beyond():
    assert len(claim_weights()) == len(weight_grid(3)) + 6 + len(NAMED_PREFERENCES)
    assert np.allclose(claim_weights(1, 2)[4:6], safety_sweep(2))
    front = synthetic_front()
    got = front_claims(front, {"td3": np.array([Q_MET, Q_MET]), "dqn": np.array([Q_BEATS, Q_BEATS])}, grid=1, sweep=2)
    assert got["safety_heavy"]["met"]  # 92% success, 2% collisions: exactly at the threshold
    assert got["sweep"] == {"w_safety": [0.0, 1.0], "collision_rate": [0.1, 0.0], "spearman": pytest.approx(-1.0),
                            "spearman_low": pytest.approx(-1.0), "spearman_high": pytest.approx(-1.0), "met": True}
    assert got["dominance"]["td3"] == {"margin": pytest.approx(0.0), "low": pytest.approx(0.0),
                                       "high": pytest.approx(0.0), "met": True}
    assert got["dominance"]["dqn"]["margin"] == pytest.approx(-0.1) and not got["dominance"]["dqn"]["met"]
    assert not got["met"]
    # the grid's quality: the corners' points only (WORSE, P, P, P), per seed as front_metrics says
    want = pareto.front_metrics([WORSE, P, P, P], weight_grid(1))
    assert got["grid"]["hypervolume"]["mean"] == pytest.approx(want["hypervolume"])
    assert got["grid"]["expected_utility"]["mean"] == pytest.approx(want["expected_utility"])
    assert front_claims(front, {"td3": np.array([Q_MET])}, grid=1, sweep=2)["met"]
    assert not front_claims(synthetic_front(safety=(0.92, 0.021)), {}, grid=1, sweep=2)["safety_heavy"]["met"]
    assert not front_claims(synthetic_front(safety=(0.899, 0.0)), {}, grid=1, sweep=2)["safety_heavy"]["met"]
    flat = front_claims(synthetic_front(sweep_collisions=(0.05, 0.05)), {}, grid=1, sweep=2)
    assert math.isnan(flat["sweep"]["spearman"]) and not flat["sweep"]["met"] and not flat["met"]


def test_a_front_made_at_other_preferences_is_refused():
    with pytest.raises(ValueError, match=r"claim_weights\(3, 6\) \(11 preferences, expected 31\)"):
        front_claims(synthetic_front(), {})


def test_per_seed_vector_return_reads_the_summary_in_objective_order():
    summary = {"per_seed": {"return_goal": [1, 2], "return_safety": [3, 4], "return_speed": [5, 6],
                            "return_smoothness": [7, 8]}}
    assert per_seed_vector_return(summary).tolist() == [[1, 3, 5, 7], [2, 4, 6, 8]]


def test_a_sub_summary_is_the_summary_of_those_preferences_alone():
    rng = np.random.default_rng(4)
    w, s, e = 7, 3, 5
    per_episode = {k: rng.normal(-100, 40, (w, s, e)).astype(np.float32) for k in EPISODE_FIELDS if k != "outcome"}
    per_episode["outcome"] = rng.integers(1, 5, (w, s, e)).astype(np.int32)
    per_episode["steps"] = rng.integers(1, 500, (w, s, e)).astype(np.int32)
    weights = np.concatenate([weight_grid(1), safety_sweep(3)])
    whole = pareto.pareto_summary(per_episode, weights, {"stage": "B"})
    idx = [4, 5, 6]
    alone = pareto.pareto_summary({k: v[idx] for k, v in per_episode.items()}, weights[idx], {"stage": "B"})
    part = pareto.sub_summary(whole, idx)
    assert part["weights"] == alone["weights"] and part["suite"] == alone["suite"]
    assert part["preferences"] == alone["preferences"]
    assert part["front"]["points"] == alone["front"]["points"]
    assert part["front"]["nondominated"] == alone["front"]["nondominated"]
    for m in pareto.FRONT_METRICS:
        assert part["front"]["per_seed"][m] == pytest.approx(alone["front"]["per_seed"][m], rel=1e-6)
        assert part["front"]["across_seeds"][m]["mean"] == pytest.approx(alone["front"]["across_seeds"][m]["mean"])
    assert len(whole["preferences"]) == 7  # the whole is left as it was


def test_the_printed_spearman_is_not_rounded_onto_its_target():
    """MO-TD3 B's sweep on 2026-12-24: collisions 11.2, 7.2, 5.2, 4.8, 4.4, 4.8% over weights 0..1.
    Ranks 6, 5, 4, 2.5, 1, 2.5 against 1..6: deviations from 3.5 give sum of products -15.5,
    squares 17.5 and 17, so rho = -15.5 / sqrt(17.5 * 17) = -0.89865: above -0.9, not met,
    and printed -0.90 with 2 decimals."""
    from morlnav.report.pareto_report import _claim_lines

    rates = [0.112, 0.072, 0.052, 0.048, 0.044, 0.048]
    rho = sweep_spearman(safety_sweep(6)[:, 1], rates)
    assert rho == pytest.approx(-15.5 / math.sqrt(17.5 * 17))

    def agg(m):
        return {"mean": m, "ci95": 0.0, "n": 5}

    claims = {"safety_heavy": {"success_rate": agg(0.952), "collision_rate": agg(0.048), "timeout_rate": agg(0.0),
                               "met": False},
              "sweep": {"collision_rate": rates, "spearman": rho, "spearman_low": -1.0, "spearman_high": -0.43,
                        "met": rho <= SPEARMAN_MAX},
              "dominance": {}}
    assert _claim_lines(claims, {})[1].endswith("Spearman -0.899 [-1.000, -0.430] (<= -0.9: not met)")
