"""Exceptions that mean "the input is wrong", as opposed to a bug.

The CLI turns an :class:`InputError` into one line on stderr and exit code 2.
"""


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an unknown name, wrong shapes, NaNs."""


class RegistryError(InputError):
    """An unknown name, a name clash, or a plugin that fails to import."""


#: Optional dependencies (top-level module) -> the pyproject.toml extra that installs them.
EXTRAS = {"torch": "torch", "jax": "jax", "jaxlib": "jax", "distributed": "cluster",
          "dask": "cluster", "dask_jobqueue": "cluster"}  # fmt: skip


def missing_extra(exc: BaseException) -> str | None:
    """``torch, which is not installed: pip install 'hamcheck[torch]'`` when ``exc`` (or what
    caused it) is the import of a missing optional dependency; None otherwise."""
    seen = 0
    while exc is not None and seen < 10:
        if isinstance(exc, ModuleNotFoundError) and exc.name:
            root = exc.name.split(".")[0]
            if root in EXTRAS:
                return f"{root}, which is not installed: pip install 'hamcheck[{EXTRAS[root]}]'"
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None
