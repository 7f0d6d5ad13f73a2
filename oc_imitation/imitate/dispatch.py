"""From a model file to what a robot is sent: ``oc-imitation reproduce``.

:func:`reproduce_on_robot` places the model on the robot (:mod:`.onrobot`), reproduces it with
the objects where they are now (Sec. 2.4, :func:`~.reproduction.reproduce_at`) at the
demonstrations' rate over their mean duration, and turns the controller's steps into the
dispatched trajectory with Ruckig (:func:`~oc_imitation.smoothing.smooth`): uniformly sampled
at the dispatch rate, jerk-limited, at rest at both ends, within the URDF's position and
velocity limits and the acceleration and jerk limits. :func:`write_dispatch` writes
``trajectory.csv``, ``reproduction.json`` and ``reproduction.png``.

The dispatched stream reaches the controller's path by an approach (one Ruckig move from the
start posture, within the first :data:`~.reproduction.APPROACH` of the steps), then follows
the controller's samples on their own clock (:func:`~oc_imitation.smoothing.smooth`).

The stream's approach keeps every end effector below the demonstrations' peak hand speed,
``--speed-scale`` slows the whole stream, and its limits are the URDF's velocities and the
documented acceleration and jerk of a real arm, or a MoveIt ``joint_limits.yaml``
(:mod:`.gentle`). Whether the result is fit to send is :mod:`.feasibility`'s one definition.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..control.collision import CollisionLimit, CollisionSettings
from ..demonstrations.dataset import AXES, TASK_OBJECT
from ..demonstrations.kinds import equipped
from ..exceptions import InputError
from ..fileio import atomic_write_text, json_number, staged_output
from ..kinematics import Robot
from ..kinematics.collision import CollisionModel, MinDistances, Obstacle, collision_model
from ..kinematics.limits_file import UNITS, joint_kinds
from ..metric.schedule import WeightMode
from ..smoothing.ruckig_smooth import Smoothed, Timing
from .feasibility import Stream, Verdict, collision_reasons, judge, reach_reasons, target_name
from .gentle import Gentle, demonstrated_peak_speed, gentle_stream, joint_rates
from .imitation import Imitation, chosen, imitate, object_positions
from .onrobot import Placement, place, unplaced
from .orientation import orientation_modes, oriented_robot
from .reproduction import APPROACH, TaskReproduction, reach_misses, reproduce_at
from .scene import object_track, write_reproduction_scene

if TYPE_CHECKING:
    from ..model import TaskModel

#: Rate of ``trajectory.csv`` by default [Hz].
DISPATCH_HZ = 500.0


class Dispatch(NamedTuple):
    """A reproduction on a robot and the trajectory dispatched to it.

    Attributes
    ----------
    placement : Placement
    imitation : Imitation
    objects : dict of str to array, shape (3,)
        Where the objects were for this reproduction [m].
    result : TaskReproduction
        The controller's reproduction at the model's rate.
    smoothed : Smoothed
        The dispatched trajectory.
    hand_error_mm : dict of str to float
        RMS distance of each model end effector to its desired path over the task, from the
        hands' arrival [mm], over its weighted coordinates (``result.hand_error_mm`` by model
        end effector).
    rate_hz : float
        Rate of the dispatched trajectory [Hz].
    verdict : Verdict
        Whether it is feasible, and why not (:mod:`.feasibility`).
    approach : Approach
        The approach's hand speed, its bound and the speed scale.
    min_distance : MinDistances or None
        The smallest self and environment distances over the dispatched samples [m]
        (:meth:`~oc_imitation.kinematics.collision.CollisionModel.min_distances`); None when
        no collision was checked.
    orientation : dict of str to str
        Each model end effector's orientation: ``signals``, ``hold`` or ``free``
        (:func:`.orientation.orientation_modes`).
    obstacles : tuple of Obstacle
        The table and obstacles the links were kept out of (``settings.obstacles``).
    """

    placement: Placement
    imitation: Imitation
    objects: dict[str, np.ndarray]
    result: TaskReproduction
    smoothed: Smoothed
    hand_error_mm: dict[str, float]
    rate_hz: float
    verdict: Verdict
    approach: Approach
    min_distance: MinDistances | None = None
    orientation: dict[str, str] = {}
    obstacles: tuple[Obstacle, ...] = ()


class Approach(NamedTuple):
    """How gently the stream starts (:mod:`.gentle`).

    Attributes
    ----------
    speed_bound : float
        The end effectors' speed bound of the approach [m/s].
    peak_speed : float
        Their peak speed during it, by forward kinematics of the stream [m/s].
    demonstrated : float
        The model's own peak hand speed [m/s] (the default bound).
    speed_scale : float
        The speed scale S of the whole stream.
    """

    speed_bound: float
    peak_speed: float
    demonstrated: float
    speed_scale: float


def needed_objects(imitation: Imitation) -> dict[str, set[int]]:
    """Return the objects, and their axes, the reproduction uses.

    Objects, and their axes, whose position the reproduction uses: those of the reproduced
    relative signals.
    """
    out: dict[str, set[int]] = {}
    for s in imitation.signals:
        if (s.end_effector in imitation.frames and s.relative_to is not None
                and s.axis is not None
                and chosen(imitation, s.end_effector) == "relative"):
            obj = imitation.task_object if s.relative_to == TASK_OBJECT else s.relative_to
            out.setdefault(obj, set()).add(AXES.index(s.axis))
    return out


@dataclass(frozen=True)
class DispatchSettings:
    """How :func:`reproduce_on_robot` reproduces and smooths.

    Attributes
    ----------
    solver : str
        QP solver backend.
    dispatch_hz : float
        Rate of the dispatched trajectory [Hz].
    a_max, j_max : float, optional
        Acceleration [rad/s^2] and jerk [rad/s^3] limits of every joint (defaults in the
        module docstring).
    weights : WeightMode, optional
        What the controller weighs by (default: the model's own ``weights``).
    gentle : Gentle, optional
        Approach speed, speed scale and limits file (:mod:`.gentle`); ``a_max`` and
        ``j_max`` above override its own.
    joint_signals : str
        ``"keep"``, ``"drop"`` or the joint signals to apply, separated by commas
        (:func:`.onrobot.chosen_joint_signals`).
    obstacles : tuple of Obstacle
        The table and obstacles the links keep out of (:mod:`~oc_imitation.control.collision`).
    self_collision : bool
        Keep the links out of each other too.
    srdf : str, optional
        An SRDF whose ``disable_collisions`` pairs are not checked (implies self_collision).
    orientation : {"hold", "free"}, optional
        What the end effectors without orientation signals do with their orientation
        (default ``free``: :func:`.orientation.orientation_modes`).
    """

    solver: str = "daqp"
    dispatch_hz: float = DISPATCH_HZ
    a_max: float | None = None
    j_max: float | None = None
    weights: WeightMode | None = None
    gentle: Gentle | None = None
    joint_signals: str = "keep"
    obstacles: tuple[Obstacle, ...] = ()
    self_collision: bool = False
    srdf: str | None = None
    orientation: str | None = None

    @property
    def collisions(self) -> bool:
        """Whether collisions are avoided and checked."""
        return bool(self.obstacles) or self.self_collision or self.srdf is not None


def placement_collisions(urdf: str | os.PathLike, placement: Placement,
                         settings: DispatchSettings) -> CollisionModel:
    """Return the collision model of a placed robot: the settings' obstacles, and its self pairs if asked.

    Pairs within the safety margin at the start posture are not checked (a base on its
    table; :func:`~oc_imitation.kinematics.collision.collision_pairs`).
    """
    collision = collision_model(urdf, placement.robot, placement.locked, settings.obstacles,
                                settings.srdf, placement.start, CollisionSettings().margin)
    if not (settings.self_collision or settings.srdf is not None):
        collision.keep_pairs(collision.environment)
    return collision


def checked_collisions(urdf: str | os.PathLike, placement: Placement,
                       settings: DispatchSettings, controlled: CollisionModel) -> CollisionModel:
    """Return the pairs the check of the dispatched samples measures (clause 4 of feasible).

    The controller's self pairs (those touching at the start are the links' own overlap, at
    every posture), and every moving geometry against every obstacle, those already within
    the margin at the start included: a link that starts inside the table is a collision the
    controller did not avoid, not a pair to leave out of the verdict.
    """
    check = collision_model(urdf, placement.robot, placement.locked, settings.obstacles,
                            settings.srdf, placement.start, -np.inf)
    own = {(int(a), int(b)) for a, b in controlled.pair_ids}
    check.keep_pairs(check.environment
                     | np.array([(int(a), int(b)) in own for a, b in check.pair_ids], dtype=bool))
    return check

def reproduce_on_robot(model: TaskModel, urdf: str | os.PathLike,
                       frames: Mapping[str, str] | None = None,
                       objects: Mapping[str, ArrayLike] | None = None,
                       start: Mapping[str, float] | None = None,
                       settings: DispatchSettings = DispatchSettings(),
                       source: str | os.PathLike | None = None) -> Dispatch:
    """Reproduce a fitted model on the robot of ``urdf`` and smooth it for dispatch.

    Parameters
    ----------
    model : TaskModel
    urdf : path-like
    frames : mapping of str to str, optional
        Model end effector -> frame (see :func:`.onrobot.place`).
    objects : mapping of str to array-like (3,), optional
        Where the objects are now [m] (robot base frame); the others stay where they were in
        the demonstrations.
    start : mapping of str to float, optional
        Start angles by joint name [rad].
    settings : DispatchSettings
        The solver, the dispatch rate, the smoothing limits and the weights.
    source : path-like, optional
        The model's file, for messages.

    Raises
    ------
    InputError
        Bad frames, joints or objects (see :func:`.onrobot.place`), an object the model does
        not know, or one whose demonstrated place is unknown and not given.
    """
    dispatch_hz, a_max, j_max = settings.dispatch_hz, settings.a_max, settings.j_max
    objects = dict(objects or {})
    unknown = [o for o in objects if o not in model.objects_]
    if unknown:
        raise InputError("--object", f"{', '.join(unknown)} is not an object of the model "
                         f"({', '.join(model.objects_) or 'it has none'})")
    if dispatch_hz <= 0 or not np.isfinite(dispatch_hz):
        raise InputError("--rate-hz", f"must be a positive number, got {dispatch_hz}")
    gentle = settings.gentle or Gentle()
    gentle = replace(gentle, a_max=gentle.a_max if a_max is None else a_max,
                     j_max=gentle.j_max if j_max is None else j_max)
    gentle.check()
    rate = model.rate_hz_
    n_samples = max(2, int(round(model.duration_ * rate)) + 1)
    placement = place(model, urdf, frames, start, n_samples, source, settings.joint_signals)
    robot = equipped(placement.robot, placement.frames, model.signals_)  # the kinds' rows
    modes = orientation_modes(model.signals_, placement.frames, settings.orientation)
    placement = placement._replace(robot=oriented_robot(robot, placement.frames, modes,
                                                        placement.start))
    imitation = unplaced(imitate(model, placement.robot, n_samples, 1.0 / rate, settings.solver,
                                 frames=placement.frames, weights=settings.weights)._replace(
        hold=tuple(ee for ee, mode in modes.items() if mode == "hold")),
                         placement.dropped_signals)
    places = object_positions(imitation, objects)
    missing = sorted(o for o, axes in needed_objects(imitation).items()
                     if not np.all(np.isfinite(places[o][sorted(axes)])))
    if missing:
        raise InputError("--object", f"the demonstrations do not say where {', '.join(missing)} "
                         f"was; give --object {missing[0]}=X,Y,Z")
    collision = (placement_collisions(urdf, placement, settings) if settings.collisions
                 else None)
    limits = () if collision is None else (CollisionLimit(collision),)
    result = reproduce_at(imitation, places, start=placement.start, limits=limits)
    smoothed, approach = dispatched_stream(placement.robot, result, gentle, rate, dispatch_hz)
    ends = placement.robot.end_effectors
    errors = {ee: float(result.hand_error_mm[ends.index(frame)])
              for ee, frame in imitation.frames.items()
              if np.isfinite(result.hand_error_mm[ends.index(frame)])}
    lowest = None if collision is None else checked_collisions(
        urdf, placement, settings, collision).min_distances(smoothed.position)
    return Dispatch(placement, imitation, places, result, smoothed, errors, float(dispatch_hz),
                    verdict(placement.robot, imitation, result, smoothed, approach.speed_scale,
                            lowest),
                    approach, lowest, modes, tuple(settings.obstacles))


def dispatched_stream(robot: Robot, result: TaskReproduction, gentle: Gentle, rate_hz: float,
                      dispatch_hz: float) -> tuple[Smoothed, Approach]:
    """Make the stream sent to the robot from the controller's steps (:mod:`.gentle`).

    It may reach the controller's path by its own move within the steps the task allows for the
    approach, no faster than the bound on the hands, then follows the controller on its clock,
    everything slowed by the speed scale.
    """
    theta = result.reproduction.theta
    timing = Timing(rate_hz, dispatch_hz, int(np.ceil(APPROACH * len(theta))),
                    time_scale=gentle.speed_scale)
    demonstrated = demonstrated_peak_speed(result.desired.x_d, 1.0 / rate_hz)
    bound = gentle.approach_speed if gentle.approach_speed is not None else demonstrated
    bound = bound if bound > 0 else math.inf  # a model whose hands stand still
    smoothed, peak = gentle_stream(theta, robot, joint_rates(robot, gentle, theta, rate_hz),
                                   timing, bound)
    return smoothed, Approach(bound, peak, demonstrated, gentle.speed_scale)


def verdict(robot: Robot, imitation: Imitation, result: TaskReproduction, smoothed: Smoothed,
            speed_scale: float = 1.0, lowest: MinDistances | None = None) -> Verdict:
    """:func:`.feasibility.judge` of a reproduction and its dispatched stream.

    Clause 4 from the smallest distances over the dispatched samples (``lowest``; None: no
    collision model was asked for, and so none is checked).
    """
    ends = robot.end_effectors
    misses = reach_misses(result, imitation)
    reach = reach_reasons({ee: float(misses[ends.index(f)]) for ee, f in imitation.frames.items()},
                          {ee: target_name(imitation, ee) for ee in imitation.frames},
                          max(result.reproduction.joint_limit_violation,
                              result.reach.joint_limit_violation))
    stream = Stream(robot.joint_names, smoothed.position, smoothed.velocity,
                    smoothed.acceleration, robot.lower, robot.upper, smoothed.v_max,
                    smoothed.a_max, max_lag(smoothed, imitation.dt / speed_scale))
    return judge(reach, stream, joint_kinds(robot.model, robot.joint_names),
                 collision_reasons(lowest))


def _number(value: float) -> float | None:
    return json_number(value, 9)


def max_lag(smoothed: Smoothed, dt: float) -> float:
    """Return how far the dispatched stream falls behind its clock.

    How far [s] the dispatched stream falls behind the controller's samples on their clock
    after the approach (0 when it keeps the clock).
    """
    k0 = smoothed.approach
    after = smoothed.sample_times[k0:]
    return float(max(0.0, np.max(after - after[0] - np.arange(len(after)) * dt)))


#: Deviation of the dispatched stream from the controller's samples [rad] above which
#: ``reproduce`` warns (the controller's steps change faster than the limits allow).
DEVIATION_WARNING = 0.05


#: Retrieved displacement [m] above which an object moves with the task (the ball lifted).
MOVING = 0.005


def moving_objects(imitation: Imitation, objects: Mapping[str, np.ndarray]) -> list[str]:
    """Name the objects the task moves.

    An object moves when its retrieved motion (:func:`.scene.object_track`) goes further than
    :data:`MOVING` from where it starts.
    """
    return [name for name, at in objects.items()
            if np.max(np.linalg.norm(object_track(imitation, name, at) - at, axis=1)) > MOVING]


def dispatch_summary(dispatch: Dispatch, model_path: str, robot: str) -> dict:
    """Return the ``reproduction.json`` object (see the README's ``reproduce`` section)."""
    p, rep, sm = dispatch.placement, dispatch.result.reproduction, dispatch.smoothed
    joints = p.robot.joint_names

    def per_joint(values: np.ndarray) -> dict[str, float | None]:
        return {j: _number(v) for j, v in zip(joints, values, strict=True)}

    return {
        "model": model_path, "robot": robot,
        "end_effectors": dict(p.frames),
        "objects": {name: [_number(a) for a in pos] for name, pos in dispatch.objects.items()},
        "moving_objects": moving_objects(dispatch.imitation, dispatch.objects),
        "dropped_signals": list(p.dropped_signals),
        "locked_joints": {j: _number(v) for j, v in p.locked.items()},
        "continuous_joints": {j: [lo, hi] for j, (lo, hi) in p.continuous.items()},
        "joints": list(joints),
        "orientation": dict(dispatch.orientation),
        "weights": dispatch.imitation.weight_mode.value,
        "joint_types": {j: {"type": k, "unit": UNITS[k]}
                        for j, k in zip(joints, joint_kinds(p.robot.model, joints), strict=True)},
        "start": per_joint(p.start),
        "H": _number(dispatch.result.H), "feasible": bool(dispatch.verdict.feasible),
        "infeasible_because": list(dispatch.verdict.reasons),
        "hand_error_mm": {ee: round(e, 3) for ee, e in dispatch.hand_error_mm.items()},
        "joint_limit_violation": float(rep.joint_limit_violation),
        "min_distance_mm": {kind: None if dispatch.min_distance is None
                            else _number(1000 * getattr(dispatch.min_distance, kind))
                            for kind in ("self", "environment")},
        "obstacles": [{"name": o.name, "shape": o.kind, "center": list(o.center),
                       "size": list(o.size)} for o in dispatch.obstacles],
        "smoothing": {"rate_hz": dispatch.rate_hz,
                      "duration_s": _number(sm.t[-1]),
                      "approach_s": _number(sm.sample_times[sm.approach]),
                      "approach_samples": int(sm.approach),
                      "max_deviation_rad": _number(sm.max_deviation),
                      "max_lag_s": _number(max_lag(sm, dispatch.imitation.dt
                                                   / dispatch.approach.speed_scale)),
                      "speed_scale": dispatch.approach.speed_scale,
                      "approach_speed_bound_m_s": _number(dispatch.approach.speed_bound),
                      "approach_peak_hand_speed_m_s": _number(dispatch.approach.peak_speed),
                      "demonstrated_peak_hand_speed_m_s": _number(dispatch.approach.demonstrated),
                      "v_max": per_joint(sm.v_max), "a_max": per_joint(sm.a_max),
                      "j_max": per_joint(sm.j_max)},
    }


def trajectory_csv(joints: list[str], smoothed: Smoothed) -> str:
    """``trajectory.csv``.

    ``t``, the joints [rad], their ``_vel`` [rad/s] and ``_acc`` [rad/s^2]; written by the
    :mod:`csv` module (RFC 4180 quoting: a joint name with a comma or a quote stays one cell),
    values by ``repr`` (they read back bit for bit).
    """
    import csv
    import io

    header = ["t", *joints, *(f"{j}_vel" for j in joints), *(f"{j}_acc" for j in joints)]
    table = np.column_stack([smoothed.t, smoothed.position, smoothed.velocity,
                             smoothed.acceleration])
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([repr(float(v)) for v in row] for row in table)
    return text.getvalue()


#: The files :func:`write_dispatch` writes (checked writable before the reproduction).
OUTPUTS = ("trajectory.csv", "reproduction.json", "reproduction.png", "scene.html")
#: The files ``simulate`` adds to a reproduce folder. The folder is replaced whole, so a new
#: reproduction there removes them with the rest: they never describe another run.
LATER_OUTPUTS = ("simulation.json", "simulation.csv")


def write_dispatch(dispatch: Dispatch, out_dir: str | os.PathLike, summary: dict) -> None:
    """Write a dispatch's files.

    Write ``trajectory.csv``, ``reproduction.json``, ``reproduction.png`` and ``scene.html``
    (:func:`.scene.write_reproduction_scene`) into ``out_dir``, staged beside it and swapped in
    whole (:func:`~oc_imitation.fileio.staged_output`).
    """
    with staged_output(out_dir, (*OUTPUTS, *LATER_OUTPUTS)) as staging:
        _write_outputs(dispatch, staging, summary)


def _write_outputs(dispatch: Dispatch, out: Path, summary: dict) -> None:
    """Write the files of :func:`write_dispatch` into the staging folder ``out``."""
    from ..plots.reproduction import (  # matplotlib only when writing
        HandPaths,
        JointPaths,
        reproduction_figure,
    )
    atomic_write_text(out / "trajectory.csv",
                      trajectory_csv(dispatch.placement.robot.joint_names, dispatch.smoothed))
    atomic_write_text(out / "reproduction.json", json.dumps(summary, indent=1) + "\n")
    rep, desired = dispatch.result.reproduction, dispatch.result.desired
    title = f"{Path(summary['model']).name} on {Path(summary['robot']).stem}"
    hands = HandPaths(list(dispatch.imitation.frames), rep.x, desired.x_d,
                      dispatch.result.weights.w_x)
    joints = JointPaths(dispatch.smoothed.t, dispatch.smoothed.position,
                        dispatch.placement.robot.joint_names)
    reproduction_figure(hands, joints, title, out / "reproduction.png",
                        approach=int(np.ceil(APPROACH * len(rep.x))))
    write_reproduction_scene(out / "scene.html", dispatch.placement.robot, dispatch.smoothed,
                             dispatch.imitation, dispatch.objects, desired.x_d,
                             dispatch.placement.locked, title)
