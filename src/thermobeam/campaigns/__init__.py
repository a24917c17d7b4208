"""Many cases on Dask into one Zarr store: the case kinds (:mod:`.cases`), the driver
(:mod:`.engine`) and the store with its checksums (:mod:`.store`).
"""

#: Workers of the local cluster when none are asked for (here, so that the command line's help
#: names it without importing the engine).
DEFAULT_WORKERS = 2
