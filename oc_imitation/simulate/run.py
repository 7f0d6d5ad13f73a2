"""Play a dispatched trajectory on the robot in MuJoCo: joints, hands, torques, contacts.

The scene is the robot of :mod:`.robot`, the table and objects of :mod:`.world` and the
servos of :mod:`.servo`. It starts at the trajectory's first sample (position and
velocity), then MuJoCo steps it at its own time step (:data:`TIMESTEP`, the ``implicitfast``
integrator) over the trajectory and ``seconds_after`` more, the servos' set point at each
step being the trajectory interpolated linearly at the step's end time (its last sample once
it has ended).

A carried box (:mod:`.carry`) stands on the table at its source object, and the carrying hand's suction
gripper is closed from the grasp instant to the release instant of the same set points.

The reference of the hands is the forward kinematics of the same set points by Pinocchio on
the full URDF (:class:`~oc_imitation.kinematics.Robot`, the locked joints at their positions),
so that a simulated hand away from it is the physics (or a wrong joint mapping), never a
second kinematic model's convention.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import DependencyError, InputError, RobotError, SolverError
from ..export.ros2 import JointTrajectory
from ..kinematics.collision import Obstacle
from ..kinematics.robot import Robot, read_urdf
from ..scene.geometry import Look
from .carry import Carry, GripEvents, Suction, add_suction, grip_instants, start_position
from .robot import RobotSpec, robot_spec
from .servo import ServoGains, add_servos, servo_gains
from .world import TableBox, WorldObject, add_world, scene_table, world_objects

#: MuJoCo's time step [s].
TIMESTEP = 0.002
#: MuJoCo's ratio of frictional to normal constraint impedance, with elliptic friction cones:
#: above 1, a held object does not creep through the grip (MuJoCo's advice for grasping).
IMPRATIO = 10.0
#: Colour of a carried box (RGBA).
CARRIED_RGBA = (0.85, 0.25, 0.20, 1.0)


@dataclass(frozen=True)
class SimulationSettings:
    """How the simulation runs.

    Attributes
    ----------
    seconds_after : float
        Simulated time after the trajectory's end, the set point held [s].
    gains : ServoGains
        The joint servos (:mod:`.servo`).
    free_objects : tuple of str
        Objects to make free bodies (:mod:`.world`) besides those the task moves
        (:attr:`Scene.moving`).
    carry : Carry, optional
        A box the robot carries with a suction gripper (:mod:`.carry`).
    """

    seconds_after: float = 0.5
    gains: ServoGains = field(default_factory=ServoGains)
    free_objects: tuple[str, ...] = ()
    carry: Carry | None = None


class Scene(NamedTuple):
    """What is simulated (``reproduce``'s outputs).

    Attributes
    ----------
    urdf : Path
        The robot.
    trajectory : JointTrajectory
        ``trajectory.csv``: the controlled joints and their set points.
    frames : dict of str to str
        Model end effector -> the robot frame (a link) that plays it.
    locked : dict of str to float
        Joints fixed at these positions [rad or m].
    objects : dict of str to array, shape (3,)
        Where the objects are [m].
    moving : tuple of str
        The objects the task moves (``reproduction.json``'s ``moving_objects``).
    obstacles : tuple of Obstacle
        The table and obstacles the reproduction kept its links out of
        (``reproduction.json``'s ``obstacles``).
    """

    urdf: Path
    trajectory: JointTrajectory
    frames: dict[str, str]
    locked: dict[str, float]
    objects: dict[str, np.ndarray]
    moving: tuple[str, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()


def free_objects(scene: Scene, settings: SimulationSettings) -> tuple[str, ...]:
    """Name the free bodies: the objects the task moves and those the settings add."""
    return tuple(dict.fromkeys((*scene.moving, *settings.free_objects)))


class Contact(NamedTuple):
    """Two bodies that touched: when first [s] and the largest normal force between them [N]."""

    bodies: tuple[str, str]
    first_s: float
    peak_force_n: float


class Simulation(NamedTuple):
    """A simulated run, sampled at every MuJoCo step.

    Attributes
    ----------
    t : array, shape (S,)
        Time [s].
    q, q_ref : array, shape (S, n)
        Simulated joint positions and their set points [rad or m].
    hands, hands_ref : array, shape (S, 3E)
        Simulated end-effector positions and the set points' forward kinematics [m].
    torque : array, shape (S, n)
        Each joint's actuator plus gravity-compensation torque [N m or N].
    objects : dict of str to array, shape (S, 3)
        The objects' positions [m].
    contacts : list of Contact
    efforts : dict of str to float
        The URDF's effort limits of the controlled joints that have one.
    dropped_meshes : list of str
        Collision meshes not loaded (:mod:`.robot`).
    table_links : tuple of str
        The robot's bodies (for telling a link's contact with the table).
    grip : GripEvents or None
        The carried box's start and what its gripper did (:mod:`.carry`), if there is one.
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray
    hands: np.ndarray
    hands_ref: np.ndarray
    torque: np.ndarray
    objects: dict[str, np.ndarray]
    contacts: list[Contact]
    efforts: dict[str, float]
    dropped_meshes: list[str]
    table_links: tuple[str, ...]
    grip: GripEvents | None = None


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise DependencyError("simulate needs MuJoCo: pip install 'oc-imitation[sim]'") from None
    return mujoco


def set_points(trajectory: JointTrajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate ``trajectory``'s positions and velocities at ``times``.

    Held after its end; arrays of shape (len(times), n).
    """
    t = trajectory.t
    q = np.column_stack([np.interp(times, t, c) for c in trajectory.position.T])
    v = np.column_stack([np.interp(times, t, c, right=0.0) for c in trajectory.velocity.T])
    return q, v


def reference_hands(scene: Scene, q: np.ndarray) -> np.ndarray:
    """Forward kinematics (Pinocchio, full URDF) of the set points ``q`` (S, n): (S, 3E) [m]."""
    robot = Robot(read_urdf(scene.urdf), list(scene.frames.values()))
    full = np.tile(robot.middle(), (len(q), 1))
    for name, value in scene.locked.items():
        full[:, robot.joint_index(name)] = value
    for k, name in enumerate(scene.trajectory.joints):
        full[:, robot.joint_index(name)] = q[:, k]
    return np.array([robot.forward(row) for row in full])


def _contacts(model: Any, data: Any, names: list[str], seen: dict) -> None:
    """Record this step's contacts in ``seen`` (pair -> [first time, peak force]).

    In place: ``seen`` is the caller's own record.
    """
    mujoco = _mujoco()
    force = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        pair = tuple(sorted((names[model.geom_bodyid[c.geom1]], names[model.geom_bodyid[c.geom2]])))
        mujoco.mj_contactForce(model, data, i, force)
        entry = seen.setdefault(pair, [float(data.time), 0.0])
        entry[1] = max(entry[1], abs(float(force[0])))


def _carrier(scene: Scene, carry: Carry) -> str:
    """Name the robot frame that holds ``carry``'s gripper, its objects checked in ``scene``.

    Raises
    ------
    InputError
        The carrying hand is not one of the scene's end effectors, or an object is missing.
    """
    if carry.hand not in scene.frames:
        raise InputError("carry", f"the carrying hand {carry.hand!r} is not an end effector of "
                         f"the reproduction ({', '.join(scene.frames)})")
    if carry.source not in scene.objects or carry.target not in scene.objects \
            or carry.name in scene.objects:
        raise InputError("carry", f"the carried {carry.name!r} needs the objects "
                         f"{carry.source!r} and {carry.target!r} of the reproduction (it has "
                         f"{', '.join(scene.objects) or 'none'}) and a name of its own")
    return scene.frames[carry.hand]


def _world(scene: Scene, settings: SimulationSettings) -> tuple[list[WorldObject], TableBox | None]:
    """Make the scene's objects bodies, and its table; the carried box stands on the table."""
    objects = world_objects(scene.objects, free_objects(scene, settings))
    table = scene_table(objects, scene.obstacles)
    carry = settings.carry
    if carry is None or table is None:
        return objects, table
    look = Look("box", carry.size, CARRIED_RGBA)
    return [*objects, WorldObject(carry.name, look, start_position(carry, scene.objects, table.top),
                                  True, carry.mass, carry.friction)], table


def build(scene: Scene, settings: SimulationSettings) -> tuple[Any, RobotSpec]:
    """Compile the MuJoCo model of ``scene``; return it and its robot's :class:`~.robot.RobotSpec`.

    Raises
    ------
    RobotError
        A joint of the trajectory or an end-effector frame is not in the MuJoCo model.
    InputError
        The carried box's hand or objects are not the reproduction's.
    """
    mujoco = _mujoco()
    robot = robot_spec(scene.urdf, scene.locked)
    spec = robot.spec
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = IMPRATIO
    carrier = None if settings.carry is None else _carrier(scene, settings.carry)
    objects, table = _world(scene, settings)
    add_world(spec, objects, table, scene.obstacles)
    joints = {j.name for j in spec.joints}
    missing = [j for j in scene.trajectory.joints if j not in joints]
    if missing:
        raise RobotError(scene.urdf, f"no joint {', '.join(missing)} in it for the trajectory")
    bodies = {b.name for b in spec.bodies}
    missing = [f for f in scene.frames.values() if f not in bodies]
    if missing:
        raise RobotError(scene.urdf, f"end-effector frame {', '.join(missing)} is not a link")
    if settings.carry is not None and carrier is not None:
        add_suction(spec, settings.carry, carrier)
    model = spec.compile()
    data = mujoco.MjData(model)
    dof = [model.jnt_dofadr[model.joint(j).id] for j in scene.trajectory.joints]
    _start(model, data, scene.trajectory)
    inertia = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, inertia)
    kp, kv = servo_gains(np.diag(inertia)[dof], settings.gains)
    add_servos(spec, scene.trajectory.joints, kp, kv)
    return spec.compile(), robot


def _start(model: Any, data: Any, trajectory: JointTrajectory) -> None:
    mujoco = _mujoco()
    for k, name in enumerate(trajectory.joints):
        jid = model.joint(name).id
        data.qpos[model.jnt_qposadr[jid]] = trajectory.position[0, k]
        data.qvel[model.jnt_dofadr[jid]] = trajectory.velocity[0, k]
    mujoco.mj_forward(model, data)


def _gripper(model: Any, data: Any, scene: Scene, carry: Carry, times: np.ndarray,
             hands_ref: np.ndarray) -> tuple[Suction, tuple[float, float]]:
    """Make the suction gripper of ``carry``; tell when it closes and opens [s] (:mod:`.carry`)."""
    k = list(scene.frames).index(carry.hand)
    instants = grip_instants(carry, times, hands_ref[:, 3 * k:3 * k + 3], scene.objects)
    return Suction(model, data, carry, scene.frames[carry.hand]), instants


def simulate(scene: Scene, settings: SimulationSettings | None = None) -> Simulation:
    """Simulate ``scene`` (module docstring).

    Parameters
    ----------
    scene : Scene
    settings : SimulationSettings, optional

    Returns
    -------
    Simulation

    Raises
    ------
    SolverError
        MuJoCo found the simulation unstable (bad accelerations) and reset it.
    """
    settings = settings or SimulationSettings()
    mujoco = _mujoco()
    model, robot = build(scene, settings)
    data = mujoco.MjData(model)
    _start(model, data, scene.trajectory)
    traj = scene.trajectory
    n = len(traj.joints)
    steps = int(np.ceil((traj.t[-1] + max(settings.seconds_after, 0.0)) / TIMESTEP - 1e-9))
    times = TIMESTEP * np.arange(1, steps + 1)
    q_ref, v_ref = set_points(traj, times)
    qadr = np.array([model.jnt_qposadr[model.joint(j).id] for j in traj.joints])
    dadr = np.array([model.jnt_dofadr[model.joint(j).id] for j in traj.joints])
    ee = [model.body(f).id for f in scene.frames.values()]
    hands_ref = reference_hands(scene, q_ref)
    carry = settings.carry
    obj = {name: model.body(name).id for name in (*scene.objects, *([carry.name] if carry else []))}
    gripper = None if carry is None else _gripper(model, data, scene, carry, times, hands_ref)
    names = [model.body(i).name for i in range(model.nbody)]
    q, torque = np.zeros((steps, n)), np.zeros((steps, n))
    hands = np.zeros((steps, 3 * len(ee)))
    places = {name: np.zeros((steps, 3)) for name in obj}
    seen: dict = {}
    bad = mujoco.mjtWarning.mjWARN_BADQACC
    for s in range(steps):
        data.ctrl[:n] = q_ref[s]
        data.ctrl[n:2 * n] = v_ref[s]
        if gripper is not None:
            suction, (close_s, open_s) = gripper
            suction.update(close_s <= data.time < open_s)
        mujoco.mj_step(model, data)
        if data.warning[bad].number:
            raise SolverError("mujoco", f"the simulation became unstable at t = {data.time:.3f} s "
                              "(MuJoCo reset it)")
        mujoco.mj_kinematics(model, data)  # the bodies where the step left the joints
        q[s] = data.qpos[qadr]
        torque[s] = data.qfrc_actuator[dadr] + data.qfrc_gravcomp[dadr]
        hands[s] = data.xpos[ee].ravel()
        for name, b in obj.items():
            places[name][s] = data.xpos[b]
        _contacts(model, data, names, seen)
    contacts = [Contact(pair, first, peak) for pair, (first, peak) in sorted(seen.items())]
    efforts = {j: robot.efforts[j] for j in traj.joints if j in robot.efforts}
    grip = None
    if carry is not None and gripper is not None:
        suction, (close_s, open_s) = gripper
        grip = GripEvents(np.array(model.body_pos[obj[carry.name]]), close_s, suction.held_s, open_s,
                          suction.released_s)
    return Simulation(times, q, q_ref, hands, hands_ref, torque, places,
                      contacts, efforts, robot.dropped_meshes, robot.links, grip)


def scene_from(urdf: str | os.PathLike, trajectory: JointTrajectory, frames: Mapping[str, str],
               locked: Mapping[str, float], objects: Mapping[str, object],
               obstacles: Sequence[Obstacle] = ()) -> Scene:
    """Make a :class:`Scene` from plain values (positions as array-likes (3,) [m])."""
    return Scene(Path(urdf), trajectory, dict(frames), {k: float(v) for k, v in locked.items()},
                 {k: np.asarray(v, dtype=float) for k, v in objects.items()},
                 obstacles=tuple(obstacles))
