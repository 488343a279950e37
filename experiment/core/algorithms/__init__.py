"""The three decision-making algorithms, chosen by name through one registry."""

from __future__ import annotations

from collections.abc import Mapping
from concurrent.futures import Executor
from typing import Any

from ..params import ConfigError, build
from ..scene import Geometry
from .base import Algorithm, Decision, Observation
from .iampdm import Iampdm
from .iampdm import build_key as _iampdm_build_key
from .iampdm_group import GroupIampdm
from .iampdm_params import IampdmParams
from .nia import Nia, NiaParams
from .rbdm import Rbdm, RbdmParams
from .restrictive import MostRestrictive

PARAMS: dict[str, type[IampdmParams | RbdmParams | NiaParams]] = {
    "iampdm": IampdmParams,
    "rbdm": RbdmParams,
    "nia": NiaParams,
}
NAMES = tuple(PARAMS)


def parameters(
    name: str,
    values: Mapping[str, Any] | None = None,
    where: str = "",
    lines: Mapping[str, int] | None = None,
    source: str = "",
) -> IampdmParams | RbdmParams | NiaParams:
    """The validated parameter set of algorithm ``name`` (defaults for what is omitted)."""
    if name not in PARAMS:
        raise ConfigError(f"{source or where or 'algorithm'}: unknown algorithm '{name}'; allowed: {', '.join(NAMES)}")
    return build(PARAMS[name], values, where, lines, source)


def make(
    name: str,
    params: Any = None,
    geometry: Geometry | None = None,
    helper: Executor | None = None,
    pedestrians: int = 1,
) -> Algorithm:
    """The algorithm called ``name`` with a parameter set (object or mapping); ``helper``, a
    one-thread executor, lets IAMPDM solve its second homotopy class on another core. With
    several ``pedestrians``, IAMPDM models each one, and the rules act for each (core/group.py)."""
    if params is None or isinstance(params, Mapping):
        params = parameters(name, params)
    geometry = geometry or Geometry()
    if name == "iampdm":
        return Iampdm(params, helper) if pedestrians == 1 else GroupIampdm(params, helper, pedestrians)
    rules = Rbdm(params, geometry) if name == "rbdm" else Nia(params, geometry)
    return rules if pedestrians == 1 else MostRestrictive(rules, pedestrians)


def build_key(name: str, params: Any, pedestrians: int = 1) -> tuple[tuple[str, object], ...]:
    """What making algorithm ``name`` with ``params`` (for ``pedestrians``) builds once per process
    (IAMPDM's solver): equal keys share one build; () when nothing is built (the rules)."""
    if name != "iampdm":
        return ()
    key = _iampdm_build_key(params)
    return (*key, ("pedestrians", pedestrians)) if pedestrians > 1 else key


__all__ = ["NAMES", "PARAMS", "Algorithm", "Decision", "Observation", "build_key", "make", "parameters"]
