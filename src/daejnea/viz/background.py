"""Figures drawn in a process of their own (:class:`BackgroundPlots`), so that matplotlib's import and the
drawing overlap the caller's work."""

from __future__ import annotations

__all__ = ["BackgroundPlots"]


def _serve(conn) -> None:
    """The figures' process: import matplotlib, then run (fn, args, kwargs) requests until None."""
    from matplotlib.figure import Figure  # noqa: F401  (the import is the point: it takes about a second)

    while (request := conn.recv()) is not None:
        fn, args, kwargs = request
        try:
            conn.send((True, fn(*args, **kwargs)))
        except Exception as exc:  # raised again by the caller's result()
            conn.send((False, exc))


class _Job:
    """A request to the figures' process; ``result()`` waits for it (and raises what it raised)."""

    def __init__(self, owner=None, index=None, value=None, error=None):
        self._owner, self._index, self._value, self._error = owner, index, value, error

    def result(self):
        if self._owner is not None:
            ok, out = self._owner._answer(self._index)
            self._owner = None
            self._value, self._error = (out, None) if ok else (None, out)
        if self._error is not None:
            raise self._error
        return self._value


class BackgroundPlots:
    """Figures drawn in a separate process, started on construction so that matplotlib's import overlaps
    the caller's own work (``daejnea simulate`` creates one before it simulates, on a second core).

    ``submit(fn, *args, **kwargs)`` runs a plot function (:mod:`daejnea.viz.plots`) there and returns a job whose
    ``result()`` waits for it; ``close()`` ends the process (a daemon: it never outlives the caller).
    Where a process cannot be started, or with ``process=False``, the plots run in the caller's process.
    The process is started by ``multiprocessing``'s spawn method: a script that creates one needs the
    usual ``if __name__ == "__main__":`` guard.
    """

    def __init__(self, process: bool = True):
        import multiprocessing

        self._conn = self._proc = None
        self._sent, self._received = 0, 0  # requests sent, answered
        self._answers: dict[int, tuple] = {}  # answers not yet read
        if not process:
            return
        try:
            ctx = multiprocessing.get_context("spawn")
            self._conn, child = ctx.Pipe()
            self._proc = ctx.Process(target=_serve, args=(child,), daemon=True, name="daejnea-plots")
            self._proc.start()
        except (OSError, RuntimeError, ImportError) as exc:  # no processes here: draw in this one
            import logging

            logging.getLogger(__name__).debug("plots in this process (%s)", exc)
            self._conn = self._proc = None

    def submit(self, fn, *args, **kwargs) -> _Job:
        if self._conn is not None:
            self._conn.send((fn, args, kwargs))
            self._sent += 1
            return _Job(self, self._sent - 1)
        try:
            return _Job(value=fn(*args, **kwargs))
        except Exception as exc:  # delivered by result(), as from the process
            return _Job(error=exc)

    def _answer(self, index: int):
        """The (ok, value) answer to request ``index`` (the process answers in order)."""
        while index not in self._answers:
            try:
                if self._conn is None:
                    raise EOFError
                self._answers[self._received] = self._conn.recv()
                self._received += 1
            except (EOFError, OSError, AttributeError):  # ended, or closed before it answered
                from daejnea.core.errors import DaejneaError

                return False, DaejneaError("the process drawing the figures ended before it answered "
                                           "(is matplotlib installed?)")
        return self._answers.pop(index)

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send(None)
            except OSError:  # the process already ended
                pass
            self._conn.close()
            self._conn = self._proc = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
