"""``tsmc batch``: a whole study (subjects × trials × steps) in parallel, resumable, with one
table.

``tsmc.batch.run(study, out, client=None, *, jobs, workers, force, shard, progress)``
(:func:`tsmc.batch.runner.run`) runs the study file ``study`` (:mod:`tsmc.batch.study`)
into the folder ``out``: each trial's steps in order (:mod:`tsmc.batch.worker`), trials in
parallel on local worker processes (:mod:`tsmc.batch.pool`; ``workers``, a
:class:`tsmc.batch.pool.LocalWorkers`, keeps them up from one run to the next) or on a Dask
cluster (``client``), steps already up to date skipped (:mod:`tsmc.batch.manifest`), and writes
the study table (:mod:`tsmc.batch.summary`). :func:`tsmc.batch.starter.write_starter`
writes a starter study from a folder of ``.trc`` files.

The public names are loaded on first access (PEP 562 ``__getattr__``), so that a local
worker (``python -m tsmc.batch.worker``) loads neither the runner nor the study reader.
"""

from __future__ import annotations

from tsmc.lazy import lazy_getattr

_LAZY = {
    "BatchResult": "tsmc.batch.runner:BatchResult",
    "LocalWorkers": "tsmc.batch.pool:LocalWorkers",
    "run": "tsmc.batch.runner:run",
    "Study": "tsmc.batch.study:Study",
    "read_study": "tsmc.batch.study:read_study",
}

__all__ = ["BatchResult", "LocalWorkers", "Study", "read_study", "run"]

__getattr__ = lazy_getattr(globals(), _LAZY)
