"""How much mesh data a page may hold.

Which mesh files may be read at all is :mod:`oc_imitation.kinematics.meshpaths` (inside the
robot's package only; a refused mesh's link is drawn as a stick figure). Meshes are read as
geometry only (vertices and triangles, by coal): no texture or image a mesh file references
is ever opened or put into the page.
"""

from __future__ import annotations

#: Most mesh data one ``scene.html`` holds [bytes], counted as MeshCat packs it (float32
#: vertices, uint32 triangles) and once per distinct mesh; base64 makes the page 4/3 of it.
#: Beyond it, the largest meshes are drawn as a stick figure instead, with a warning.
MAX_MESH_BYTES = 24 * 2**20


def mesh_bytes(num_vertices: int, num_triangles: int) -> int:
    """Count the bytes a mesh takes in the page before base64.

    Float32 x 3 a vertex, uint32 x 3 a triangle, as counted against :data:`MAX_MESH_BYTES`.
    """
    return 12 * (int(num_vertices) + int(num_triangles))


def over_budget(sizes: dict[str, int], budget: int = MAX_MESH_BYTES) -> set[str]:
    """Pick the meshes to leave out so that the others fit ``budget`` [bytes]: the largest first.

    Parameters
    ----------
    sizes : dict of str to int
        Bytes of each distinct mesh, by a key (e.g. its file).
    """
    left, total = set(), sum(sizes.values())
    for key in sorted(sizes, key=lambda k: (-sizes[k], k)):
        if total <= budget:
            break
        left.add(key)
        total -= sizes[key]
    return left
