"""Hypothesis property tests on the numeric core (issue 6).

``test_control.py`` already covers, on the real HOAP-2 Jacobians: unbounded QP = closed form,
joint-limit step bounds never exceeded, step bounds never empty, reported H in [0, 1]. Here
the same guarantees are pushed to arbitrary problems: Jacobians of any shape and rank, weights
with exact zeros, arbitrary (also zero-width) boxes; whole reproductions from starts outside
the limits towards unreachable targets; and random demonstration sets through the learner.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from oc_imitation import learn, reproduce
from oc_imitation.control import Desired, TaskWeights
from oc_imitation.control.backends import bounded_backends, make_solver
from oc_imitation.control.lagrange import DEFAULT_DAMPING, quadratic_form, solve_closed_form
from oc_imitation.demonstrations import Demonstration, DemonstrationSet, Signal
from oc_imitation.exceptions import DemonstrationError
from tests.support.qp import kkt_residual

seeds = st.integers(0, 2**32 - 1)
QUICK = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _random_step(rng: np.random.Generator, n: int, m: int):
    """A step problem with a Jacobian of random rank (zeroed columns: joints that do not move
    the hand) and weights with exact zeros (dropped signals)."""
    J = rng.normal(size=(m, n)) * 10.0 ** rng.uniform(-3, 1)
    J[:, rng.random(n) < 0.3] = 0.0
    c = rng.normal(size=n)
    d = rng.normal(size=m) * 0.1
    W_theta = rng.uniform(0, 1, n) * (rng.random(n) < 0.7)
    W_x = rng.uniform(0, 10, m) * (rng.random(m) < 0.8)
    return J, c, d, W_theta, W_x


@QUICK
@given(n=st.integers(1, 7), m=st.integers(1, 6), seed=seeds)
def test_closed_form_is_stationary_for_any_jacobian(n, m, seed):
    """Eq. 13 solves Eq. 12: W_theta (theta_dot + c) + J^T W_x (J theta_dot + d) + mu theta_dot = 0."""
    J, c, d, W_theta, W_x = _random_step(np.random.default_rng(seed), n, m)
    theta_dot = solve_closed_form(J, c, d, W_theta, W_x)
    assert np.all(np.isfinite(theta_dot))
    eq12 = W_theta * (theta_dot + c) + J.T @ (W_x * (J @ theta_dot + d)) \
        + DEFAULT_DAMPING * theta_dot
    P, g = quadratic_form(J, c, d, W_theta, W_x)
    assert np.abs(eq12).max() <= 1e-8 * (1 + np.abs(g).max() + np.abs(P).max())


@QUICK
@given(n=st.integers(1, 7), m=st.integers(1, 6), seed=seeds,
       backend=st.sampled_from(bounded_backends()), box=st.sampled_from(["wide", "cut", "flat"]))
@example(n=3, m=4, seed=21737417, backend="proxqp", box="flat")  # ProxQP: 2e-8 inside an active bound
def test_any_box_is_honoured_and_optimal(n, m, seed, backend, box):
    rng = np.random.default_rng(seed)
    J, c, d, W_theta, W_x = _random_step(rng, n, m)
    W_theta = W_theta + 1e-2  # keep P well conditioned so every solver's tolerance suffices
    free = solve_closed_form(J, c, d, W_theta, W_x)
    if box == "wide":  # inactive bounds: the bounded optimum is the free one
        lower, upper = free - 1.0 - np.abs(free), free + 1.0 + np.abs(free)
    elif box == "cut":  # random boxes around 0, often cutting the free solution
        a, b = rng.uniform(-1, 1, (2, n)) * np.abs(free).max()
        lower, upper = np.minimum(a, b), np.maximum(a, b)
    else:  # zero-width boxes on some joints (a joint pinned at a limit)
        lower = rng.uniform(-0.2, 0.0, n)
        upper = np.where(rng.random(n) < 0.5, lower, lower + 0.3)
    z = make_solver(backend, n, m).solve(J, c, d, W_theta, W_x, lower, upper).theta_dot
    assert np.all(z >= lower) and np.all(z <= upper)  # exactly: the final clip
    P, g = quadratic_form(J, c, d, W_theta, W_x)
    assert kkt_residual(J, c, d, W_theta, W_x, lower, upper, z) <= 1e-5 * (1 + np.abs(g).max())
    if box == "wide":
        np.testing.assert_allclose(z, free, atol=1e-6 * (1 + np.abs(free).max()))




@settings(max_examples=25, deadline=None)
@given(seed=seeds, backend=st.sampled_from(["closed-form", *bounded_backends()]),
       reach=st.floats(0.1, 3.0), outside=st.floats(0.0, 1.5))
def test_any_reproduction_has_H_in_unit_interval_and_never_leaves_the_limits_further(
        planar_imitator, seed, backend, reach, outside):
    """Random weights (with zeros), hand targets up to 3 arm lengths away, a start up to 1.5 rad
    outside the limits: finite, H in [0, 1], never further out than the start."""
    arm = planar_imitator
    rng = np.random.default_rng(seed)
    N = 20
    theta_d = rng.uniform(arm.lower, arm.upper, (N, 2))
    x_d = np.column_stack([rng.uniform(-1, 1, (N, 2)) * 0.55 * reach, np.zeros(N)])
    start = rng.uniform(arm.lower, arm.upper) + outside * rng.choice([-1.0, 1.0], 2)
    weights = TaskWeights(rng.uniform(0, 1, 2) * (rng.random(2) < 0.8),
                          rng.uniform(0, 1, 3) * (rng.random(3) < 0.8),
                          np.full(2, 2 * np.pi), np.full(3, 1.1))
    rep = reproduce(arm, Desired(theta_d, x_d), weights, backend=backend, start=start)
    assert np.all(np.isfinite(rep.theta)) and np.all(np.isfinite(rep.x))
    assert np.all((rep.H_steps >= 0) & (rep.H_steps <= 1)) and 0 <= rep.H <= 1
    assert rep.start_outside == pytest.approx(
        max(0.0, float(np.max(np.maximum(arm.lower - start, start - arm.upper)))))
    assert rep.joint_limit_violation <= rep.start_outside + 1e-9


def _column(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    s = np.linspace(0, 1, n)
    return {"constant": np.full(n, 2.0),
            "curve": np.sin(2 * np.pi * s) + rng.normal(0, 0.02, n),
            "noise": rng.uniform(-1, 1, n),
            "step": (s > 0.5).astype(float)}[kind]


demo_sets = st.fixed_dictionaries({
    "lengths": st.lists(st.integers(3, 30), min_size=2, max_size=4),
    "kinds": st.lists(st.sampled_from(["constant", "curve", "noise", "step"]), min_size=1,
                      max_size=4),
    "log_scale": st.integers(-4, 4),
    "seed": seeds,
})


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=demo_sets)
def test_random_demonstration_sets_give_unit_weights_and_finite_models(spec):
    rng = np.random.default_rng(spec["seed"])
    scale = 10.0 ** spec["log_scale"]
    demos = [Demonstration(np.arange(n) / 15.0,
                           scale * np.column_stack([_column(k, n, rng) for k in spec["kinds"]]))
             for n in spec["lengths"]]
    signals = tuple(Signal(f"s{j}", range=2.5 * scale, resolution=0.02 * scale)
                    for j in range(len(spec["kinds"])))
    try:
        m = learn(DemonstrationSet(signals, demos), max_states=4, n_restarts=1)
    except DemonstrationError as exc:  # only the documented "nothing to imitate" refusal
        assert "all weights < 0.1" in str(exc)
        return
    assert np.all((m.weights_ >= 0) & (m.weights_ <= 1))
    np.testing.assert_array_equal(m.kept_, m.weights_ >= 0.1)
    assert np.all(m.controller_weights_ <= m.weights_)
    assert np.all(m.variability_ >= 0.02 * scale * (1 - 1e-12)) and np.all(np.isfinite(m.variability_))
    assert 1 <= m.n_states_ <= max(1, min(spec["lengths"]) // 2)
    for j, kind in enumerate(spec["kinds"]):
        if kind == "constant":
            assert m.weights_[j] == 1.0
    assert np.all(np.isfinite(m.retrieve(15))) and all(np.isfinite(m.score(d)) for d in demos)
