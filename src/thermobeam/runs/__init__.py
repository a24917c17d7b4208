"""One run of a scenario: the scenario (:mod:`.scenario`, config files and presets), the loop
design and its run (:mod:`.run`), results (:mod:`.results`), figures of merit (:mod:`.metrics`),
provenance (:mod:`.provenance`) and the design study (:mod:`.study`).
"""
