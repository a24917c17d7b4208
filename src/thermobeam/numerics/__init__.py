"""Discretisation-generic numerics: grids, differentiation and quadrature (:mod:`.grid`),
too-coarse-grid warnings (:mod:`.resolution`), sparse operators with Volterra blocks
(:mod:`.operator`), time integration (:mod:`.simulate`) and rightmost eigenvalues
(:mod:`.spectra`).
"""
