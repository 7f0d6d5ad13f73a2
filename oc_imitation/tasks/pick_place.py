"""The pick-and-place experiment: constant weights (Eq. 5) against W(t).

The right hand picks a cube on the pad A (the config's first object) and puts it on the pad B
(the second); A and B were moved independently between the demonstrations. Here both are
moved independently again, to :data:`N_PLACES` new places drawn uniformly within their
``spread`` where the robot's hand reaches them (seeded by the config's seed), and the task is
reproduced twice at each: with the model learnt and reproduced with constant weights (the
paper) and with the one learnt and reproduced with time-varying weights W(t)
(:mod:`oc_imitation.metric.timevarying`), each keeping the links above the config's
``[table]`` like the run's shown reproductions.

Judged at the demonstrated grasp and release instants: the samples of the retrieved
trajectory where the hand's path relative to A (resp. B) comes closest to the pad, i.e.
where the demonstrations held the cube on it. ``grasp_error_mm`` is the reproduced hand's
distance there to the new A (+ the gesture's ``grip`` offset), ``release_error_mm`` to the
new B.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..demonstrations.dataset import AXES
from ..exceptions import ConfigError
from ..imitate import Imitation, reproduce_at
from ..kinematics.reach import reach_gap
from ..kinematics.robot import Robot
from ..metric.schedule import WeightMode
from ..plots.pick_place import PadTrial, pick_place_figure
from .config import TaskConfig
from .gestures import PickPlace
from .imitation import task_imitation
from .steps import feasible_above, task_table

#: New (A, B) placements reproduced.
N_PLACES = 8
#: Draws per placement before :func:`new_places` gives up on a robot that reaches none.
MAX_DRAWS = 20
#: A pad the hand reaches to within this is reachable [m] (the least squares' own accuracy is
#: a micron; this leaves room for a pad on the edge of the reachable set).
REACH_TOLERANCE = 1e-3


def grip(config: TaskConfig) -> np.ndarray:
    """Return where the hand holds the cube relative to the pad [m], shape (3,).

    The gesture's ``grip`` (0 for another simulator).
    """
    gesture = config.simulator.params
    return np.asarray(gesture.grip if isinstance(gesture, PickPlace) else (0.0, 0.0, 0.0), float)


def new_places(config: TaskConfig, n: int = N_PLACES, robot: Robot | None = None
               ) -> list[dict[str, np.ndarray]]:
    """Draw ``n`` placements of the first two objects, each moved within its spread.

    Both where the robot's hand reaches (:func:`~oc_imitation.kinematics.reach.reach_gap`).

    The draws go on until ``n`` placements are reachable (at most :data:`MAX_DRAWS` per
    placement; fewer are returned if the robot reaches few): a pad the arm cannot reach
    tests the robot, not the imitation (HOAP-2 does not reach the far corner of pick-place's
    spread).
    """
    robot = config.robot() if robot is None else robot
    rng = np.random.default_rng(config.seed + 1000)  # not the demonstrations' draws
    pads = config.objects[:2]
    hand = grip(config)
    out: list[dict[str, np.ndarray]] = []
    for _ in range(MAX_DRAWS * n):
        places = {o.name: np.asarray(o.position) + rng.uniform(-1.0, 1.0, 3) * np.asarray(o.spread)
                  for o in pads}
        if all(reach_gap(robot, config.end_effectors[0], (p + hand)[None])[0] <= REACH_TOLERANCE
               for p in places.values()):  # the second pad is not tried if the first fails
            out.append(places)
            if len(out) == n:
                break
    if not out and n:
        names = " and ".join(o.name for o in pads)
        raise ConfigError(config.source, f"[objects] {names}: {config.end_effectors[0]} reaches "
                          f"no placement of them within their spread ({MAX_DRAWS * n} draws); "
                          "move them within the robot's reach")
    return out


def held_instant(imitation: Imitation, ee: str, obj: str) -> int:
    """Sample of the retrieved trajectory where ``ee``'s path relative to ``obj`` is shortest."""
    cols = [imitation.names.index(f"{ee}_rel_{obj}_{a}") for a in AXES]
    return int(np.argmin(np.linalg.norm(imitation.retrieved[:, cols], axis=1)))


def compare_weights(config: TaskConfig, models: dict, backend: str | None = None
                    ) -> tuple[list[dict], list[PadTrial]]:
    """Reproduce at every new placement with each model of ``models`` ({weights mode: model}).

    Returns
    -------
    entries : list of dict
        One per placement and mode: ``objects`` ({name: [x, y, z]}), ``weights``,
        ``grasp_error_mm``, ``release_error_mm``, ``feasible``, ``H``, ``joint_limit_violation``,
        and with the config's ``[table]`` ``table_min_distance_mm``.
    runs : list of PadTrial
        The same reproductions for the figure (unrounded errors, the hand paths, the instants).

    With the config's ``[table]``, every reproduction keeps the links above it, as the run's
    shown reproductions do (:meth:`~.steps.TaskTable.reproduce`), and is feasible only when they did.
    """
    robot = config.robot()
    ee = config.end_effectors[0]
    rows = robot.frame_rows(ee)
    pick, place = (o.name for o in config.objects[:2])
    offset = grip(config)
    entries, runs = [], []
    imitations = {mode: task_imitation(config, model, backend, robot, weights=mode)
                  for mode, model in models.items()}
    specs = {mode: task_table(config, imitation) for mode, imitation in imitations.items()}
    tables = {mode: None if spec is None else spec.checked(imitations[mode].robot)
              for mode, spec in specs.items()}
    for places in new_places(config, robot=robot):
        for mode, imitation in imitations.items():
            table = tables[mode]
            if table is None:
                result, lowest = reproduce_at(imitation, places), None
            else:
                (result,), (lowest,) = table.reproduce(imitation, [places])
            feasible = feasible_above(result, lowest)
            rep = result.reproduction
            hand = rep.x[:, rows]
            grasp, release = held_instant(imitation, ee, pick), held_instant(imitation, ee, place)
            grasp_mm = 1e3 * float(np.linalg.norm(hand[grasp] - places[pick] - offset))
            release_mm = 1e3 * float(np.linalg.norm(hand[release] - places[place] - offset))
            entry = {
                "objects": {k: [round(float(a), 6) for a in v] for k, v in places.items()},
                "weights": mode.value,
                "grasp_error_mm": round(grasp_mm, 3), "release_error_mm": round(release_mm, 3),
                "feasible": feasible, "H": round(float(rep.H), 6),
                "joint_limit_violation": float(rep.joint_limit_violation)}
            if lowest is not None:
                entry["table_min_distance_mm"] = round(1e3 * lowest, 3)
            entries.append(entry)
            runs.append(PadTrial(mode, places, rep.x, grasp, release, grasp_mm, release_mm,
                                  feasible))
    return entries, runs


def comparison_summary(entries: list[dict]) -> dict:
    """Medians and counts of :func:`compare_weights`' entries per weights mode."""
    out = {}
    for mode in dict.fromkeys(e["weights"] for e in entries):
        mine = [e for e in entries if e["weights"] == mode]
        feasible = [e for e in mine if e["feasible"]]
        out[mode] = {
            "median_grasp_error_mm": round(float(np.median([e["grasp_error_mm"] for e in mine])), 3),
            "median_release_error_mm": round(float(np.median([e["release_error_mm"] for e in mine])), 3),
            "feasible": f"{len(feasible)}/{len(mine)}",
            "feasible_within_10_mm": f"{sum(max(e['grasp_error_mm'], e['release_error_mm']) <= 10.0 for e in feasible)}/{len(feasible)}"}
    return out


class Comparison(NamedTuple):
    """The pick-and-place run step's result: :func:`write_comparison`.

    Attributes
    ----------
    entries : list of dict
        :func:`compare_weights`' entries, every placement and weights mode.
    """

    entries: list[dict]

    def json(self) -> dict[str, object]:
        """Return ``summary.json``'s ``reproductions`` and ``comparison``.

        The entries, and :func:`comparison_summary` of them.
        """
        return {"reproductions": self.entries, "comparison": comparison_summary(self.entries)}


def write_comparison(config: TaskConfig, demo_set: Any, model: Any, path: Any,
                     backend: str | None = None) -> Comparison:
    """Learn the task in the other weights mode too and reproduce both at the new placements.

    Draws ``path`` (:func:`~oc_imitation.plots.pick_place.pick_place_figure`).
    """
    from ..model import TaskModel

    other = WeightMode.CONSTANT if model.weight_mode.over_time else WeightMode.OVER_TIME
    models = {model.weight_mode: model,
              other: TaskModel(max_states=model.max_states, random_state=model.random_state,
                               weights=other).fit(demo_set)}
    models = {m: models[m] for m in (WeightMode.OVER_TIME, WeightMode.CONSTANT)}
    entries, runs = compare_weights(config, models, backend)
    pick_place_figure(config.name, runs, config.end_effectors[0],
                      [o.name for o in config.objects[:2]], path)
    return Comparison(entries)
