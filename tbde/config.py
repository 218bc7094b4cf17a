"""Shared validation of every config (the bottom layer: importable from everywhere, imports nothing of tbde).

A value is checked where it enters; a bad one raises `ConfigError` (a ValueError) whose message names the
field, what is allowed and what was given.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["ConfigError", "RayConfig", "check_keys", "need", "one_of", "seed_field"]


class ConfigError(ValueError):
    """A configuration value out of its allowed range; the message names the field."""


def need(ok: bool, field: str, allowed: str, value) -> None:
    """Raise ConfigError "<field> must be <allowed>, got <value>" unless ``ok`` (every schema's check)."""
    if not ok:
        raise ConfigError(f"{field} must be {allowed}, got {value!r}")


def one_of(field: str, value, choices) -> None:
    need(value in choices, field, f"one of {list(choices)}", value)


def seed_field(field: str, value) -> None:
    """A seed is an integer in 0 .. 2**63 - 1 (numpy and torch take no negative seed)."""
    ok = isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**63
    need(ok, field, "an integer in 0 .. 2**63 - 1", value)


def check_keys(where: str, cls: type, values: Any) -> None:
    """``values`` (a plain mapping, e.g. a Hydra section) may hold only fields of the dataclass ``cls``:
    else ConfigError "unknown <where> keys [...]; allowed: [...]" (or "<where> must be a mapping")."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {type(values).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"unknown {where} keys {unknown}; allowed: {sorted(known)}")


@dataclass
class RayConfig:
    """The Ray cluster of ``launcher=ray`` (tbde-eval, tbde-sim) and ``collector=ray`` (tbde-train):
    ``address`` of a running one ("auto": the one on this machine, or "<head ip>:6379"; ``ray start --head``
    prints it), or null: a new local Ray instance of ``num_cpus`` CPUs (null: all of this machine's)."""

    address: str | None = None
    num_cpus: int | None = None  # the local instance's CPUs; null with an address (the cluster sets its own)

    def __post_init__(self):
        self.check()

    def check(self) -> None:
        need(self.num_cpus is None or (isinstance(self.num_cpus, int) and self.num_cpus >= 1), "ray.num_cpus",
             "null or an integer >= 1", self.num_cpus)
        need(self.address is None or self.num_cpus is None, "ray.num_cpus",
             "null when ray.address names a running cluster (its CPUs are set by ray start)", self.num_cpus)
