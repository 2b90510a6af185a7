"""Figures of tsmc's commands, drawn with matplotlib's Agg backend (``pip install
'tsmc[plot]'``) as PNG files beside a run's outputs.

One module per figure family, each fed by the tables a command writes (plotting computes
no result of its own):

* :mod:`~tsmc.plots.figures`: matplotlib on demand, colours, paged grids, limit bands;
* :mod:`~tsmc.plots.ik`: marker error over time, per-marker RMS, coordinates against a
  reference;
* :mod:`~tsmc.plots.cmc`: excitations, residuals on their limits, reserves, task errors;
* :mod:`~tsmc.plots.dynamics`: ``rra``, ``id``, ``so`` and ``analyze``;
* :mod:`~tsmc.plots.compare`: A and B overlaid and their difference;
* :mod:`~tsmc.plots.batch`: the study dashboard;
* :mod:`~tsmc.plots.runs`: a run's figures from memory (``--plot``) or from its folder
  (``tsmc plot``), written all or none.

Nothing here imports matplotlib until a figure is drawn.
"""
