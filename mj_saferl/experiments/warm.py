"""What a campaign's fork server loads once, so that every worker forked from it starts warm.

This module is meant to be imported by one process only: the ``forkserver`` of
:class:`mj_saferl.experiments.campaign.LocalBackend` (``multiprocessing``'s ``set_forkserver_preload``). It
is the one module of the package with effects at import, and that is its purpose: the import

- arms ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (Linux), so that the server dies with the campaign process that
  started it; each worker arms the same against the server (``campaign._worker_init``), so a SIGKILLed
  campaign takes the server and then every worker with it (multiprocessing's own end-of-server signal, EOF on
  its "alive" pipe, comes only when the workers have gone too: they hold that pipe's write end);
- runs one tiny episode of each kernel path (the compiled loop; the external mode of Python methods, the
  guard and the env), which imports what an episode imports and loads the compiled kernel from numba's cache
  (or compiles it, once per version) - the 2-10 s a spawned worker pays before its first episode.

``SERVER_PID``, ``CAMPAIGN_PID`` and ``ARMED`` are read by the workers (forked copies of this process).
Failures are kept in ``WARM_ERROR``: warming is an optimisation, a worker that starts cold is still right.
"""

from __future__ import annotations

import os
from typing import Any

from .campaign import arm_parent_death

SERVER_PID = os.getpid()
CAMPAIGN_PID = os.getppid()  # the process that started the server (checked against the workers' argument)
ARMED = arm_parent_death()
if os.getppid() != CAMPAIGN_PID:  # the campaign died before the signal was armed
    os._exit(1)

# a few control steps of each kernel path (robots = 2: the smallest scene with a pair)
WARM_EPISODES: tuple[dict[str, Any], ...] = (
    {"robots": 2, "duration": 0.02, "stop_on_violation": False},
    {"robots": 2, "duration": 0.02, "stop_on_violation": False, "vmax": 2.0, "guard": True},
)


def _warm() -> str | None:
    try:
        from ..config import resolve
        from .episode import run_episode

        for fields in WARM_EPISODES:
            run_episode(resolve(**fields), progress=False)
    except Exception as exc:  # noqa: BLE001 - see WARM_ERROR
        return f"{type(exc).__name__}: {exc}"
    return None


WARM_ERROR = _warm()
