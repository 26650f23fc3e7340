"""Hands by name, and fingertips read from any URDF.

Named hands (:data:`HANDS`, :func:`load_hand`):

- ``"paper"``: the three-fingered hand of the paper's section 6 (``urdf/paper_hand.urdf``, built by
  ``urdf/build_paper_hand.py``): hemispherical tips of radius 0.01 m centred at each ``fingerN_tip``
  frame, whose x is the distal direction; the chart frame has ``y = -distal`` and ``z`` along the
  flexion axis, so the distal point is ``(alpha, beta) = (0, pi/2)`` and the hemisphere is
  ``beta in [0, pi]``.
- ``"allegro_right"``, ``"allegro_left"``: the Wonik Allegro hand from the ``example-robot-data``
  package (16 joints; fingers index, middle, ring, then the thumb, four joints each). Each fingertip
  is the collision sphere of the finger's ``link_N.0_tip`` link (radius 0.012 m, read from the URDF);
  the distal direction is the tip link's z, the flexion axis its y.

Any other URDF: :func:`urdf_fingertip` builds a fingertip from a link, reading the tip sphere's centre
(the collision origin) and radius from the link's ``<collision><sphere>`` when they are not given;
:func:`urdf_hand` builds the whole hand. ``package://`` paths (the URDF's meshes, or the URDF itself)
are resolved in the hand's package folders (:func:`resolve_package_uri`); the ``example-robot-data``
share folder is always one of them.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import sys
from collections.abc import Iterator, Sequence
from functools import lru_cache
from pathlib import Path
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import MissingExtraError, ModelError
from handplan.geometry.surfaces import Ellipsoid
from handplan.model.hand import Fingertip, HandModel, distal_chart_rotation, sphere_fingertip

PAPER_TIP_RADIUS = 0.01

#: Where the robots of ``example-robot-data`` live, below its install prefix.
ERD_SHARE = Path("share") / "example-robot-data"


def urdf_dir() -> Path:
    """Folder holding the URDFs shipped with handplan (inside the wheel, or the repository's ``urdf/``)."""
    here = Path(__file__).resolve().parents[1]  # the package (handplan/model/catalogue.py)
    for candidate in (here / "_urdf", here.parent / "urdf"):
        if (candidate / "paper_hand.urdf").is_file():
            return candidate
    raise ModelError("the shipped URDFs are missing: reinstall handplan (pip install .)")


# --- example-robot-data -----------------------------------------------------------------------------

def _erd_candidates() -> Iterator[Path]:
    """Candidate ``.../share/example-robot-data`` folders, most specific first."""
    env = os.environ.get("EXAMPLE_ROBOT_DATA_DIR")
    if env:  # an explicit override: the share/example-robot-data folder (or its robots/ folder)
        p = Path(env)
        yield p.parent if p.name == "robots" else p
    try:  # releases before 5 shipped a Python module with its own path helper
        import example_robot_data

        get = getattr(example_robot_data, "getModelPath", None)
        if get is not None:
            path = Path(get("allegro_hand_description/urdf/allegro_right_hand.urdf"))
            yield path.parent if path.name == "robots" else path / "example-robot-data"
            yield path
    except Exception:  # noqa: BLE001 - the module is optional (6.x has none)
        pass
    try:  # the PyPI wheel (cmeel): files under <site-packages>/cmeel.prefix/share/example-robot-data
        dist = importlib.metadata.distribution("example-robot-data")
        yield Path(cast(os.PathLike, dist.locate_file(Path("cmeel.prefix") / ERD_SHARE)))
        for f in dist.files or ():
            parts = Path(f).parts
            if "example-robot-data" in parts and "robots" in parts:
                i = parts.index("robots")
                yield Path(cast(os.PathLike, dist.locate_file(Path(*parts[:i]))))
                break
    except importlib.metadata.PackageNotFoundError:
        pass
    for entry in sys.path:  # a cmeel prefix on the path, or a system install (ROS, conda, robotpkg)
        p = Path(entry)
        for up in (p, *p.parents[:4]):
            yield up / "cmeel.prefix" / ERD_SHARE
            yield up / ERD_SHARE
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH", "CONDA_PREFIX"):
        for prefix in os.environ.get(var, "").split(os.pathsep):
            if prefix:
                yield Path(prefix) / ERD_SHARE


@lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """The ``share/example-robot-data`` folder of the installed ``example-robot-data`` package.

    Its ``robots/`` folder holds the robot descriptions; its parent (the ``share`` folder) is the
    package folder in which ``package://example-robot-data/...`` paths resolve. Found from the
    installed distribution (no machine paths); ``EXAMPLE_ROBOT_DATA_DIR`` overrides it.

    Raises:
        MissingHandsError: If example-robot-data is not installed (the ``hands`` extra; a
            :class:`~handplan.exceptions.ModelError` too).
    """
    for cand in _erd_candidates():
        if (cand / "robots").is_dir():
            return cand.resolve()
    raise MissingHandsError()


class MissingHandsError(MissingExtraError, ModelError):
    """example-robot-data (the Allegro hands' URDFs and meshes) is not installed: the ``hands`` extra."""

    def __init__(self) -> None:
        super().__init__("an Allegro hand", "example-robot-data", "hands")


def example_robot_data_urdf(relative: str) -> Path:
    """Path of a URDF of example-robot-data, e.g. ``"allegro_hand_description/urdf/allegro_right_hand.urdf"``.

    Raises:
        ModelError: If the package or the file is missing.
    """
    path = example_robot_data_dir() / "robots" / relative
    if not path.is_file():
        raise ModelError(f"example-robot-data has no file robots/{relative} (in {example_robot_data_dir()})")
    return path


def default_package_dirs(urdf: str | Path | None = None) -> list[str]:
    """Package folders for ``package://`` paths: the example-robot-data share folder (when installed),
    and the folders above the URDF (so ``package://<its package>/...`` resolves in a ROS-style tree)."""
    out = []
    try:
        out.append(str(example_robot_data_dir().parent))
    except ModelError:
        pass
    if urdf is not None:
        p = Path(urdf).resolve()
        out += [str(d) for d in list(p.parents)[:3]]
    return list(dict.fromkeys(out))


def resolve_package_uri(uri: str, package_dirs: Sequence[str | Path] = ()) -> Path:
    """A file path from a ``package://name/rest`` URI (or a plain path, returned as is).

    ``name/rest`` is looked up in each package folder, then in the defaults of
    :func:`default_package_dirs`.

    Raises:
        ModelError: If no package folder holds the file.
    """
    if not uri.startswith("package://"):
        return Path(uri[len("file://"):] if uri.startswith("file://") else uri)
    rel = uri[len("package://"):]
    dirs = [Path(d) for d in package_dirs] + [Path(d) for d in default_package_dirs()]
    for d in dirs:
        if (d / rel).exists():
            return (d / rel).resolve()
    raise ModelError(f"cannot resolve {uri}: no package folder holds {rel} (searched: "
                     f"{', '.join(str(d) for d in dirs) or 'none'}); give hand.package_dirs")


# --- fingertips from a URDF -------------------------------------------------------------------------

def _floats(text: str | None, n: int, what: str, path: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in (text or "").split()], dtype=float)
    except ValueError:
        v = np.array([])
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ModelError(f"cannot parse URDF {path}: {what} must be {n} finite numbers, got {text!r}")
    return v


@lru_cache(maxsize=16)
def _collision_spheres(path: str, mtime: float) -> dict:
    """``{link: [(origin xyz [m], radius [m]), ...]}`` of every link's collision spheres (the standard
    library's XML parser: no mesh or scene loading)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError, UnicodeDecodeError) as err:
        raise ModelError(f"cannot parse URDF {path}: {err}") from None
    if root.tag != "robot":
        raise ModelError(f"cannot parse URDF {path}: the root element is <{root.tag}>, not <robot>")
    links: dict = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ModelError(f"cannot parse URDF {path}: a <link> without a name")
        spheres = []
        for col in link.findall("collision"):
            sphere = col.find("geometry/sphere")
            if sphere is None:
                continue
            origin = col.find("origin")
            xyz = _floats(origin.get("xyz", "0 0 0") if origin is not None else "0 0 0", 3,
                          f"link '{name}': the collision origin's xyz", path)
            radius = _floats(sphere.get("radius"), 1, f"link '{name}': the collision sphere's radius", path)[0]
            spheres.append((xyz, float(radius)))
        links[name] = spheres
    return links


def urdf_collision_sphere(urdf: str | Path, link: str) -> tuple[np.ndarray, float] | None:
    """The collision sphere of ``link``: ``(centre in the link frame [m], radius [m])``, or ``None``.

    The centre is the collision element's origin; when a link has several collision spheres the first
    one is used. Read from the URDF's XML directly, independently of Pinocchio.

    Raises:
        ModelError: For a missing or unparsable URDF, or a link it does not have.
    """
    path = Path(urdf).resolve()
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    links = _collision_spheres(str(path), path.stat().st_mtime)
    if link not in links:
        import difflib

        close = difflib.get_close_matches(link, list(links), n=3)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise ModelError(f"link '{link}' is not in URDF {path.name}{hint}")
    for centre, radius in links[link]:
        return centre.copy(), radius
    return None


def ellipsoid_fingertip(link: str, axes: Sequence[float], centre: ArrayLike = (0.0, 0.0, 0.0),
                        rotation: ArrayLike | None = None, name: str = "") -> Fingertip:
    """A half-ellipsoid fingertip, its distal half ``beta in [0, pi]`` (the chart of :class:`Ellipsoid`).

    Args:
        link: URDF link.
        axes: Semi-axes [m] along the chart frame's axes: across (``pole x distal``), along the distal
            direction, along the pole.
        centre: Ellipsoid centre in the link frame [m].
        rotation: Chart frame in the link frame (see :func:`handplan.model.hand.distal_chart_rotation`);
            default: distal = link x, pole = link z.
    """
    if rotation is None:
        rotation = distal_chart_rotation([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    surface = Ellipsoid(axes, beta_range=(0.0, math.pi))
    surface.name = "half-ellipsoid"
    return Fingertip(link, surface, np.asarray(centre), np.asarray(rotation), name)


def urdf_fingertip(urdf: str | Path, link: str, radius: float | None = None, centre: ArrayLike | None = None,
                   axes: Sequence[float] | None = None, distal: ArrayLike = (1.0, 0.0, 0.0),
                   pole: ArrayLike = (0.0, 0.0, 1.0), name: str = "") -> Fingertip:
    """A fingertip on ``link`` of ``urdf``: a hemisphere (``radius``) or a half-ellipsoid (``axes``).

    ``radius`` and ``centre`` default to the link's collision sphere (:func:`urdf_collision_sphere`);
    a half-ellipsoid's ``centre`` defaults to it too (else the link origin).

    Raises:
        ModelError: When neither ``radius`` nor ``axes`` is given and the link has no collision sphere,
            or for an invalid size.
    """
    rot = distal_chart_rotation(distal, pole)
    sphere = None
    if centre is None or (radius is None and axes is None):
        sphere = urdf_collision_sphere(urdf, link)
    if axes is not None:
        if radius is not None:
            raise ModelError(f"fingertip '{link}': give a radius (sphere) or axes (ellipsoid), not both")
        c = centre if centre is not None else (sphere[0] if sphere is not None else np.zeros(3))
        try:
            return ellipsoid_fingertip(link, axes, c, rot, name)
        except Exception as err:  # SurfaceError for bad axes
            raise ModelError(f"fingertip '{link}': {err}") from None
    if radius is None:
        if sphere is None:
            raise ModelError(f"fingertip '{link}': the link has no collision sphere in {Path(urdf).name}; "
                             "give its radius [m] (and centre)")
        radius = sphere[1]
    if centre is None:
        centre = sphere[0] if sphere is not None else np.zeros(3)
    if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
        raise ModelError(f"fingertip '{link}': the radius must be a positive number [m], got {radius!r}")
    return sphere_fingertip(link, float(radius), centre, rot, name)


def urdf_hand(urdf: str | Path, fingertips: Sequence[dict | Fingertip], package_dirs: Sequence[str | Path] | None = None
              ) -> HandModel:
    """A hand from any URDF.

    Args:
        urdf: Path to the URDF, or a ``package://`` URI.
        fingertips: :class:`Fingertip` objects or dicts of :func:`urdf_fingertip` arguments
            (``link``, optional ``radius``, ``centre``, ``axes``, ``distal``, ``pole``, ``name``).
        package_dirs: Folders for ``package://`` paths (default :func:`default_package_dirs`).
    """
    dirs = [str(d) for d in (package_dirs or ())]
    path = resolve_package_uri(str(urdf), dirs)
    tips = [t if isinstance(t, Fingertip) else urdf_fingertip(path, **t) for t in fingertips]
    return HandModel(path, tips, list(dict.fromkeys(dirs + default_package_dirs(path))))


# --- named hands ------------------------------------------------------------------------------------

def paper_fingertips() -> list[Fingertip]:
    """The paper hand's three fingertips, in contact order (fingers I, II, III)."""
    rot = distal_chart_rotation([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    return [sphere_fingertip(f"finger{i}_tip", PAPER_TIP_RADIUS, rotation=rot, name=name)
            for i, name in zip((1, 2, 3), ("finger I", "finger II", "finger III"))]


def paper_hand() -> HandModel:
    """The paper's hand, loaded by Pinocchio."""
    return HandModel(urdf_dir() / "paper_hand.urdf", paper_fingertips())


#: Allegro fingertip links and names, in contact order (the same links on both hands).
ALLEGRO_FINGERS = (("link_3.0_tip", "index"), ("link_7.0_tip", "middle"), ("link_11.0_tip", "ring"),
                   ("link_15.0_tip", "thumb"))


def allegro_urdf(side: str = "right") -> Path:
    """Path of the Allegro hand's URDF in example-robot-data (``side``: ``"right"`` or ``"left"``)."""
    if side not in ("right", "left"):
        raise ModelError(f"the Allegro hand's side is 'right' or 'left', got {side!r}")
    return example_robot_data_urdf(f"allegro_hand_description/urdf/allegro_{side}_hand.urdf")


def allegro_fingertips(side: str = "right", fingers: Sequence[str] | None = None) -> list[Fingertip]:
    """The Allegro hand's fingertips (the tip links' collision spheres), in contact order.

    Args:
        fingers: A subset of ``index, middle, ring, thumb`` (default: all four, in that order).
    """
    urdf = allegro_urdf(side)
    known = dict((n, l) for l, n in ALLEGRO_FINGERS)
    names = [n for _, n in ALLEGRO_FINGERS] if fingers is None else list(fingers)
    for n in names:
        if n not in known:
            raise ModelError(f"the Allegro hand has no finger {n!r} (fingers: {', '.join(known)})")
    return [urdf_fingertip(urdf, known[n], distal=(0.0, 0.0, 1.0), pole=(0.0, 1.0, 0.0), name=n) for n in names]


def allegro_hand(side: str = "right", fingers: Sequence[str] | None = None) -> HandModel:
    """The Allegro hand (example-robot-data), its meshes resolvable through ``hand.package_dirs``."""
    urdf = allegro_urdf(side)
    return HandModel(urdf, allegro_fingertips(side, fingers), [str(example_robot_data_dir().parent)])


#: The named hands (the scenario's ``hand.name``, :func:`load_hand`): each name's function builds the hand.
HANDS = {
    "paper": paper_hand,
    "allegro_right": lambda: allegro_hand("right"),
    "allegro_left": lambda: allegro_hand("left"),
}


def load_hand(name: str) -> HandModel:
    """A hand by name (see :data:`HANDS`)."""
    try:
        factory = HANDS[name]
    except KeyError:
        raise ModelError(f"unknown hand '{name}'; known hands: {', '.join(HANDS)}") from None
    return factory()
