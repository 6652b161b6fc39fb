"""The generator protocol: what ``hamcheck eval`` and plugins rely on. (Its design notes,
``design.md``, are not in this repository: they live in ``../shared/`` beside the checkout.)

A generator class provides

- ``load(arm, checkpoint=None, **options)`` (classmethod): a ready-to-sample instance for
  ``arm``; unknown options and a checkpoint of another kind or arm are :class:`InputError`;
- ``sample(request, guidance) -> Trajectories``: ``request.n`` trajectories of
  ``request.length`` steps whose first state is exactly ``(request.q0, request.p0)``;

and may declare (read them with :func:`generator_causal`, :func:`generator_max_length` and
:func:`generator_takes_guidance`, which supply the defaults for a generator that does not):

- ``takes_guidance: bool`` (default False): True when ``sample`` acts on a guidance strategy;
  ``hamcheck eval`` refuses any guidance but ``none`` for a generator that does not say so,
  before it writes anything, rather than score a guided row the guidance never touched;
- ``causal: bool`` (default False): True when the first L rows of an answer never depend on
  the torques after row L (prefix consistency), so one call at the longest length serves
  every shorter length;
- ``max_length: int | None`` (default None, any length): the longest request it can answer
  (a fixed-length network).

:func:`hamcheck.types.check_answer` is the part of that contract a generator can check on its
own output.

Importing this module imports neither torch nor the sampling layer: the numpy baselines use it.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from hamcheck.types import SampleRequest, Trajectories

#: What :func:`generator_causal`, :func:`generator_max_length` and
#: :func:`generator_takes_guidance` assume for a generator that does not declare them.
DEFAULT_CAUSAL = False
DEFAULT_MAX_LENGTH = None
DEFAULT_TAKES_GUIDANCE = False


@runtime_checkable
class Generator(Protocol):
    """``name``, ``load`` and ``sample`` (checked by ``isinstance``), plus the optional
    attributes

    - ``takes_guidance: bool = False``: ``sample`` acts on a guidance strategy;
    - ``causal: bool = False``: the first L rows do not depend on torques after L;
    - ``max_length: int | None = None``: the longest request it answers (None: any).

    The optional attributes are documented here but not part of the ``isinstance`` check (a
    plugin without them is a generator with the defaults); read them through
    :func:`generator_takes_guidance`, :func:`generator_causal`, :func:`generator_max_length`.
    """

    name: str

    @classmethod
    def load(cls, arm: Any, checkpoint: Any = None, **options: Any) -> Generator: ...

    def sample(self, request: SampleRequest, guidance: Any = None) -> Trajectories: ...


def generator_takes_guidance(gen: Any) -> bool:
    """``gen.takes_guidance`` as a bool; :data:`DEFAULT_TAKES_GUIDANCE` (False) where it
    declares none."""
    return bool(getattr(gen, "takes_guidance", DEFAULT_TAKES_GUIDANCE))


def generator_causal(gen: Any) -> bool:
    """``gen.causal`` as a bool; :data:`DEFAULT_CAUSAL` (False) where it declares none."""
    return bool(getattr(gen, "causal", DEFAULT_CAUSAL))


def generator_max_length(gen: Any) -> int | None:
    """``gen.max_length`` as an int, or None (any length, :data:`DEFAULT_MAX_LENGTH`)."""
    limit = getattr(gen, "max_length", DEFAULT_MAX_LENGTH)
    return None if limit is None else int(limit)


def guidance_name(guidance: Any) -> str:
    """'none' for no guidance (None, the string 'none' or an object named 'none')."""
    if guidance is None:
        return "none"
    if isinstance(guidance, str):
        return guidance
    return str(getattr(guidance, "name", type(guidance).__name__))
