"""MeshCat's static page, written in-process: no server, no socket, no other process.

:class:`meshcat.Visualizer` normally sends each scene command to a ZMQ server (a process that
listens on the network) and asks it for the static HTML. :class:`StaticPage` takes the
server's place as the visualizer's window (``meshcat.Visualizer(window=StaticPage())``): it
keeps the same scene tree as MeshCat's server (:mod:`meshcat.servers.tree`, a command
replacing the earlier one of its kind at a node) and writes the same page, MeshCat's viewer
script followed by one ``fetch("data:...")`` per command.

A mesh (an object of more than :data:`SHARED_BYTES`) drawn more than once (each reproduction's robot, or two links of one mesh) is stored
once: a later ``set_object`` of the same geometry and material becomes a copy, ``[from, to]``
paths in :attr:`StaticPage.copies`, that the page's player makes by cloning the three.js
object once the commands have run.
"""

from __future__ import annotations

import base64
import hashlib
import re
import uuid
from pathlib import Path
from typing import Any

import umsgpack

#: Objects packed larger than this [bytes] (meshes, not primitives) are stored once a page.
SHARED_BYTES = 4096


def _viewer_script() -> str:
    """MeshCat's bundled viewer (three.js and the MeshCat client), as its server embeds it."""
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()


def _without_ids(value: Any) -> Any:
    """Return a lowered three.js object with its uuids (and references by uuid) left out."""
    if isinstance(value, dict):
        return {k: _without_ids(v) for k, v in value.items()
                if k not in ("uuid", "geometry", "material") or isinstance(v, dict | list)}
    if isinstance(value, list):
        return [_without_ids(v) for v in value]
    return value


_UUID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")


def _node_path(text: str) -> list[str]:
    return [part for part in text.split("/") if part]


class StaticPage:
    """A window for :class:`meshcat.Visualizer` that keeps the scene for a static page.

    Attributes
    ----------
    copies : list of (list of str, list of str)
        Objects stored once and drawn again: the path of the stored one, the path of the copy.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()
        self.copies: list[tuple[list[str], list[str]]] = []
        self._stored: dict[bytes, list[str]] = {}
        self._ids: dict[str, str] = {}

    def _stable(self, value: Any) -> Any:
        """Return ``value`` with MeshCat's random uuids numbered in order of first use.

        The same scene then makes the same page, byte for byte.
        """
        if isinstance(value, dict):
            return {k: self._stable(v) for k, v in value.items()}
        if isinstance(value, list):
            return [self._stable(v) for v in value]
        if isinstance(value, str) and _UUID.match(value):
            if value not in self._ids:
                self._ids[value] = str(uuid.UUID(int=len(self._ids) + 1))
            return self._ids[value]
        return value

    def send(self, command: Any) -> None:
        """Apply one MeshCat command (``SetObject``, ``SetTransform``, ...) to the scene."""
        from meshcat.servers.tree import SceneTree, find_node

        data = self._stable(command.lower())
        kind, path = data["type"], _node_path(data.get("path", ""))
        node = find_node(self.tree, path)
        packed = umsgpack.packb(data)
        if kind == "set_object":
            key = (hashlib.sha256(umsgpack.packb(_without_ids(data["object"]))).digest()
                   if len(packed) > SHARED_BYTES else None)
            node.properties = []
            if key is not None and key in self._stored and self._stored[key] != path:
                node.object = None
                self.copies.append((self._stored[key], path))
            else:
                if key is not None:
                    self._stored.setdefault(key, path)
                node.object = packed
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ValueError(f"MeshCat command {kind!r} has no place in a static page")

    def commands(self) -> list[bytes]:
        """Return the packed commands of the scene, in the order MeshCat's server writes them."""
        from meshcat.servers.tree import walk

        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            for last in (node.transform, node.animation):
                if last is not None:
                    out.append(last)
        return out

    def html(self, title: str, extra: str = "") -> str:
        """Return the self-contained page: viewer, commands, then ``extra`` (e.g. a player).

        Parameters
        ----------
        title : str
            Already HTML-escaped.
        extra : str
            HTML put after the commands' script, inside ``<body>``.
        """
        runs = "".join(
            f'fetch("data:application/octet-binary;base64,{base64.b64encode(c).decode()}")\n'
            "    .then(res => res.arrayBuffer())\n"
            "    .then(buffer => viewer.handle_command_bytearray(new Uint8Array(buffer)));\n"
            for c in self.commands())
        script = _viewer_script().replace("</script", "<\\/script")
        return ("<!DOCTYPE html>\n<html>\n<head><meta charset=utf-8><title>" + title
                + "</title></head>\n<body>\n<div id=\"meshcat-pane\"></div>\n<script>\n"
                + script + "\n</script>\n<script>\n"
                "var viewer = new MeshCat.Viewer(document.getElementById(\"meshcat-pane\"));\n"
                + runs + "</script>\n<style>body {margin: 0; } #meshcat-pane {width: 100vw; "
                "height: 100vh; overflow: hidden; }</style>\n" + extra + "\n</body>\n</html>\n")
