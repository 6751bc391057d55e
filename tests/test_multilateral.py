"""Multilateral coupling: the N x N modal map, its singular cases, and the scenario meeting the
stated bounds of each coupling."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from slidingmodes.control.hierarchy import solve_hierarchy
from slidingmodes.core.model import ModelState
from slidingmodes.errors import ParameterError
from slidingmodes.experiment.files import load_builtin
from slidingmodes.manifolds.base import Context
from slidingmodes.manifolds.multilateral import Topology, coupled_manifolds, modal_matrix

ALPHA = 20.0 / 3.0


def _J(top, gamma):
    mans = coupled_manifolds(top, ALPHA, 1.0, gamma=gamma, C_x=20.0, M_v=1.0, B_v=100.0)
    n = top.n
    sig = {s: np.zeros(1) for s in [top.operator_force(i) for i in range(top.n_masters)]
           + [top.environment_force(j) for j in range(top.n_slaves)]}
    ms = ModelState(np.eye(n), np.eye(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))
    ctx = Context(0.0, 1e-3, np.zeros(n), np.zeros(n), sig, ms)
    return np.vstack([m.evaluate(ctx, m.new_state()).J for m in mans])


@pytest.mark.parametrize("M,S,w,gamma", [(2, 1, (0.6, 0.4), 0.0), (1, 2, (), 0.0),
                                         (1, 2, (), ALPHA), (3, 1, (0.5, 0.3, 0.2), 0.0),
                                         (1, 3, (), 1.0), (1, 1, (), ALPHA)])
def test_hierarchy_is_the_nxn_modal_map(rng, M, S, w, gamma):
    top = Topology(M, S, w)
    J = _J(top, gamma)
    A = modal_matrix(top, ALPHA, gamma)
    assert_allclose(J, A, rtol=0, atol=0)
    masses = np.concatenate([rng.uniform(0.2, 0.5, M), rng.uniform(1e6, 4e6, S)])
    P = np.diag(1.0 / masses)
    for _ in range(4):
        target = rng.normal(size=top.n)
        sol = solve_hierarchy(P, [J], [target], rank_tol=1e-14)
        assert sol.levels[0].rank_loss == 0
        assert_allclose(sol.tau, masses * (np.linalg.inv(A) @ target), rtol=1e-8,
                        atol=1e-9 * masses.max())


@pytest.mark.parametrize("S", [1, 2, 3])
def test_determinant_and_the_singular_gamma(S):
    """One master, S slaves: |det A| = alpha^(S-1) |alpha + gamma|, singular at gamma = -alpha."""
    top = Topology(1, S)
    for gamma in (0.0, 1.0, ALPHA):
        assert_allclose(abs(np.linalg.det(modal_matrix(top, ALPHA, gamma))),
                        ALPHA ** (S - 1) * abs(ALPHA + gamma), rtol=1e-12)
    with pytest.raises(ParameterError, match="gamma") as ei:
        modal_matrix(top, ALPHA, -ALPHA)
    assert ei.value.field == "gamma"


def test_several_masters_have_unit_determinant_scaled_by_alpha():
    for M in (2, 3):
        top = Topology(M, 1)
        assert_allclose(abs(np.linalg.det(modal_matrix(top, ALPHA, 0.0))), ALPHA, rtol=1e-12)


def test_bad_topologies():
    with pytest.raises(ParameterError, match="weights"):
        Topology(2, 1, (0.7, 0.7))
    with pytest.raises(ParameterError, match="weights"):
        Topology(2, 1, (1.0,))
    with pytest.raises(ParameterError, match="n_masters"):
        Topology(0, 1)
    with pytest.raises(ParameterError, match="gamma"):
        modal_matrix(Topology(2, 1), ALPHA, 1.0)
    with pytest.raises(ParameterError, match="gamma"):
        load_builtin("multilateral").parameters({"gamma": 2.0})
    with pytest.raises(ParameterError, match="weight_1"):
        load_builtin("multilateral").parameters({"weight_1": 1.5})


#: the error bounds docs/bilateral.md states for every coupling (written out here, independent of
#: the preset's own table)
BOUNDS = {"rms_ex_free": 1e-6, "rms_ex_contact": 3e-6, "rms_eF_free": 0.2,
          "rms_eF_contact": 0.05, "max_eF_contact": 0.3}


@pytest.fixture(scope="module")
def run():
    # 8 s: both topologies reach their walls (shared slave at 6.3 s, dual slaves at 6.2 s)
    return load_builtin("multilateral").run({"duration": 8.0})


def test_multilateral_meets_the_stated_bounds(run):
    m = run.metrics
    for kind, errs in (("shared-slave", ("e_x", "e_F1", "e_F2")),
                       ("dual-slave", ("e_x1", "e_x2", "e_F"))):
        mk = m[kind]
        for e in errs:
            for k, bound in BOUNDS.items():
                if k in mk[e]:
                    assert mk[e][k] < bound, (kind, e, k, mk[e][k])
        for r in mk["peak_force_ratio"].values():
            assert abs(r - 1.0) < 0.02
        assert all(v > 0 for v in mk["contact_fraction"].values())
    assert m["all_pass"] is True


def test_forces_are_shared_by_the_weights(run):
    """In contact each operator feels w_i beta F_e (shared slave) and the operator of two slaves
    feels the sum (dual slave), measured from the true signals."""
    tr = run.trajectory
    c = tr["shared_F_e"] > 1.0
    for i, w in ((1, 0.6), (2, 0.4)):
        assert_allclose(tr[f"shared_F_h{i}"][c], w * tr["shared_F_e"][c], rtol=0.02, atol=0.05)
    c2 = (tr["dual_F_e1"] + tr["dual_F_e2"]) > 1.0
    assert_allclose(tr["dual_F_h"][c2], (tr["dual_F_e1"] + tr["dual_F_e2"])[c2], rtol=0.02,
                    atol=0.05)
