"""The backstepping design of Secs. III–IV: the kernels (:mod:`.kernels`), the state-feedback
law (:mod:`.control`), the gains of Appendix B (:mod:`.gains`) and the observer dynamics
(:mod:`.observer`).
"""
