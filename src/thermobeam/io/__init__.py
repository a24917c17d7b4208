"""Files and records: atomic writes, run directories and signal handling (:mod:`.output`), and
the JSON form of the typed records (:mod:`.records`).
"""
