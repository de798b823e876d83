"""The state of one browser tab of ``vesselvtk serve`` and its URL query form.

Each tab has its own :class:`ViewState` (file, 3D camera, selection, pattern, colour code,
layout mode, risk threshold, tumour / path toggles). The page keeps it in its URL query
(``?file=sample&cam=...&sel=12&pattern=stipple&color=surface&thr=15``), so a link
reproduces the same view, as Neuroglancer's links do.

Examples
--------
>>> from vesselvtk.app.state import ViewState
>>> s = ViewState(file="sample", selection=(12,), pattern="hatch", threshold=10.0)
>>> q = s.to_query()
>>> q
'file=sample&sel=12&pattern=hatch&color=layout&mode=radial&thr=10&tumours=1&path=1'
>>> ViewState.from_query(q) == s
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from urllib.parse import parse_qs, urlencode

__all__ = ["ViewState", "StateError", "PATTERN_NAMES"]

#: Pattern names as they appear in the URL and the page's select ("none" = no pattern).
PATTERN_NAMES = ("none", "stipple", "hatch", "grid")


class StateError(ValueError):
    """A URL query that does not describe a view (names the bad key and value)."""


def _fmt(v: float) -> str:
    return f"{float(v):.6g}"


@dataclass(frozen=True)
class ViewState:
    """What one tab shows.

    Parameters
    ----------
    file : str
        Key of the case on the server (``"sample"``: the shipped liver scene).
    camera : tuple of 10 float, optional
        3D camera: position (3), focal point (3), view up (3), view angle; None: the
        case's default camera.
    selection : tuple of int
        Edge ids whose branches are selected.
    pattern : {"none", "stipple", "hatch", "grid"}
    color_by : str
    mode : {"radial", "linear"}
    threshold : float, optional
        Risk threshold: the pattern is drawn where the case's risk scalar (wall distance
        to the tumours, else to the path, else the radius) is below it; None: the case's
        default.
    tumours, path : bool
        Whether the tumours / the access path are drawn in the 3D view.

    Examples
    --------
    >>> ViewState().file
    'sample'
    """

    file: str = "sample"
    camera: tuple | None = None
    selection: tuple = field(default=())
    pattern: str = "stipple"
    color_by: str = "layout"
    mode: str = "radial"
    threshold: float | None = None
    tumours: bool = True
    path: bool = True

    def to_query(self) -> str:
        """The URL query string of this state (without ``?``).

        Examples
        --------
        >>> ViewState(camera=(0, 0, 100, 0, 0, 0, 0, 1, 0, 30)).to_query()[:40]
        'file=sample&cam=0,0,100,0,0,0,0,1,0,30&p'
        """
        q = {"file": self.file}
        if self.camera is not None:
            q["cam"] = ",".join(_fmt(v) for v in self.camera)
        if self.selection:
            q["sel"] = ",".join(str(int(e)) for e in self.selection)
        q["pattern"] = self.pattern
        q["color"] = self.color_by
        q["mode"] = self.mode
        if self.threshold is not None:
            q["thr"] = _fmt(self.threshold)
        q["tumours"] = "1" if self.tumours else "0"
        q["path"] = "1" if self.path else "0"
        return urlencode(q, safe=",")

    @classmethod
    def from_query(cls, query: str, default: "ViewState | None" = None) -> "ViewState":
        """Parse a URL query (with or without ``?``); keys not given keep ``default``'s
        values. Raises :class:`StateError` naming a malformed key.

        Examples
        --------
        >>> ViewState.from_query("?sel=3,7&mode=linear").selection
        (3, 7)
        >>> ViewState.from_query("cam=1,2")
        Traceback (most recent call last):
        ...
        vesselvtk.app.state.StateError: URL key cam: expected 10 numbers, got 2
        """
        base = default or cls()
        q = {k: v[-1] for k, v in parse_qs(query.lstrip("?"), keep_blank_values=True).items()}
        kw: dict = {}
        if "file" in q:
            if not q["file"]:
                raise StateError("URL key file: empty")
            kw["file"] = q["file"]
        if "cam" in q:
            try:
                cam = tuple(float(v) for v in q["cam"].split(","))
            except ValueError:
                raise StateError(f"URL key cam: not numbers: {q['cam']!r}") from None
            if len(cam) != 10:
                raise StateError(f"URL key cam: expected 10 numbers, got {len(cam)}")
            if not all(math.isfinite(v) for v in cam):
                raise StateError("URL key cam: numbers must be finite")
            kw["camera"] = cam
        if "sel" in q:
            try:
                kw["selection"] = tuple(int(v) for v in q["sel"].split(",") if v != "")
            except ValueError:
                raise StateError(f"URL key sel: not edge ids: {q['sel']!r}") from None
        if "pattern" in q:
            if q["pattern"] not in PATTERN_NAMES:
                raise StateError(f"URL key pattern: {q['pattern']!r} is not one of "
                                 f"{', '.join(PATTERN_NAMES)}")
            kw["pattern"] = q["pattern"]
        if "color" in q:
            kw["color_by"] = q["color"]
        if "mode" in q:
            if q["mode"] not in ("radial", "linear"):
                raise StateError(f"URL key mode: {q['mode']!r} is not radial or linear")
            kw["mode"] = q["mode"]
        if "thr" in q:
            try:
                thr = float(q["thr"])
            except ValueError:
                raise StateError(f"URL key thr: not a number: {q['thr']!r}") from None
            if not math.isfinite(thr):
                raise StateError("URL key thr: must be finite")
            kw["threshold"] = thr
        for key in ("tumours", "path"):
            if key in q:
                if q[key] not in ("0", "1"):
                    raise StateError(f"URL key {key}: expected 0 or 1, got {q[key]!r}")
                kw[key] = q[key] == "1"
        return replace(base, **kw)
