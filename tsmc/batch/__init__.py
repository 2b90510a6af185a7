"""``tsmc batch``: a whole study (subjects × trials × steps) in parallel, resumable, with one
table.

``tsmc.batch.run(study, out, client=None, *, jobs, force, shard, progress)``
(:func:`tsmc.batch.runner.run`) runs the study file ``study`` (:mod:`tsmc.batch.study`)
into the folder ``out``: each trial's steps in order (:mod:`tsmc.batch.worker`), trials in
parallel on local worker processes (:mod:`tsmc.batch.pool`) or on a Dask cluster
(``client``), steps already up to date skipped (:mod:`tsmc.batch.manifest`), and writes
the study table (:mod:`tsmc.batch.summary`). :func:`tsmc.batch.starter.write_starter`
writes a starter study from a folder of ``.trc`` files.
"""

from tsmc.batch.runner import BatchResult, run
from tsmc.batch.study import Study, read_study

__all__ = ["BatchResult", "Study", "read_study", "run"]
