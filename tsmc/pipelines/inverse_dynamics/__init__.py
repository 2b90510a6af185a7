"""Inverse dynamics of a motion (``tsmc id``): :mod:`.motion` computes the generalized
forces frame by frame, :mod:`.run` reads the inputs and writes OpenSim's outputs."""

from tsmc.pipelines.inverse_dynamics.run import (
    IdResult,
    inverse_dynamics,
    output_paths,
    write_inverse_dynamics,
)

__all__ = ["IdResult", "inverse_dynamics", "output_paths", "write_inverse_dynamics"]
