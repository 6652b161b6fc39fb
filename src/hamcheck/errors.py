"""Exceptions that mean "the input is wrong", as opposed to a bug.

The CLI turns an :class:`InputError` into one line on stderr and exit code 2.
"""


class InputError(ValueError):
    """Bad user input: a missing or malformed file, an unknown name, wrong shapes, NaNs."""


class RegistryError(InputError):
    """An unknown name, a name clash, or a plugin that fails to import."""


class PluginError(InputError):
    """A plugin (generator, guidance, metric) failed with an exception of its own: one line
    naming the plugin and the call, the exception chained (``--debug`` shows its traceback).
    A plugin that raises :class:`InputError` for bad input speaks for itself instead."""


class ConformanceError(AssertionError):
    """A generator breaks the protocol; the message names the check (and the length).

    ``hamcheck.testing`` raises it for the checks a test suite runs (determinism, prefix
    consistency); an ``AssertionError``, so a failed check reads as a failed test."""


class GeneratorOutputError(InputError, ConformanceError):
    """A generator's answer does not fit its request (type, shape, dt, torques, first state,
    finite values): :func:`hamcheck.types.check_answer`, the one output check.

    Both an :class:`InputError` (the CLI prints one line and exits 2: a plugin returned the
    wrong thing) and a :class:`ConformanceError` (an ``AssertionError`` in a test suite)."""


#: Optional dependencies (top-level module) -> the pyproject.toml extra that installs them.
#: ``pip install hamcheck`` alone brings what the numpy metrics and the data files need.
EXTRAS = {"mujoco": "sim", "pinocchio": "sim", "matplotlib": "figures", "torch": "torch",
          "jax": "jax", "jaxlib": "jax", "distributed": "cluster", "dask": "cluster",
          "dask_jobqueue": "cluster"}  # fmt: skip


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
