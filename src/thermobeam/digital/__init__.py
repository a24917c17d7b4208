"""The digital output-feedback controllers of the full blade: the LQG (:mod:`.lqg`), its modal
reduction (:mod:`.reduced`), the robust controller of the real blade (:mod:`.robust`), its run
(:mod:`.run`) and its margins (:mod:`.atlas`).
"""
