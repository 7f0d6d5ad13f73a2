"""The steps of ``oc-imitation run TASK`` (:func:`.run.run_config`), each with a typed result.

learn (:func:`.imitation.learn_task`) -> :func:`sweep` (:class:`Swept`: the cost map and the 4
positions shown) -> :func:`reproduce_shown` (:class:`Reproductions`, the positions kept
where the reproduction with the table is feasible) ->
:func:`demonstrated_paths` (:class:`Demonstrated`, what the figures draw the reproductions
over) -> :func:`write_figures` -> :class:`Summary` (``summary.json``, :meth:`Summary.json`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from ..control.collision import CollisionLimit
from ..demonstrations.dataset import AXES, DemonstrationSet
from ..fileio import json_number
from ..imitate import APPROACH, Imitation, TaskReproduction, reproduce_at
from ..imitate.dispatch import DispatchSettings, checked_collisions, placement_collisions
from ..imitate.imitation import desired_at
from ..imitate.onrobot import Placement
from ..kinematics.collision import CollisionModel
from ..kinematics.robot import Robot
from ..sweeps.cost_map import CostMap, cost_map
from .config import TableSpec, TaskConfig
from .imitation import Learnt
from .positions import pick_positions


class Swept(NamedTuple):
    """The cost map and where the reproductions are shown.

    Attributes
    ----------
    cost_map : CostMap
        H over the config's grid (NaN where the task has no solution).
    positions : array, shape (4, 3)
        The task's object at the 4 reproductions of ``trajectories.png`` [m]: the config's
        ``[reproduction] positions``, else picked from the map (:func:`.positions.pick_positions`).
    """

    cost_map: CostMap
    positions: np.ndarray


class Reproductions(NamedTuple):
    """The task reproduced with its object at each of :attr:`Swept.positions`.

    Attributes
    ----------
    positions : array, shape (4, 3)
        The object [m].
    results : tuple of TaskReproduction
        One per position.
    table_distance : tuple of float
        Per position, the smallest distance of the robot's moving links to the config's table
        over the controller's steps [m] (< 0: into it); empty without a table.
    """

    positions: np.ndarray
    results: tuple[TaskReproduction, ...]
    table_distance: tuple[float, ...] = ()

    def feasible(self) -> tuple[bool, ...]:
        """Tell, per position, whether the reproduction is :func:`feasible_above`."""
        distances = self.table_distance or (None,) * len(self.results)
        return tuple(feasible_above(r, d) for r, d in zip(self.results, distances, strict=True))


def feasible_above(result: TaskReproduction, table_distance: float | None) -> bool:
    """Whether a task's reproduction is feasible: it reaches, and keeps out of the table.

    ``table_distance`` is its links' smallest distance to the config's table [m] (None: the
    config declares no table).
    """
    return bool(result.feasible and (table_distance is None or table_distance >= 0.0))


class Demonstrated(NamedTuple):
    """The first demonstration's hand paths, drawn under the reproductions.

    Attributes
    ----------
    paths : dict of str to array, shape (n_samples, 3)
        Per end effector with a recorded hand signal [m] (0 on axes not recorded, e.g. a
        planar hand's z): in the object's frame where ``relative[ee]``, else absolute.
    relative : dict of str to bool
        Per end effector of the robot: whether a signal relative to the object was recorded
        (then ``paths[ee]`` is transported to each object position).
    """

    paths: dict[str, np.ndarray]
    relative: dict[str, bool]


class SummaryPart(Protocol):
    """The result of a gesture's own run step (the S figure, pick and place).

    What it adds to ``summary.json``.
    """

    def json(self) -> dict[str, object]:
        """Entries merged over the summary's (in order; an existing key keeps its place)."""
        ...


def sweep(learnt: Learnt, engine: str | None = None, scheduler: str | None = None,
          progress: Callable[[int, int], None] | None = None) -> Swept:
    """Sweep the cost map over the config's grid and pick the 4 object positions.

    :func:`~oc_imitation.sweeps.cost_map.cost_map`: the paper's map, its cells reproduced
    without the table (``cost_map(..., limits=...)`` keeps them above it, at a collision
    query per step and cell). The positions are those of the reproductions, checked with the
    table by :func:`reproduce_shown`.
    """
    config = learnt.config
    cmap = cost_map(learnt.imitation, config.grid, sweep=engine, scheduler=scheduler,
                    progress=progress)
    chosen = config.reproduction.positions
    positions = (pick_positions(_standing(cmap, config), config.task_object.position)
                 if chosen is None else np.asarray(chosen, dtype=float))
    return Swept(cmap, positions)


#: At most this many times the shown positions are picked again (:func:`reproduce_shown`),
#: each time without the cells whose reproduction with the table was not feasible.
MAX_PICKS = 8


def reproduce_shown(learnt: Learnt, swept: Swept) -> tuple[Swept, Reproductions]:
    """Reproduce the task at the shown positions, kept above the config's table.

    A picked position whose reproduction with the table is not feasible (it does not reach
    the task's targets within the tracker's tolerance, or its links enter the table) is
    passed over: its cell is left out and the four are picked again from the rest of the map
    (:func:`.positions.pick_positions`), at most :data:`MAX_PICKS` times. Positions the
    config names, and tasks without a table, are reproduced as they are.

    Returns
    -------
    Swept
        ``swept`` with the positions shown.
    Reproductions
        Their reproductions with the table.
    """
    config, imitation = learnt.config, learnt.imitation
    spec = task_table(config, imitation)
    table = None if spec is None else spec.checked(imitation.robot)
    done = reproduce_positions(imitation, swept.positions, table)
    if table is None or config.reproduction.positions is not None:
        return swept, done
    candidates = _standing(swept.cost_map, config)
    known = _by_position(done)
    for _ in range(MAX_PICKS):
        kept = done.feasible()
        if all(kept) or not np.isfinite(candidates.H).any():
            break
        for position, ok in zip(done.positions, kept, strict=True):
            if not ok:
                candidates = _without(candidates, position)
        positions = pick_positions(candidates, config.task_object.position)
        new = [p for p in positions if tuple(p) not in known]
        known.update(_by_position(reproduce_positions(imitation, np.reshape(new, (-1, 3)),
                                                      table)))
        shown = [known[tuple(p)] for p in positions]
        done = Reproductions(positions, tuple(r for r, _ in shown), tuple(d for _, d in shown))
    return swept._replace(positions=done.positions), done


def _by_position(done: Reproductions) -> dict[tuple[float, ...], tuple[TaskReproduction, float]]:
    """Return each reproduction and its table distance by its position's coordinates."""
    return {tuple(p): (r, d) for p, r, d in zip(done.positions, done.results,
                                                 done.table_distance, strict=True)}


def _without(cmap: CostMap, position: np.ndarray) -> CostMap:
    """Return the map with the cell at ``position`` (shape (3,), [m]) left out (NaN)."""
    iu, iv = AXES.index(cmap.axes[0]), AXES.index(cmap.axes[1])
    j, i = int(np.argmin(np.abs(cmap.u - position[iu]))), int(np.argmin(np.abs(cmap.v - position[iv])))
    H = cmap.H.copy()
    H[i, j] = np.nan
    return cmap._replace(H=H)


def _standing(cmap: CostMap, config: TaskConfig) -> CostMap:
    """Return the map with the cells whose object would sink into the config's table unreached.

    The task's object stands on the table (:class:`~.config.TableSpec`) at its nominal
    position, so its centre's height above the top there is how far it reaches down: a cell
    of a grid over ``z`` lower than that puts the object into the table, and is no placement
    to reproduce at (it may be raised on a stand, not sunk).
    """
    if config.table is None or "z" not in cmap.axes:
        return cmap
    z = cmap.u[None, :] if cmap.axes[0] == "z" else cmap.v[:, None]
    inside = np.broadcast_to(z < config.task_object.position[2], cmap.H.shape)
    return cmap._replace(H=np.where(inside, np.nan, cmap.H))


def reproduce_positions(imitation: Imitation, positions: np.ndarray,
                        table: TaskTable | CheckedTable | None = None) -> Reproductions:
    """Reproduce the task with its object at each of ``positions`` (array, shape (k, 3), [m]).

    With a ``table``, each reproduction keeps the links above it (collision rows in the step
    QP, :mod:`~oc_imitation.control.collision`, as the cost map's cells do) and its smallest
    distance to it is measured over the controller's steps, every moving link against it.
    """
    if table is None:
        return Reproductions(positions, tuple(reproduce_at(imitation, p) for p in positions))
    return Reproductions(positions, *table.reproduce(imitation, positions))


class TaskTable(NamedTuple):
    """The table of a task config (``[table]``) and the robot that keeps above it.

    Attributes
    ----------
    urdf : Path
        The task's robot (its ``<collision>`` elements).
    table : TableSpec
        The config's table.
    start : array, shape (n,)
        The task's start posture [rad] (theta_d(0) at the object's nominal position, within
        the joint limits): the links within the safety margin of the table there are not
        kept above it (:func:`~oc_imitation.imitate.dispatch.placement_collisions`), the same
        links for every object position.
    """

    urdf: Path
    table: TableSpec
    start: np.ndarray

    def settings(self) -> DispatchSettings:
        """Return the dispatch settings whose one obstacle is the table."""
        return DispatchSettings(obstacles=(self.table.obstacle(),))

    def placement(self, robot: Robot) -> Placement:
        """Return the task's robot placed at :attr:`start`, nothing locked."""
        return Placement(robot, {}, [], {}, self.start, {})

    def limits(self, robot: Robot) -> tuple[CollisionLimit]:
        """Return the collision rows of the table for ``robot`` (the task's, or a copy of it).

        The collision model and its pairs are those ``reproduce --table`` builds
        (:func:`~oc_imitation.imitate.dispatch.placement_collisions`).
        """
        return (CollisionLimit(placement_collisions(self.urdf, self.placement(robot),
                                                    self.settings())),)

    def checked(self, robot: Robot) -> CheckedTable:
        """Return the table's collision rows and check for ``robot``, built once for many positions."""
        limits = self.limits(robot)
        placement = self.placement(robot)
        return CheckedTable(limits, checked_collisions(self.urdf, placement, self.settings(),
                                                       limits[0].collision))

    def reproduce(self, imitation: Imitation, positions: Sequence[Any] | np.ndarray
                  ) -> tuple[tuple[TaskReproduction, ...], tuple[float, ...]]:
        """Reproduce the task kept above the table at each of ``positions``.

        :meth:`CheckedTable.reproduce` of :meth:`checked` for the imitation's robot.
        """
        return self.checked(imitation.robot).reproduce(imitation, positions)


class CheckedTable(NamedTuple):
    """A :class:`TaskTable` built for one robot: the rows that keep it above, and the check.

    Attributes
    ----------
    limits : tuple of CollisionLimit
        The table's collision rows (:meth:`TaskTable.limits`).
    check : CollisionModel
        The pairs the dispatched samples are checked on
        (:func:`~oc_imitation.imitate.dispatch.checked_collisions`).
    """

    limits: tuple[CollisionLimit]
    check: CollisionModel

    def reproduce(self, imitation: Imitation, positions: Sequence[Any] | np.ndarray
                  ) -> tuple[tuple[TaskReproduction, ...], tuple[float, ...]]:
        """Reproduce the task kept above the table at each of ``positions``.

        A position is the object's new place (3,) [m], or each object's, as in
        :func:`~oc_imitation.imitate.imitation.desired_at`. Returns the reproductions and, per
        position, the smallest distance of the moving links to the table over the
        controller's steps [m] (< 0: into it), measured by the check ``reproduce --table``
        builds. A collision model measures a posture the same whatever it measured before,
        so one serves every position.
        """
        results = tuple(reproduce_at(imitation, p, limits=self.limits) for p in positions)
        return results, tuple(self.check.min_distances(r.reproduction.theta).environment
                              for r in results)


def task_table(config: TaskConfig, imitation: Imitation) -> TaskTable | None:
    """Return the config's table kept by the task's reproductions, None without ``[table]``."""
    robot = imitation.robot
    if config.table is None:
        return None
    start = np.clip(desired_at(imitation)[0].theta_d[0], robot.lower, robot.upper)
    return TaskTable(config.urdf, config.table, start)


def demonstrated_paths(demos: DemonstrationSet, end_effectors: Sequence[str]) -> Demonstrated:
    """Return the first demonstration's path of each end effector, from its hand signals.

    With both an absolute and a relative path recorded, the absolute path minus the object's
    mean tracked position: the path in the object's frame without the tracker's per-sample
    noise (10 mm in the simulated demonstrations).
    """
    first = demos.demos[0]

    def path(ee: str, relative: bool) -> np.ndarray | None:
        cols = {s.axis: k for k, s in enumerate(demos.signals) if s.end_effector == ee
                and (s.relative_to is not None) == relative}
        if not cols:
            return None
        return np.column_stack([first.values[:, cols[a]] if a in cols
                                else np.zeros(first.n_samples) for a in AXES])

    paths, relative = {}, {}
    for ee in end_effectors:
        absolute, rel = path(ee, False), path(ee, True)
        relative[ee] = rel is not None
        if absolute is not None and rel is not None:
            paths[ee] = absolute - (absolute - rel).mean(axis=0)
        elif absolute is not None:
            paths[ee] = absolute
    return Demonstrated(paths, relative)


def write_figures(out: Path, learnt: Learnt, swept: Swept, reproductions: Reproductions,
                  demonstrated: Demonstrated) -> None:
    """Write the run's figures and ``scene.html`` in ``out``.

    ``weights.png`` (Fig. 12), ``weights_over_time.png`` (W(t)), ``cost_map.png`` (Figs. 13,
    18, 20, 24), ``trajectories.png`` (Figs. 14, 19, 21, 25) and ``scene.html`` in ``out``.
    """
    from ..model import WEIGHTS_OVER_TIME_POINTS
    from ..plots.figures import cost_map_figure, weights_figure
    from ..plots.trajectories import DemonstratedPaths, trajectories_figure
    from ..plots.weights_time import weights_over_time_figure
    from ..preprocessing.timenorm import normalised_time
    from .scene import write_run_scene

    config, model, cmap = learnt.config, learnt.model, swept.cost_map
    # the figures draw the cost and the objects as summary.json reports them: below its 6
    # digits H is the solver's tolerance, not the task's cost (the S figure's H is ~1e-7
    # everywhere, which drawn unrounded would show solver noise as structure)
    H, objects = _as_reported(cmap.H), _as_reported(reproductions.positions)
    weights_figure(config.name, model.signals_, model.weights_, model.kept_,
                   len(learnt.demos.demos), out / "weights.png")
    weights_over_time_figure(config.name, model.signals_, model.weights_,
                             normalised_time(WEIGHTS_OVER_TIME_POINTS),
                             model.retrieve_weights(WEIGHTS_OVER_TIME_POINTS),
                             out / "weights_over_time.png")
    cost_map_figure(config.name, cmap.axes, cmap.u, cmap.v, H, objects, out / "cost_map.png")
    trajectories_figure(config.name, cmap.axes, objects,
                        [r.reproduction.x for r in reproductions.results],
                        DemonstratedPaths(demonstrated.paths, demonstrated.relative),
                        out / "trajectories.png", config.simulator.rate_hz, approach=APPROACH)
    write_run_scene(out / "scene.html", learnt.imitation, reproductions, demonstrated,
                    config.name, None if config.table is None else config.table.top)


def _as_reported(values: np.ndarray) -> np.ndarray:
    """Return ``values`` as ``summary.json`` reports them, NaN where it says null.

    :func:`~oc_imitation.fileio.json_number`.
    """
    flat = [json_number(v) for v in np.ravel(values)]
    return np.array([np.nan if v is None else v for v in flat], dtype=float).reshape(
        np.shape(values))


class Summary(NamedTuple):
    """What ``summary.json`` reports of a run.

    Attributes
    ----------
    learnt : Learnt
    swept : Swept
    reproductions : Reproductions
    parts : tuple of SummaryPart
        The gesture's own steps' results, merged over the rest in order.
    seconds : float
        Wall time of the run [s].
    """

    learnt: Learnt
    swept: Swept
    reproductions: Reproductions
    parts: tuple[SummaryPart, ...] = ()
    seconds: float = 0.0

    def json(self) -> dict:
        """Return the ``summary.json`` object.

        ``task``, ``signals`` (name, group, variability, weight, kept), ``n_states``, ``n_demos``,
        ``representation`` (per hand), ``weights``, ``backend``, ``reproductions`` (object, H over
        the task, H_approach and approach_s [s] of reaching it from the start posture, feasible,
        hand_error_mm per end effector, joint_limit_violation [rad]), ``cost_map`` (axes, their
        grid values [m], H with null where the task is not reachable, the largest
        joint_limit_violation [rad]), ``phases_with_constant_weight``, the parts' entries,
        ``seconds``.
        """
        config, demos, model, imitation = self.learnt
        cmap = self.swept.cost_map
        out: dict = {
            "task": config.name,
            "signals": [{"name": s.name, "group": s.group, "variability": float(d),
                         "weight": float(w), "kept": bool(k)}
                        for s, d, w, k in zip(demos.signals, model.variability_, model.weights_,
                                              model.kept_, strict=True)],
            "n_states": int(model.n_states_),
            "n_demos": len(demos.demos),
            "representation": {r.hand: r.chosen for r in imitation.reps},
            "weights": config.reproduction.weights.value,
            "backend": config.reproduction.backend,
            "reproductions": [_reproduction_json(p, r, imitation, feasible)
                              for p, r, feasible in zip(self.reproductions.positions,
                                                        self.reproductions.results,
                                                        self.reproductions.feasible(),
                                                        strict=True)],
            "cost_map": {"axes": list(cmap.axes), cmap.axes[0]: cmap.u.tolist(),
                         cmap.axes[1]: cmap.v.tolist(),
                         "H": [[json_number(h) for h in row] for row in cmap.H],
                         "joint_limit_violation": float(np.max(cmap.joint_limit_violation))},
            # phases too short to measure W(t) in use the constant weight of Eq. 5
            "phases_with_constant_weight": [int(k) for k in
                                            np.flatnonzero(~model.state_measured_)],
        }
        if config.table is not None and self.reproductions.table_distance:  # kept above it
            t = config.table
            lowest = [json_number(1e3 * d, 3) for d in self.reproductions.table_distance]
            out["table"] = {"top": t.top, "center": list(t.center), "size": list(t.size),
                            "min_distance_mm": lowest}
        for part in self.parts:
            out.update(part.json())
        out["seconds"] = round(self.seconds, 2)
        return out


def _reproduction_json(position: np.ndarray, result: TaskReproduction,
                       imitation: Imitation, feasible: bool) -> dict:
    """One entry of the summary's ``reproductions``.

    ``feasible`` is :meth:`Reproductions.feasible`'s: every coordinate reached (as
    :mod:`~oc_imitation.imitate.feasibility` defines it for the controller's steps) and,
    where the config declares a table, clear of it.
    """
    rep = result.reproduction
    return {"object": [round(float(a), 6) for a in position], "H": json_number(result.H),
            "H_approach": json_number(result.H_approach),
            "approach_s": round(result.arrival * imitation.dt, 6),
            "feasible": bool(feasible),
            "hand_error_mm": {ee: json_number(e) for ee, e in
                              zip(imitation.robot.end_effectors, result.hand_error_mm,
                                  strict=True)},
            "joint_limit_violation": float(rep.joint_limit_violation)}
