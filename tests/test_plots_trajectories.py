"""The trajectory figure draws only the hands that act (plots/trajectories.py)."""

from __future__ import annotations

import numpy as np

import oc_imitation.plots.trajectories as trajectories


def _figure_titles(monkeypatch, tmp_path, demonstrated, reproduced) -> list[str]:
    """The axes' titles of the figure ``trajectories_figure`` would save."""
    saved = []
    monkeypatch.setattr(trajectories, "save_figure", lambda fig, path: saved.append(fig))
    objects = np.zeros((len(reproduced), 3))
    trajectories.trajectories_figure("t", ("x", "y"), objects, reproduced,
                                     trajectories.DemonstratedPaths(demonstrated),
                                     tmp_path / "t.png", rate_hz=15.0)
    return [ax.get_title() for ax in saved[0].axes]


def test_a_still_hand_under_tracker_noise_is_not_drawn(monkeypatch, tmp_path):
    # The simulated tracker's 10 mm per axis (hand minus object: ~14 mm) makes a still hand's
    # demonstrated path span ~60 mm; its reproduced path, the controller's, stays put.
    rng = np.random.default_rng(0)
    n = 100
    phase = np.linspace(0, 6 * np.pi, n)
    circle = 0.02 * np.column_stack([np.cos(phase), np.sin(phase), np.zeros(n)])
    noise = 0.014
    demonstrated = {"r_hand": circle + rng.normal(0, noise, (n, 3)),
                    "l_hand": 0.1 + rng.normal(0, noise, (n, 3))}
    still = np.full((n, 3), 0.1) + 0.001 * np.sin(phase)[:, None]
    reproduced = [np.hstack([circle, still]) for _ in range(4)]
    assert np.ptp(demonstrated["l_hand"], axis=0).max() > 0.04    # noise alone
    titles = _figure_titles(monkeypatch, tmp_path, demonstrated, reproduced)
    assert titles[0].startswith("r hand path")


def test_hands_that_both_move_are_both_drawn(monkeypatch, tmp_path):
    n = 100
    lift = np.column_stack([np.zeros(n), np.zeros(n), np.linspace(0, 0.05, n)])
    demonstrated = {"r_hand": lift, "l_hand": lift + [0, 0.2, 0]}
    reproduced = [np.hstack([lift, lift + [0, 0.2, 0]]) for _ in range(4)]
    titles = _figure_titles(monkeypatch, tmp_path, demonstrated, reproduced)
    assert titles[0].startswith("r hand, l hand path")
