"""The viewer windows: meshcat's live server, and an offline window that writes one HTML page.

:class:`OfflineWindow` is an in-process stand-in for meshcat's ZMQ window that keeps
the same scene tree the server keeps (:mod:`meshcat.servers.tree`) and writes the page
itself: meshcat's bundled viewer (``viewer/dist/main.min.js``, three.js included)
inlined in a ``<script>``, and every scene command as a base64 string of its msgpack
bytes, decoded and fed to ``viewer.handle_command_bytearray`` synchronously in order
(floats packed in single precision). The page loads nothing from the network or the
disk.
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from pathlib import Path

from daejnea.core.errors import ModelError, ParameterError

__all__ = ["OfflineWindow", "offline_visualizer", "start_visualizer", "close_visualizer", "require_meshcat"]


def require_meshcat():
    """The ``meshcat`` package (with its ``animation`` and ``geometry`` modules loaded), or an
    ImportError that says how to install it."""
    try:
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "daejnea.viz needs meshcat: `pip install meshcat` (or `pip install daejnea`, which depends on it)"
        ) from exc
    return meshcat


class OfflineWindow:
    """In-process stand-in for meshcat's ``ViewerWindow`` that needs no server.

    It receives commands exactly like the ZMQ window (``send(command)`` with a meshcat
    command object having ``lower()``), stores them in meshcat's own scene tree with
    the server's rules (a later ``set_object`` replaces the object and its
    properties, ``delete`` removes a subtree), and renders the tree with
    :meth:`get_scene` as a self-contained HTML page.
    """

    web_url = None

    def __init__(self):
        require_meshcat()
        from meshcat.servers.tree import SceneTree

        self._new_tree = SceneTree
        self.tree = SceneTree()

    def send(self, command):
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        packed = umsgpack.packb(data, force_float_precision="single")  # 1e-7 relative is plenty to look at
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = self._new_tree()
        else:
            raise ParameterError(f"OfflineWindow cannot handle meshcat command {kind!r} (it has no browser)")

    def commands(self) -> list[bytes]:
        """The msgpack command blobs of the scene, in the order the page replays them."""
        from meshcat.servers.tree import walk

        blobs, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                blobs.append(node.object)
            blobs.extend(node.properties)
            if node.transform is not None:
                blobs.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return blobs + animations  # animations last: their target nodes then exist

    def get_scene(self, title: str = "daejnea replay", legend: Sequence[tuple[str, tuple]] = ()) -> str:
        """The scene as one HTML page that embeds meshcat's viewer bundle; ``legend`` (label, rgb)
        pairs are drawn as a key in the page's corner (see :func:`scene_legend`)."""
        import html

        bundle = _viewer_bundle()
        data = ",\n".join(f'"{base64.b64encode(b).decode("ascii")}"' for b in self.commands())
        key = "".join(f'<div><span style="background: rgb({", ".join(str(round(255 * c)) for c in rgb)})">'
                      f'</span>{html.escape(label)}</div>' for label, rgb in legend)
        return _PAGE.format(title=html.escape(title), bundle=bundle, commands=data, legend=key)

    def close(self):
        """Nothing to release (no server, no socket)."""

    def __repr__(self):
        return "<daejnea OfflineWindow (no server)>"


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#daejnea-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 4px 8px; font: 13px sans-serif;
  background: rgba(255, 255, 255, 0.8); border-radius: 4px; pointer-events: none; }}
#daejnea-legend span {{ display: inline-block; width: 12px; height: 12px; margin-right: 6px;
  vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="daejnea-legend">{legend}</div>
<script>
{bundle}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var daejneaCommands = [
{commands}
];
for (const encoded of daejneaCommands) {{
  const raw = atob(encoded);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


def _viewer_bundle() -> str:
    meshcat = require_meshcat()
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    if not path.is_file():  # pragma: no cover - broken installation
        raise ModelError(f"meshcat's viewer bundle {path} is missing; reinstall meshcat")
    text = path.read_text(encoding="utf-8")
    if "</script" in text.lower():  # pragma: no cover - would end the inline script early
        raise ModelError(f"{path} contains '</script>' and cannot be inlined")
    return text


def start_visualizer():
    """A live ``meshcat.Visualizer``: meshcat's server in a subprocess (loopback ports 7000+ / 6000+);
    stop it with :func:`close_visualizer`."""
    return require_meshcat().Visualizer()


def offline_visualizer():
    """A :class:`meshcat.Visualizer` backed by :class:`OfflineWindow` (no server, no port).

    ``vis.static_html()`` then returns the self-contained page of the scene.
    """
    meshcat = require_meshcat()
    return meshcat.Visualizer(window=OfflineWindow())


def close_visualizer(vis) -> None:
    """Stop the meshcat server that ``meshcat.Visualizer()`` started, and close its socket.

    meshcat 0.3.2's ``Visualizer.close`` calls a method its window lacks, and its
    server is only killed at interpreter exit; this ends it now. Safe to call twice,
    and a no-op for an :func:`offline_visualizer`.
    """
    window = vis.window
    proc = getattr(window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait(timeout=10)
    if proc is not None:
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    sock = getattr(window, "zmq_socket", None)
    if sock is not None and not sock.closed:
        sock.close(linger=0)

