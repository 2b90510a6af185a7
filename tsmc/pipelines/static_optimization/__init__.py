"""OpenSim's static optimisation (``tsmc so``): :mod:`.frames` solves each frame,
:mod:`.run` reads the inputs and writes OpenSim's outputs."""

from tsmc.pipelines.static_optimization.run import (
    SoResult,
    output_paths,
    static_optimization,
    write_static_optimization,
)

__all__ = ["SoResult", "output_paths", "static_optimization", "write_static_optimization"]
