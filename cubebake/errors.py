"""One error hierarchy for cubebake.

Every error the user can cause is a :class:`CubebakeError` whose message is one line that names
the file (when there is one), says what is wrong and how to fix it. The CLI prints ``str(err)``
on stderr and exits with ``err.exit_code``: 1 for bad input files and failed outputs, 2 for bad
settings (usage errors). Library callers catch :class:`CubebakeError`.
"""

from __future__ import annotations

import contextlib
import os
import sys


class CubebakeError(Exception):
    """Base class: a user-facing, one-line error.

    path : the file the error is about, or None.
    problem : what is wrong.
    fix : how to fix it (optional, appended after "; ").
    """

    exit_code = 1

    def __init__(self, problem: str, path: str | os.PathLike | None = None, fix: str | None = None):
        self.path = None if path is None else os.fspath(path)
        self.problem = problem
        self.fix = fix
        super().__init__(self._format())

    def _format(self) -> str:
        text = self.problem if self.path is None else f"{self.path}: {self.problem}"
        if self.fix:
            text = f"{text}; {self.fix}"
        return " ".join(text.split())  # always one line


class InputError(CubebakeError):
    """An input file is missing, unreadable, truncated or of a shape cubebake cannot use."""

    exit_code = 1


class FormatError(InputError):
    """A container file (DDS, KTX2, EXR) is broken or not what its header says."""

    exit_code = 1


class SettingsError(CubebakeError):
    """A setting is out of range or inconsistent (a usage error)."""

    exit_code = 2


class OutputError(CubebakeError):
    """An output could not be written."""

    exit_code = 1


class MemoryLimitError(CubebakeError):
    """A bake needs more memory than the machine has available or ``--max-memory`` allows
    (estimated before its pixels are read, or a MemoryError met while baking)."""

    exit_code = 1


class Interrupted(BaseException):
    """The process was asked to stop (SIGINT, SIGTERM, SIGHUP: the CLI's handlers raise it).

    A BaseException like KeyboardInterrupt, so that ``except Exception`` does not swallow it and
    every ``finally`` (staging folders, temporary files) runs on the way out. signum : the signal.
    """

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signum)


_stop_signal: int | None = None


def request_stop(signum: int) -> None:
    """Record that the process was asked to stop (the CLI's signal handlers call it before they
    raise :class:`Interrupted`). A signal that lands inside a numba call can come out of it as a
    SystemError, or be swallowed by an ``except Exception``; the record lets the pipeline stop at
    its next stage (:func:`raise_if_stopped`) and the CLI report an interrupt whatever the
    exception became."""
    global _stop_signal
    if _stop_signal is None:
        _stop_signal = int(signum)


def stop_requested() -> int | None:
    """The signal that asked the process to stop, or None."""
    return _stop_signal


def raise_if_stopped() -> None:
    """Raise :class:`Interrupted` when the process was asked to stop."""
    if _stop_signal is not None:
        raise Interrupted(_stop_signal)


_deferring = 0


@contextlib.contextmanager
def stop_deferred():
    """A block that a stop request does not cut short (publishing a bake: its renames are all
    done, or none): the request is recorded and :class:`Interrupted` raised when the block ends."""
    global _deferring
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
    raise_if_stopped()


def stop_is_deferred() -> bool:
    """True inside :func:`stop_deferred` (the CLI's signal handlers then only record the request)."""
    return _deferring > 0


def exit_now(code: int) -> None:
    """End this process now with exit status ``code``, without the interpreter's teardown (cli.run
    says why), after multiprocessing's exit finalizers, where it was imported (they release named
    semaphores: a batch's pool queues, numba's lock in each worker; left, the resource tracker
    reports them as leaked on stderr), and with stdout and stderr flushed."""
    if "multiprocessing.util" in sys.modules:
        sys.modules["multiprocessing.util"]._run_finalizers(0)  # what a normal exit runs (private, stable)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # closed pipe or stream: nothing more can reach it
            pass
    os._exit(code)


STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
"""Signals that the ``cubebake`` process ends like an interrupt (cli.run): the current
command stops where it is, removes its staging folder and temporary files and ends with one line
and exit code 128 + the signal's number (SIGINT 130, SIGTERM 143, SIGHUP 129: what a shell
reports for a process the signal ended)."""


def stop_on_signals() -> list:
    """Install the handlers of STOP_SIGNALS (those this platform has); returns the signals.

    The first signal raises :class:`~cubebake.errors.Interrupted` in the main thread (between two
    Python steps: a numba kernel running there finishes its rows first), or, while a bake
    publishes its files (errors.stop_deferred), once they are all renamed; later signals are
    ignored while the command cleans up. The ``cubebake`` command installs them first thing
    (cli.run), and so does each worker process of a batch (cubebake.batch): nothing else does.
    Once a stop is requested, errors Python cannot raise (sys.unraisablehook) go unreported
    (:func:`_quiet_after_stop`).
    """
    import signal

    wanted = [getattr(signal, name) for name in STOP_SIGNALS if hasattr(signal, name)]

    def stop(signum, frame):
        for s in wanted:
            signal.signal(s, signal.SIG_IGN)
        request_stop(signum)
        if not stop_is_deferred():  # else it is raised when the deferring block (publishing) ends
            raise Interrupted(signum)

    for s in wanted:
        signal.signal(s, stop)
    if not getattr(sys.unraisablehook, "quiet_after_stop", False):
        sys.unraisablehook = _quiet_after_stop(sys.unraisablehook)
    return wanted


def _quiet_after_stop(report):
    """An unraisable-exception hook (sys.unraisablehook) that stays silent once the process was
    asked to stop and passes the others to ``report``. A stop signal that lands in a callback
    from C (numba loading a kernel calls into Python from LLVM) raises there, where Python can
    only print the exception, a traceback, and the objects it leaves half-built fail in their
    destructors the same way; the stop itself is recorded and ends the command as any other."""

    def hook(unraisable):
        if stop_requested() is None:
            report(unraisable)

    hook.quiet_after_stop = True
    return hook


class CubebakeWarning(UserWarning):
    """Base class of cubebake's warnings: something was repaired or is worth a look, but the
    result is usable (the CLI prints these as one line each)."""


@contextlib.contextmanager
def reported_warnings(own):
    """Record the warnings of a block: each of cubebake's (:class:`CubebakeWarning`, every time
    one is met) goes to ``own(message)``, also when the block fails; other libraries' are
    warned again after it, so that Python's filters decide as they would have (-W,
    PYTHONWARNINGS; a ResourceWarning is off by default). Not inside the recording block: a
    warning shown there is recorded again, in the list being read, for ever."""
    import warnings

    seen: list = []
    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            yield
    finally:
        for w in seen:
            if issubclass(w.category, CubebakeWarning):
                own(w.message)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
