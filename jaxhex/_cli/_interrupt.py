"""The command line's Ctrl-C handler (`jaxhex.cli.main` installs it first). Only the
standard library: it is in place before a command's modules and JAX load."""

from __future__ import annotations

import _thread
import contextlib
import os
import signal
import sys
import threading


class Interrupt:
    """Ctrl-C from the first instant to the last, a SIGINT handler installed before any
    heavy import. Its phases:

    - `"startup"`, while the command's modules (JAX among them) load: when `main` is
      the program (`exit_now`), the process ends at once with exit 130 and the one
      line. A `KeyboardInterrupt` raised there would surface inside JAX's compiled
      extensions, which abort the process (C++ `terminate`) or print tracebacks; no
      output exists yet, so there is nothing to clean up.
    - `"running"`: `KeyboardInterrupt` is raised, and `main` removes the outputs
      written so far. Python ignores an exception raised inside some callbacks (XLA's
      garbage-collector callback prints "Exception ignored in _xla_gc_callback" and
      carries on); such an interrupt is raised again in the main flow, and `seen`
      stays set so that a command that ran on anyway writes nothing.
    - `"committing"`, while the outputs are renamed into place: only remembered.
    """

    def __init__(self, name: str, exit_now: bool) -> None:
        self.name = name
        self.exit_now = exit_now
        self.phase = "startup"
        self.seen = False
        self._previous = None
        self._hook = None

    @property
    def message(self) -> str:
        return f"{self.name}: interrupted; no output file was written"

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return  # signals reach the main thread only; nothing to install
        self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        self._hook = sys.unraisablehook
        sys.unraisablehook = self._on_unraisable

    def restore(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            sys.unraisablehook = self._hook

    def end(self, status: int) -> int:
        """`status`, or, for an interrupted program, the process ended with it: an
        interrupt can leave XLA's compiler and runtime threads mid-task, and the
        interpreter's teardown then may crash (SIGSEGV after the message). The outputs
        are already removed; only the standard streams are flushed."""
        if status == 130 and self.exit_now:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(OSError, ValueError):
                    stream.flush()
            os._exit(130)
        return status

    def _on_sigint(self, signum, frame) -> None:
        self.seen = True
        if self.phase == "startup" and self.exit_now:
            sys.stderr.write(self.message + "\n")
            sys.stderr.flush()
            os._exit(130)
        if self.phase != "committing":
            raise KeyboardInterrupt

    def _on_unraisable(self, info) -> None:
        if isinstance(info.exc_value, KeyboardInterrupt):
            if self.phase != "committing":  # raise it again once this callback is over
                threading.Timer(0.01, _thread.interrupt_main).start()
            return
        self._hook(info)
