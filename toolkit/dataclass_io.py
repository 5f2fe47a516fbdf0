"""Hyperparameter dataclasses to and from plain dicts (YAML files, checkpoint metadata)."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, Mapping, TypeVar

T = TypeVar("T", bound="DictConfig")


class DictConfig:
    """Mixin for a config dataclass: ``from_dict`` refuses unknown keys (naming the valid ones)."""

    label: ClassVar[str] = "config"

    @classmethod
    def from_dict(cls: type[T], data: Mapping[str, Any]) -> T:
        valid = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - valid)
        if unknown:
            raise TypeError(f"unknown {cls.label} parameter(s) {unknown}; valid: {sorted(valid)}")
        return cls(**dict(data))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]
