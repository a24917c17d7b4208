"""Foundations every layer uses: the loops by name (:mod:`.loop`), input checks
(:mod:`.validation`), memory guards (:mod:`.resources`), the whitelist evaluator of config
expressions (:mod:`.expressions`), read-only arrays (:mod:`.readonly`), and the Chebyshev–Lobatto
nodes and cumulative trapezoids that several layers' grids share (:mod:`.gridops`).

Imports nothing of thermobeam but :mod:`thermobeam.errors`.
"""
