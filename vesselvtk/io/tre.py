"""TubeTK / ITK MetaIO ``.tre`` tube files (text), read only, in pure Python.

A ``.tre`` file is a sequence of objects, each a header of ``Key = Value`` lines:
``ObjectType = Scene`` or ``Group`` (wrappers) and ``ObjectType = Tube`` (also
``VesselTube``), with ``ID``, ``ParentID`` (-1: none), ``NDims``, ``PointDim`` (the
names of the point columns), ``NPoints`` and finally ``Points =`` followed by
``NPoints`` rows of numbers, one point a row.

What this reader does, exactly:

* Columns are found by name in ``PointDim``: ``x``, ``y``, ``z`` and the radius
  ``r`` (also ``R``, ``s``, ``rad``, ``radius``, as MetaIO accepts). Without
  ``PointDim``, MetaIO's default ``x y z r v1x v1y v1z v2x v2y v2z tx ty tz red green
  blue alpha id`` is assumed. ``NDims = 2`` gives z = 0.
* Positions are ``M @ (x * ElementSpacing) + Offset`` (``TransformMatrix`` read row
  by row, default identity; ``Position``/``Origin`` are synonyms of ``Offset``,
  ``Rotation``/``Orientation`` of ``TransformMatrix``). ``CenterOfRotation`` does not
  move points: ITK writes ``Offset`` as the full affine offset. The tube's own
  ``ElementSpacing`` scales its point coordinates per axis and its radii by the first
  spacing (as MetaIO does); a group's spacing scales nothing. Which transforms make
  ``M`` and ``Offset`` is ``transforms=``: by default (``'itk'``) exactly what ITK
  5.4's ``SpatialObjectReader`` gives after ``Update()``. ITK makes every object a
  child of the file's first object (a Group written by ITK has no ``ID``, so its
  tubes carry no ``ParentID``), and adding a child keeps the child's not yet
  computed world transform, which resets its own: the first object's transform
  applies to every tube when that object is a Group, and no other object's
  transform is applied. ``transforms='hierarchy'`` composes every object's transform
  with those of its parents (by ``ParentID``; objects without one hang from the first
  object), the world positions of the object tree that was written. Radii are scaled
  by ``|det M| ** (1/3)`` (ITK's ``GetRadiusInWorldSpace`` averages the covariant
  components instead, which shrinks radii when the transform scales up).
* Each tube is a chain of its points in file order. A tube whose ``ParentID`` names
  another tube hangs from it as TubeTK's tube trees do: with ``ParentPoint = j``
  (0-based index in the parent's points; ``-1``: none) the tube's first point joins
  the parent's point ``j`` by one edge (TubeTK's connectivity filter reverses a child
  tube so that its first point is the one at the parent). Without a parent point,
  the tube's end (first or last point) nearer to the parent tube joins the parent's
  point nearest to it. Tubes without a parent tube are roots (several of them are a
  forest: ``forest='largest'``); the tree root is the first point of the root tube
  (``Root = True`` is not consulted).
* Node ``i`` is the ``i``-th point row of the file. Point data ``tube_id`` holds the
  ``ID`` of each point's tube.
* Binary point data (``BinaryData = True``) is not supported: a TreeError says so.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import TreeError
from .swc import is_float

__all__ = ["read", "parse"]

_DEFAULT_POINT_DIM = "x y z r v1x v1y v1z v2x v2y v2z tx ty tz red green blue alpha id"
_RADIUS_NAMES = ("r", "R", "s", "S", "rad", "Rad", "radius", "Radius")
_SYNONYMS = {"Position": "Offset", "Origin": "Offset", "Rotation": "TransformMatrix",
             "Orientation": "TransformMatrix"}


def _numbers(text, key, source, line, count=None):
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise TreeError(f"{key} must be numbers, got {text!r}", path=source, line=line) from None
    if count is not None and len(values) != count:
        raise TreeError(f"{key} must have {count} numbers, got {len(values)}",
                        path=source, line=line)
    return values


def _int(text, key, source, line):
    try:
        return int(float(text))
    except ValueError:
        raise TreeError(f"{key} must be an integer, got {text!r}", path=source,
                        line=line) from None


def parse(lines, *, source=None):
    """Parse the objects of a ``.tre`` file.

    Returns
    -------
    list of dict
        One dict per object: ``type``, ``id``, ``parent``, ``line`` (where it starts),
        ``header`` (key -> (value, line)), and for tubes ``points`` ((n, 3)), ``radii``,
        ``point_lines``.

    Examples
    --------
    >>> text = '''ObjectType = Tube
    ... ID = 3
    ... PointDim = x y z r
    ... NPoints = 2
    ... Points =
    ... 0 0 0 1
    ... 0 0 5 0.5
    ... '''
    >>> obj = parse(text.splitlines())[0]
    >>> obj["type"], obj["id"], obj["radii"].tolist()
    ('Tube', 3, [1.0, 0.5])
    """
    lines = list(lines)
    objects = []
    current = None
    i = 0
    while i < len(lines):
        lineno = i + 1
        text = lines[i].strip()
        i += 1
        if not text or text.startswith("#"):
            continue
        if "=" not in text:
            raise TreeError(f"expected 'Key = Value', got {text[:40]!r}", path=source, line=lineno)
        key, value = (part.strip() for part in text.split("=", 1))
        key = _SYNONYMS.get(key, key)
        if key == "ObjectType":
            current = {"type": value, "line": lineno, "header": {}}
            objects.append(current)
            continue
        if current is None:
            raise TreeError(f"{key!r} before any 'ObjectType ='", path=source, line=lineno)
        current["header"][key] = (value, lineno)
        if key in ("Points", "ElementDataFile") and current["type"] in ("Tube", "VesselTube",
                                                                        "DTITube"):
            i = _read_points(current, lines, i, source, lineno)
    for obj in objects:
        head = obj["header"]
        obj["id"] = _int(head["ID"][0], "ID", source, head["ID"][1]) if "ID" in head else None
        obj["parent"] = (_int(head["ParentID"][0], "ParentID", source, head["ParentID"][1])
                         if "ParentID" in head else -1)
        if obj["type"] in ("Tube", "VesselTube", "DTITube") and "points" not in obj:
            raise TreeError("tube without 'Points ='", path=source, line=obj["line"])
    return objects


def _read_points(obj, lines, i, source, lineno):
    head = obj["header"]
    if head.get("BinaryData", ("False",))[0].lower() in ("true", "1", "t"):
        raise TreeError("binary .tre point data is not supported (write it as text)",
                        path=source, line=lineno)
    ndims = _int(head["NDims"][0], "NDims", source, head["NDims"][1]) if "NDims" in head else 3
    if ndims not in (2, 3):
        raise TreeError(f"NDims must be 2 or 3, got {ndims}", path=source, line=head["NDims"][1])
    if "NPoints" not in head:
        raise TreeError("'Points =' before 'NPoints ='", path=source, line=lineno)
    npoints = _int(head["NPoints"][0], "NPoints", source, head["NPoints"][1])
    names = head.get("PointDim", (_DEFAULT_POINT_DIM, None))[0].split()
    cols = {}
    for axis in "xyz"[:ndims]:
        found = [j for j, n in enumerate(names) if n in (axis, axis.upper())]
        if not found:
            raise TreeError(f"PointDim has no column {axis!r}: {' '.join(names)}",
                            path=source, line=head.get("PointDim", (None, lineno))[1])
        cols[axis] = found[0]
    found = [j for j, n in enumerate(names) if n in _RADIUS_NAMES]
    if not found:
        raise TreeError(f"PointDim has no radius column (r): {' '.join(names)}",
                        path=source, line=head.get("PointDim", (None, lineno))[1])
    rcol = found[0]
    rows, row_lines = [], []
    while len(rows) < npoints:
        if i >= len(lines):
            raise TreeError(f"file ends after {len(rows)} of {npoints} points",
                            path=source, line=len(lines))
        text = lines[i].strip()
        i += 1
        if not text:
            continue
        values = text.split()
        if len(values) != len(names):
            raise TreeError(f"point row has {len(values)} values, PointDim names {len(names)}",
                            path=source, line=i)
        try:
            rows.append([float(v) for v in values])
        except ValueError:
            bad = next(v for v in values if not is_float(v))
            raise TreeError(f"point row value {bad!r} is not a number", path=source,
                            line=i) from None
        row_lines.append(i)
    data = np.asarray(rows, dtype=np.float64).reshape(-1, len(names))
    pts = np.zeros((len(data), 3))
    for d, axis in enumerate("xyz"[:ndims]):
        pts[:, d] = data[:, cols[axis]]
    obj["points"] = pts
    obj["radii"] = data[:, rcol].copy()
    obj["point_lines"] = np.asarray(row_lines, dtype=np.int64)
    obj["ndims"] = ndims
    return i



def _ndims(obj):
    head = obj["header"]
    return obj.get("ndims") or (int(float(head["NDims"][0])) if "NDims" in head else 3)


def _transform(obj, source):
    """(matrix, offset) of an object's own transform to its parent, from its header.

    ITK's ``MetaSceneConverter`` reads ``TransformMatrix`` row by row and ``Offset``
    as the affine offset, so the map is ``M @ x + Offset``; ``CenterOfRotation`` only
    records how the writer's transform was parametrised and does not move points.
    """
    head = obj["header"]
    n = _ndims(obj)
    matrix = np.eye(3)
    offset = np.zeros(3)
    if "TransformMatrix" in head:
        value, line = head["TransformMatrix"]
        matrix[:n, :n] = np.reshape(_numbers(value, "TransformMatrix", source, line, n * n), (n, n))
    if "Offset" in head:
        value, line = head["Offset"]
        offset[:n] = _numbers(value, "Offset", source, line, n)
    if "CenterOfRotation" in head:   # checked, not used (see above)
        value, line = head["CenterOfRotation"]
        _numbers(value, "CenterOfRotation", source, line, n)
    return matrix, offset


def _spacing(obj, source):
    """ElementSpacing of a tube: MetaIO multiplies point coordinates by it (per axis)
    and the radius by its first value."""
    head = obj["header"]
    n = _ndims(obj)
    spacing = np.ones(3)
    if "ElementSpacing" in head:
        value, line = head["ElementSpacing"]
        spacing[:n] = _numbers(value, "ElementSpacing", source, line, n)
    return spacing


def _world_transforms(objects, by_id, transforms, source):
    """(matrix, offset) from each object's space to the world, by ``id(obj)``."""
    listed = [o for o in objects if o["type"] != "Scene"]
    identity = (np.eye(3), np.zeros(3))
    if not listed:
        return {}
    first = listed[0]
    if transforms == "itk":
        # ITK 5.4's SpatialObjectReader: every object is added as a child of the first
        # object, and SpatialObject::SetParent keeps the child's (not yet computed,
        # identity) world transform, resetting its ObjectToParent transform: only
        # the first object's transform survives, and only when that object is a
        # Group (any other first object is wrapped in a new group the same way).
        m, off = _transform(first, source) if first["type"] == "Group" else identity
        for obj in listed:
            _transform(obj, source)   # still validated
        return {id(o): (m, off) for o in listed}
    world = {}

    def solve(obj, depth=0):
        key = id(obj)
        if key in world:
            return world[key]
        if depth > len(listed):
            raise TreeError(f"ParentID cycle through object ID {obj['id']}", path=source,
                            line=obj["line"])
        m, off = _transform(obj, source)
        parent = by_id.get(obj["parent"]) if obj["parent"] is not None and \
            obj["parent"] >= 0 else None
        if parent is obj:
            parent = None
        if parent is None and obj is not first:
            parent = first    # ITK: objects without a (known) ParentID hang from the first
        if parent is not None:
            pm, poff = solve(parent, depth + 1)
            m, off = pm @ m, pm @ off + poff
        world[key] = (m, off)
        return world[key]

    for obj in listed:
        solve(obj)
    return world


_TRANSFORMS = ("itk", "hierarchy")


def read(path, *, forest="error", min_radius=None, transforms="itk"):
    """Read a TubeTK ``.tre`` file (see the module notes for what is applied).

    Parameters
    ----------
    path : str or os.PathLike
    forest : {'error', 'largest'}, default: 'error'
        Several root tubes: raise, or keep the largest tree.
    min_radius : float, optional
        Value radii of 0 are raised to.
    transforms : {'itk', 'hierarchy'}, default: 'itk'
        ``'itk'``: world positions as ITK 5.4's own ``SpatialObjectReader`` gives
        them (after ``Update()``): the transform of the file's first object, when it
        is a Group, applies to every tube; the other objects' transforms are not
        applied (ITK's reader resets them). ``'hierarchy'``: every object's
        transform composed with its parents' (by ``ParentID``; objects without one
        hang from the first object), the positions the writer's object tree had.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "t.tre")
    >>> _ = open(path, "w").write('''ObjectType = Scene
    ... NObjects = 2
    ... ObjectType = Tube
    ... ID = 1
    ... ParentID = -1
    ... PointDim = x y z r
    ... NPoints = 3
    ... Points =
    ... 0 0 0 2
    ... 0 0 1 2
    ... 0 0 2 2
    ... ObjectType = Tube
    ... ID = 2
    ... ParentID = 1
    ... PointDim = x y z r
    ... NPoints = 2
    ... Points =
    ... 0.5 0 1 1
    ... 1 0 1 1
    ... ''')
    >>> tree = read(path)
    >>> tree.parents.tolist(), tree.point_data["tube_id"].tolist()
    ([-1, 0, 1, 1, 3], [1, 1, 1, 2, 2])
    """
    from ..tree import VesselTree

    source = os.fspath(path)
    if transforms not in _TRANSFORMS:
        raise TreeError(f"transforms must be one of {_TRANSFORMS}, got {transforms!r}",
                        path=source)
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
    except IsADirectoryError:
        raise TreeError("is a directory", path=source) from None
    objects = parse(text.splitlines(), source=source)
    tubes = [o for o in objects if "points" in o]
    if not tubes:
        raise TreeError("no Tube objects in the file", path=source)
    by_id = {}
    for obj in objects:
        if obj["id"] is not None and obj["id"] >= 0:
            if obj["id"] in by_id:
                raise TreeError(f"duplicated object ID {obj['id']} (first on line "
                                f"{by_id[obj['id']]['header']['ID'][1]})", path=source,
                                line=obj["header"]["ID"][1])
            by_id[obj["id"]] = obj
    world = _world_transforms(objects, by_id, transforms, source)

    starts, offset_count = {}, 0
    pts_all, rad_all, tube_ids, line_all = [], [], [], []
    for k, tube in enumerate(tubes):
        m, off = world[id(tube)]
        spacing = _spacing(tube, source)
        n = _ndims(tube)
        scale = float(abs(np.linalg.det(m[:n, :n])) ** (1.0 / n))
        pts_all.append((tube["points"] * spacing) @ m.T + off)
        rad_all.append(tube["radii"] * spacing[0] * scale)
        tube_ids.append(np.full(len(tube["points"]), -1 if tube["id"] is None else tube["id"]))
        line_all.append(tube["point_lines"])
        starts[k] = offset_count
        offset_count += len(tube["points"])
    points = np.concatenate(pts_all) if pts_all else np.zeros((0, 3))
    radii = np.concatenate(rad_all)
    lines_of = np.concatenate(line_all)
    parents = np.full(len(points), -1, dtype=np.int64)
    index_of = {id(t): k for k, t in enumerate(tubes)}
    for k, tube in enumerate(tubes):
        first, n = starts[k], len(tube["points"])
        if n == 0:
            continue
        parent = by_id.get(tube["parent"]) if tube["parent"] >= 0 else None
        if parent is not None and "points" not in parent:
            parent = None  # hangs from a group: a root tube
        if tube["parent"] >= 0 and tube["parent"] not in by_id:
            raise TreeError(f"tube ID {tube['id']}: ParentID {tube['parent']} is not an object "
                            "in the file", path=source, line=tube["header"]["ParentID"][1])
        own = np.arange(first, first + n)
        if parent is None:
            parents[own[1:]] = own[:-1]
            continue
        pk = index_of[id(parent)]
        pfirst, pn = starts[pk], len(parent["points"])
        if pn == 0:
            raise TreeError(f"tube ID {tube['id']}: parent tube {parent['id']} has no points",
                            path=source, line=tube["line"])
        j = -1
        if "ParentPoint" in tube["header"]:
            value, line = tube["header"]["ParentPoint"]
            j = _int(value, "ParentPoint", source, line)
            if not -1 <= j < pn:
                raise TreeError(f"ParentPoint {j} out of range (parent tube {parent['id']} has "
                                f"{pn} points)", path=source, line=line)
        if j >= 0:
            # TubeTK: the child's first point joins the parent's point ParentPoint
            # (its MST connectivity filter reverses a child to make it so)
            chain = own
        else:
            ppts = points[pfirst:pfirst + pn]
            ends = points[[first, first + n - 1]]
            dist = np.linalg.norm(ppts[None, :, :] - ends[:, None, :], axis=2)   # (2, pn)
            flip = dist[1].min() < dist[0].min()
            j = int(np.argmin(dist[1 if flip else 0]))
            chain = own[::-1] if flip else own
        parents[chain[1:]] = chain[:-1]
        parents[chain[0]] = pfirst + j
    try:
        tree = VesselTree(points, radii, parents, point_data={"tube_id": np.concatenate(tube_ids)},
                          forest=forest, min_radius=min_radius, source=source)
    except TreeError as err:
        if err.nodes:
            raise TreeError(f"{err.reason} (point rows)", nodes=err.nodes, path=source,
                            line=int(lines_of[err.nodes[0]])) from None
        raise err.with_location(source) from None
    return tree
