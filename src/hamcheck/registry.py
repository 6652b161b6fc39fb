"""Name -> object registries for generators, guidance, oracles and metrics.

Every name points at a ``"module:Object"`` target that is imported only when the name is
looked up, so listing names (``hamcheck plugins``, ``--help``) never imports torch, mujoco or
pinocchio. Built-ins live in the tables below; third-party packages add names through the
entry-point groups ``hamcheck.<kind>`` and are discovered on the first listing or lookup.

Clashes are recorded at discovery and reported when the clashing name is looked up: listing
still works (and shows the clash), but ``get`` refuses to guess which object was meant.
"""

from __future__ import annotations

import difflib
import importlib
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from hamcheck.errors import InputError, PluginError, RegistryError, missing_extra

# Built-in names per kind. Adding a built-in is one line here; nothing is imported until used.
BUILTIN_GENERATORS: dict[str, str] = {
    "dpf": "hamcheck.generators.dpf:DPF",
    "transformer": "hamcheck.generators.transformer:TransformerDiffusion",
    "hnn-rollout": "hamcheck.generators.hnn_rollout:HNNRollout",
    "hold": "hamcheck.generators.baselines:Hold",
    "constant-velocity": "hamcheck.generators.baselines:ConstantVelocity",
}
BUILTIN_GUIDANCE: dict[str, str] = {
    "none": "hamcheck.guidance.none:NoGuidance",
    "gradient": "hamcheck.guidance.gradient:GradientGuidance",
    "snis": "hamcheck.guidance.snis:SNISGuidance",
}
BUILTIN_ORACLES: dict[str, str] = {
    "mujoco": "hamcheck.oracles.mujoco:MujocoOracle",
    "pinocchio": "hamcheck.oracles.pinocchio:PinocchioHamiltonian",
}
# The metrics are the catalog's Metric objects (columns and metadata; each callable as its
# functional form), in report order. This is the one list of them: the catalog's BUILTIN is
# read from it, and checks that each target is its Metric of that name.
BUILTIN_METRICS: dict[str, str] = {
    "rmse": "hamcheck.metrics.catalog:RMSE",
    "nmse": "hamcheck.metrics.catalog:NMSE",
    "hamres": "hamcheck.metrics.catalog:HAMRES",
    "hamres-robust": "hamcheck.metrics.catalog:HAMRES_ROBUST",
    "hamres-oracle": "hamcheck.metrics.catalog:HAMRES_ORACLE",
    "hamres-oracle-raw": "hamcheck.metrics.catalog:HAMRES_ORACLE_RAW",
    "power-residual": "hamcheck.metrics.catalog:POWER_RESIDUAL",
    "energy-drift": "hamcheck.metrics.catalog:ENERGY_DRIFT",
    "authors": "hamcheck.metrics.catalog:AUTHORS",
}

BUILTIN = "builtin"
RUNTIME = "runtime"
DISABLE_ENV = "HAMCHECK_DISABLE_PLUGINS"

# Singular nouns for messages ("unknown generator 'x'").
_NOUNS = {
    "generators": "generator",
    "guidance": "guidance",
    "oracles": "oracle",
    "metrics": "metric",
}


def plugins_disabled() -> bool:
    """True when ``HAMCHECK_DISABLE_PLUGINS`` is set to something other than empty/0/false/no."""
    return os.environ.get(DISABLE_ENV, "").strip().lower() not in {"", "0", "false", "no", "off"}


@dataclass(frozen=True)
class Entry:
    """One registered name, described without importing it.

    ``origin`` is ``"builtin"``, ``"runtime"`` or ``"distribution==version"``; ``problem`` is
    the one-line error a lookup of this name would raise (a clash), else ``None``.
    """

    name: str
    kind: str
    target: str
    origin: str
    problem: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "origin": self.origin,
            "target": self.target,
            "problem": self.problem,
        }


_UNLOADED = object()


@dataclass
class _Candidate:
    target: str
    origin: str
    loaded: Any = _UNLOADED


# Long as a class, short per method: listing, discovery, lookup and runtime registration
# of one kind share its table of names.
class Registry:
    """Names of one kind, each mapped to a lazily imported ``"module:Object"`` target."""

    def __init__(self, kind: str, builtins: dict[str, str] | None = None, group: str | None = None):
        self.kind = kind
        self.noun = _NOUNS.get(kind, kind)
        self.group = group or f"hamcheck.{kind}"
        # name -> candidates; more than one candidate is a clash.
        self._names: dict[str, list[_Candidate]] = {}
        for name, target in (builtins or {}).items():
            self._names[name] = [_Candidate(_check_target(target), BUILTIN)]
        self._discovered = False

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, group={self.group!r})"

    # -- listing (never imports a target) -------------------------------------------------

    def names(self) -> list[str]:
        self._discover()
        return sorted(self._names)

    def __contains__(self, name: object) -> bool:
        self._discover()
        return name in self._names

    def entries(self) -> list[Entry]:
        """Every (name, candidate) pair, clashing ones included, sorted by name."""
        self._discover()
        rows = []
        for name in sorted(self._names):
            candidates = self._names[name]
            problem = self._clash_message(name) if len(candidates) > 1 else None
            rows.extend(Entry(name, self.kind, c.target, c.origin, problem) for c in candidates)
        return rows

    # -- lookup -----------------------------------------------------------------------------

    def get(self, name: str) -> Any:
        """The object registered under ``name``, imported on first use and then cached."""
        self._discover()
        candidates = self._names.get(name)
        if candidates is None:
            raise unknown_name_error(self.noun, name, self._names)
        if len(candidates) > 1:
            raise RegistryError(self._clash_message(name))
        candidate = candidates[0]
        if candidate.loaded is _UNLOADED:
            candidate.loaded = self._load(name, candidate)
        return candidate.loaded

    def builtins(self) -> dict[str, Any]:
        """The built-in objects of this kind by name, in the table's order, imported now.

        Unlike :meth:`get` this runs no discovery: a plugin that registers a built-in's name
        changes nothing here (its clash is reported when the name is looked up)."""
        out = {}
        for name, candidates in self._names.items():
            for candidate in candidates:
                if candidate.origin == BUILTIN:
                    if candidate.loaded is _UNLOADED:
                        candidate.loaded = self._load(name, candidate)
                    out[name] = candidate.loaded
        return out

    def origin(self, name: str) -> str:
        """Where ``name`` comes from: :data:`BUILTIN`, the origin of a runtime registration,
        or ``distribution==version`` of an entry point."""
        self.get(name)  # unknown and clashing names fail as in a lookup
        return self._names[name][0].origin

    def register(self, name: str, target: Any, origin: str = RUNTIME) -> None:
        """Add ``name`` at runtime: ``target`` is a ``"module:Object"`` string or the object.

        Raises ``RegistryError`` if the name is already taken (built-in, plugin or runtime).
        """
        self._discover()  # so a clash with an installed plugin shows up now, not later
        if not name or not isinstance(name, str):
            raise RegistryError(f"{self.noun} name must be a non-empty string, got {name!r}")
        if isinstance(target, str):
            candidate = _Candidate(_check_target(target), origin)
        else:
            candidate = _Candidate(_describe(target), origin, loaded=target)
        if name in self._names:
            existing = self._names[name][0]
            if _same(existing, candidate):
                return  # registering the same thing twice (a re-run notebook cell) is harmless
            raise RegistryError(
                f"{self.noun} {name!r} is already registered by {existing.origin} "
                f"({existing.target}); cannot register it again from {origin} ({candidate.target})"
            )
        self._names[name] = [candidate]

    # -- internals --------------------------------------------------------------------------

    def _discover(self) -> None:
        if self._discovered:
            return
        self._discovered = True
        if plugins_disabled():
            return
        for ep in entry_points(group=self.group):
            target = f"{ep.module}:{ep.attr}" if ep.attr else ep.module
            candidates = self._names.setdefault(ep.name, [])
            # The same target listed twice (e.g. hamcheck declaring its own built-ins) is one
            # object, not a clash.
            if any(c.target == target for c in candidates):
                continue
            candidates.append(_Candidate(target, _origin(ep)))

    def _load(self, name: str, candidate: _Candidate) -> Any:
        try:
            return _import_target(candidate.target)
        except Exception as exc:
            who = {BUILTIN: "built-in", RUNTIME: "registered at runtime"}.get(
                candidate.origin, f"plugin from {candidate.origin}"
            )
            hint = missing_extra(exc)
            if hint is not None:
                raise RegistryError(f"{self.noun} {name!r} ({who}) needs {hint}") from exc
            raise RegistryError(
                f"{self.noun} {name!r} ({who}) failed to import {candidate.target!r}: "
                f"{type(exc).__name__}: {_one_line(exc)}"
            ) from exc

    def _clash_message(self, name: str) -> str:
        sources = " and ".join(f"{c.origin} ({c.target})" for c in self._names[name])
        return (
            f"{self.noun} name {name!r} is registered more than once: by {sources}; "
            f"uninstall one, or set {DISABLE_ENV}=1 to ignore third-party plugins"
        )


def unknown_name_error(noun: str, name: str, known: Iterable[str]) -> RegistryError:
    """``unknown <noun> 'x'; did you mean 'y'? Known: ...`` as one line."""
    known = sorted(known)
    message = f"unknown {noun} {name!r}"
    close = difflib.get_close_matches(str(name), known, n=1)
    message += f"; did you mean {close[0]!r}?" if close else "."
    message += f" Known: {', '.join(known) if known else '(none)'}"
    if plugins_disabled():
        message += f" (third-party plugins are off: {DISABLE_ENV} is set)"
    return RegistryError(message)


def _same(a: _Candidate, b: _Candidate) -> bool:
    if b.loaded is not _UNLOADED:
        return a.loaded is b.loaded
    return a.target == b.target


def _origin(ep: Any) -> str:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return "unknown distribution"
    return f"{dist.name or 'unnamed'}=={dist.version or '?'}"


def _check_target(target: str) -> str:
    module, colon, attr = target.partition(":")
    parts = module.split(".") + (attr.split(".") if colon else [])
    if not all(part.isidentifier() for part in parts):
        raise RegistryError(f"target must look like 'package.module:Object', got {target!r}")
    return target


def _import_target(target: str) -> Any:
    module, _, attr = target.partition(":")
    obj = importlib.import_module(module)
    for part in attr.split(".") if attr else ():
        obj = getattr(obj, part)
    return obj


def _describe(obj: Any) -> str:
    module = getattr(obj, "__module__", None) or "?"
    qualname = getattr(obj, "__qualname__", None) or type(obj).__qualname__
    return f"{module}:{qualname}"


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or "(no message)"


registries: dict[str, Registry] = {
    "generators": Registry("generators", BUILTIN_GENERATORS),
    "guidance": Registry("guidance", BUILTIN_GUIDANCE),
    "oracles": Registry("oracles", BUILTIN_ORACLES),
    "metrics": Registry("metrics", BUILTIN_METRICS),
}
generators = registries["generators"]
guidance = registries["guidance"]
oracles = registries["oracles"]
metrics = registries["metrics"]


def registry_for(kind: str) -> Registry:
    """The registry for ``kind`` (``generators``, ``guidance``, ``oracles``, ``metrics``)."""
    try:
        return registries[kind]
    except KeyError:
        close = difflib.get_close_matches(str(kind), list(registries), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else "."
        raise RegistryError(
            f"unknown registry kind {kind!r}{hint} Kinds: {', '.join(registries)}"
        ) from None


def get(kind: str, name: str) -> Any:
    """The object registered as ``name`` in ``kind``, e.g. ``get("oracles", "mujoco")``."""
    return registry_for(kind).get(name)


def describe(kind: str, name: str) -> str:
    """``generator 'mygen' (plugin from my-pkg==0.4.1)``; a built-in says ``(built-in)``."""
    reg = registry_for(kind)
    origin = reg.origin(name)
    who = "built-in" if origin == BUILTIN else f"plugin from {origin}"
    return f"{reg.noun} {name!r} ({who})"


@contextmanager
def plugin_errors(what: str, *names: tuple[str, str]) -> Iterator[None]:
    """Run a call into registered objects (``names``: (kind, name) pairs) so that an
    exception a plugin raises, other than :class:`InputError`, becomes one
    :class:`PluginError` line naming them: ``generator 'mygen' (plugin from my-pkg==0.4.1)
    failed in sample(): ValueError: ...``. Where every one is a built-in, the exception passes
    unchanged: a bug, whose traceback is wanted."""
    try:
        yield
    except InputError:
        raise
    except Exception as exc:
        if all(registry_for(kind).origin(name) == BUILTIN for kind, name in names):
            raise
        who = " with ".join(describe(kind, name) for kind, name in names)
        raise PluginError(
            f"{who} failed in {what}: {type(exc).__name__}: {_one_line(exc)}"
        ) from exc


def register(kind: str, name: str, target: Any, origin: str = RUNTIME) -> None:
    """Register ``name`` in ``kind`` at runtime; see :meth:`Registry.register`."""
    registry_for(kind).register(name, target, origin)


def all_entries() -> list[Entry]:
    """Every entry of every kind, in kind order, without importing any target."""
    return [entry for reg in registries.values() for entry in reg.entries()]
