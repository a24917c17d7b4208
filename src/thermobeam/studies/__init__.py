"""What each command computes, for Python users too: the paper's Sec. VI (:mod:`.reproduce`),
one simulation (:mod:`.simulation`), spectra on several grids (:mod:`.spectrum`), the
controller kernels and their check (:mod:`.kernels`) and the robustness atlas (:mod:`.atlas`).
"""
