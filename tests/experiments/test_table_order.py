"""The table runs its longest runs first, so that two workers finish close together."""

from itertools import combinations

from ghmpc.experiments.table import RUN_MINUTES, run_priority, table_points


def _greedy_makespan(points, workers: int = 2) -> float:
    """What the grid's runner does: the next run by priority goes to the first free worker."""
    free = [0.0] * workers
    for p in sorted(points, key=lambda p: -p.priority):
        i = free.index(min(free))
        free[i] += RUN_MINUTES[p.key]
    return max(free)


def _best_makespan(points) -> float:
    minutes = [RUN_MINUTES[p.key] for p in points]
    total, best = sum(minutes), float("inf")
    for r in range(len(minutes) + 1):
        for part in combinations(minutes, r):
            best = min(best, max(sum(part), total - sum(part)))
    return best


def test_the_paper_runs_on_two_workers_end_as_early_as_any_order_allows():
    points = table_points(controllers=("none", "nempc", "nempc-money", "rule"))
    assert len(points) == 8
    assert abs(_greedy_makespan(points) - _best_makespan(points)) < 1e-9
    first_two = {p.key for p in sorted(points, key=lambda p: -p.priority)[:2]}
    assert first_two == {("faithful", "nempc-money"), ("corrected", "nempc-money")}


def test_an_unlisted_nmpc_counts_as_its_variants_nempc():
    assert run_priority("faithful", "nempc-nolimit") == run_priority("faithful", "nempc")
    assert run_priority("corrected", "nempc-nolimit") > run_priority("corrected", "rule")
