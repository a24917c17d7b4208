"""Observer dynamics (obz)-(obd): separation and the error system (erz)-(erd).

Independent truth: the paper's error system, written out row by row here from (erz)-(erd),
and the separation identity (with ideal measurements the observer reproduces the plant when
S_hat = S, so the error obeys an autonomous system)."""

import numpy as np
import pytest

from mms import generic_test_plant
from thermobeam import ParameterError, SemiDiscretePlant, make_grid
from thermobeam.design.observer import ObserverDynamics, ObserverGains, measurement_map
from thermobeam.plant.semidiscrete import pde_right_hand_sides

GAINS = ObserverGains(Gamma_z=1.7, Gamma_eta=lambda x: 0.3 + x, Gamma_xi=lambda x: np.cos(x),
                      L_x=[[2.0], [1.0]], L_d=[[1.5], [0.5]])


@pytest.mark.parametrize("kind, N", [("chebyshev", 12), ("upwind", 20)])
def test_separation_and_error_system(kind, N):
    plant = SemiDiscretePlant(generic_test_plant(), make_grid(kind, N))
    obs = ObserverDynamics(plant, GAINS)
    sy, L, x = plant.system, plant.layout, plant.grid.x
    # Separation: A_o + B_y C_y = A exactly.
    assert np.abs(obs.A_o + obs.B_y @ measurement_map(plant) - plant.A).max() < 1e-12
    # Error system (erz)-(erd), assembled from the printed equations.
    S = L.size
    eye = np.eye(S)
    Exi = np.zeros((N + 1, S))
    Exi[:N] = eye[L.xi]
    Eeta = np.zeros((N + 1, S))
    Eeta[1:] = eye[L.eta]
    Ez, EX, Ed = eye[[L.z]], eye[L.X], eye[L.d]
    Exi[N] = -sy.q1 * Eeta[N] + sy.q0 * Ez[0]      # (eretab)
    Eeta[0] = 0.0                                   # (eretab): eta~(0) = 0
    Eu = np.zeros((N + 1, S))
    Eu[1:N] = eye[L.u]
    Eu[0] = sy.q[0] @ Ed + sy.p2[0] @ EX            # (eru)
    rxi, reta = pde_right_hand_sides(sy, plant.grid, Exi, Eeta, Eu, EX, Ed)
    rxi -= np.outer(np.cos(x), Exi[0]) / sy.eps2    # (erxi)
    reta -= np.outer(0.3 + x, Exi[0]) / sy.eps1     # (ereta)
    Lx, Ld = np.array([[2.0], [1.0]]), np.array([[1.5], [0.5]])
    Aerr = np.zeros((S, S))
    Aerr[L.xi], Aerr[L.eta] = rxi[:N], reta[1:]
    Aerr[L.u] = sy.kappa0 * (plant.grid.D2 @ Eu)[1:N]
    Aerr[L.z] = sy.c0 * Ez[0] + sy.cz * Exi[N] - 1.7 * Exi[0]            # (erz)
    Aerr[L.X] = (sy.A - Lx @ sy.C) @ EX                                   # (erx)
    Aerr[L.d] = (sy.Ad - Ld @ sy.q) @ Ed - Ld @ sy.p2 @ EX                # (erd)
    assert np.abs(obs.A_o - Aerr).max() < 1e-12 * np.abs(Aerr).max()
    # The composite in error coordinates is block triangular: e' = A_o e.
    A_c, B_c = obs.composite()
    T = np.block([[np.eye(S), np.zeros((S, S))], [-np.eye(S), np.eye(S)]])
    Ae = T @ A_c @ np.linalg.inv(T)
    assert np.abs(Ae[S:, :S]).max() < 1e-10 and np.abs((T @ B_c)[S:]).max() == 0


def test_bad_gains():
    plant = SemiDiscretePlant(generic_test_plant(), make_grid("chebyshev", 8))
    with pytest.raises(ParameterError, match="L_x"):
        ObserverDynamics(plant, ObserverGains(1.0, 0.0, 0.0, L_x=[[1.0]], L_d=[[1.0], [1.0]]))
    with pytest.raises(ParameterError, match="Gamma_xi"):
        ObserverDynamics(plant, ObserverGains(1.0, 0.0, lambda x: np.full(x.shape, np.nan),
                                              L_x=[[1.0], [1.0]], L_d=[[1.0], [1.0]]))
