"""Dask worker plugins for our own LocalCluster (imported only where dask runs)."""

from __future__ import annotations

import logging
import signal
import threading

from distributed import WorkerPlugin


class IgnoreSigint(WorkerPlugin):
    """A terminal's Ctrl-C reaches the whole process group: each worker printed ~30 lines
    of traceback while the client was already stopping the sweep. The client alone handles
    it (rows kept, the cluster closed); an external ``dask worker`` keeps its own."""

    def setup(self, worker: object) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        # our LocalCluster's scheduler lives in the client's process: a heartbeat to it fails
        # only while the client is closing it (a Ctrl-C), and then the traceback is noise
        logging.getLogger("distributed.worker").addFilter(_SchedulerGoneFilter())


class _SchedulerGoneFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Failed to communicate with scheduler")
