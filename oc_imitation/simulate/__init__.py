"""The physics check of a reproduction.

The dispatched trajectory played on the robot in MuJoCo (:mod:`.robot`: the URDF imported; :mod:`.world`: the table and objects;
:mod:`.servo`: the joints' position servos; :mod:`.run`: the simulation; :mod:`.folder`:
``oc-imitation simulate DIR`` and its ``simulation.json``). MuJoCo is the optional extra
``sim``; it is imported only when a simulation runs.
"""

from .folder import read_folder, simulation_summary, write_simulation
from .run import Scene, Simulation, SimulationSettings, simulate
from .servo import ServoGains

__all__ = ["Scene", "ServoGains", "Simulation", "SimulationSettings", "read_folder",
           "simulate", "simulation_summary", "write_simulation"]
