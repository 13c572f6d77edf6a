"""benchmarks/bench_quality.py's verdict: the matched pairs of an ensemble, their median, and
IPOPT's spread around its unperturbed run (docs/control.md, "Quality")."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).parents[2] / "benchmarks" / "bench_quality.py"


def load_bench(name: str):
    """A script of benchmarks/ as a module (its own imports resolved from that folder, as
    when it runs)."""
    spec = importlib.util.spec_from_file_location(name, BENCH.with_name(f"{name}.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(BENCH.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(BENCH.parent))
    return module


def _bench():
    return load_bench("bench_quality")


def _row(money: float, net: float, conv: float = 1.0, cpu: float = 1.0) -> dict:
    return {"money_total_eur": money, "net_eur": net, "money_without_solver_energy_eur": money,
            "lettuce_revenue_eur": 70.0, "energy_actuators_kwh": 4.0, "converged_share": conv,
            "solver_cpu_s": cpu}


def test_the_target_is_judged_on_the_median_pair_and_the_reference_spread_is_recorded():
    b = _bench()
    runs = {  # a lottery at a regime switch: one pair lands on different branches
        0.0: {"hpipm": _row(20.0, -5.0), "ipopt": _row(20.01, -5.01, cpu=6.0)},
        1e-10: {"hpipm": _row(20.0, -5.0, conv=0.996), "ipopt": _row(20.0, -5.0, cpu=6.0)},
        -1e-10: {"hpipm": _row(20.0, -5.0), "ipopt": _row(19.0, -6.0, cpu=6.0)},
    }
    s = b.summarise(runs)
    assert [p["eps"] for p in s["pairs"]] == [-1e-10, 0.0, 1e-10]
    assert s["median_relative_difference"]["net_eur"] == pytest.approx(0.01 / 5.01)
    assert s["max_relative_difference"]["net_eur"] == pytest.approx(1.0 / 6.0)
    assert s["ipopt_spread"]["net_eur"] == pytest.approx(0.99 / 5.01)
    assert s["ipopt_range"]["net_eur"] == [-6.0, -5.0]
    assert s["net_met"] and s["money_met"]
    assert s["fast_converged_min"] == 0.996 and s["converged_met"]
    assert s["solver_cpu_ratio_ipopt_over_fast"] == pytest.approx(6.0)
    assert s["unperturbed"]["relative_difference"]["money_total_eur"] == pytest.approx(0.01 / 20.01)


def test_a_median_beyond_the_target_is_not_met_and_an_unfinished_pair_is_left_out():
    b = _bench()
    runs = {0.0: {"hpipm": _row(20.0, -5.0), "ipopt": _row(20.5, -5.5)},
            1e-9: {"ipopt": _row(20.0, -5.0)}}  # its fast run not finished yet
    s = b.summarise(runs)
    assert len(s["pairs"]) == 1
    assert not s["money_met"] and not s["net_met"]
    assert s["ipopt_spread"]["net_eur"] == pytest.approx(0.5 / 5.5)
    assert b.summarise({1e-9: {"ipopt": _row(20.0, -5.0)}}) == {"pairs": []}


def _plan_bench():
    return load_bench("bench_plan_quality")


class _Answer:
    def __init__(self, u, objective, status="Solve_Succeeded"):
        self.u, self.status, self.converged = u, status, status.startswith("Solve_Succeeded")
        self.fallback, self.cpu_time_s = False, 0.01
        self.info = {} if objective is None else {"objective": objective}


class _Fixed:
    """A controller that answers from a list and remembers what it was told."""

    name, horizon = "fake", 3

    def __init__(self, answers):
        self.answers, self.told, self.u_prev = list(answers), [], None

    def reset(self, x0, u_prev):
        self.u_prev = u_prev

    def decide(self, k, x, forecast):
        self.told.append((k, x, forecast, self.u_prev))
        return self.answers[k]

    def get_state(self):
        return {"u_prev": self.u_prev}

    def set_state(self, state):
        self.u_prev = state["u_prev"]


def test_the_shadow_answers_the_applied_trajectory_and_is_told_the_applied_input():
    import numpy as np

    b = _plan_bench()
    ref = _Fixed([_Answer(np.full(4, 10.0), -100.0), _Answer(np.full(4, 20.0), -100.0),
                  _Answer(np.full(4, 30.0), -100.0)])
    fast = _Fixed([_Answer(np.full(4, 10.0), -100.0 + 1e-6),   # the same plan
                   _Answer(np.full(4, 50.0), -99.0),            # a worse local optimum
                   _Answer(np.full(4, 30.0), None, "Maximum_Iterations_Exceeded")])
    sh = b.Shadowed(ref, fast)
    sh.reset(np.zeros(11), np.zeros(4))
    applied = [sh.decide(k, np.full(11, k), "fc") for k in range(3)]
    assert [a.u[0] for a in applied] == [10.0, 20.0, 30.0]  # the reference's decisions
    assert [t[1][0] for t in fast.told] == [0, 1, 2] and fast.told[2][2] == "fc"
    assert fast.told[1][3][0] == 10.0 and fast.told[2][3][0] == 20.0  # told what was applied
    s = b.summarise(sh.steps)
    assert (s["steps"], s["compared"], s["same_plan"], s["fast_worse"], s["fast_better"]) == (3, 2, 1, 1, 0)
    assert s["steps_fast_worse"] == [1] and s["objective_gap_sum_worse"] == pytest.approx(1.0)
    assert s["steps_du_over_1pt"] == 1 and s["both_converged"] == 2


@pytest.mark.parametrize("content", ["not json", "[1, 2]", '{"net_eur": 1}', None])
def test_an_out_that_is_not_a_quality_file_is_refused_and_left_as_it_was(tmp_path, capsys,
                                                                          content):
    b = _bench()
    target = tmp_path / "mine"
    if content is None:
        target.mkdir()  # a folder of the user's
    else:
        target.write_text(content)
    with pytest.raises(SystemExit) as e:
        b._kept(target)
    assert e.value.code == 2
    assert "is not a quality results file" in capsys.readouterr().err
    assert target.is_dir() if content is None else target.read_text() == content


def test_a_quality_file_at_out_is_kept_and_a_missing_one_is_empty(tmp_path):
    b = _bench()
    assert b._kept(tmp_path / "new.json") == {}
    (tmp_path / "q.json").write_text('{"target_rel": 0.005, "day_ahead": {"days": 3}}')
    assert b._kept(tmp_path / "q.json")["day_ahead"] == {"days": 3}
