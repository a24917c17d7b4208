"""The end-to-end studies: the paper's Sec. VI (:mod:`.reproduce`) and the robustness atlas
(:mod:`.atlas`).
"""
