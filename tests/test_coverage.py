"""The coverage check: at each scene's coverage points the error estimate bounds the true
error against the scene's exact or independent reference, and is within 10× of it (plus a
round-off floor). Slow points run under the ``slow`` marker."""

import pytest

from pde_granular.analysis.verdict import check
from pde_granular.coverage import coverage_points, judge, point_id, run_point

FAST = coverage_points(slow=False)
SLOW = coverage_points(slow=True)


def _assert_rows(rows):
    bad = [r for r in rows if not r["passed"]]
    assert not bad, "\n".join(f"{r['point']} {r['quantity']}: {r['reason']}" for r in bad)


@pytest.mark.parametrize("name,point", FAST, ids=[point_id(n, p) for n, p in FAST])
def test_coverage(name, point):
    _assert_rows(run_point(name, point))


@pytest.mark.slow
@pytest.mark.parametrize("name,point", SLOW, ids=[point_id(n, p) for n, p in SLOW])
def test_coverage_slow(name, point):
    _assert_rows(run_point(name, point))


def test_judge_rejects_small_and_wide_estimates():
    """The coverage rule itself: a too-small estimate, a too-wide one and an undetermined
    check all fail; a bound within 10× passes."""
    assert judge(check("x", 1.0, 1.1, 0.2))[0]
    assert not judge(check("x", 1.0, 1.1, 0.05))[0]  # estimate below the true error
    assert not judge(check("x", 1.0, 1.1, 5.0))[0]  # 50× the true error
    assert judge(check("x", 1.0, 1.0 + 1e-14, 1e-9), floor=1e-8)[0]  # round-off floor
    assert not judge(check("x", float("nan"), 1.0, 0.1))[0]  # undetermined
    explained = check("x", 1.0, 2.0, 0.1, explanation="the reference is the α → 0 limit")
    ok, _, reason = judge(explained)
    assert ok and reason.startswith("explained")
