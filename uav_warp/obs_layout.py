"""Named observation layouts: which slice of an observation vector holds which quantity, in which frame,
unit and scale.

A task publishes one :class:`ObsLayout` per observation group (``tasks.observations``); everything that
reads observations — a classical controller, the evaluator, a recorder, a deployed policy's contract — looks
terms up by name (``layout["lin_vel"].slice``, ``layout.unscale(obs, "lin_vel")``) instead of by index.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class ObsTerm:
    """One named block of an observation vector."""

    name: str
    start: int
    """First index of the block in the vector."""
    size: int
    frame: str
    """Frame of a vector quantity (``"obs"``: the task's observation frame, ``"body"``: body FLU), or ``"-"``."""
    unit: str
    """Unit of the physical quantity before scaling (``"m"``, ``"m/s"``, ``"rad/s"``, ``"N"``, ``"s"``, ``"1"``)."""
    scale: float
    """Observation value = physical value * ``scale``."""
    description: str = ""

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)

    @property
    def stop(self) -> int:
        return self.start + self.size


@dataclass(frozen=True)
class ObsLayout:
    """The ordered terms of one observation group."""

    group: str
    terms: tuple[ObsTerm, ...]

    @classmethod
    def from_specs(cls, group: str, specs) -> ObsLayout:
        """Build from ``(name, size, frame, unit, scale, description)`` tuples laid out back to back."""
        terms, start = [], 0
        for name, size, frame, unit, scale, description in specs:
            terms.append(ObsTerm(name, start, size, frame, unit, float(scale), description))
            start += size
        names = [t.name for t in terms]
        if len(set(names)) != len(names):
            raise ValueError(f"ObsLayout {group!r}: duplicate term names {names}")
        return cls(group, tuple(terms))

    @property
    def dim(self) -> int:
        return self.terms[-1].stop if self.terms else 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    def __getitem__(self, name: str) -> ObsTerm:
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"observation group {self.group!r} has no term {name!r}; terms: {', '.join(self.names)}")

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def get(self, obs, name: str):
        """The (scaled) block ``name`` of ``obs`` (..., dim)."""
        return obs[..., self[name].slice]

    def unscale(self, obs, name: str):
        """The block ``name`` of ``obs`` in its physical unit (value / scale)."""
        t = self[name]
        return obs[..., t.slice] / t.scale

    def require(self, *names: str) -> None:
        """Raise ``ValueError`` naming the missing terms (for consumers that need specific terms)."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise ValueError(f"observation group {self.group!r} lacks terms {missing}; has {list(self.names)}")

    def to_dict(self) -> dict:
        return {"group": self.group, "dim": self.dim, "terms": [asdict(t) for t in self.terms]}


__all__ = ["ObsLayout", "ObsTerm"]
