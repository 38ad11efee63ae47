"""A tiny named registry shared by kernels, time steppers and solvers."""

from __future__ import annotations

import difflib

from ..errors import SceneError


class Registry(dict):
    """A dict of named choices whose lookup failure names what is allowed."""

    def __init__(self, what: str):
        super().__init__()
        self.what = what

    def register(self, item):
        """Add ``item`` under ``item.name``; returns the item (usable as a decorator)."""
        if item.name in self:
            raise ValueError(f"{self.what} {item.name!r} is registered twice")
        self[item.name] = item
        return item

    def get_named(self, name: str):
        """The item called ``name``, or a SceneError listing the known names."""
        try:
            return self[name]
        except (KeyError, TypeError):
            close = difflib.get_close_matches(str(name), list(self), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise SceneError(
                f"unknown {self.what} {name!r}; known: {', '.join(sorted(self))}.{hint}"
            ) from None
