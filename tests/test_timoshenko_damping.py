"""Structural damping of the full Timoshenko plant (thermobeam.plant.timoshenko).

Truths:

* a manufactured solution of the damped (st0), (st1) and the damped boundary conditions in the
  original variables (tests/test_timoshenko.py ``Manufactured``: hand-coded derivatives, no
  grid matrix, no plant variable);
* the classical modal result for Rayleigh damping C = alpha M + tau K: with every coupling off
  and a hinged or clamped root (all boundary terms stiffness terms), each undamped frequency
  omega_n of the same beam (tests/timoshenko_reference.py, independent of the package) gives
  the eigenvalues lambda^2 + (alpha + tau omega_n^2) lambda + omega_n^2 = 0;
* the undamped plant's operator as it was before damping was added (SHA-256 of its bytes).
"""

from __future__ import annotations

import hashlib
import itertools

import numpy as np
import pytest

from test_timoshenko import GENERIC, Manufactured, _uncoupled
from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.plant.timoshenko import (
    KelvinVoigtPlant,
    TimoshenkoModel,
    TimoshenkoPlant,
    full_timoshenko_plant,
)
from timoshenko_reference import frequencies

DAMPED = {
    "viscous": TimoshenkoModel(**GENERIC, alpha=0.6),
    "viscous-damped-root": TimoshenkoModel(**GENERIC, alpha=0.6, root_damping=0.45),
    "kelvin-voigt": TimoshenkoModel(**GENERIC, tau=0.05),
    "kelvin-voigt-small": TimoshenkoModel(**GENERIC, tau=1e-3),
    "both-damped-root": TimoshenkoModel(**GENERIC, tau=0.05, alpha=0.6, root_damping=0.45),
    "kelvin-voigt-hinged": TimoshenkoModel(**GENERIC, tau=0.05, root="free-moment"),
    "kelvin-voigt-clamped": TimoshenkoModel(**GENERIC, tau=0.05, root="clamped"),
    "kelvin-voigt-hamilton": TimoshenkoModel(**{**GENERIC, "sigma": -1.0}, tau=0.5),
}


@pytest.mark.parametrize("name", sorted(DAMPED))
@pytest.mark.parametrize("lam", [1j * np.pi, 0.7 + 2.0j])
def test_damped_manufactured_solution_converges_spectrally(name, lam):
    mo = DAMPED[name]
    ms = Manufactured(mo, lam)
    nxs = (6, 10, 16)
    plants = [full_timoshenko_plant(mo, make_grid("chebyshev", n)) for n in nxs]
    assert all(isinstance(p, KelvinVoigtPlant) == (mo.tau > 0) for p in plants)
    errs = [ms.error(p) for p in plants]
    msg = f"{name}, lam = {lam}: errors {dict(zip(nxs, errs, strict=True))}"
    assert errs[0] > 1e-6, msg  # not trivially resolved
    assert errs[1] < 1e-2 * errs[0] and errs[2] < 1e-11, msg


@pytest.mark.parametrize("name", ["viscous", "kelvin-voigt"])
def test_the_damping_terms_are_seen_by_the_manufactured_check(name):
    # The damped solution is not one of the undamped plant: its error does not converge there.
    mo = DAMPED[name]
    ms = Manufactured(mo, 0.7 + 2.0j)
    err = ms.error(TimoshenkoPlant(mo.with_(alpha=0.0, tau=0.0), make_grid("chebyshev", 16)))
    assert err > 1e-3, err


#: SHA-256 of ``TimoshenkoPlant(...).A.tobytes()`` recorded from the plant before damping was
#: added (commit c490891), with this environment's numpy; a different BLAS may round
#: differently, and the digest is then to be re-recorded from that commit.
UNDAMPED_A_SHA256 = {
    ("generic", "chebyshev", 16):
        "897414276090f19b4d4bd2511f17790c7ea337d5ec2c2609500f0792432f5fbf",
    ("generic-damped-root", "chebyshev", 16):
        "6af54dc15a57bec1c6abc4f4083e26f0976d203c4b617c859621056cd28d1003",
    ("blade", "upwind", 40):
        "7325246e95ec311b2eb84f3223b7110bb37299cac5bb2ffffcb3df3175252a48",
}


def test_zero_damping_gives_the_undamped_operator_bit_for_bit():
    models = {"generic": TimoshenkoModel(**GENERIC),
              "generic-damped-root": TimoshenkoModel(**GENERIC, root_damping=0.45),
              "blade": TimoshenkoModel.from_blade(Blade())}
    for (name, kind, nx), digest in UNDAMPED_A_SHA256.items():
        mo = models[name].with_(alpha=0.0, tau=0.0)
        plant = full_timoshenko_plant(mo, make_grid(kind, nx))
        assert type(plant) is TimoshenkoPlant
        assert hashlib.sha256(plant.A.tobytes()).hexdigest() == digest, (name, kind, nx)
        assert np.array_equal(plant.A, TimoshenkoPlant(models[name], plant.grid).A)
        viscous = full_timoshenko_plant(mo.with_(alpha=1e-3), plant.grid)
        assert not np.array_equal(viscous.A, plant.A)  # the digest sees the damping


def _beam_eigenvalues(mo: TimoshenkoModel, nx: int) -> np.ndarray:
    P = full_timoshenko_plant(mo, make_grid("chebyshev", nx))
    L = P.layout
    beam = np.r_[0:L.u.start, L.X, L.Y]  # heat, disk and d are decoupled (I0 = R = 0)
    return np.linalg.eigvals(P.A[np.ix_(beam, beam)])


@pytest.mark.parametrize("root, reference_root", [("free-moment", "hinged"),
                                                  ("clamped", "clamped")])
@pytest.mark.parametrize("alpha, tau", [(0.5, 0.0), (0.0, 0.02), (0.3, 0.05), (0.0, 0.3)])
def test_uncoupled_damped_eigenvalues_match_the_rayleigh_closed_form(root, reference_root,
                                                                     alpha, tau):
    mo = _uncoupled(Blade(), root).with_(alpha=alpha, tau=tau)
    omega = frequencies(mo.eps, mo.mu, mo.b2, root=reference_root, count=6)
    ev = _beam_eigenvalues(mo, 40)
    errs = []
    for om in omega:  # both roots, under- or overdamped
        for lam in np.roots([1.0, alpha + tau * om**2, om**2]):
            errs.append(np.abs(ev - lam).min() / abs(lam))
    assert max(errs) < 1e-10, (omega, errs)
    # and nothing grows: the rightmost is the hinged rigid rotation (0, split by rounding)
    assert ev.real.max() < 1e-6


def test_the_paper_root_moment_is_not_modal_damping():
    # The paper's u1 is not a stiffness term: the Rayleigh closed form does not hold for it
    # (the check above would see a wrong boundary treatment).
    mo = _uncoupled(Blade(), "paper").with_(tau=0.02)
    omega = frequencies(mo.eps, mo.mu, mo.b2, root="hinged", count=3)
    ev = _beam_eigenvalues(mo, 40)
    lam = np.roots([1.0, mo.tau * omega[0] ** 2, omega[0] ** 2])[0]
    assert np.abs(ev - lam).min() > 1e-2 * abs(lam)


def test_damping_parameters_are_validated_with_their_key():
    for name in ("alpha", "tau"):
        for bad in (-1e-3, np.inf, np.nan):
            with pytest.raises(ParameterError, match=rf"\[model\] {name}"):
                TimoshenkoModel(**GENERIC, **{name: bad})
    kv = TimoshenkoModel(**GENERIC, tau=0.1)
    with pytest.raises(ParameterError, match=r"\[model\] tau"):
        TimoshenkoPlant(kv, make_grid("chebyshev", 8))  # the Riemann form would drop tau
    with pytest.raises(ParameterError, match="discretisation"):
        full_timoshenko_plant(kv, make_grid("upwind", 20))


def test_kelvin_voigt_views_of_the_manufactured_state():
    # Truths, by hand on the manufactured fields: (trm0), (trm1) with scaling (b) for the
    # projection; y = (xi(0), C X, DeltaT(0)); the root moment (1 + tau lam) Phi_x(1) =
    # u1 - k lam Phi(1) that the fields satisfy by construction; initial_state packs them.
    mo = DAMPED["both-damped-root"]
    lam = 0.7 + 2.0j
    ms = Manufactured(mo, lam)
    P = full_timoshenko_plant(mo, make_grid("chebyshev", 24))
    St = ms.state(P)
    x, N = P.grid.x, P.grid.N
    S = P.slender_projection() @ St
    xi = (mo.s * lam * ms.W(x) + ms.W1(x)) / mo.phi2(x)
    eta_g = (mo.s * lam * ms.W(x) - ms.W1(x)) / (mo.phi1(x) * mo.r0)
    assert np.allclose(S[:N], xi[:N], rtol=1e-12, atol=1e-12)
    assert np.allclose(S[N:2 * N], eta_g[1:], rtol=1e-12, atol=1e-12)
    assert np.allclose(S[2 * N:3 * N - 1], ms.T(x)[1:N])
    assert S[3 * N - 1] == ms.w and S[3 * N] == ms.X
    y = P.measurements(0.7) @ St
    assert np.allclose(y, [xi[0], 0.7 * ms.X, ms.T(0.0)], rtol=1e-12)
    moment = P.root_moment(St, P.u1_row @ St)
    assert abs(moment - ms.g * ms.P1(1.0)) < 1e-12 * abs(moment)
    assert abs(moment - (ms.u1() - mo.root_damping * lam * ms.P(1.0))) < 1e-12 * abs(moment)
    for part in (np.real, np.imag):
        packed = P.initial_state(*(part(f) for f in (
            lam * ms.W(x), ms.W1(x), lam * ms.P(x), ms.P1(x), ms.T(x))),
            part(ms.w), part(ms.X), part(ms.Y), part(ms.v))
        assert np.allclose(packed, part(St), rtol=1e-12, atol=1e-12)


def test_riemann_root_moment_of_the_manufactured_state():
    # The same truth on the undamped-structure plant (viscous damping, root damper).
    mo = DAMPED["viscous-damped-root"]
    ms = Manufactured(mo, 0.7 + 2.0j)
    P = full_timoshenko_plant(mo, make_grid("chebyshev", 24))
    St = ms.state(P)
    moment = P.root_moment(St, P.u1_row @ St)
    assert abs(moment - ms.P1(1.0)) < 1e-12 * abs(moment)


def test_kelvin_voigt_slender_limit_is_regular_and_matches_the_slender_plant():
    # The slender model with Kelvin-Voigt damping is the full Kelvin-Voigt plant's limit mu -> 0
    # (the damping makes the fast rotation subsystem parabolic and stable, so the limit is
    # regular, unlike the undamped one: docs/timoshenko.md). Independent truths: (a) the low
    # eigenvalues converge as mu falls (a factor 10 in mu changes them less each time); (b) they
    # equal the slender plant's (no Kelvin-Voigt; thermobeam.plant.semidiscrete, another
    # discretisation) shifted by the Rayleigh damping -tau w^2 / 2 of a mode of frequency w.
    import thermobeam as tb
    from thermobeam.robustness.implemented import full_model
    from thermobeam.runs.run import build_plant

    tau = 1e-3
    sc = tb.load_preset("real-blade").with_overrides({"damping": {"loss_factor": tau}})
    grid = make_grid("chebyshev", 32)

    def low(mu):
        pl = full_timoshenko_plant(full_model(sc).with_(mu=mu), grid)
        lam = np.linalg.eigvals(np.asarray(pl.A)[np.ix_(pl.keep, pl.keep)])
        real = lam[np.abs(lam.imag) < 1e-9][np.argmax(lam[np.abs(lam.imag) < 1e-9].real)]
        pair = lam[(lam.imag > 3) & (lam.imag < 7)]
        return real.real, pair[np.argmax(pair.real)]

    seq = [low(mu) for mu in (1e-3, 1e-4, 1e-5)]
    steps = [abs(b[1] - a[1]) for a, b in itertools.pairwise(seq)]
    assert steps[1] < 0.2 * steps[0], steps
    slender = sc.with_overrides({"damping": {"loss_factor": 0.0}, "model": {"kind": "slender"}})
    p = build_plant(slender, nx=32)
    keep = np.r_[0:p.layout.d.start]
    lam = np.linalg.eigvals(np.asarray(p.operator)[np.ix_(keep, keep)])
    s_real = lam[np.abs(lam.imag) < 1e-9].real.max()
    s_pair = lam[(lam.imag > 3) & (lam.imag < 7)]
    s_pair = s_pair[np.argmax(s_pair.real)]
    real, pair = seq[-1]
    assert real == pytest.approx(s_real, abs=2e-3)
    assert pair.imag == pytest.approx(s_pair.imag, rel=1e-3)
    shift = pair.real - s_pair.real
    assert shift == pytest.approx(-tau * abs(s_pair) ** 2 / 2, rel=0.2)
