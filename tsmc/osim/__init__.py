"""OpenSim model (.osim) to MJCF conversion: :func:`tsmc.osim.convert.convert_osim` and
:func:`tsmc.osim.convert.write_mjcf`."""
