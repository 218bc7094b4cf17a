"""Schemas of the methods (``method=<name> method.<param>=...`` in tbde-eval and tbde-explore).

Each classical method's schema is made from its constructor's signature: the keyword names,
their type hints and defaults, so a default lives in one place (the constructor) and Hydra
refuses a wrong key or type naming the field; the constructor checks the ranges.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing

from tbde.methods.registry import METHODS, method_class


def method_schema(name: str) -> type:
    """A dataclass ``<Name>Config`` with a ``name`` field and one field per constructor keyword."""
    cls = method_class(name)
    hints = typing.get_type_hints(cls.__init__)
    fields = [("name", str, dataclasses.field(default=name))]
    for p in list(inspect.signature(cls.__init__).parameters.values())[1:]:
        if p.kind not in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) or p.default is p.empty:
            continue
        fields.append((p.name, hints.get(p.name, typing.Any), dataclasses.field(default=p.default)))
    title = "".join(part.title() for part in name.split("_"))
    return dataclasses.make_dataclass(f"{title}Config", fields)


def method_params(cfg) -> tuple[str, dict]:
    """(name, constructor keywords) of a ``method`` config node (a DictConfig or a dataclass)."""
    values = dict(cfg) if not dataclasses.is_dataclass(cfg) else dataclasses.asdict(cfg)
    name = str(values.pop("name"))
    return name, values


__all__ = ["METHODS", "method_params", "method_schema"]
