"""One registry per swappable layer: the names a layer knows, in one place.

A :class:`Registry` is a read-only mapping name -> entry (iterating gives the names in
registration order, so ``choices=REGISTRY`` in argparse and ``", ".join(REGISTRY)`` work);
:meth:`Registry.resolve` raises a :class:`~formation_env.errors.ConfigError` that names the
layer, the bad name and the known ones. The registries:

- compensators: :data:`formation_env.compensation.COMPENSATORS`;
- action layers: :data:`formation_env.envs.action_layers.ACTION_LAYERS`;
- plan families: :data:`formation_env.planning.PLANS`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Generic, TypeVar

from formation_env.errors import ConfigError

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Mapping[str, T], Generic[T]):
    """Names of one layer (``kind``, e.g. "compensator") and their entries."""

    def __init__(self, kind: str, entries: Iterable[tuple[str, T]] = ()) -> None:
        self.kind = kind
        self._entries: dict[str, T] = {}
        for name, entry in entries:
            self.register(name, entry)

    def register(self, name: str, entry: T) -> T:
        """Add ``entry`` under ``name``; a name already taken is a ConfigError (no silent
        replacement of a layer someone else relies on)."""
        if not isinstance(name, str) or not name:
            raise ConfigError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if name in self._entries:
            raise ConfigError(f"{self.kind} {name!r} is already registered")
        self._entries[name] = entry
        return entry

    def resolve(self, name: object, what: str | None = None) -> T:
        """The entry of ``name``; a ConfigError naming ``what`` (the argument, default the
        registry's kind), the bad name and the known ones if there is none."""
        if isinstance(name, str) and name in self._entries:
            return self._entries[name]
        raise ConfigError(f"unknown {what or self.kind} {name!r}; known: {', '.join(self._entries)}")

    @property
    def names(self) -> tuple[str, ...]:
        """The names, in registration order."""
        return tuple(self._entries)

    def __getitem__(self, name: str) -> T:
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {list(self._entries)})"
