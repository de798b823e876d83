"""``vesselvtk serve``: the linked 2D/3D views of :class:`~vesselvtk.views.LinkedViews` on a
web page, a trame app.

The trame server renders off screen (the traced 3D frame, depth-composited with the
tumours and the access path, and the 2D graph) and answers each tab's trame triggers with
the JPEG frames of its views; each tab has its own camera, selection and settings (sent
with every request, kept in the page's URL and in trame client-only state). See
:mod:`vesselvtk.app.server` for the triggers, :mod:`vesselvtk.app.page` for the trame
layout and the element ids, :mod:`vesselvtk.app.state` for the URL.

Examples
--------
>>> from vesselvtk.app import VesselApp, ViewState
>>> ViewState.from_query("sel=5").selection
(5,)
>>> VesselApp().run("127.0.0.1", 8080)        # doctest: +SKIP
"""

from __future__ import annotations

from .cases import Case, CaseError, load_case
from .server import VesselApp
from .state import StateError, ViewState

__all__ = ["VesselApp", "ViewState", "StateError", "Case", "CaseError", "load_case"]
