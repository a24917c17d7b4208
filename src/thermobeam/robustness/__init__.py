"""Loops away from the ideal: holds, delays and plant mismatch (:mod:`.loops`), their
margins (:mod:`.margins`, :mod:`.mismatch`), LQR/LQG baselines (:mod:`.baselines`), the slender
design on the full blade (:mod:`.full_plant`), a loop run as implemented (:mod:`.implemented`)
and whether a delay-robust design can exist (:mod:`.diagnostic`).
"""
