"""3-D scenes of reproductions in the browser: ``scene.html`` through MeshCat.

Sits above kinematics and smoothing (it draws a :class:`~oc_imitation.kinematics.Robot`
moving along its dispatched, Ruckig-smoothed trajectory) and below the tasks and the command
line, which call :func:`write_scene`.
"""

from .geometry import LOOKS, Look
from .meshcat_scene import SceneRun, ToolAxes, dispatched_run, scene_run, write_scene

__all__ = ["LOOKS", "Look", "SceneRun", "ToolAxes", "dispatched_run", "scene_run",
           "write_scene"]
