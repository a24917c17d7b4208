"""What a run tells its reader: the verdicts and the report (:mod:`.report`) and the figures
(:mod:`.plots`).
"""
