"""The blade and the PDE system: Table I, scaling and the Riemann form of the slender blade
(:mod:`.blade`), the general mixed hyperbolic–parabolic–ODE class (gsz)–(gxd) (:mod:`.system`),
piston theory for the flow coefficients (:mod:`.flow`) and the content keys of designs
(:mod:`.fingerprint`).
"""
