"""Speed of the LMI design (README, speed table). Writes speed_design.json (where: see
``benchmarks.speed_results``).

For agents of order n = 2 .. 8 (integrator chains and the paper's agent): the observer LMI (12) with
its conditioning bisection, plus the alpha search of Theorem 2 (``certify_c2``), timed warm (cvxpy
already loaded and the problem compiled once) and cold (a fresh process, cvxpy's first use included).
The LMIs are of the agent's size, so the time does not depend on N: the full ``design_for`` is timed at
N = 100 and N = 10,000 as well (it adds the eigenvalues of H).

Run: ``python benchmarks/speed_design.py``
"""

from __future__ import annotations

import subprocess
import sys
import time
import warnings

import ftmas_env
from benchmarks.speed_results import options, write_results
from ftmas_env import design
from ftmas_env.scenarios.integrator_chain import chain_agent

COLD = """
import time, warnings
warnings.filterwarnings("ignore")
t = time.perf_counter()
import ftmas_env
from ftmas_env import design
sc = ftmas_env.get_scenario("paper-v0")
t0 = time.perf_counter()
design.design_observer(sc.agent)
design.certify_c2(sc.agent, sc.ftb)
print(time.perf_counter() - t0)
"""


def agent_design_seconds(agent, ftb) -> float:
    t = time.perf_counter()
    design.design_observer(agent)
    design.certify_c2(agent, ftb)
    return time.perf_counter() - t


def main(argv=None) -> None:
    args = options(__doc__, argv)
    warnings.filterwarnings("ignore")
    import numpy as np

    from ftmas_env.rewards import FTBSpec

    results = {"warm_seconds_by_order": {}, "design_for_seconds_by_N": {}}
    paper = ftmas_env.get_scenario("paper-v0")
    agent_design_seconds(paper.agent, paper.ftb)  # compile once
    results["warm_seconds_by_order"]["paper n=4"] = agent_design_seconds(paper.agent, paper.ftb)
    for order in range(2, 9):
        agent = chain_agent(order)
        ftb = FTBSpec(c1=1.0, c2=10.0, T=20.0, R=np.eye(order), delta=1.0)
        agent_design_seconds(agent, ftb)
        results["warm_seconds_by_order"][f"chain n={order}"] = agent_design_seconds(agent, ftb)
    for N in (100, 10_000):
        sc = ftmas_env.get_scenario("paper-large-v0", n_agents=N)
        t = time.perf_counter()
        design.design_for(sc)
        results["design_for_seconds_by_N"][N] = time.perf_counter() - t
    cold = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, check=True)
    results["cold_seconds_paper_first_design_in_a_process"] = float(cold.stdout.strip().splitlines()[-1])
    results["target_seconds"] = 1.0
    write_results("speed_design", results, args.out)


if __name__ == "__main__":
    main()
