"""The plants: the paper's slender blade as a semi-discrete operator (:mod:`.semidiscrete`),
its reconstruction and energy (:mod:`.physics`), and the full Timoshenko blade with rotary
inertia (:mod:`.timoshenko`) with its energy and power balance (:mod:`.timoshenko_energy`).
"""
