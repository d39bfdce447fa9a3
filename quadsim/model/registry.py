"""One registry shape for everything that is chosen by name: controllers, trajectories, the
disturbance presets, each record's presets (and, next, vehicles).

A `Registry` is a read-only mapping name → entry, in registration order, filled by `register`
beside the entry's own definition; looking up an unknown name raises a ValueError that names the
kind and lists the choices, the same words everywhere (library, CLI, app, files).

    >>> from quadsim.model.registry import Registry
    >>> colours = Registry("colour")
    >>> colours.register("red", (1.0, 0.0, 0.0))
    (1.0, 0.0, 0.0)
    >>> list(colours), colours.entry("red")
    (['red'], (1.0, 0.0, 0.0))
    >>> colours.entry("blue")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: colour: unknown 'blue'; choose from red
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Generic, TypeVar

from quadsim.model._validate import FieldError

T = TypeVar("T")


class Registry(Mapping[str, T], Generic[T]):
    """Named entries of one kind, in registration order (a read-only mapping).

    Parameters
    ----------
    kind : str
        The word errors use ("controller", "trajectory", "preset").
    scope : str, optional
        What the names belong to, said after an unknown name ("for pd").

    Examples
    --------
    >>> presets = Registry("preset", scope="toy")
    >>> presets.register("soft", 1.0), presets.register("stiff", 4.0)
    (1.0, 4.0)
    >>> tuple(presets), presets["stiff"]
    (('soft', 'stiff'), 4.0)
    >>> presets.entry("hard")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: preset: unknown 'hard' for toy; choose from soft, stiff
    """

    def __init__(self, kind: str, *, scope: str = ""):
        self.kind, self.scope = kind, scope
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T) -> T:
        """Add `entry` under `name` (a second entry of one name is refused); returns the entry."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind}: a name must be a non-empty string, got {name!r}")
        if name in self._entries:
            raise ValueError(f"{self.kind}: {name!r} is already registered")
        self._entries[name] = entry
        return entry

    def named(self, attribute: str = "name") -> Callable[[T], T]:
        """A class decorator registering the class under its own `name` attribute."""
        def deco(entry: T) -> T:
            return self.register(getattr(entry, attribute), entry)
        return deco

    def entry(self, name: str) -> T:
        """The entry of `name`; a FieldError (a ValueError) naming the kind and listing the choices otherwise."""
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            scope = f" for {self.scope}" if self.scope else ""
            choices = ", ".join(self._entries)
            raise FieldError(self.kind, f"unknown {name!r}{scope}; choose from {choices}") from None

    def unregister(self, name: str) -> T:
        """Remove and return the entry of `name` (for tests and plug-ins that come and go)."""
        self.entry(name)
        return self._entries.pop(name)

    def __getitem__(self, name: str) -> T:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._entries)})"
