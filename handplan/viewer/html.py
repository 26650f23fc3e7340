"""Scenes as self-contained HTML pages: meshcat's commands recorded without a server, and written with
meshcat's own JavaScript into one page that opens offline (nothing in it is fetched from the web)."""

from __future__ import annotations

import base64
import html as html_lib
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NoReturn

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from handplan.viewer.base import ViewerError

#: URLs that may appear in a page without being fetched: XML namespace names, and the template of the
#: websocket back to the serving host in meshcat's ``Viewer.connect()``, which an exported page never calls.
NAMESPACE_URLS = ("http://www.w3.org/", "ws://${location.host}")


class SceneRecorder:
    """Stands in for meshcat's ZMQ server: keeps the scene tree the commands build, as the server does.

    Use as the window of a :class:`meshcat.Visualizer` (:func:`recording_visualizer`); then
    ``vis.static_html()`` returns the self-contained page, as with a server.
    """

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.web_url = None
        self.server_proc = None
        self.count = 0

    def send(self, command: Any) -> None:  # a meshcat command object
        data = command.lower()
        cmd = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        packed = umsgpack.packb(data)
        self.count += 1
        node = find_node(self.tree, path)
        if cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_object":
            node.object = packed
            node.properties = []
        elif cmd == "set_property":
            node.properties.append(packed)
        elif cmd == "set_animation":
            node.animation = packed
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ViewerError(f"the scene recorder cannot record a '{cmd}' command")

    def commands(self) -> list[bytes]:
        """The msgpack commands that rebuild the scene: objects, properties, transforms, then animations."""
        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self, title: str = "handplan", overlay: str = "") -> str:
        """The page: meshcat's JavaScript and the scene commands in one HTML document."""
        return scene_html(self.commands(), title=title, overlay=overlay)

    def get_image(self) -> NoReturn:
        raise ViewerError("a recorded scene has no browser to take an image from: use export_html and a browser")

    def open(self) -> NoReturn:
        raise ViewerError("a recorded scene has no server to open: use export_html")

    def wait(self) -> str:
        return "ok"

    def close(self) -> None:
        pass


def recording_visualizer() -> meshcat.Visualizer:
    """A meshcat visualizer whose commands are recorded (:class:`SceneRecorder`) instead of served."""
    return meshcat.Visualizer(window=SceneRecorder())


def meshcat_js() -> str:
    """meshcat's viewer JavaScript (``main.min.js``), shipped inside the meshcat package."""
    from meshcat.servers.zmqserver import VIEWER_ROOT
    return (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#handplan-legend {{ position: absolute; left: 8px; top: 8px; padding: 6px 9px; background: rgba(255,255,255,0.85);
  font: 12px/1.45 sans-serif; color: #222; border-radius: 4px; pointer-events: none; }}
#handplan-legend .sw {{ display: inline-block; width: 10px; height: 10px; margin-right: 4px; border-radius: 2px;
  vertical-align: -1px; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay}
<script>
{js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var bin = atob(commands[i]);
    var bytes = new Uint8Array(bin.length);
    for (var j = 0; j < bin.length; j++) bytes[j] = bin.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }}
}})();
</script>
</body>
</html>
"""


def scene_html(commands: Iterable[bytes], title: str = "handplan", overlay: str = "") -> str:
    """One self-contained HTML page: meshcat's JavaScript and ``commands`` (msgpack), run in order."""
    js = meshcat_js().replace("</script", "<\\/script")
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return _PAGE.format(title=html_lib.escape(title), overlay=overlay, js=js, commands=cmds)


_URL_RE = re.compile(r"""(?:https?|wss?|ftp):(?://|\\/\\/)[^\s"'<>()\\]*""", re.IGNORECASE)


def external_urls(page: str) -> list[str]:
    """URLs in ``page`` that a browser could fetch, besides those of :data:`NAMESPACE_URLS` (names, not
    fetched), and ``<script src>`` / ``<link href>`` / ``<img src>`` / ``<iframe src>`` references."""
    urls = {u for u in _URL_RE.findall(page) if not u.startswith(NAMESPACE_URLS)}
    refs = re.findall(r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*["']?([^"'\s>]+)""", page,
                      re.IGNORECASE)
    urls |= {u for u in refs if not u.startswith(("data:", "blob:", "#"))}
    return sorted(urls)


def write_page(page: str, html_path: str | os.PathLike) -> Path:
    """Write ``page`` to ``html_path`` (folders made), after checking that it names no URL a browser
    could fetch (:func:`external_urls`).

    Raises:
        ViewerError: If it does (it never should).
    """
    urls = external_urls(page)
    if urls:
        raise ViewerError(f"the page would fetch {urls}: refusing to write a page that needs the web")
    html_path = Path(html_path)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(page, encoding="utf-8")
    return html_path


__all__ = ["NAMESPACE_URLS", "SceneRecorder", "external_urls", "meshcat_js", "recording_visualizer", "scene_html",
           "write_page"]
