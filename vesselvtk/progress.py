"""Progress bars for long builds, as pyvista does it: a keyword ``progress_bar=False`` on
every function that can take over a second, drawing a ``tqdm`` bar when True.

Examples
--------
>>> from vesselvtk.progress import progress
>>> with progress(3, "stages", enabled=False) as bar:
...     for _ in range(3):
...         bar.update(1)
"""

from __future__ import annotations

__all__ = ["progress"]


class _Silent:
    """The do-nothing bar used when ``progress_bar=False``."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix_str(self, text: str) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(total: int, desc: str, *, enabled: bool = False, unit: str = "stage"):
    """A context-managed progress bar of ``total`` steps: ``tqdm`` when ``enabled``, a silent
    stand-in otherwise (``update``, ``set_postfix_str``, ``close``).

    Examples
    --------
    >>> from vesselvtk.progress import progress
    >>> bar = progress(2, "SDF", enabled=False)
    >>> bar.update(2); bar.close()
    """
    if not enabled:
        return _Silent()
    from tqdm.auto import tqdm

    return tqdm(total=int(total), desc=desc, unit=unit, leave=False)
