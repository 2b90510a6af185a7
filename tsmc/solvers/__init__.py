"""Optimisation problems of tsmc, each built once and then solved: muscle redundancy
(Eq. 43, :mod:`tsmc.solvers.redundancy`), optimisation IK (:mod:`tsmc.solvers.ik_opt`) and
the dual Newton method (:mod:`tsmc.solvers.dual_newton`).

The package imports none of them, so a command loads only the solver it uses.
"""
