"""The paper's qualitative findings (Secs. 4.1-4.3, Figs. 1-2) as tests on one seed's run.

Each experiment is simulated, learnt and reproduced at one seed (:func:`seed_run`), and each
finding of the paper becomes a yes/no question on that run (:func:`findings`). Over many
seeds, ``scripts/fidelity.py`` counts how often each holds: a finding the method makes holds
at most seeds; one the inputs set, or one the method does not make, shows as such.

The weight findings are functions of the variabilities d_i alone, so their sensitivity to the
transfer function's cut-off and to the declared sensor ranges is re-evaluated from the same
d_i without re-learning (:func:`weights_with`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..demonstrations.dataset import Signal
from ..imitate import reproduce_at
from ..metric.weights import DROP_THRESHOLD, Weights, reproduced_signal_weights, signal_weights
from ..preprocessing.transfer import DEFAULT_CUTOFF_FRACTION
from ..sweeps.cost_map import CostMap, cost_map
from .config import TaskConfig, load_task
from .imitation import learn_task

#: The experiments, in the order of the paper.
TASKS = ("sfigure", "fondue", "hammer-static", "hammer-random", "ball")
#: Cost-map cells per axis in the area findings (the figures use 21).
GRID_N = 9
#: Displacement of the nail along y [m] when asking whether the left hand follows it.
NAIL_SHIFT = 0.03
#: A hand "follows" the object when it moves by at least this fraction of its displacement.
FOLLOWS = 0.5
#: A weight at least this ties a signal to the task (and it is constrained in a reproduction).
TIED = 0.5


class SeedRun(NamedTuple):
    """One experiment at one seed.

    Attributes
    ----------
    task : str
    seed : int
    signals : tuple of Signal
    variability : array, shape (n_signals,)
        d_i of Eq. 2.
    weights : dict of str to float
        w_i by signal name.
    representation : dict of str to str
        Sec. 3's choice per hand, ``"absolute"`` or ``"relative"``.
    cost_map : CostMap or None
        On a :data:`GRID_N` x :data:`GRID_N` grid (None for the S figure).
    follows : float or None
        Hammer: the left hand's mean y displacement over the task per metre of nail
        displacement along y (1: it follows the nail, 0: it stays).
    forced : tuple of (float, CostMap) or None
        Hammer, a counterfactual and not the paper's rule: ``follows`` and the cost map with
        the left hand's relative description imposed (:func:`with_description`).
    """

    task: str
    seed: int
    signals: tuple[Signal, ...]
    variability: np.ndarray
    weights: dict[str, float]
    representation: dict[str, str]
    cost_map: CostMap | None
    follows: float | None
    forced: tuple[float, CostMap] | None = None


def seed_run(task: str, seed: int, grid_n: int = GRID_N) -> SeedRun:
    """Simulate the task's demonstrations at ``seed``, learn them, sweep a small cost map."""
    config = load_task(task, overrides={"grid": {"n": [grid_n, grid_n]}})
    _, _, model, imitation = learn_task(config, random_state=seed)
    cmap = None if task == "sfigure" else cost_map(imitation, config.grid)
    follows = forced = None
    if task.startswith("hammer"):
        follows = _left_hand_follows(config, imitation)
        relative = with_description(imitation, "l_hand", "relative")
        forced = (_left_hand_follows(config, relative), cost_map(relative, config.grid))
    return SeedRun(task, seed, tuple(model.signals_), np.asarray(model.variability_),
                   {s.name: float(w) for s, w in zip(model.signals_, model.weights_)},
                   {r.hand: r.chosen for r in imitation.reps}, cmap, follows, forced)


def with_description(imitation: Any, hand: str, chosen: str) -> Any:
    """Impose ``hand``'s description (``"absolute"``/``"relative"``) on the imitation.

    Instead of Sec. 3's choice, with the controller weights that follow from it.
    """
    reps = [r._replace(chosen=chosen) if r.hand == hand else r for r in imitation.reps]
    weights = Weights(imitation.weight, imitation.weight >= DROP_THRESHOLD)
    return imitation._replace(reps=reps, control_weight=reproduced_signal_weights(
        imitation.signals, weights, reps))


def _left_hand_follows(config: TaskConfig, imitation: Any) -> float:
    """Sec. 4.2, Fig. 19: how much the left hand moves along y with the nail."""
    nail = np.asarray(config.task_object.position, dtype=float)
    row = 3 * imitation.robot.end_effectors.index("l_hand") + 1
    y = []
    for dy in (-NAIL_SHIFT, NAIL_SHIFT):
        result = reproduce_at(imitation, nail + [0.0, dy, 0.0])
        y.append(result.reproduction.x[result.arrival:, row].mean())
    return float((y[1] - y[0]) / (2 * NAIL_SHIFT))


def weights_with(run: SeedRun, cutoff_fraction: float = DEFAULT_CUTOFF_FRACTION,
                 hand_range: float | None = None) -> dict[str, float]:
    """Return the run's weights with another cut-off of f (Fig. 6) or another hand range.

    The range [m] declared for the hand and relative signals; from the same d_i.
    """
    signals = tuple(Signal(s.name, s.group, hand_range, s.resolution) if hand_range is not None
                    and s.kind.hand_path else s for s in run.signals)
    w = signal_weights(run.variability, signals, cutoff_fraction).weight
    return {s.name: float(x) for s, x in zip(signals, w)}


def _edge_above_inner(cmap: CostMap) -> bool:
    """Figs. 13, 18, 20, 24: H is higher on the edge of the valid area than inside it."""
    H = cmap.H
    valid = np.isfinite(H)
    padded = np.pad(valid, 1, constant_values=False)
    inner = valid & padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    edge = valid & ~inner
    return bool(inner.any() and edge.any() and np.mean(H[edge]) > np.mean(H[inner]))


def near_valid(cmap: CostMap, config: TaskConfig) -> int:
    """Return the valid cells nearer the robot (x below the object's nominal x) than the object."""
    if "x" not in cmap.axes:
        raise ValueError("the cost map does not vary x")
    x0 = config.task_object.position[0]
    valid = np.isfinite(cmap.H)
    near = (cmap.u < x0)[None, :] if cmap.axes[0] == "x" else (cmap.v < x0)[:, None]
    return int(np.count_nonzero(valid & near))


def weight_findings(task: str, w: dict[str, float]) -> dict[str, bool]:
    """Return the findings about one task's weights (no reproduction needed)."""
    if task == "sfigure":
        hand = [v for k, v in w.items() if k.startswith("hand_")]
        joints = [w["shoulder"], w["elbow"]]
        return {"hand path outweighs the joints (every hand weight > every joint weight)":
                min(hand) > max(joints)}
    if task == "fondue":
        right = {j: w[f"r_{j}"] for j in ("sfe", "saa", "shr", "eb")}
        return {
            "SAA is the lowest right-arm joint (Fig. 12)":
                min(right, key=lambda j: right[j]) == "saa",
            "right hand: relative outweighs absolute in x and y":
                w["r_hand_rel_x"] > w["r_hand_x"] and w["r_hand_rel_y"] > w["r_hand_y"],
            "right hand absolute: z outweighs x": w["r_hand_z"] > w["r_hand_x"],
            "right hand absolute: y outweighs x (pan moved mainly along x)":
                w["r_hand_y"] > w["r_hand_x"],
        }
    if task == "ball":
        rel = np.mean([v for k, v in w.items() if "_rel_" in k and k.startswith(("r_", "l_"))])
        absolute = np.mean([w[f"{h}_{a}"] for h in ("r_hand", "l_hand") for a in "xyz"])
        return {"hands: relative outweighs absolute (Fig. 23)": bool(rel > absolute)}
    return {}


def counterfactuals(runs: dict[str, SeedRun]) -> dict[tuple[str, str], bool]:
    """Not the paper's findings.

    The hammer's with the static left hand's relative description imposed, to tell whether the
    rest of the method would produce them.
    """
    static, random = runs["hammer-static"], runs["hammer-random"]
    assert static.forced is not None and random.cost_map is not None
    follows, cmap = static.forced
    config = load_task("hammer-static")
    return {
        ("hammer", f"static, relative imposed: left hand follows the nail (>= {FOLLOWS:.0%})"):
            follows >= FOLLOWS,
        ("hammer", "static, relative imposed: fewer valid cells near the robot than random"):
            near_valid(cmap, config) < near_valid(random.cost_map, config),
    }


def findings(runs: dict[str, SeedRun]) -> dict[tuple[str, str], bool]:
    """Every finding of the paper on one seed's runs of every task (``TASKS``)."""
    out: dict[tuple[str, str], bool] = {}
    for task in ("sfigure", "fondue", "ball"):
        for name, ok in weight_findings(task, runs[task].weights).items():
            out[(task, name)] = ok
    static, random = runs["hammer-static"], runs["hammer-random"]
    ws, wr = static.weights, random.weights
    out[("hammer", "static: left hand tied to the nail in y and z (w >= 0.5, Fig. 16)")] = \
        min(ws["l_hand_rel_y"], ws["l_hand_rel_z"]) >= TIED
    out[("hammer", "random: left hand not tied to the nail in y and z (w < 0.5, Fig. 17)")] = \
        max(wr["l_hand_rel_y"], wr["l_hand_rel_z"]) < TIED
    out[("hammer", "static: relative description chosen for the left hand (Sec. 3)")] = \
        static.representation["l_hand"] == "relative"
    out[("hammer", f"static: left hand follows the nail along y (>= {FOLLOWS:.0%}, Fig. 19)")] = \
        bool(static.follows is not None and static.follows >= FOLLOWS)
    out[("hammer", f"random: left hand does not follow the nail (< {FOLLOWS:.0%}, Fig. 21)")] = \
        bool(random.follows is not None and random.follows < FOLLOWS)
    config = load_task("hammer-static")
    assert static.cost_map is not None and random.cost_map is not None
    out[("hammer", "static: fewer valid cells near the robot than random (Figs. 18, 20)")] = \
        near_valid(static.cost_map, config) < near_valid(random.cost_map, config)
    for task in ("fondue", "hammer-static", "hammer-random", "ball"):
        cmap = runs[task].cost_map
        assert cmap is not None
        out[(task, "H higher on the edge of the valid area than inside")] = _edge_above_inner(cmap)
    return out
