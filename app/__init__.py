"""wheelpoly's HTTP service and command line: a thin layer over :mod:`wheelpoly_core`."""
