"""Reading a URDF that may come from anyone: its size, its structure and the files it names, checked first.

:func:`check_urdf` is called before Pinocchio or yourdfpy parses a URDF (neither can be interrupted, and
Pinocchio's parser recurses: a 4,000-link chain crashes it). It

- refuses a file larger than :func:`max_urdf_bytes` (4 MiB unless ``HANDPLAN_MAX_URDF_BYTES`` says
  otherwise; a real hand's URDF is 10-200 kB) before reading it;
- refuses a DOCTYPE (XML entities) before parsing, parses it once with the standard library's XML
  parser, and refuses XInclude and ``xacro:include`` (nothing is included), and more than
  :data:`MAX_JOINTS` joints or links (the parse takes a fraction of a second, so Ctrl-C is honoured
  right after it);
- resolves every ``<mesh filename=...>`` (real paths, symbolic links followed) inside the URDF's folder
  or a declared package folder (:func:`resolve_mesh`), else raises :class:`URDFAccessError` naming the
  file; nothing outside them is ever opened.

:func:`confined_urdf_xml` gives the URDF text with each mesh filename replaced by its checked absolute
path, for Pinocchio to build the visual geometry from (it then resolves nothing itself).
:func:`check_references` checks, for the planner (which reads no mesh), that none lies outside.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from handplan.exceptions import ModelError

#: Default largest URDF size [bytes]; ``HANDPLAN_MAX_URDF_BYTES`` overrides it.
DEFAULT_MAX_URDF_BYTES = 4 * 2**20
#: Largest number of joints, and of links, in a URDF.
MAX_JOINTS = 1000
_XINCLUDE = "{http://www.w3.org/2001/XInclude}include"


class URDFAccessError(ModelError):
    """A URDF names a file outside its folder and its package folders (or includes one).

    Attributes:
        urdf: The URDF.
        reference: The filename as the URDF writes it.
    """

    def __init__(self, message: str, urdf: str = "", reference: str = "") -> None:
        self.urdf = urdf
        self.reference = reference
        super().__init__(message)


def max_urdf_bytes() -> int:
    """The largest URDF accepted [bytes]: ``HANDPLAN_MAX_URDF_BYTES`` (a number of bytes, or with a ``k``/``M``
    suffix), else :data:`DEFAULT_MAX_URDF_BYTES`."""
    raw = os.environ.get("HANDPLAN_MAX_URDF_BYTES", "").strip()
    if not raw:
        return DEFAULT_MAX_URDF_BYTES
    scale = {"k": 2**10, "m": 2**20, "g": 2**30}.get(raw[-1].lower(), 1)
    try:
        value = int(float(raw[:-1] if scale != 1 else raw) * scale)
    except ValueError:
        raise ModelError(f"HANDPLAN_MAX_URDF_BYTES = {raw!r}: give a number of bytes, e.g. 8M") from None
    if value <= 0:
        raise ModelError(f"HANDPLAN_MAX_URDF_BYTES = {raw!r}: must be positive")
    return value


@dataclass(frozen=True)
class CheckedURDF:
    """A URDF that passed :func:`check_urdf`: its path (real), text and mesh filenames as written."""

    path: Path
    text: str
    meshes: tuple[str, ...]
    joints: int
    links: int


def check_urdf(urdf: str | os.PathLike) -> CheckedURDF:
    """The URDF's size and structure checked (see the module docstring).

    Raises:
        ModelError: A missing, too large, unparsable or too large a robot; :class:`URDFAccessError` for an
            entity, XInclude or xacro include.
    """
    import xml.etree.ElementTree as ET

    path = Path(urdf)
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    size = path.stat().st_size
    limit = max_urdf_bytes()
    if size > limit:
        raise ModelError(f"URDF {path} is {size / 2**20:.1f} MiB, more than the {limit / 2**20:.1f} MiB allowed "
                         "(a hand's "
                         "URDF is 10-200 kB); set HANDPLAN_MAX_URDF_BYTES (e.g. 16M) to read a larger one")
    data = path.read_bytes()
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelError(f"cannot parse URDF {path}: not UTF-8 text ({err})") from None
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:  # before parsing: no entity is ever expanded or fetched
        raise URDFAccessError(f"URDF {path} has a DOCTYPE (XML entities): not read, a URDF needs none",
                              urdf=str(path), reference="<!DOCTYPE")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as err:
        raise ModelError(f"cannot parse URDF {path}: {err}") from None
    for el in root.iter():
        tag = el.tag if isinstance(el.tag, str) else ""
        if tag == _XINCLUDE or tag.endswith("}include") or tag == "include":
            ref = el.get("href") or el.get("filename") or ""
            raise URDFAccessError(f"URDF {path} includes another file ({ref or tag}): not read; expand it (xacro) "
                                  "into one URDF first", urdf=str(path), reference=ref)
    joints = sum(1 for _ in root.iter("joint"))
    links = sum(1 for _ in root.iter("link"))
    if max(joints, links) > MAX_JOINTS:
        raise ModelError(f"URDF {path} has {joints} joints and {links} links, more than the {MAX_JOINTS} handplan "
                         "reads (a hand has tens)")
    meshes = tuple(el.get("filename") or "" for el in root.iter("mesh"))
    return CheckedURDF(path.resolve(), data.decode("utf-8"), meshes, joints, links)


def _inside(p: Path, roots: Sequence[Path]) -> bool:
    return any(p == r or r in p.parents for r in roots)


def package_roots(urdf: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] = ()) -> list[Path]:
    """The folders a URDF's files may be in: its own folder and each declared package folder (real paths).

    A declared folder that holds the URDF (an ancestor, as default package folders often are) is not a
    root as a whole: only its package folders are (``<folder>/PKG`` for ``package://PKG/...``)."""
    here = Path(urdf).resolve().parent
    roots = [here]
    for d in package_dirs:
        try:
            real = Path(os.path.realpath(d))
        except (OSError, RuntimeError, ValueError):
            continue
        if real not in here.parents:
            roots.append(real)
    return list(dict.fromkeys(roots))


def resolve_mesh(reference: str, urdf: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] = (),
                 must_exist: bool = True) -> Path | None:
    """The real path of a mesh a URDF names, inside the URDF's folder or a declared package folder.

    ``package://PKG/rest`` is ``<dir>/PKG/rest`` for the first declared folder ``<dir>`` holding it, or
    ``<ancestor>/rest`` for a folder named ``PKG`` above the URDF (a ROS package tree); ``file://`` and
    absolute paths are taken as they are; other paths are relative to the URDF's folder. Then the real
    path (``..`` and symbolic links resolved) must lie inside the URDF's folder, a declared package
    folder or that package folder.

    Returns:
        The real path; ``None`` for a missing file when ``must_exist`` is false.

    Raises:
        URDFAccessError: If it lies elsewhere, or (``must_exist``) does not exist.
    """
    urdf = Path(urdf).resolve()
    roots = package_roots(urdf, package_dirs)
    candidates: list[tuple[Path, list[Path]]] = []
    if reference.startswith("package://"):
        pkg, _, rest = reference[len("package://"):].partition("/")
        for d in package_dirs:
            folder = Path(os.path.realpath(Path(d) / pkg)) if pkg not in ("", ".", "..") else None
            if folder is not None:
                candidates.append((folder / rest, roots + [folder]))
        for up in urdf.parents:
            if up.name == pkg:
                candidates.append((up / rest, roots + [up]))
    elif reference.startswith("file://"):
        candidates.append((Path(reference[len("file://"):]), roots))
    else:
        p = Path(reference)
        candidates.append((p if p.is_absolute() else urdf.parent / p, roots))
    outside = None
    for cand, allowed in candidates:
        real = Path(os.path.realpath(cand))
        if not _inside(real, allowed):
            outside = real  # the last one tried: the package folder above the URDF, when there is one
            continue
        if real.is_file():
            return real
    if outside is not None:
        raise URDFAccessError(f"URDF {urdf} names the file {reference!r} ({outside}), outside its folder and its "
                              "package folders: not read; move the file there, or give its folder in "
                              "hand.package_dirs", urdf=str(urdf), reference=reference)
    if not must_exist:
        return None
    raise URDFAccessError(f"URDF {urdf}: mesh {reference!r} not found in its folder or its package folders "
                          f"({', '.join(str(r) for r in roots)}); give its package folder in hand.package_dirs",
                          urdf=str(urdf), reference=reference)


def check_references(urdf: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] = ()) -> CheckedURDF:
    """:func:`check_urdf`, and no mesh filename outside the URDF's folder and package folders (missing
    meshes are allowed: planning reads none).

    Raises:
        ModelError, URDFAccessError: As :func:`check_urdf` and :func:`resolve_mesh` raise them.
    """
    checked = check_urdf(urdf)
    for ref in checked.meshes:
        resolve_mesh(ref, checked.path, package_dirs, must_exist=False)
    return checked


def confined_urdf_xml(urdf: str | os.PathLike, package_dirs: Sequence[str | os.PathLike] = ()) -> str:
    """The URDF's text with each ``<mesh filename>`` replaced by its checked real path (:func:`resolve_mesh`)."""
    import xml.etree.ElementTree as ET

    checked = check_urdf(urdf)
    root = ET.fromstring(checked.text)
    for el in root.iter("mesh"):
        el.set("filename", str(resolve_mesh(el.get("filename") or "", checked.path, package_dirs)))
    return ET.tostring(root, encoding="unicode")


__all__ = ["CheckedURDF", "DEFAULT_MAX_URDF_BYTES", "MAX_JOINTS", "URDFAccessError", "check_references", "check_urdf",
           "confined_urdf_xml",
           "max_urdf_bytes", "package_roots", "resolve_mesh"]
