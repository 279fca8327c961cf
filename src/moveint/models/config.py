"""JSON round trip for the dataclass configs of every model (saved next to each checkpoint)."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Self


class JsonConfig:
    """Mixin for dataclass configs: ``to_dict`` (tuples as lists) and ``from_dict``.

    Model configs are strict (an unknown key means another model or version). Training configs
    set ``strict_keys = False``: a run written by a newer version still resumes, and a setting
    it does not know falls back to its default.
    """

    strict_keys: ClassVar[bool] = True

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)  # type: ignore[call-overload]
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Self:
        fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = set(d) - set(fields)
        if not cls.strict_keys:
            d = {k: v for k, v in d.items() if k in fields}
        elif unknown:
            raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}; the checkpoint "
                             "was written by another version or for another model")
        kw = dict(d)
        for name, f in fields.items():  # lists come back as the tuples the defaults use
            if name in kw and isinstance(kw[name], list) and isinstance(f.default, tuple):
                kw[name] = tuple(kw[name])
        return cls(**kw)
