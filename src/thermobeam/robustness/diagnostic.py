"""Can this blade be controlled robustly at all?  The high-frequency chain, the unstable
spectrum and a verdict per actuation (docs/real_blade.md §2).

**The chain.**  At high frequency the beam's waves run between the tip (x = 0) and the root
(x = 1) like a difference equation: a wave leaving the tip returns after the round-trip time
T multiplied by the round-trip gain ``g = |rho_tip rho_root| exp(-int (d_1/lambda_1 +
d_2/lambda_2) dx)`` (the reflection coefficients at both ends and the attenuation by the
diagonal, damping-like, terms along both transits).  Bounded off-diagonal couplings and
integral terms do not change it at leading order, so the high-frequency eigenvalues lie
on the vertical line ``Re lambda = ln(g) / T``, the **chain abscissa**.  In closed form:

* slender model, any system of the general class (gsz)–(gxd): the diagonal terms are
  already transformed away (the Riemann weights of (trm0)–(trm1)), eta(0) = xi(0) + C X
  reflects with 1 and xi(1) = -q1 eta(1) + q0 z with -q1: ``g = |q1|``, ``T = eps1 + eps2``;
  for the blade ``q1 = r0 exp(k1_eff / sqrt(eps))``, r0 = (s + Q2)/(s - Q2);
* full Timoshenko plant (:mod:`thermobeam.plant.timoshenko`), two chains: the **transverse** one
  (r, l; speeds 1/s) with the same tip reflection r0, root reflection -1 and transit
  attenuation exp((k1 - alpha eps)/s), ``T = 2 s``; the **rotation** one (p, q; speeds 1/m,
  m = sqrt(mu)) with tip reflection 1, root reflection (1 - k/m)/(1 + k/m) for a root damper
  k (-1 clamped) and transit attenuation exp(-alpha m), ``T = 2 m``.  Kelvin–Voigt damping
  (tau > 0) makes the principal part parabolic: there is no chain, and the high-frequency
  spectrum accumulates at ``-1/tau`` (the strongly damped wave, lambda^2 + tau w^2 lambda +
  w^2 = 0 as w -> infinity), which is reported as the abscissa.

**Why it decides.**  A loop that survives small delays needs a strongly stable difference
operator (Hale & Verduyn Lunel 2002).  A feedback law acts through its own delay,
independent of the plant's transit times; in the strong-stability test that delay enters as
a free phase z = exp(-i w delta) with |z| <= 1, and the closed-loop round trip is an analytic
function of z whose value at z = 0 is the open loop's.  By the maximum-modulus principle its
largest modulus over |z| = 1 is at least the open-loop gain: **no proper law, at any actuator,
lowers a chain's gain robustly** (for the 2x2 case: Auriol, Aarsnes, Martin & Di Meglio, IEEE
TAC 2018, whose condition is |rho q| < 1).  Only the physics can: damping, a passive damper,
the flow.  A chain with g >= 1 therefore rules out every delay-robust design; with every g < 1,
finitely many eigenvalues are unstable, and the design problem is finite-dimensional (its
bandwidth: the largest unstable |lambda|).

:func:`diagnose` returns a :class:`Diagnostic`: the chains, the open-loop unstable
eigenvalues on the grids asked for (their count and highest frequency, converged or not), and a
:class:`Verdict` per :class:`Actuation`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from thermobeam._core import validation as check
from thermobeam.errors import ParameterError
from thermobeam.io.records import Record
from thermobeam.plant.timoshenko import TimoshenkoModel, full_timoshenko_plant
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.run import build_plant
from thermobeam.runs.scenario import Scenario

if TYPE_CHECKING:  # a campaign's workers import this module and need no xarray
    import xarray as xr

#: The theorem every verdict rests on (docs/real_blade.md §2).
THEOREM = ("strong stability of the difference operator is necessary for robustness to small "
           "delays (Hale & Verduyn Lunel 2002); a proper law cannot lower a chain's gain "
           "(maximum modulus; Auriol et al., IEEE TAC 2018, |rho q| < 1)")

#: The grids of the unstable-spectrum check when none are given (the chains need none).
DIAGNOSTIC_NX = (48, 72)

#: Relative spread of the highest unstable frequency between the two finest grids below which
#: the unstable spectrum counts as converged (the count must agree exactly).
FREQUENCY_RTOL = 0.02


class Actuation(StrEnum):
    """How the blade is actuated.

    ``DISK_TORQUE``: the disk torque U through the disk ODE (st3), the root moment u1 the
    paper's functional of the state (the paper's actuation).  ``DISK_AND_ROOT_MOMENT``: U and
    an active root moment u1 (full plant).  ``DISK_AND_PASSIVE_DAMPER``: U with a passive
    root damper matched to the rotation wave, k = sqrt(mu) (full plant; not a clamped root).
    """

    DISK_TORQUE = "disk-torque"
    DISK_AND_ROOT_MOMENT = "disk-torque+root-moment"
    DISK_AND_PASSIVE_DAMPER = "disk-torque+matched-root-damper"


@dataclass(frozen=True)
class Chain(Record):
    """One high-frequency chain (module docstring).

    ``name``: ``"transverse"`` or ``"rotation"``; ``tip_reflection``, ``root_reflection``;
    ``transit_gain``: the round trip's attenuation (1: none); ``round_trip_time`` T;
    ``gain`` g = |tip root| transit (0 where Kelvin–Voigt damping removes the chain);
    ``abscissa``: ln(g)/T, or -1/tau with Kelvin–Voigt damping; ``formula``: how g is made.
    """

    name: str
    tip_reflection: float
    root_reflection: float
    transit_gain: float
    round_trip_time: float
    gain: float
    abscissa: float
    formula: str

    @property
    def strongly_stable(self) -> bool:
        return self.gain < 1.0


@dataclass(frozen=True)
class UnstableSpectrum(Record):
    """The open-loop eigenvalues with Re > 0 (d switched off) on each grid.

    ``nx``: the grids; ``count``, ``highest_frequency`` (largest |Im| among them, None if
    none), ``largest_real`` (None if none), ``largest_modulus`` (the bandwidth the unstable
    part needs, None if none) per grid; ``converged``: the count equal and the highest
    frequency within :data:`FREQUENCY_RTOL` on the two finest grids; ``growing``: the count
    grew with every refinement (an unstable chain: infinitely many)."""

    nx: tuple[int, ...]
    count: tuple[int, ...]
    highest_frequency: tuple[float | None, ...]
    largest_real: tuple[float | None, ...]
    largest_modulus: tuple[float | None, ...]
    converged: bool
    growing: bool


@dataclass(frozen=True)
class Verdict(Record):
    """Whether a delay-robust stabilising design can exist for ``actuation``.

    ``possible``: True, False; ``limiting_chain``: the chain that rules it out (None if
    possible); ``bandwidth``: the largest unstable |lambda| on the finest grid (what a
    design must reach; None if no unstable mode or possible is False); ``delay_estimate``:
    1/bandwidth, the delay at which the highest unstable mode lags one radian (an estimate,
    not a bound); ``period_estimate``: 2 x delay_estimate (a hold acts like a delay of h/2);
    ``reason``: one sentence; ``theorem``: :data:`THEOREM`."""

    actuation: Actuation
    possible: bool
    limiting_chain: str | None
    bandwidth: float | None
    delay_estimate: float | None
    period_estimate: float | None
    reason: str
    theorem: str = THEOREM


@dataclass(frozen=True)
class DiagnosticSummary(Record):
    """The diagnostic in scalars (one row of the envelope, one campaign case): the largest
    chain abscissa and round-trip gain, the unstable count on the finest grid and whether it
    converged, and the verdict of the best actuation the plant has (``possible``, its
    ``actuation``, ``bandwidth``, ``delay_estimate``, ``period_estimate``; None / "" where
    no actuation admits a delay-robust design)."""

    chain_abscissa: float
    round_trip_gain: float
    unstable_count: int
    highest_frequency: float | None
    converged: bool
    possible: bool
    actuation: str
    bandwidth: float | None
    delay_estimate: float | None
    period_estimate: float | None


@dataclass(frozen=True)
class Diagnostic(Record):
    """:func:`diagnose`'s answer: ``model`` (``"slender"`` or ``"timoshenko"``),
    ``chains``, ``chain_abscissa`` (the largest), ``round_trip_gain`` (the largest),
    ``spectrum`` (:class:`UnstableSpectrum`) and ``verdicts``."""

    model: str
    chains: tuple[Chain, ...]
    chain_abscissa: float
    round_trip_gain: float
    spectrum: UnstableSpectrum
    verdicts: tuple[Verdict, ...]

    def summary(self) -> DiagnosticSummary:
        """The scalars of :class:`DiagnosticSummary` (the first actuation that admits a
        delay-robust design, in the order of :class:`Actuation`)."""
        sp = self.spectrum
        best = next((v for v in self.verdicts if v.possible), None)
        return DiagnosticSummary(
            self.chain_abscissa, self.round_trip_gain, sp.count[-1], sp.highest_frequency[-1],
            sp.converged, best is not None, best.actuation.value if best else "",
            best.bandwidth if best else None, best.delay_estimate if best else None,
            best.period_estimate if best else None)

    def lines(self) -> list[str]:
        """The diagnostic as readable lines (``thermobeam params`` and ``spectrum``)."""
        out = [f"## can it be controlled robustly? ({self.model} plant; docs/real_blade.md)"]
        for c in self.chains:
            ab = f"{c.abscissa:+.6g}"
            out.append(f"  chain {c.name:10s} gain {c.gain:<10.6g} abscissa {ab:<12s} "
                       f"(T = {c.round_trip_time:.6g}; {c.formula})")
        sp = self.spectrum
        for nx, n, w in zip(sp.nx, sp.count, sp.highest_frequency, strict=True):
            freq = "-" if w is None else f"{w:.6g}"
            out.append(f"  unstable modes nx = {nx:4d}: {n:5d}, highest frequency {freq}")
        state = ("converged" if sp.converged else
                 "growing with the grid (infinitely many)" if sp.growing else "not converged")
        out.append(f"  unstable spectrum: {state}")
        for v in self.verdicts:
            word = "can exist" if v.possible else "cannot exist"
            out.append(f"  {v.actuation.value:32s} delay-robust design {word}: {v.reason}")
        out.append(f"  (theorem: {THEOREM})")
        return out


def _abscissa(gain: float, T: float) -> float:
    return float(np.log(gain) / T) if gain > 0 else float("-inf")


def slender_chain(scenario: Scenario) -> Chain:
    """The chain of the slender model (general form; module docstring).

    Parameters
    ----------
    scenario
        A blade or ``[system]`` scenario; its general-form ``q1``, ``eps1``, ``eps2``.

    Returns
    -------
    Chain
        ``"transverse"``: tip reflection 1, root -q1, T = eps1 + eps2.
    """
    sy = scenario.system
    T = sy.eps1 + sy.eps2
    g = abs(sy.q1)
    if scenario.blade is not None:
        b = scenario.blade
        formula = (f"q1 = r0 exp(k1_eff/s), r0 = {b.r0:.6g}, "
                   f"exp(k1_eff/s) = {np.exp(b.k1_eff / b.s):.6g}")
    else:
        formula = "q1 of [system]"
    return Chain("transverse", 1.0, -float(sy.q1), 1.0, T, g, _abscissa(g, T), formula)


def full_chains(model: TimoshenkoModel) -> tuple[Chain, Chain]:
    """The transverse and rotation chains of the full plant (module docstring).

    Parameters
    ----------
    model
        The full model: its ``k1``, ``Q2`` (through r0), ``alpha``, ``tau``, ``mu``, ``root``
        and ``root_damping``.

    Returns
    -------
    tuple of Chain
        ``(transverse, rotation)``; with ``tau > 0`` both have gain 0 and abscissa -1/tau.
    """
    s, m = model.s, model.m
    if model.tau > 0:  # Kelvin–Voigt: no transport chain, the spectrum accumulates at -1/tau
        kv = f"Kelvin-Voigt tau = {model.tau:.6g}: parabolic, no chain; spectrum -> -1/tau"
        return (Chain("transverse", 0.0, 0.0, 0.0, 2 * s, 0.0, -1.0 / model.tau, kv),
                Chain("rotation", 0.0, 0.0, 0.0, 2 * m, 0.0, -1.0 / model.tau, kv))
    if model.root == "clamped":
        root = -1.0
    else:
        kr = model.root_damping / m
        root = (1.0 - kr) / (1.0 + kr)
    tr_w = float(np.exp((model.k1 - model.alpha * model.eps) / s))
    tr_p = float(np.exp(-model.alpha * m))
    g_w = abs(model.r0) * tr_w
    g_p = abs(root) * tr_p
    return (Chain("transverse", model.r0, -1.0, tr_w, 2 * s, g_w, _abscissa(g_w, 2 * s),
                  "r0 exp((k1 - alpha eps)/s)"),
            Chain("rotation", 1.0, root, tr_p, 2 * m, g_p, _abscissa(g_p, 2 * m),
                  "(1 - k/m)/(1 + k/m) exp(-alpha m)"))


#: A mode counts as unstable when Re lambda > NEUTRAL_RTOL max(1, |lambda|): an undamped
#: chain (gain exactly 1) has its modes on the imaginary axis, which eigvals places at
#: +-1e-12 |lambda| or so; they are neutral, not unstable.
NEUTRAL_RTOL = 1e-8


def _unstable(A: np.ndarray) -> np.ndarray:
    lam = np.linalg.eigvals(A)
    return lam[lam.real > NEUTRAL_RTOL * np.maximum(1.0, np.abs(lam))]


def unstable_spectrum(scenario: Scenario, nx: tuple[int, ...]) -> UnstableSpectrum:
    """The open-loop unstable eigenvalues of the scenario's plant (``[model] kind``) on each
    grid of ``nx`` (the scenario's discretisation; dense eigenvalues of the d-off states).

    Parameters
    ----------
    scenario
        The scenario; the slender plant refuses Kelvin–Voigt damping
        (:meth:`~thermobeam.runs.scenario.Scenario.require_slender_plant`).
    nx
        The grids, coarsest first (each >= 4); convergence is judged on the last two.

    Returns
    -------
    UnstableSpectrum
    """
    nx = tuple(check.integer("nx", n, minimum=4) for n in nx)
    if not nx:
        raise ParameterError("nx", "needs at least one grid", nx)
    model = full_model(scenario) if scenario.model.kind == "timoshenko" else None
    if model is None:
        scenario.require_slender_plant()
    count, high, real, mod = [], [], [], []
    for n in nx:
        plant = build_plant(scenario, nx=n)
        if model is None:
            keep = np.r_[0:plant.layout.d.start]
            A = plant.operator
            A = (A.toarray() if hasattr(A, "toarray") else np.asarray(A))[np.ix_(keep, keep)]
        else:
            full = full_timoshenko_plant(model, plant.grid)
            A = np.asarray(full.A)[np.ix_(full.keep, full.keep)]
        u = _unstable(A)
        count.append(int(u.size))
        high.append(float(np.abs(u.imag).max()) if u.size else None)
        real.append(float(u.real.max()) if u.size else None)
        mod.append(float(np.abs(u).max()) if u.size else None)
    converged = growing = False
    if len(nx) >= 2:
        same = count[-1] == count[-2]
        if same and count[-1] == 0:
            converged = True
        elif same:
            converged = abs(high[-1] - high[-2]) <= FREQUENCY_RTOL * high[-1]
        growing = all(b > a for a, b in itertools.pairwise(count))
    return UnstableSpectrum(nx, tuple(count), tuple(high), tuple(real), tuple(mod),
                            converged, growing)


def _verdict(actuation: Actuation, chains: tuple[Chain, ...], sp: UnstableSpectrum) -> Verdict:
    bad = [c for c in chains if not c.strongly_stable]
    if bad:
        worst = max(bad, key=lambda c: c.gain)
        return Verdict(actuation, False, worst.name, None, None, None,
                       f"the {worst.name} chain's round-trip gain {worst.gain:.6g} >= 1 "
                       f"(abscissa {worst.abscissa:+.6g}): no proper law lowers it")
    if not sp.converged:
        return Verdict(actuation, False, None, None, None, None,
                       "every chain is strongly stable, but the unstable spectrum is not "
                       "converged on these grids: refine (--nx) before concluding")
    w = sp.largest_modulus[-1]
    if w is None:
        return Verdict(actuation, True, None, None, None, None,
                       "every chain is strongly stable and no mode is unstable")
    return Verdict(actuation, True, None, w, 1.0 / w, 2.0 / w,
                   f"every chain is strongly stable; {sp.count[-1]} unstable modes up to "
                   f"|lambda| = {w:.6g} (a finite-dimensional problem)")


def diagnose(scenario: Scenario, nx: tuple[int, ...] | None = None) -> Diagnostic:
    """The diagnostic of ``scenario``'s plant (module docstring): its chains in closed form,
    its open-loop unstable spectrum on the grids ``nx`` (default :data:`DIAGNOSTIC_NX`), and
    a verdict per actuation the plant has.

    Parameters
    ----------
    scenario
        Any scenario: a preset, a config file, a ``[system]``; ``[model] kind`` picks the
        slender or the full Timoshenko plant.
    nx
        The grids of the spectrum check (each >= 4).

    Returns
    -------
    Diagnostic
    """
    check.instance("scenario", scenario, Scenario, "a Scenario")
    if nx is None:
        nx = DIAGNOSTIC_NX
    sp = unstable_spectrum(scenario, tuple(nx))
    if scenario.model.kind == "timoshenko":
        model = full_model(scenario)
        chains = full_chains(model)
        verdicts = [_verdict(Actuation.DISK_TORQUE, chains, sp)]
        if model.root != "clamped":  # a clamped root has no moment to actuate or damp
            verdicts.append(_verdict(Actuation.DISK_AND_ROOT_MOMENT, chains, sp))
            matched = full_chains(model.with_(root_damping=model.m))
            # The matched damper changes the plant: its spectrum is the damped plant's.
            damped = (sp if model.root_damping == model.m else
                      unstable_spectrum(_with_root_damping(scenario, model.m), tuple(nx)))
            verdicts.append(_verdict(Actuation.DISK_AND_PASSIVE_DAMPER, matched, damped))
    else:
        chains = (slender_chain(scenario),)
        verdicts = [_verdict(Actuation.DISK_TORQUE, chains, sp)]
    worst = max(chains, key=lambda c: c.abscissa)
    return Diagnostic(scenario.model.kind, chains, worst.abscissa,
                      max(c.gain for c in chains), sp, tuple(verdicts))


def _with_root_damping(scenario: Scenario, k: float) -> Scenario:
    return scenario.with_overrides({"model": {"root_damping": float(k)}})


# --- the envelope: where a delay-robust design can exist ---------------------------------------

#: The envelope's axes in a campaign store of kind ``diagnostic``: the flow (the paper's
#: coefficients k1 = k2 = Q1 = Q2 zipped on one axis: 1 is the paper's flow), the material loss
#: factor and the rotary inertia (docs/real_blade/envelope.toml).
ENVELOPE_AXES = {"flow_scale": "scenario.k1", "loss_factor": "damping.loss_factor",
                 "mu": "run.mu"}


def check_envelope(kind: str, keys, where: str = "spec") -> None:
    """Refuse, before any work, a campaign that is not an envelope: its ``kind`` must be
    ``"diagnostic"`` and its axis (or store variable) ``keys`` must hold every axis of
    :data:`ENVELOPE_AXES`; ``where`` names what is checked in the error.

    Parameters
    ----------
    kind : str
        The campaign's kind.
    keys : iterable of str
        The campaign's axis keys, or the store's variable names.
    where : str
        The name the ParameterError gives (``"spec"``, ``"store"``).
    """
    if kind != "diagnostic":
        raise ParameterError(where, f"is a campaign of kind '{kind}': an envelope is of kind "
                             "'diagnostic' (docs/real_blade.md §3)")
    missing = [key for key in ENVELOPE_AXES.values() if key not in set(keys)]
    if missing:
        raise ParameterError(where, f"is not an envelope campaign: it has no axis {missing} "
                             "(docs/real_blade.md §3)")


def envelope_grid(store: xr.Dataset) -> xr.Dataset:
    """The cases of a ``diagnostic`` campaign store on the grid of :data:`ENVELOPE_AXES`
    (dimensions ``flow_scale``, ``loss_factor``, ``mu``): the variables of
    :class:`DiagnosticSummary`, a case missing from the product as NaN.

    Parameters
    ----------
    store
        The campaign store (``xarray.open_zarr``), with a coordinate per axis of
        :data:`ENVELOPE_AXES` along ``case``.

    Returns
    -------
    xarray.Dataset
    """
    check_envelope(store.attrs.get("campaign_kind", "diagnostic"), store.variables, "store")
    names = [f.name for f in fields(DiagnosticSummary)]
    ds = store[names].reset_coords(drop=True)
    for dim, key in ENVELOPE_AXES.items():
        ds = ds.assign_coords({dim: ("case", np.asarray(store[key].values, dtype=float))})
    ds = ds.set_index(case=list(ENVELOPE_AXES)).unstack("case")
    ds.attrs["description"] = ("where a delay-robust design can exist "
                               "(thermobeam.robustness.diagnostic; docs/real_blade.md §3)")
    return ds
