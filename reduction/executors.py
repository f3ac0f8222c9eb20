"""Where a sweep's runs are computed: moved to :mod:`sweep.executors` (this name stays)."""

from sweep.executors import (  # noqa: F401 - the names this module has always had
    CHUNKS_PER_WORKER,
    MIN_CHUNK,
    TASK_OVERHEAD_S,
    DaskExecutor,
    Executor,
    InProcessExecutor,
    ProcessExecutor,
    __all__,  # noqa: F401
    check_scheduler,
    chunk_ranges,
    chunk_size_for,
    dask_available,
    make_executor,
    max_local_workers,
)
