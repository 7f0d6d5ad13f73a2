"""The paper's ball task and pick-place in physics, over seeds: writes ``docs/physics_seeds.json``.

Usage: ``python scripts/physics_seeds.py [--seeds N] [--out FILE]``. For each task's config
seed and the next N - 1 seeds (default 5 in all), the task is run (its demonstrations
simulated and learnt; a 3 x 3 cost map, which the physics does not use), its model reproduced
on HOAP-2 with the objects where the demonstrations had them, and the trajectory simulated in
MuJoCo (``oc_imitation.deploy``):

* ``ball``: whether the two hands lift the ball by at least 3 cm (``object_lift_m``) without
  dropping it;
* ``pick-place``, reproduced above the task's ``[table]`` (the table MuJoCo simulates and
  the cube stands on) and simulated with the task's ``[carry]`` (the cube and the hand's
  suction cup): whether the cube, carried from pad A, ends within 1 cm of pad B (x-y,
  ``carried``'s ``target_distance_mm``), let go and at rest; whether the reproduction is
  feasible and how near its links come to the table (``table_min_distance_mm``, over the
  dispatched samples), and which links touched it in physics; and how near the reproduced
  hand itself passes each pad (``reproduced_miss_mm``), which the physics cannot make up for.

The JSON lists each seed's outcome and contacts, and in how many seeds the finding holds.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from oc_imitation import deploy
from oc_imitation.deploy import Deployment
from oc_imitation.fileio import atomic_write_text
from oc_imitation.resources import robot_path
from oc_imitation.simulate import SimulationSettings
from oc_imitation.simulate.carry import Carry
from oc_imitation.tasks.config import load_task
from oc_imitation.tasks.run import run_task

#: The rise [m] the ball must reach with the hands.
LIFT = 0.03
#: How near [m] pad B's centre (x-y) the cube must end.
ON_PAD = 0.01


def ball_seed(seed: int, scratch: Path) -> dict:
    """Run, reproduce and simulate the ball task of ``seed``; its outcome."""
    out = scratch / f"ball-{seed}"
    run_task("ball", out, progress=None, overrides={"grid": {"n": [3, 3]}, "seed": seed})
    run = deploy(out / "model.npz", robot_path("hoap2"), simulation=SimulationSettings())
    s = run.simulation_summary
    rise = s["object_lift_m"]["ball"]["rise"]
    return {"seed": seed, "rise_m": rise, "dropped": s["dropped"]["ball"],
            "lifted": bool(rise >= LIFT and not s["dropped"]["ball"]),
            "hand_error_mm": s["hand_error_mm"], "contacts": s["contacts"]}


def pick_place_seed(seed: int, scratch: Path) -> dict:
    """Run, reproduce and simulate pick-place of ``seed`` with its [carry]; its outcome."""
    out = scratch / f"pick-place-{seed}"
    run_task("pick-place", out, progress=None, overrides={"grid": {"n": [3, 3]}, "seed": seed})
    config = load_task("pick-place")
    carry = config.carry
    run = deploy(out / "model.npz", robot_path("hoap2"),
                 simulation=SimulationSettings(carry=carry), obstacles=(config.table.obstacle(),))
    s = run.simulation_summary
    cube = s["carried"][carry.name]
    placed = (cube["held_s"] is not None and cube["released_s"] is not None
              and cube["target_distance_mm"] <= 1e3 * ON_PAD and not s["dropped"][carry.name])
    return {"seed": seed, **cube, "dropped": s["dropped"][carry.name], "placed": bool(placed),
            "feasible": run.reproduction["feasible"],
            "infeasible_because": run.reproduction["infeasible_because"],
            "table_min_distance_mm": run.reproduction["min_distance_mm"]["environment"],
            "links_on_table": s["links_on_table"],
            "reproduced_miss_mm": reproduced_miss_mm(run, carry), "hand_error_mm": s["hand_error_mm"],
            "contacts": s["contacts"]}


def reproduced_miss_mm(run: Deployment, carry: Carry) -> dict[str, float]:
    """How near [mm] the reproduced hand passes each pad, in x-y, before any physics.

    The nearest approach of the set points' forward kinematics (``hands_ref``) to the carry's
    source and target: what the reproduction itself misses them by.
    """
    sim, objects = run.simulation, run.reproduction["objects"]
    k = 3 * list(run.reproduction["end_effectors"]).index(carry.hand)
    hand = sim.hands_ref[:, k:k + 2]
    return {pad: round(1e3 * float(np.min(np.linalg.norm(hand - np.asarray(objects[pad][:2]),
                                                         axis=1))), 3)
            for pad in (carry.source, carry.target)}


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"
                                             / "physics_seeds.json"))
    args = parser.parse_args()
    first, second = load_task("ball").seed, load_task("pick-place").seed
    with tempfile.TemporaryDirectory() as scratch:
        runs = [ball_seed(first + k, Path(scratch)) for k in range(args.seeds)]
        carried = [pick_place_seed(second + k, Path(scratch)) for k in range(args.seeds)]
    result = {"ball": {"lift_m": LIFT, "seeds": [r["seed"] for r in runs],
                       "lifted_in": sum(r["lifted"] for r in runs), "of": len(runs),
                       "runs": runs},
              "pick-place": {"on_pad_m": ON_PAD, "seeds": [r["seed"] for r in carried],
                             "placed_in": sum(r["placed"] for r in carried), "of": len(carried),
                             "runs": carried}}
    atomic_write_text(args.out, json.dumps(result, indent=1) + "\n")
    print(f"ball lifted >= {LIFT * 100:.0f} cm, not dropped, in {result['ball']['lifted_in']} "
          f"of {len(runs)} seeds ({', '.join(map(str, result['ball']['seeds']))})")
    pp = result["pick-place"]
    print(f"pick-place cube within {ON_PAD * 100:.0f} cm of pad B in {pp['placed_in']} of "
          f"{len(carried)} seeds ({', '.join(map(str, pp['seeds']))})")


if __name__ == "__main__":
    main()
