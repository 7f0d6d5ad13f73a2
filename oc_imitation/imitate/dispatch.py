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

Default limits: v_max = the URDF's velocity limits; a_max = v_max x the control rate (full
speed within one control step); j_max = a_max x the control rate.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..demonstrations.dataset import AXES, TASK_OBJECT
from ..exceptions import InputError
from ..fileio import atomic_write_text, json_number, output_dir
from ..smoothing.ruckig_smooth import Smoothed, smooth
from .imitation import Imitation, chosen, imitate, object_positions
from .onrobot import Placement, place
from .orientation import orientation_modes, oriented_robot
from .reproduction import APPROACH, TaskReproduction, reproduce_at
from .scene import write_reproduction_scene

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
    orientation : dict of str to str
        Each model end effector's orientation: ``signals``, ``hold`` or ``free``
        (:func:`.orientation.orientation_modes`).
    """

    placement: Placement
    imitation: Imitation
    objects: dict[str, np.ndarray]
    result: TaskReproduction
    smoothed: Smoothed
    hand_error_mm: dict[str, float]
    rate_hz: float
    orientation: dict[str, str] = {}


def needed_objects(imitation: Imitation) -> dict[str, set[int]]:
    """Objects, and their axes, whose position the reproduction uses: those of the reproduced
    relative signals."""
    out: dict[str, set[int]] = {}
    for s in imitation.signals:
        if (s.end_effector in imitation.frames and s.relative_to is not None
                and s.axis is not None
                and chosen(imitation, s.end_effector) == "relative"):
            obj = imitation.task_object if s.relative_to == TASK_OBJECT else s.relative_to
            out.setdefault(obj, set()).add(AXES.index(s.axis))
    return out


def reproduce_on_robot(model, urdf: str | os.PathLike, frames: Mapping[str, str] | None = None,
                       objects: Mapping[str, object] | None = None,
                       start: Mapping[str, float] | None = None, backend: str = "daqp",
                       dispatch_hz: float = DISPATCH_HZ, a_max: float | None = None,
                       j_max: float | None = None,
                       source: str | os.PathLike | None = None,
                       weights: str | None = None, orientation: str | None = None) -> Dispatch:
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
    backend : str
        Solver backend.
    dispatch_hz : float
        Rate of the dispatched trajectory [Hz].
    a_max, j_max : float, optional
        Acceleration [rad/s^2] and jerk [rad/s^3] limits of every joint (defaults in the
        module docstring).
    source : path-like, optional
        The model's file, for messages.
    weights : {"constant", "time-varying"}, optional
        What the controller weighs by (default: the model's own ``weights``).
    orientation : {"hold", "free"}, optional
        What the end effectors without orientation signals do with their orientation
        (default ``free``: :func:`.orientation.orientation_modes`).

    Raises
    ------
    InputError
        Bad frames, joints or objects (see :func:`.onrobot.place`), an object the model does
        not know, or one whose demonstrated place is unknown and not given.
    """
    objects = dict(objects or {})
    unknown = [o for o in objects if o not in model.objects_]
    if unknown:
        raise InputError("--object", f"{', '.join(unknown)} is not an object of the model "
                         f"({', '.join(model.objects_) or 'it has none'})")
    if dispatch_hz <= 0 or not np.isfinite(dispatch_hz):
        raise InputError("--rate-hz", f"must be a positive number, got {dispatch_hz}")
    for flag, value in (("--max-acceleration", a_max), ("--max-jerk", j_max)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise InputError(flag, f"must be a positive number, got {value}")
    rate = model.rate_hz_
    n_samples = max(2, int(round(model.duration_ * rate)) + 1)
    placement = place(model, urdf, frames, start, n_samples, source)
    modes = orientation_modes(model.signals_, placement.frames, orientation)
    placement = placement._replace(robot=oriented_robot(placement.robot, placement.frames, modes,
                                                        placement.start))
    imitation = imitate(model, placement.robot, n_samples, 1.0 / rate, backend,
                        frames=placement.frames, weights=weights)._replace(
        hold=tuple(ee for ee, mode in modes.items() if mode == "hold"))
    places = object_positions(imitation, objects)
    missing = sorted(o for o, axes in needed_objects(imitation).items()
                     if not np.all(np.isfinite(places[o][sorted(axes)])))
    if missing:
        raise InputError("--object", f"the demonstrations do not say where {', '.join(missing)} "
                         f"was; give --object {missing[0]}=X,Y,Z")
    result = reproduce_at(imitation, places, start=placement.start)
    after = int(np.ceil(APPROACH * n_samples))
    # the stream may reach the controller's path by its own move within the steps the task
    # allows for the approach, then follows the controller on its clock
    smoothed = smooth(result.reproduction.theta, placement.robot, rate_hz=rate,
                      dispatch_hz=dispatch_hz, a_max=a_max, j_max=j_max, approach=after)
    ends = placement.robot.end_effectors
    errors = {ee: float(result.hand_error_mm[ends.index(frame)])
              for ee, frame in imitation.frames.items()
              if np.isfinite(result.hand_error_mm[ends.index(frame)])}
    return Dispatch(placement, imitation, places, result, smoothed, errors, float(dispatch_hz),
                    modes)


def _number(value: float) -> float | None:
    return json_number(value, 9)


def max_lag(smoothed: Smoothed, dt: float) -> float:
    """How far [s] the dispatched stream falls behind the controller's samples on their clock
    after the approach (0 when it keeps the clock)."""
    k0 = smoothed.approach
    after = smoothed.sample_times[k0:]
    return float(max(0.0, np.max(after - after[0] - np.arange(len(after)) * dt)))


#: Deviation of the dispatched stream from the controller's samples [rad] above which
#: ``reproduce`` warns (the controller's steps change faster than the limits allow).
DEVIATION_WARNING = 0.05


def dispatch_summary(dispatch: Dispatch, model_path: str, robot: str) -> dict:
    """The ``reproduction.json`` object (see the README's ``reproduce`` section)."""
    p, rep, sm = dispatch.placement, dispatch.result.reproduction, dispatch.smoothed
    joints = p.robot.joint_names

    def per_joint(values: np.ndarray) -> dict[str, float | None]:
        return {j: _number(v) for j, v in zip(joints, values)}

    return {
        "model": model_path, "robot": robot,
        "end_effectors": dict(p.frames),
        "objects": {name: [_number(a) for a in pos] for name, pos in dispatch.objects.items()},
        "dropped_signals": list(p.dropped_signals),
        "locked_joints": {j: _number(v) for j, v in p.locked.items()},
        "continuous_joints": {j: [lo, hi] for j, (lo, hi) in p.continuous.items()},
        "joints": list(joints),
        "orientation": dict(dispatch.orientation),
        "weights": ("constant" if dispatch.imitation.weights_over_time is None
                    else "time-varying"),
        "H": _number(dispatch.result.H), "feasible": bool(dispatch.result.feasible),
        "hand_error_mm": {ee: round(e, 3) for ee, e in dispatch.hand_error_mm.items()},
        "joint_limit_violation": float(rep.joint_limit_violation),
        "smoothing": {"rate_hz": dispatch.rate_hz,
                      "duration_s": _number(sm.t[-1]),
                      "approach_s": _number(sm.sample_times[sm.approach]),
                      "approach_samples": int(sm.approach),
                      "max_deviation_rad": _number(sm.max_deviation),
                      "max_lag_s": _number(max_lag(sm, dispatch.imitation.dt)),
                      "v_max": per_joint(sm.v_max), "a_max": per_joint(sm.a_max),
                      "j_max": per_joint(sm.j_max)},
    }


def trajectory_csv(joints: list[str], smoothed: Smoothed) -> str:
    """``trajectory.csv``: ``t``, the joints [rad], their ``_vel`` [rad/s] and ``_acc`` [rad/s^2]."""
    header = ["t", *joints, *(f"{j}_vel" for j in joints), *(f"{j}_acc" for j in joints)]
    table = np.column_stack([smoothed.t, smoothed.position, smoothed.velocity,
                             smoothed.acceleration])
    return "\n".join([",".join(header), *(",".join(repr(float(v)) for v in row)
                                          for row in table)]) + "\n"


#: The files :func:`write_dispatch` writes (checked writable before the reproduction).
OUTPUTS = ("trajectory.csv", "reproduction.json", "reproduction.png", "scene.html")


def write_dispatch(dispatch: Dispatch, out_dir: str | os.PathLike, summary: dict) -> None:
    """Write ``trajectory.csv``, ``reproduction.json``, ``reproduction.png`` and ``scene.html``
    (:func:`.scene.write_reproduction_scene`) into ``out_dir``."""
    from ..plots.reproduction import reproduction_figure  # matplotlib only when writing
    out = output_dir(out_dir)
    atomic_write_text(out / "trajectory.csv",
                      trajectory_csv(dispatch.placement.robot.joint_names, dispatch.smoothed))
    atomic_write_text(out / "reproduction.json", json.dumps(summary, indent=1) + "\n")
    rep, desired = dispatch.result.reproduction, dispatch.result.desired
    title = f"{Path(summary['model']).name} on {Path(summary['robot']).stem}"
    reproduction_figure(list(dispatch.imitation.frames), rep.x, desired.x_d,
                        dispatch.result.weights.w_x, dispatch.smoothed.t,
                        dispatch.smoothed.position, dispatch.placement.robot.joint_names,
                        title, out / "reproduction.png",
                        approach=int(np.ceil(APPROACH * len(rep.x))))
    write_reproduction_scene(out / "scene.html", dispatch.placement.robot, dispatch.smoothed,
                             dispatch.imitation, dispatch.objects, desired.x_d,
                             dispatch.placement.locked, title)
