"""Errors shown to a user at the command line without a traceback.

The library raises its own typed errors (an invalid input file is a :class:`common.config.ConfigError`:
``WorldConfigError``, ``ScenarioError``, ``MapFormatError``, ...; a database that cannot be used is a
:class:`backend.core.storage.StorageUnusable`); :func:`user_error` turns those into a :class:`UserError`, which
the CLI prints on one line and exits with.

Exit status of every command: 0 done, 1 failed, 2 bad option, input file or setting,
3 (:data:`EXIT_DATA_STORE`) the data store is unusable (corrupt, read-only, its directory not writable,
in use), 130 interrupted.
"""

from __future__ import annotations

#: exit status for "the data store is unusable": restarting cannot help until the user acts
EXIT_DATA_STORE = 3

#: modules of the optional parts -> the extras of pyproject.toml that install them (``pip install abhsmc``
#: alone is the algorithm core)
EXTRA_OF_MODULE: dict[str, tuple[str, ...]] = {
    **{m: ("service",) for m in ("fastapi", "fastapi_offline", "starlette", "uvicorn", "h11", "websockets",
                                 "pydantic_settings", "msgspec")},
    "zenoh": ("robot", "service"),
    **{m: ("ros",) for m in ("rosbags", "mcap", "foxglove")},
    **{m: ("cluster",) for m in ("dask", "distributed", "pandas")},
    "control": ("research",),
}


class UserError(Exception):
    """A problem the user can fix (bad file, bad option, occupied goal...).

    The CLI prints ``str(exc)`` and exits with ``exit_code``; no traceback.
    """

    exit_code = 2

    def __init__(self, message: str, exit_code: int | None = None):
        super().__init__(message)
        if exit_code is not None:
            self.exit_code = exit_code


def user_error(exc: BaseException) -> UserError | None:
    """The :class:`UserError` a library error stands for (an invalid input file: exit code 2), or None."""
    if isinstance(exc, UserError):
        return exc
    from common.config import ConfigError

    if isinstance(exc, ConfigError):
        return UserError(str(exc), exit_code=2)
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] in EXTRA_OF_MODULE:
        extras = EXTRA_OF_MODULE[exc.name.split(".")[0]]
        how = " or ".join(f"pip install 'abhsmc[{e}]'" for e in extras)
        return UserError(f"the package {exc.name.split('.')[0]!r} is not installed: it comes with "
                         f"{how} ('abhsmc[all]' installs every part)", exit_code=2)
    if type(exc).__name__ == "StorageUnusable":  # the backend is imported only by the commands that use it
        from backend.core.storage import StorageUnusable

        if isinstance(exc, StorageUnusable):
            return UserError(str(exc), exit_code=EXIT_DATA_STORE)
    return None
