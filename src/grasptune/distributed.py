"""Ray: checking a cluster address before any work, and a session for the duration of a run.

``local`` starts a Ray on this machine (whatever a stale session file says); ``auto`` joins the
cluster ``ray start --head`` started; ``HOST:PORT`` joins that one. A worker node needs the same
grasptune (``pip install grasptune==<version>`` and its dependencies, or Ray's ``runtime_env``):
the tasks check the code version they run against the driver's.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Hashable, Iterator
from typing import Any

from grasptune.errors import GrasptuneError
from grasptune.extras import require

RAY_CONNECT_TIMEOUT = 5.0
"""Seconds a Ray cluster's address (``--ray HOST:PORT``, or the one ``--ray auto`` finds) has to
accept a connection before ``simulate`` gives up with one line. Ray itself retries a dead
address for minutes; a live head node answers in milliseconds, even across a data centre."""


def check_ray(address: str | None, purpose: str = "simulate --ray") -> None:
    """Before any work: Ray is installed, and a cluster address answers within
    :data:`RAY_CONNECT_TIMEOUT` (``local`` starts a Ray here and needs no answer)."""
    import socket

    if address is None:
        return
    require("ray", purpose)
    if address == "local":
        return
    remedy = "Start one with `ray start --head`, or use --ray local to start Ray on this machine"
    target = address
    if address == "auto":
        import importlib

        try:
            services = importlib.import_module("ray._private.services")
            target = services.canonicalize_bootstrap_address_or_die("auto")
        except (ImportError, AttributeError):  # another Ray layout: ray.init searches itself
            return
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise GrasptuneError(
                f"cannot find a running Ray cluster for --ray auto ({str(exc).rstrip('.')}). "
                f"{remedy}"
            ) from None
    host, _, port = target.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise GrasptuneError(
            f"--ray must be local, auto or HOST:PORT of a Ray cluster, got '{address}'"
        )
    found = "" if target == address else f" (the address Ray recorded: {target})"
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT).close()
    except OSError as exc:
        reason = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise GrasptuneError(
            f"cannot connect to a Ray cluster at '{address}'{found}: {reason} within "
            f"{RAY_CONNECT_TIMEOUT:g} s. {remedy}"
        ) from None


@contextlib.contextmanager
def ray_session(address: str, num_cpus: int | None, purpose: str) -> Iterator[Any]:
    """The ``ray`` module, initialised for ``address`` (joined, or started here for ``local``
    with ``num_cpus``), and shut down afterwards when this call started it."""
    ray = require("ray", purpose)
    started_here = False
    if not ray.is_initialized():
        try:
            if address == "local":  # a new Ray here, whatever a stale session file says
                ray.init(
                    address="local",
                    num_cpus=num_cpus,
                    include_dashboard=False,
                    log_to_driver=False,
                )
            else:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise GrasptuneError(
                f"cannot connect to a Ray cluster at '{address}': {str(exc).rstrip('.')}. "
                "Start one with `ray start --head`, or use --ray local to start Ray on this "
                "machine"
            ) from exc
        started_here = True
    try:
        yield ray
    finally:
        if started_here:
            ray.shutdown()


def finished(
    ray: Any, pending: dict[Any, Hashable], refill: Callable[[dict], None] | None = None
) -> Iterator[tuple[Hashable, Any]]:
    """``(key, ref)`` of each task of ``pending`` (object ref → key) as it finishes; Ctrl-C
    cancels the tasks still running. ``refill(pending)``, where given, may add tasks to the
    pending ones before each wait (to keep a bounded number in flight)."""
    pending = dict(pending)

    def waited(step: Callable[[], Any]) -> Any:
        try:
            return step()
        except KeyboardInterrupt:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise

    if refill is not None:
        waited(lambda: refill(pending))
    while pending:
        ready, _ = waited(lambda: ray.wait(list(pending), num_returns=1))
        yield pending.pop(ready[0]), ready[0]
        if refill is not None:
            waited(lambda: refill(pending))
