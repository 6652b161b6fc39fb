"""Comma-list options of the CLI (``--lengths 50,100``, ``--policies sinusoidal,gp``).

No numpy here: ``hamcheck bench`` and ``eval`` parse their options before importing anything
heavy. An option the user leaves out keeps its default (``None`` in, ``None`` out); a list
given explicitly must hold something, so ``--lengths ''`` is an error, not the defaults.
"""

from __future__ import annotations

from collections.abc import Iterable

from hamcheck.errors import InputError


def parse_int_list(
    text: str | Iterable[int] | None, what: str, example: str = "50,100 or 50:500:50"
) -> tuple[int, ...] | None:
    """ "50,100,150" or "50:1000:50" (start:stop:step, stop included) -> (50, 100, ...)."""
    if text is None:
        return None
    if not isinstance(text, str):
        return tuple(int(x) for x in text)
    expected = f"integers separated by commas (or start:stop:step), e.g. {example}"
    if not text.strip():
        raise InputError(f"{what} is empty ({text!r}): give {expected}, or leave it out")
    values: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if ":" in part:
                bits = [int(b) for b in part.split(":")]
                if len(bits) != 3 or bits[2] <= 0:
                    raise ValueError
                values.extend(range(bits[0], bits[1] + 1, bits[2]))
            else:
                values.append(int(part))
        except ValueError:
            raise InputError(f"{what} must be {expected}, got {text!r}") from None
    if not values:  # e.g. 100:50:10
        raise InputError(f"{what} {text!r} gives no values: start:stop:step needs start <= stop")
    return tuple(values)


def parse_name_list(text: str | None, what: str, example: str) -> tuple[str, ...] | None:
    """ "sinusoidal, gp" -> ("sinusoidal", "gp"); an explicitly empty list is an error."""
    if text is None:
        return None
    names = tuple(part.strip() for part in text.split(","))
    if not any(names):
        raise InputError(
            f"{what} is empty ({text!r}): give names separated by commas, e.g. {example}"
        )
    if not all(names):
        raise InputError(f"{what} has an empty name in {text!r}: e.g. {example}")
    return names
