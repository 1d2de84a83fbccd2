"""The LMI design: verified residuals, infeasibility, the paper's printed gains, and the FTB certificate."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

import ftmas_env
from ftmas_env import design
from ftmas_env.errors import DesignInfeasibleError
from ftmas_env.rewards import FTBSpec
from ftmas_env.scenarios.paper import paper_data
from ftmas_env.systems import AgentModel


def test_observer_design_satisfies_lmi_12(paper):
    obs = design.design_observer(paper.agent)
    assert obs.solver in design.SOLVERS and obs.kappa == 1.0
    assert np.allclose(obs.P1, obs.P1.T) and np.linalg.eigvalsh(obs.P1)[0] > 0
    lhs = paper.agent.A.T @ obs.P1 + obs.P1 @ paper.agent.A - paper.agent.C.T @ paper.agent.C + np.eye(4)
    assert np.linalg.eigvalsh(lhs)[-1] < 0 and np.isclose(np.linalg.eigvalsh(lhs)[-1], obs.lmi_max_eig)
    assert np.allclose(obs.G, 0.5 * np.linalg.inv(obs.P1) @ paper.agent.C.T)
    assert obs.condition_number < 100 and np.abs(obs.G).max() < 10  # well conditioned, moderate G


def test_integrator_chain_needs_a_larger_kappa():
    sc = ftmas_env.get_scenario("chain3-v0")
    with pytest.raises(DesignInfeasibleError, match=r"LMI \(12\)"):
        design.design_observer(sc.agent, kappa=1.0)
    obs = design.design_observer(sc.agent)
    assert obs.kappa > 1 and obs.lmi_max_eig < 0


def test_undetectable_pair_raises_naming_the_lmi():
    agent = AgentModel(A=[[1.0, 0.0], [0.0, -1.0]], B=[[1.0], [0.0]], C=[[0.0, 1.0]], F=[[0.0], [1.0]],
                       Phi=[[0.0]], check_assumptions=False)
    with pytest.raises(DesignInfeasibleError, match=r"LMI \(12\).*undetectable"):
        design.design_observer(agent)


def test_sliding_mode_lmis_verified(paper):
    sm = design.design_sliding_mode(paper.agent, paper.ftb, alpha=0.01, T1=1.0, mu=0.1)
    a, ftb = paper.agent, paper.ftb
    Q2, Q3 = np.linalg.inv(sm.P2), np.linalg.inv(sm.P3)
    assert np.allclose(sm.K, -a.B.T @ sm.P2) and np.allclose(sm.L, a.B.T @ Q2)
    assert np.linalg.eigvalsh(design.lmi39(a, Q2, Q3, 0.01, sm.L))[-1] < 0
    assert np.linalg.eigvalsh(sm.P2 - ftb.R / 2)[0] > 0 and np.linalg.eigvalsh(ftb.R / sm.mu1 - sm.P2)[0] > 0
    assert np.linalg.eigvalsh(np.eye(a.r) / sm.mu2 - sm.P3)[0] > 0
    # (55) with the mu (T - T1) term, by hand
    lhs = ftb.c1 / sm.mu1 + ftb.delta / sm.mu2 + 0.1 * (ftb.T - 1.0)
    assert lhs < math.exp(-0.01 * (ftb.T - 1.0)) * sm.c2 / 2 * (1 + 1e-6)
    assert all(v < 0 for v in sm.lmi_max_eig.values())
    ok, _ = design.check_c2(sm, ftb.__class__(c1=ftb.c1, c2=sm.c2 * 1.01, T=ftb.T, R=ftb.R, delta=ftb.delta), T1=1.0)
    assert ok
    ok, _ = design.check_c2(sm, ftb.__class__(c1=ftb.c1, c2=sm.c2 * 0.9, T=ftb.T, R=ftb.R, delta=ftb.delta), T1=1.0)
    assert not ok


def test_certified_c2_grows_with_the_parameter_error_term(paper):
    base = design.certify_c2(paper.agent, paper.ftb)
    with_mu = design.certify_c2(paper.agent, paper.ftb, mu=0.5)
    assert with_mu.c2 > base.c2 and 1e-3 <= base.alpha <= 1.0


def test_paper_printed_gains():
    sc = ftmas_env.get_scenario("paper-v0")
    rep = design.printed_gain_report(sc.agent, paper_data()["paper_printed_gains"], sc.ftb.R)
    assert 0.45 < rep["P1 asymmetry max|P1 - P1^T|"] < 0.55  # not symmetric
    assert rep["G residual vs 1/2 P1^-1 C^T (printed P1)"] < 1e-4  # G was computed from the printed P1
    assert rep["G residual vs 1/2 sym(P1)^-1 C^T"] > 0.1
    assert rep["LMI (12) lambda_max with sym(P1)"] < -1.0  # its symmetric part satisfies (12)
    assert rep["K residual vs -B^T P2"] < 1e-4 and rep["(40) R/2 < P2: lambda_min(R^-1/2 P2 R^-1/2) - 1/2"] > 0
    assert rep["(39) best lambda_max with printed P2"] < 0


def test_bounds_forms():
    sc = ftmas_env.get_scenario("paper-v0")
    P1 = design.design_observer(sc.agent).P1
    topo = sc.topology
    T1c = design.observer_settling_bound(P1, topo, d1=5.0, V1_0=10.0)
    T1p = design.observer_settling_bound(P1, topo, d1=5.0, V1_0=10.0, form="printed")
    lam_max = np.linalg.eigvalsh(P1)[-1]
    h_min = topo.eigenvalues_H()[0]
    lam2 = 2 * 5.0 * math.sqrt(h_min * np.linalg.eigvalsh(P1)[0])
    assert np.isclose(T1c, 2 * lam_max * math.log((math.sqrt(10.0) / lam_max + lam2) / lam2))
    assert T1p > 0 and T1c > 0
    assert design.observer_settling_bound(P1, topo, d1=50.0, V1_0=10.0) < T1c  # larger d1, faster
    P2 = np.eye(4) * 0.5
    s = np.array([[0.3], [-0.6]])
    beta = (sc.agent.B.T @ np.linalg.solve(P2, sc.agent.B)).item()  # B^T P2^-1 B
    assert np.isclose(design.reaching_time_bound(s, sc.agent.B, P2, 0.1), 0.6 / beta / 0.1)
    assert np.isclose(design.reaching_time_bound(s, sc.agent.B, P2, 0.1, form="printed"),
                      2 * np.linalg.norm(s) / ((1 / beta) * 0.1))
    with pytest.raises(ValueError, match="form"):
        design.d1_condition(P1, topo, sc.agent, 1.0, 1.0, 1.0, form="other")


def test_design_for_is_cached_and_serializable():
    sc = ftmas_env.get_scenario("paper-distributed-v0")
    d1 = design.design_for(sc)
    assert design.design_for(ftmas_env.get_scenario("paper-distributed-v0")) is d1
    data = json.loads(d1.to_json())
    assert data["observer"]["P1"] == d1.observer.P1.tolist() and data["scenario_id"] == "paper-distributed-v0"
    assert d1.T1_bound > 0 and d1.sliding.c2 > sc.ftb.c1


def _random_agent(seed: int, unstable: bool) -> AgentModel:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    A = rng.standard_normal((n, n))
    shift = np.linalg.eigvals(A).real.max()
    A = A - (shift + (-0.5 if unstable else 0.5)) * np.eye(n)
    B = rng.standard_normal((n, 1))
    C = rng.standard_normal((2, n))
    F = rng.standard_normal((n, 2)) * 0.3
    return AgentModel(A=A, B=B, C=C, F=F, Phi=[[0.0, 1.0], [-1.0, 0.0]], check_assumptions=False)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), unstable=st.booleans())
def test_random_systems_either_verified_or_clear_error(seed, unstable):
    agent = _random_agent(seed, unstable)
    ftb = FTBSpec(c1=1.0, c2=10.0, T=10.0, R=np.eye(agent.n), delta=1.0)
    try:
        obs = design.design_observer(agent)
    except DesignInfeasibleError as exc:
        assert "LMI (12)" in str(exc)
    else:
        lhs = design.lmi12(agent.A, agent.C, obs.P1, obs.kappa)
        assert np.linalg.eigvalsh(lhs)[-1] < 0 and np.linalg.eigvalsh(obs.P1)[0] > 0
    try:
        sm = design.design_sliding_mode(agent, ftb, alpha=0.2)
    except DesignInfeasibleError as exc:
        assert "(39)-(41)" in str(exc)
    else:
        Q2, Q3 = np.linalg.inv(sm.P2), np.linalg.inv(sm.P3)
        assert np.linalg.eigvalsh(design.lmi39(agent, Q2, Q3, 0.2, sm.L))[-1] < 0
        # K stabilizes: (A + B K) is Hurwitz, as (39) implies
        assert np.linalg.eigvals(agent.A + agent.B @ sm.K).real.max() < 0.2 / 2 + 1e-9


@pytest.mark.parametrize("scenario_id", ["paper-v0", "chain3-v0"])
def test_ftb_certificate_holds_in_simulation(scenario_id):
    """Sliding dynamics (38) from random admissible starts stay below the certified c2 on [T1, T]."""
    sc = ftmas_env.get_scenario(scenario_id)
    a = sc.agent
    T1, T = 0.0, 10.0
    theta_bound = 0.3
    mu = theta_bound**2  # one agent, ||Gamma0|| = 1
    ftb = FTBSpec(c1=2.0, c2=100.0, T=T, R=np.eye(a.n), delta=1.0)
    sm = design.certify_c2(a, ftb, T1=T1, mu=mu)
    E = design.unmatched_projector(a.B, sm.L) @ a.F
    Acl = a.A + a.B @ sm.K
    rng = np.random.default_rng(0)
    dt = 0.01
    ldr = sc.leader
    Mz = np.block([[Acl, E, np.zeros((a.n, ldr.s))],
                   [np.zeros((a.r, a.n)), a.Phi, np.zeros((a.r, ldr.s))],
                   [np.zeros((ldr.s, a.n + a.r)), ldr.S]])
    step = expm(Mz * dt)
    worst = 0.0
    for _ in range(20):
        e = rng.standard_normal(a.n)
        e *= math.sqrt(ftb.c1) * rng.uniform(0.5, 1.0) / np.linalg.norm(e)
        w = rng.standard_normal(a.r)
        w *= math.sqrt(ftb.delta) / np.linalg.norm(w)
        th = rng.standard_normal(ldr.q)
        th *= theta_bound / np.linalg.norm(th)
        z = np.r_[e, w, ldr.v0]
        for _ in range(int((T - T1) / dt)):
            v = z[a.n + a.r:]
            # the theta~ input is Gamma0^T theta~ held over the step (piecewise constant)
            z = step @ z + np.r_[dt * a.B @ (ldr.gamma(v) @ th), np.zeros(a.r + ldr.s)]
            worst = max(worst, float(z[: a.n] @ ftb.R @ z[: a.n]))
    assert worst < sm.c2


@pytest.mark.slow
def test_scs_certifies_the_design_that_clarabel_certifies():
    sc = ftmas_env.get_scenario("paper-rl-v0")
    clarabel, scs = design.design_for(sc, solver="CLARABEL"), design.design_for(sc, solver="SCS")
    assert scs.observer.solver == scs.sliding.solver == "SCS"
    assert scs.observer.kappa == clarabel.observer.kappa == 1.0 and scs.observer.lmi_max_eig < 0
    assert all(v < 0 for v in scs.sliding.lmi_max_eig.values())
    assert clarabel.sliding.c2 <= scs.sliding.c2 < 2 * clarabel.sliding.c2  # both certified, Clarabel's tighter


def test_a_solver_failure_is_no_proof_of_infeasibility_and_names_clarabel(monkeypatch, paper):
    monkeypatch.setitem(design.SOLVER_OPTIONS, "SCS", {"max_iters": 5})
    monkeypatch.setattr(design, "_PROBLEMS", design._BoundedCache(design.CACHE_SIZE))  # no warm start from before
    clarabel = "no proof of infeasibility.*Clarabel certifies these LMIs more reliably: give solver=None or 'CLARABEL'"
    with pytest.raises(DesignInfeasibleError, match=r"LMI \(12\) has no verified solution for any kappa.*" + clarabel):
        design.design_observer(paper.agent, solver="SCS")
    with pytest.raises(DesignInfeasibleError, match=r"LMIs \(39\)-\(41\) at each alpha in \[0.001, 1\]: no verified "
                                                    r"solution \(solvers SCS\), which is " + clarabel):
        design.certify_c2(paper.agent, paper.ftb, solver="SCS")
    undetectable = AgentModel(A=[[1.0, 0.0], [0.0, -1.0]], B=[[1.0], [0.0]], C=[[0.0, 1.0]], F=[[0.0], [1.0]],
                              Phi=[[0.0]], check_assumptions=False)
    with pytest.raises(DesignInfeasibleError, match=r"is infeasible for every kappa.*infeasible \(solvers CLARABEL"):
        design.design_observer(undetectable)  # Clarabel's certificate: a proof


def test_every_public_design_function_has_numpydoc_sections():
    import inspect

    public = [f for name, f in vars(design).items() if inspect.isfunction(f) and not name.startswith("_")
              and f.__module__ == design.__name__]
    assert len(public) >= 15
    for f in public:
        doc = inspect.getdoc(f)
        assert "Parameters\n----------" in doc and "Returns\n-------" in doc, f.__name__
