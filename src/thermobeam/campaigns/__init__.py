"""Many cases on Dask into one Zarr store: the case kinds (:mod:`.cases`), the driver
(:mod:`.engine`) and the store with its checksums (:mod:`.store`).
"""
