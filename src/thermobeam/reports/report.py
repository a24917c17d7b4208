"""``report.md`` of ``thermobeam reproduce``: each figure of Sec. VI next to the paper's claim,
the numbers measured in this run and a verdict.

The verdicts are computed by :func:`verdicts` from the runs' figures of merit (each a
:class:`Verdict`: the claim, the measured value, the threshold it is held against, passed or
not, and why); :func:`write_report` only formats the summary it is given and these verdicts.
No number in the report's text is written here: every one is read from the summary.
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermobeam.io.records import Record
from thermobeam.runs.metrics import RunMetrics

if TYPE_CHECKING:
    from thermobeam.studies.reproduce import ReproduceSummary

#: A series "decays" within the run when its final value is below this fraction of its peak
#: (three decades), and "converges" when below this fraction of its initial value.
DECAY_FACTOR = 1e-3
#: A peak above this multiple of the initial value is reported as a transient growth.
TRANSIENT_FACTOR = 10.0
#: With d != 0, |X(T)| above this multiple of the d = 0 run's is a floor, not decay.
FLOOR_FACTOR = 100.0

CLAIMS = {
    "fig3": "“the states grow unbounded in the former case [open loop]” (Sec. VI-C)",
    "fig4": "“in the latter case [output feedback] the fast decay is achieved” (Sec. VI-C)",
    "fig5": "“the observer errors of xi(x,t), eta(x,t) are convergent to zero, i.e., the proposed "
            "observer converges to the actual plant for PDE states” (Sec. VI-C)",
    "fig6": "“the responses of u(x,t) under open loop control and output-feedback control are "
            "shown in Fig. 6” (no claim on u beyond boundedness: Theorem 3)",
    "fig7": "“the observer-based output-feedback control law U_of … under which … the angular "
            "velocity tracking error of the disk Delta omega(t) … the fast decay is observed”",
    "fig8": "“the tip vibration displacement X(t) … the fast decay is observed”; Theorem 3: "
            "X(t) -> 0 while the other states stay bounded",
    "fig9": "“the total energy of the overall physical model … decays fast under the proposed "
            "controller”; Remark: the energy decays to a bound set by the heat flux D_d",
    "d0": "without disturbance the whole state decays exponentially (Theorems 2 and 3, d = 0)",
}


@dataclass(frozen=True)
class Verdict(Record):
    """One claim of Sec. VI held against this run: ``key`` (the figure, or ``d0``), the
    ``claim`` checked, the ``quantity`` measured (a name of :mod:`thermobeam.runs.metrics`, or a
    ratio of two), its ``measured`` value, the ``threshold`` it is compared with, ``passed``
    (None: not applicable or not tested in this scenario) and the ``reason``, in words."""

    key: str
    claim: str
    quantity: str
    measured: float | None
    threshold: float | None
    passed: bool | None
    reason: str

    @property
    def status(self) -> str:
        """``Confirmed``, ``NOT confirmed`` or ``Not tested``."""
        return {True: "Confirmed", False: "NOT confirmed", None: "Not tested"}[self.passed]


def _g(v: Any, fmt: str = ".3g") -> str:
    if v is None:
        return "not reached"
    if isinstance(v, float):
        return format(v, fmt)
    return str(v)


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else math.inf if a > 0 else 0.0


def _transient(peak: float, initial: float) -> str:
    factor = _ratio(peak, initial)
    if factor > TRANSIENT_FACTOR:
        return f", after a transient growth to {_g(factor)} times its initial value"
    return ""


def _decay(key: str, claim: str, name: str, label: str, initial: float | None, peak: float,
           final: float) -> Verdict:
    """final < DECAY_FACTOR * peak: decayed by three decades from the peak within the run
    (the transient growth from ``initial`` said in the reason, where given)."""
    r = _ratio(final, peak)
    return Verdict(key, claim, f"{name}_final / {name}_peak", r, DECAY_FACTOR,
                   r < DECAY_FACTOR, f"{label} ends at {_g(r)} of its peak (criterion: below "
                   f"{_g(DECAY_FACTOR)})" + ("" if initial is None else _transient(peak, initial)))


def verdicts(runs: Mapping[str, RunMetrics]) -> list[Verdict]:
    """The verdicts on Sec. VI's claims from the metrics of ``reproduce``'s runs
    (``open-loop``, ``output-feedback``, ``output-feedback-d0``; ``state-feedback`` unused).

    fig3: the open loop's fitted rate of |X| > 0; fig4: the L2 norm of (xi, eta) under output
    feedback ends below DECAY_FACTOR of its peak; fig5: the (xi, eta) observer error ends
    below DECAY_FACTOR of its initial value (not applicable when it starts at 0); fig7 (blade
    only): Delta omega and the disk torque each end below DECAY_FACTOR of their peaks; fig8:
    |X(T)| < X_threshold with d != 0 (not tested when d(0) = 0), a floor when |X(T)| exceeds
    FLOOR_FACTOR times the d = 0 run's; fig9 (blade only): the energy ends below
    DECAY_FACTOR of its peak; d0: the plant state norm of the d = 0 run ends below
    DECAY_FACTOR of its initial value.

    Parameters
    ----------
    runs : Mapping of str to RunMetrics
        The metrics of the runs by name; ``open-loop``, ``output-feedback`` and
        ``output-feedback-d0`` must be present.

    Returns
    -------
    list of Verdict
        One verdict per claim, in the order fig3, fig4, fig5, fig7, fig8, fig9, d0.
    """
    ol, of, of0 = runs["open-loop"], runs["output-feedback"], runs["output-feedback-d0"]
    out: list[Verdict] = []

    rate = ol.X_rate_fit
    if math.isnan(rate):
        out.append(Verdict("fig3", CLAIMS["fig3"], "X_rate_fit", None, 0.0, None,
                           "no rate could be fitted to |X| of the open loop"))
    else:
        out.append(Verdict("fig3", CLAIMS["fig3"], "X_rate_fit", rate, 0.0, rate > 0,
                           f"|X| {'grows' if rate > 0 else 'decays'} at the fitted rate "
                           f"{rate:+.4g}" + ("" if rate > 0 else ": the open loop decays")))

    out.append(_decay("fig4", CLAIMS["fig4"], "xi_eta_norm", "the L2 norm of (xi, eta)",
                      of.xi_eta_norm_initial, of.xi_eta_norm_peak, of.xi_eta_norm_final))

    ob = of.observer
    if ob is None or ob.xi_eta_error_initial == 0:
        out.append(Verdict("fig5", CLAIMS["fig5"], "observer.xi_eta_error_final / initial", None,
                           DECAY_FACTOR, None, "not applicable: the observer starts without "
                           "an xi, eta error"))
    else:
        r = ob.xi_eta_error_final / ob.xi_eta_error_initial
        out.append(Verdict("fig5", CLAIMS["fig5"], "observer.xi_eta_error_final / initial", r,
                           DECAY_FACTOR, r < DECAY_FACTOR,
                           f"the (xi, eta) observer error ends at {_g(r)} of its initial value "
                           f"(criterion: below {_g(DECAY_FACTOR)})"))

    ph = of.physical
    if ph is None:
        out.append(Verdict("fig7", CLAIMS["fig7"], "physical.delta_omega_final / peak", None,
                           DECAY_FACTOR, None, "the system is not the blade"))
    else:
        w = _ratio(ph.delta_omega_final_rad_s, ph.delta_omega_peak_rad_s)
        tq = _ratio(ph.disk_torque_final_Nm, ph.disk_torque_peak_Nm)
        out.append(Verdict("fig7", CLAIMS["fig7"], "physical.delta_omega_final / peak", w,
                           DECAY_FACTOR, w < DECAY_FACTOR and tq < DECAY_FACTOR,
                           f"Delta omega ends at {_g(w)} and the disk torque at {_g(tq)} of "
                           f"their peaks (criterion: both below {_g(DECAY_FACTOR)})"))

    if of.d_initial == 0:
        out.append(Verdict("fig8", CLAIMS["fig8"], "X_final", of.X_final, of.X_threshold, None,
                           "d(0) = 0 in this scenario"))
    elif of.X_final >= of.X_threshold:
        out.append(Verdict("fig8", CLAIMS["fig8"], "X_final", of.X_final, of.X_threshold, False,
                           f"|X| is not below {_g(of.X_threshold)} at the end: NOT reached "
                           "within the horizon"))
    elif of.X_final > FLOOR_FACTOR * of0.X_final:
        out.append(Verdict("fig8", CLAIMS["fig8"], "X_final", of.X_final, of.X_threshold, True,
                           f"|X| falls below {_g(of.X_threshold)} with the disturbance, down to "
                           f"a floor of about {_g(of.X_final)} "
                           f"({_g(_ratio(of.X_final, of0.X_final))} times the d = 0 run's)"))
    else:
        out.append(Verdict("fig8", CLAIMS["fig8"], "X_final", of.X_final, of.X_threshold, True,
                           f"|X| falls below {_g(of.X_threshold)} with the disturbance"))

    if ph is None:
        out.append(Verdict("fig9", CLAIMS["fig9"], "physical.energy_final / peak", None,
                           DECAY_FACTOR, None, "the system is not the blade"))
    else:
        out.append(_decay("fig9", CLAIMS["fig9"], "energy", "the energy", ph.energy_initial,
                          ph.energy_peak, ph.energy_final))

    r = _ratio(of0.state_norm_final, of0.state_norm_initial)
    out.append(Verdict("d0", CLAIMS["d0"], "state_norm_final / state_norm_initial", r,
                       DECAY_FACTOR, r < DECAY_FACTOR,
                       f"the plant state norm of the d = 0 run ends at {_g(r)} of its initial "
                       f"value (criterion: below {_g(DECAY_FACTOR)}; fitted rate "
                       f"{of0.state_norm_rate_fit:+.4g})"))
    return out


def _verdict_line(v: Verdict) -> str:
    return f"*Verdict:* {v.status}: {v.reason}.\n"


def _fig(figures: dict, name: str, caption: str) -> str:
    p = figures.get(name)
    return f"![{caption}]({p.name})\n" if p is not None else f"*(figure {name} not written)*\n"


def _time_step(method: str, step: float) -> str:
    """The time integrator in words (the method's name as recorded and its internal step)."""
    words = {"radau": "the L-stable Radau IIA rational propagator (order 5) of the "
                      "semi-discrete LTI system",
             "radau-sparse": "the Radau IIA map (order 5) applied with sparse LU solves",
             "expm": "the exact exponential of the semi-discrete LTI system (up to round-off)",
             "expm-zoh": "the exact exponential with zero-order hold of the samples",
             "rk4": "explicit Runge-Kutta 4", "ivp": "scipy's solve_ivp"}
    how = words.get(method, method)
    return f"'{method}' ({how}, internal step {step:g})" if math.isfinite(step) else \
        f"'{method}' ({how}, adaptive step)"


@dataclass(frozen=True)
class _Report:
    """What the sections of :func:`write_report` read: the summary ``s``, its runs (``OL``,
    ``OF``, ``OF0``, ``SF``) and their metrics (``ol``, ``of``, ``of0``, ``sf``), the output
    feedback's design parts (``c``, ``o``, ``sp``), physical metrics (``ph``, ``ph0``), the
    verdicts ``V``, the full plant's ``model`` (None: the slender plant), the time unit ``tu``
    (s), the ``figures`` and whether the scenario is the paper's."""

    s: Any
    OL: Any
    OF: Any
    OF0: Any
    SF: Any
    ol: RunMetrics
    of: RunMetrics
    of0: RunMetrics
    sf: RunMetrics | None
    c: Any
    o: Any
    sp: Any
    ph: Any
    ph0: Any
    V: dict[str, Verdict]
    model: Any
    tu: float | None
    figures: dict[str, Path]
    paper: bool

    @classmethod
    def build(cls, s: ReproduceSummary, figures: dict[str, Path]) -> _Report:
        R = s.runs
        OL, OF, OF0, SF = (R["open-loop"], R["output-feedback"], R["output-feedback-d0"],
                           R.get("state-feedback"))
        of = OF.metrics
        des = OF.design
        ph = of.physical
        return cls(s, OL, OF, OF0, SF, OL.metrics, of, OF0.metrics,
                   SF.metrics if SF is not None else None, des.controller, des.observer,
                   des.spectrum, ph, OF0.metrics.physical,
                   {v.key: v for v in verdicts({k: run.metrics for k, run in R.items()})},
                   s.model, ph.time_unit_s if ph is not None else None, figures,
                   s.scenario == "paper")

    def rightmost(self, run: Any) -> float:
        """Of the loop as run: on the full plant, or the design's own."""
        return (run.model if self.model is not None
                else run.design.spectrum).rightmost_eigenvalue

    def below(self, m: RunMetrics) -> str:
        """When |X| falls below the threshold for good (and in ms for the blade)."""
        t = m.time_to_X_below_threshold
        if t is None:
            return f"is not below {_g(m.X_threshold)} at the end"
        return f"stays below {_g(m.X_threshold)} from t = {_g(t)}" + (
            f" ({_g(1e3 * t * self.tu)} ms)" if self.tu else "")


def _section_title(r: _Report) -> list[str]:
    s = r.s
    L: list[str] = []
    add = L.append
    add(f"# Sec. VI reproduced: scenario '{s.scenario}'\n")
    add(f"Generated by thermobeam {s.thermobeam_version} on "
        f"{datetime.date.today().isoformat()} (`thermobeam reproduce`). All numbers below are "
        "read from `summary.json` of this run; the data of every run are in "
        "`<run>/results.nc` (netCDF, xarray).\n")
    return L


def _section_model(r: _Report) -> list[str]:
    s, OF, model = r.s, r.OF, r.model
    L: list[str] = []
    add = L.append
    if model is not None:
        fm = OF.model
        own = " (the blade's own rho I)" if fm.mu == fm.mu_physical else ""
        source = ("the observer's estimate in the output-feedback runs and from the true "
                  "state in the state-feedback run" if model.u1_source == "estimate"
                  else "the true state")
        add("## Model: the full Timoshenko plant\n")
        add("Every run below is the slender design (Sec. III–IV, made with the rotary inertia "
            f"mu = 0, as in the paper) on the full Timoshenko blade: mu = {fm.mu:.6g}{own}, "
            f"root damping K = {fm.root_damping:g} (Phi_x(1) = u1 - K Phi_t(1)), the root moment "
            f"u1 computed from {source} (thermobeam.robustness.full_plant, docs/timoshenko.md). "
            "The paper's "
            "claims are made for the slender model: a claim NOT confirmed below is what the "
            "slender design does on the fuller physics, not a failure of the run. xi, eta, u, z, "
            "X, d are the slender model's variables of the full state; the energies are the "
            "full model's, rotary kinetic included.\n")
        for note in s.notes:
            add(f"* Note: {note}.")
        if s.notes:
            add("")
    return L


def _section_setting(r: _Report) -> list[str]:
    s, OF, ol, of, c, o, ph, tu, paper = r.s, r.OF, r.ol, r.of, r.c, r.o, r.ph, r.tu, r.paper
    L: list[str] = []
    add = L.append
    add("## Setting\n")
    add(f"* Grid: {OF.discretisation} collocation, nx = {OF.nx} (plant and observer); "
        f"controller kernels on nx = {c.kernel_nx} ({c.kernel_method}), observer kernels on "
        f"nx = {o.observer_nx}. Time: {_time_step(OF.time_method, OF.time_step)}; output every "
        f"dt = {OF.dt_out:g}.")
    add(f"* Design: c1bar = {c.c1bar:g}, K = {c.K}, L_z = {_g(o.L_z)}, L_x = {o.L_x}, "
        f"L_d = {o.L_d}, Gamma^z = {_g(o.Gamma_z)}"
        + (" (the paper prints only c1bar; the rest are thermobeam's documented defaults, "
           "docs/choices.md)." if paper else "."))
    if ph is not None:
        add(f"* Time is dimensionless, t = omega0* t*: one unit is {1e3 * tu:.4g} ms, so the "
            f"closed-loop horizon t = {_g(of.t_final)} is {1e3 * ph.t_final_s:.3g} ms. "
            f"Energies are in J (unit E* I*/L* = {ph.energy_unit_J:.4g} J).")
    add("* Resolution: thermobeam's docs/grid_independence.md measures how the paper "
        "blade's results change on finer grids and a halved cadence "
        "(`scripts/grid_independence.py`); rerun `reproduce --nx` to check another design.")
    if s.grid_warnings:
        add("* Grid warnings: " + "; ".join(s.grid_warnings) + ".")
    add(f"* Runs: open loop to t = {_g(ol.t_final)}; output feedback with the scenario's d(0) "
        f"and with d = 0, and state feedback, to t = {_g(of.t_final)}.\n")
    return L


def _section_spectrum(r: _Report) -> list[str]:
    OL, OF, SF, sp, model, paper = r.OL, r.OF, r.SF, r.sp, r.model, r.paper
    L: list[str] = []
    add = L.append
    add("## Spectrum of the semi-discrete loops (d switched off)\n")
    add("| operator | rightmost eigenvalue | design rate |")
    add("|---|---|---|")
    add(f"| open loop | {OL.design.spectrum.rightmost_eigenvalue:+.6g} | |")
    add(f"| state feedback A + B F | {sp.state_feedback_rightmost:+.6g} | "
        f"{sp.controller_design_rate:+.4g} (max(eig(A+BK), -c1bar)) |")
    add(f"| observer error A_o | {sp.observer_error_rightmost:+.6g} | "
        f"{sp.observer_design_rate:+.4g} (max(c0 - L_z, eig(A - L_x C), eig(A_d - L_d q))) |")
    add(f"| plant + observer, error coordinates | {sp.rightmost_eigenvalue:+.6g} | separation: "
        "the slower of the two above |")
    if model is not None:
        for label, run in (("open loop", OL), ("state feedback", SF), ("output feedback", OF)):
            if run is not None:
                add(f"| {label} on the full plant (mu = {run.model.mu:.4g}) | "
                    f"{run.model.rightmost_eigenvalue:+.6g} | the slender design's, above |")
    add("")
    if paper:
        add("(The same loop written in (S, S_hat) is badly conditioned on the blade: `eigvals` "
            "of that matrix gives other, wrong numbers; docs/output_feedback.md.)\n")
    return L


def _section_fig3(r: _Report) -> list[str]:
    OL, ol, V, figures, rightmost = r.OL, r.ol, r.V, r.figures, r.rightmost
    L: list[str] = []
    add = L.append
    add("## Fig. 3 — open loop\n")
    add(f"*Paper:* {CLAIMS['fig3']}.\n")
    add(f"*Measured:* fitted rate of |X| {ol.X_rate_fit:+.4g} (rightmost eigenvalue "
        f"{rightmost(OL):+.6g}); |X({_g(ol.t_final)})| = "
        f"{_g(ol.X_final)}, state norm {_g(ol.state_norm_initial)} -> "
        f"{_g(ol.state_norm_final)}.\n")
    add(_verdict_line(V["fig3"]))
    add(_fig(figures, "fig3_open_loop_xi_eta", "open-loop xi and eta"))
    return L


def _section_fig4(r: _Report) -> list[str]:
    of, of0, V, figures = r.of, r.of0, r.V, r.figures
    L: list[str] = []
    add = L.append
    add("## Fig. 4 — output feedback, xi and eta\n")
    add(f"*Paper:* {CLAIMS['fig4']}.\n")
    add(f"*Measured:* the L2 norm of (xi, eta) goes from {_g(of.xi_eta_norm_initial)} to "
        f"{_g(of.xi_eta_norm_final)} at t = {_g(of.t_final)} and peaks at "
        f"{_g(of.xi_eta_norm_peak)} ({_g(_ratio(of.xi_eta_norm_peak, of.xi_eta_norm_initial))} "
        f"times its initial value). With d = 0 the norm ends at {_g(of0.xi_eta_norm_final)} "
        f"(fitted rate {of0.xi_eta_norm_rate_fit:+.4g}); with d != 0 Theorem 3 bounds what the "
        "persistent heat flux forces through the thermal moment, it does not remove it.\n")
    add(_verdict_line(V["fig4"]))
    add(_fig(figures, "fig4_output_feedback_xi_eta", "output-feedback xi and eta"))
    return L


def _section_fig5(r: _Report) -> list[str]:
    of, sp, V, model, figures = r.of, r.sp, r.V, r.model, r.figures
    L: list[str] = []
    add = L.append
    add("## Fig. 5 — observer errors\n")
    add(f"*Paper:* {CLAIMS['fig5']}.\n")
    ob = of.observer
    add(f"*Measured:* the norm of the whole observer error (xi, eta, u, z, X, d) goes from "
        f"{_g(ob.error_initial)} to {_g(ob.error_final)} (ratio {_g(ob.error_ratio)}), fitted "
        f"rate {ob.error_rate_fit:+.4g} against the error operator's rightmost eigenvalue "
        f"{sp.observer_error_rightmost:+.4g}"
        + (" (on the full plant the error is also driven by the plant's difference from the "
           "slender model the observer copies)" if model is not None else "")
        + ". The (xi, eta) part of the error goes from "
        f"{_g(ob.xi_eta_error_initial)} (peak {_g(ob.xi_eta_error_peak)}) to "
        f"{_g(ob.xi_eta_error_final)}.\n")
    add(_verdict_line(V["fig5"]))
    add(_fig(figures, "fig5_observer_errors", "observer errors"))
    return L


def _section_fig6(r: _Report) -> list[str]:
    ol, ph, ph0, figures = r.ol, r.ph, r.ph0, r.figures
    L: list[str] = []
    add = L.append
    add("## Fig. 6 — u, open loop versus output feedback\n")
    add(f"*Paper:* {CLAIMS['fig6']}.\n")
    if ph is not None:
        add(f"*Measured:* max |Delta T| is {_g(ol.physical.delta_T_peak_K)} K in the open loop "
            f"(to t = {_g(ol.t_final)}, growing with X through u(0) = q d + p2 X) and "
            f"{_g(ph.delta_T_peak_K)} K under output feedback, where it ends at "
            f"{_g(ph.delta_T_final_K)} K, and at {_g(ph0.delta_T_final_K)} K with d = 0.\n")
    add(_fig(figures, "fig6_u_open_vs_closed", "u open versus closed loop"))
    return L


def _section_fig7(r: _Report) -> list[str]:
    of, ph, ph0, V, figures = r.of, r.ph, r.ph0, r.V, r.figures
    L: list[str] = []
    add = L.append
    add("## Fig. 7 — U_of and Delta omega\n")
    add(f"*Paper:* {CLAIMS['fig7']}.\n")
    if ph is not None:
        add(f"*Measured:* peak |U_of| = {_g(ph.U_beam_peak)} (dimensionless U of (st3)), a "
            f"peak disk torque of {_g(ph.disk_torque_peak_Nm)} N m; at t = {_g(of.t_final)} "
            f"the torque is {_g(ph.disk_torque_final_Nm)} N m. Delta omega peaks at "
            f"{_g(ph.delta_omega_peak_rad_s)} rad/s and ends at "
            f"{_g(ph.delta_omega_final_rad_s)} rad/s (with d = 0: torque "
            f"{_g(ph0.disk_torque_final_Nm)} N m and Delta omega "
            f"{_g(ph0.delta_omega_final_rad_s)} rad/s at the end). The model is linear, so "
            "the amplitudes scale with the initial data.\n")
    else:
        add(f"*Measured:* peak |U_of| = {_g(of.U_peak)}, final {_g(of.U_final)}.\n")
    add(_verdict_line(V["fig7"]))
    add(_fig(figures, "fig7_U_of_delta_omega", "U_of and Delta omega"))
    return L


def _section_fig8(r: _Report) -> list[str]:
    of, of0, sf, ph, V, figures, below = r.of, r.of0, r.sf, r.ph, r.V, r.figures, r.below
    L: list[str] = []
    add = L.append
    add("## Fig. 8 — tip displacement X(t)\n")
    add(f"*Paper:* {CLAIMS['fig8']}.\n")
    text = "*Measured:*"
    if ph is not None:
        text += (f" tip displacement {_g(of.X_initial * ph.length_unit_m)} m at t = 0, peak "
                 f"{_g(ph.tip_displacement_peak_m)} m, {_g(ph.tip_displacement_final_m)} m at "
                 f"t = {_g(of.t_final)}.")
    text += (f" The dimensionless |X| starts at {_g(of.X_initial)}, peaks at {_g(of.X_peak)}, "
             f"{below(of)} and is {_g(of.X_final)} at t = {_g(of.t_final)} (fitted rate "
             f"{of.X_rate_fit:+.4g}). With d = 0: peak {_g(of0.X_peak)}, {below(of0)}, final "
             f"{_g(of0.X_final)}.")
    if sf is not None:
        text += (f" Under state feedback (true state): peak {_g(sf.X_peak)}, {below(sf)}, "
                 f"final {_g(sf.X_final)}.")
    add(text + "\n")
    if V["fig8"].passed and of.X_final > FLOOR_FACTOR * of0.X_final:
        add("A floor with d != 0 is what the exact law would cancel; on the paper's blade it is "
            "the controller kernels' discretisation error and falls as design.kernel_nx grows "
            "(docs/output_feedback.md of thermobeam).\n")
    add(_verdict_line(V["fig8"]))
    add(_fig(figures, "fig8_tip_displacement", "tip displacement"))
    return L


def _section_fig9(r: _Report) -> list[str]:
    of, ph, ph0, V, model, figures = r.of, r.ph, r.ph0, r.V, r.model, r.figures
    L: list[str] = []
    add = L.append
    if ph is not None:
        add("## Fig. 9 — total energy\n")
        add(f"*Paper:* {CLAIMS['fig9']}.\n")
        if model is not None:
            add("(The full model's energy: transverse and rotary kinetic, bending, shear, disk.)\n")
        add(f"*Measured:* E(0) = {_g(ph.energy_initial_J)} J, peak {_g(ph.energy_peak_J)} J, "
            f"E({_g(of.t_final)}) = {_g(ph.energy_final_J)} J (E(T)/E(0) = "
            f"{_g(ph.energy_ratio)}); with d = 0, E(T)/E(0) = {_g(ph0.energy_ratio)} (fitted "
            f"rate {ph0.energy_rate_fit:+.4g}, twice the state's: E is quadratic).\n")
        add(_verdict_line(V["fig9"]))
        add(_fig(figures, "fig9_energy", "energy"))
    return L


def _section_decay(r: _Report) -> list[str]:
    OF0, of0, V, figures, rightmost = r.OF0, r.of0, r.V, r.figures, r.rightmost
    L: list[str] = []
    add = L.append
    add("## No disturbance (d = 0): exponential decay of everything\n")
    ob0 = of0.observer
    add(f"The plant state norm goes from {_g(of0.state_norm_initial)} to "
        f"{_g(of0.state_norm_final)} (fitted rate {of0.state_norm_rate_fit:+.4g}), the "
        f"observer error changes by a factor {_g(ob0.error_ratio)} (rate "
        f"{ob0.error_rate_fit:+.4g}), "
        f"|U_of| to {_g(of0.U_final)}; the slowest mode of the loop is "
        f"{rightmost(OF0):+.4g}.\n")
    add(_verdict_line(V["d0"]))
    add(_fig(figures, "fig10_d0_decay", "d = 0 decay"))
    return L


def _section_physical(r: _Report) -> list[str]:
    ph, figures = r.ph, r.figures
    L: list[str] = []
    add = L.append
    if ph is not None:
        add("## Physical units (output feedback, the scenario's d(0))\n")
        add("| quantity | peak | at the end |")
        add("|---|---|---|")
        for label, peak, final in (
                ("tip displacement (m)", ph.tip_displacement_peak_m, ph.tip_displacement_final_m),
                ("Delta omega (rad/s)", ph.delta_omega_peak_rad_s, ph.delta_omega_final_rad_s),
                ("root moment (N m)", ph.root_moment_peak_Nm, ph.root_moment_final_Nm),
                ("disk torque (N m)", ph.disk_torque_peak_Nm, ph.disk_torque_final_Nm),
                ("max_x Delta T (K)", ph.delta_T_peak_K, ph.delta_T_final_K),
                ("energy (J)", ph.energy_peak_J, ph.energy_final_J)):
            add(f"| {label} | {_g(peak)} | {_g(final)} |")
        add("")
        add(_fig(figures, "fig11_physical_units", "physical units"))
    return L


def _section_study(r: _Report) -> list[str]:
    s, figures = r.s, r.figures
    L: list[str] = []
    add = L.append
    st = s.study
    if st:
        add("## Design study\n")
        add(f"Output feedback to t = {_g(st.t_final)} (output every {_g(st.dt_out)}), one "
            "parameter changed at a time from the default design (marked *). 'time to |X| < "
            f"{_g(st.X_threshold)}' is the time after which |X| stays below it.\n")
        add("Design rate: the slower of the controller's max(eig(A + B K), -c1bar) and the "
            "observer's; rightmost eigenvalue: of the semi-discrete loop (error coordinates). "
            "Peak |U_of| is the general-form input U_g; the torque is in N m.\n")
        add("| parameter | value | design rate | rightmost eig. | peak abs X | peak abs U_of | "
            "peak torque (N m) | time to abs X < thr. | abs X(T) | status |")
        add("|---|---|---|---|---|---|---|---|---|---|")
        for r in st.rows:
            m, rsp = r.metrics, r.spectrum
            p = m.physical if m is not None else None
            add(f"| {r.parameter} | {r.value}{' *' if r.default else ''} | "
                f"{_g(rsp.design_rate if rsp else None, '+.4g')} | "
                f"{_g(rsp.rightmost_eigenvalue if rsp else None, '+.4g')} | "
                f"{_g(m.X_peak if m else None)} | {_g(m.U_peak if m else None)} | "
                f"{_g(p.disk_torque_peak_Nm if p else None)} | "
                f"{_g(m.time_to_X_below_threshold if m else None)} | "
                f"{_g(m.X_final if m else None)} | {r.status} |")
        add("")
        add(_fig(figures, "fig12_design_study", "design study"))
    return L


def _section_timing(r: _Report) -> list[str]:
    s = r.s
    L: list[str] = []
    add = L.append
    tm = s.timing
    parts = [(k.removesuffix("_s"), v) for k, v in tm.to_dict().items() if v is not None]
    if parts:
        add("## Timing\n")
        add(", ".join(f"{k} {v:.2f} s" for k, v in parts) + "\n")
    return L


def write_report(path: str | Path, summary: ReproduceSummary, figures: dict[str, Path]) -> Path:
    """Write the report of a ``reproduce`` summary; ``figures`` maps names to written files.

    Parameters
    ----------
    path : str or Path
        The Markdown file written (overwritten if it exists).
    summary : ReproduceSummary
        The ``reproduce`` summary (its runs, design, study and timings); a full-plant summary
        (with ``model``) reports the runs on the full Timoshenko plant.
    figures : dict of str to Path
        The figure files by name (e.g. ``"fig3_open_loop_xi_eta"``), linked by file name; a
        missing one is noted as not written.

    Returns
    -------
    Path
        ``path``.
    """
    r = _Report.build(summary, figures)
    sections = (_section_title, _section_model, _section_setting, _section_spectrum,
                _section_fig3, _section_fig4, _section_fig5, _section_fig6, _section_fig7,
                _section_fig8, _section_fig9, _section_decay, _section_physical,
                _section_study, _section_timing)
    Path(path).write_text("\n".join(line for section in sections for line in section(r)) + "\n")
    return Path(path)
