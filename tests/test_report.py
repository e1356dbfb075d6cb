"""The reproduction report from a synthetic set of scene results: the quantities table
(paper value, ours ± error, status by analysis.check), shared wall time counted once, the
strict-JSON summary and the CSV, per-scene corrections and deviations, the work–precision
page, and the paper-values table against the registry."""

import csv
import json
import math

import pytest

from pde_granular.analysis.verdict import attach_checks, check
from pde_granular.paper_values import PAPER_VALUES, SCENE_NOTES, lookup
from pde_granular.plotting import best_per_target, pareto_front
from pde_granular.report import (
    QUANTITY_FIELDS,
    load_notes,
    note_titles,
    quantity_rows,
    scene_wall_times,
    write_report,
)
from pde_granular.report_html import slug
from pde_granular.scenes import load_all


def _results():
    """Scene results in the shape run_scene returns, with chosen numbers."""
    front = {
        "scene": "front",
        "params": {"delta": 0.3},
        "front_speed": 0.2828,
        "error_estimate": 1e-3,
        "wall_time_s": 2.0,
    }
    attach_checks(front, check("front_speed", 0.2828, (1 - 0.6) / math.sqrt(2), 1e-3))
    bif = {
        "scene": "couette-bifurcation",
        "params": {"S0": 0.1},
        "W_sliding_edge": 2.875,
        "W_bistable_high": 3.5,
        "error_estimate": 0.125,
        "sweep_wall_time_s": 20.0,
        "sweep_shared": False,
        "wall_time_s": 21.0,
    }
    stress = {
        "scene": "couette-stress",
        "params": {"S0": 0.1},
        "error_estimate": 2e-5,
        "sweep_wall_time_s": 20.0,
        "sweep_shared": True,
        "wall_time_s": 0.5,
    }
    attach_checks(stress, check("S_final[up, W=4.25]", 0.71509, 0.71508, 1.5e-5))
    gap = {
        "scene": "velocity-gap",
        "params": {},
        "V0": 0.3558,
        "V0_error": 2e-5,
        "V0_simulated": 0.30,  # far from the paper's 0.35 ± 0.01: disagrees
        "V0_simulated_error": 0.001,
        "error_estimate": 2e-5,
        "wall_time_s": 3.0,
    }
    drum = {
        "scene": "drum-branch",
        "params": {"s0": 100.0},
        "hopf_omega": 0.0298,
        "hopf_omega_error_estimate": 1e-4,
        "error_estimate": 1e-4,
        "wall_time_s": 1.0,
        "work_precision": [
            {"scheme": "A", "solver": "euler", "resolution": n, "wall_s": 0.1 * n}
            | {"error": 1e-2 / n, "reference": "BVP"}
            for n in (1, 2, 4)
        ]
        + [
            {"scheme": "B", "solver": "rk", "resolution": n, "wall_s": 0.3 * n}
            | {"error": 1e-3 / n**2, "reference": "BVP"}
            for n in (1, 2)
        ]
        + [{"scheme": "B", "solver": "rk", "resolution": 8, "wall_s": 1.0, "error": None}],
    }
    toy = {"scene": "shear-3d", "params": {}, "error_estimate": 0.1, "wall_time_s": 0.25}
    return {r["scene"]: r for r in (front, bif, stress, gap, drum, toy)}


NAMES = [
    "couette-bifurcation",
    "couette-stress",
    "drum-branch",
    "front",
    "shear-3d",
    "velocity-gap",
]


def _row(rows, scene, key):
    return next(r for r in rows if r["scene"] == scene and r["key"] == key)


def test_quantity_rows_status_and_values():
    rows = quantity_rows(NAMES, _results())
    assert all(set(QUANTITY_FIELDS) <= set(r) for r in rows)
    front = _row(rows, "front", "front_speed")
    assert front["paper"] == pytest.approx(0.4 / math.sqrt(2))  # the formula at δ = 0.3
    assert front["paper_kind"] == "formula" and front["status"] == "agrees"
    assert front["error"] == 1e-3  # taken from the scene's check of the same quantity
    # |2.875 − 2.6| = 0.275 > 0.125 + 0.05: disagrees, and the package knows why
    low = _row(rows, "couette-bifurcation", "W_sliding_edge")
    assert low["status"] == "explained" and "Hopf" in low["explanation"]
    assert _row(rows, "couette-bifurcation", "W_bistable_high")["status"] == "agrees"
    assert _row(rows, "velocity-gap", "V0")["status"] == "agrees"  # 0.3558 vs 0.35 ± 0.01
    sim = _row(rows, "velocity-gap", "V0_simulated")
    assert sim["status"] == "disagrees" and "exceeds" in sim["reason"]
    # a bound: Ω_c < 0.004 in the paper, ours 0.0298 ± 1e-4
    assert _row(rows, "drum-branch", "hopf_omega")["status"] == "explained"
    # no paper number: the scene's error estimate, no reference
    toy = [r for r in rows if r["scene"] == "shear-3d"]
    assert len(toy) == 1 and toy[0]["paper"] is None and toy[0]["status"] == "undetermined"
    # the largest W of the steady Couette runs against the lower bound √(½ + S0²)
    s = [r for r in rows if r["scene"] == "couette-stress"][0]
    assert s["ours"] == 0.71509 and s["status"] == "agrees"
    assert s["paper"] == pytest.approx(math.sqrt(0.51))


def test_bound_that_is_violated_disagrees():
    res = _results()
    res["couette-stress"]["checks"][0]["value"] = 0.70  # below √(½ + S0²) = 0.714
    rows = quantity_rows(["couette-stress"], res)
    assert rows[0]["status"] == "disagrees"


def test_shared_work_counted_once():
    res = _results()
    walls = scene_wall_times(NAMES, res)
    assert walls["couette-stress"]["shared_with"] == "couette-bifurcation"
    assert walls["couette-stress"]["shared_wall_time_s"] == 20.0
    assert walls["couette-bifurcation"]["shared_wall_time_s"] is None
    rows = quantity_rows(NAMES, res)
    column = sum(r["wall_time_s"] for r in rows if r["wall_time_s"] is not None)
    assert column == pytest.approx(sum(r["wall_time_s"] for r in res.values()))
    # one wall time per scene, on its first row
    assert sum(r["wall_time_s"] is not None for r in rows) == len(NAMES)


def test_write_report_files(tmp_path):
    res = _results()
    summary = write_report(tmp_path, res, {}, quick=True, names=NAMES, coverage_wall_time_s=4.0)
    assert summary["total_wall_time_s"] == pytest.approx(summary["scenes_wall_time_s"] + 4.0)
    text = (tmp_path / "summary.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    q = data["quantities"]
    assert {"scene", "quantity", "units", "paper", "ours", "error", "status"} <= set(q[0])
    with (tmp_path / "summary.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(q) and list(table[0]) == list(QUANTITY_FIELDS)
    index = (tmp_path / "index.md").read_text()
    assert "NOTES.md" not in index and "shared/" not in index
    assert "## Corrections to the paper" in index
    # each scene lists its corrections as links to the report's own copy of the item
    assert "[paper note 1](#paper-note-1)" in index and "### Paper note 1" in index
    assert "`docs/paper-notes.md#note-1`" in index
    assert "### Deviations found in couette-bifurcation" in index
    assert f"[explained](#{slug('Deviations found in couette-bifurcation')})" in index
    assert "Rerun: `pde-granular run front --quick --outdir front --out front/trajectory.h5`" in (
        index
    )
    assert "+20.0 shared sweep, counted in couette-bifurcation" in index
    # work–precision page: plot, table, CSV
    assert (tmp_path / "drum-branch" / "work_precision.png").stat().st_size > 5000
    with (tmp_path / "drum-branch" / "work_precision.csv").open() as fh:
        wp = list(csv.DictReader(fh))
    assert len(wp) == 6 and wp[0]["scheme"] == "A"
    assert "### Work–precision: drum-branch" in index
    assert "| 1e-03 | B | rk | 1 | 0.3 | 1.00e-03 |" in index
    assert "1 runs without a positive error or time are not drawn" in index
    html = (tmp_path / "index.html").read_text()
    assert html.count('<table class="sortable">') >= 3
    assert '<span class="explained">explained</span>' in html


def test_pareto_front_and_targets():
    rows = _results()["drum-branch"]["work_precision"]
    front = pareto_front(rows)
    # A: 0.1 s 1e-2, 0.2 s 5e-3, 0.4 s 2.5e-3; B: 0.3 s 1e-3, 0.6 s 2.5e-4. A at n=4 is
    # beaten by B at n=1 (faster and more accurate); the run without an error is left out
    assert [(r["scheme"], r["resolution"]) for r in front] == [
        ("A", 1),
        ("A", 2),
        ("B", 1),
        ("B", 2),
    ]
    best = best_per_target(rows, targets=[1e-2, 5e-3, 1e-3, 1e-4])
    assert [b["row"]["wall_s"] if b["row"] else None for b in best] == [
        pytest.approx(0.1),
        pytest.approx(0.2),
        pytest.approx(0.3),
        None,
    ]


def test_paper_values_table_matches_the_registry():
    scenes = load_all()
    for pv in PAPER_VALUES:
        if pv.scene not in scenes:
            continue  # a scene of another module not loaded here
        sc = scenes[pv.scene]
        assert pv.relation in ("=", ">", "<", "is"), pv
        assert pv.where, pv
        if isinstance(pv.key, str):
            # the key's first part is a result name the scene could return; its params
            # appear in the label placeholders
            assert pv.key.split("[")[0].split(".")[0], pv
        for part in ("{p[",):
            for name in pv.quantity.split(part)[1:]:
                assert name.split("]")[0] in sc.defaults, (pv.scene, name)
    for name, items in SCENE_NOTES.items():
        if name in scenes:
            assert tuple(scenes[name].notes) == items, name
    notes = load_notes()
    assert all(i in notes for items in SCENE_NOTES.values() for i in items)
    titles = note_titles(notes)
    assert titles[1].startswith("Eq. (lvl)") and "<a id" not in notes[1]


def test_lookup_paths():
    r = {"a": {"b": [1, {"c": 5}]}, "delta": [0.8, 1.0]}
    assert lookup(r, "a.b[1].c") == 5 and lookup(r, "delta[1]") == 1.0
    assert lookup(r, "a.x", "missing") == "missing" and lookup(r, "delta[5]") is None


def test_scene_groups_keep_shared_work_together_longest_first():
    from pde_granular.report import RUN_TOGETHER, _scene_groups

    names = ["couette", "couette-bifurcation", "couette-stress", "front"]
    groups = _scene_groups(names, {"front": 5.0, "couette-bifurcation": 20.0})
    assert list(RUN_TOGETHER[0]) in groups  # reused work runs in one worker, in order
    assert groups[0] == list(RUN_TOGETHER[0])  # the longest group first
    assert sorted(n for g in groups for n in g) == sorted(names)


@pytest.mark.parametrize("bad", [0, -1, "two", 1.5, ""])
def test_jobs_must_be_a_positive_integer(bad):
    from pde_granular.errors import ParameterError
    from pde_granular.report import resolve_jobs

    with pytest.raises(ParameterError, match="jobs"):
        resolve_jobs(bad)
    assert resolve_jobs("auto") >= 1 and resolve_jobs(3) == 3


def test_reproduce_in_two_workers_gives_the_same_numbers(tmp_path):
    """Scenes run in spawned workers (NUMBA_NUM_THREADS split between them) report the
    same numbers as in one process; only wall times differ."""
    from pde_granular.report import reproduce

    only = ["front", "velocity-profile"]
    out = {}
    for jobs in (1, 2):
        d = tmp_path / f"jobs{jobs}"
        assert reproduce(d, quick=True, only=only, quiet=True, coverage=False, jobs=jobs) == 0
        out[jobs] = json.loads((d / "summary.json").read_text())

    def numbers(obj, path=""):
        if isinstance(obj, dict):
            for k, v in obj.items():
                if "wall" not in k and k not in ("trajectory", "figures"):
                    yield from numbers(v, f"{path}/{k}")
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                yield from numbers(v, f"{path}/{i}")
        elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
            yield path, obj

    one = dict(numbers(out[1]["results"]))
    two = dict(numbers(out[2]["results"]))
    assert one.keys() == two.keys() and len(one) > 10
    assert all(one[k] == two[k] for k in one), [k for k in one if one[k] != two[k]][:5]


def test_work_precision_groups_by_reference(tmp_path):
    """Runs measured against different references get separate plots and Pareto tables:
    an accurate run of one quantity must not make the other quantity's runs look
    dominated."""
    from pde_granular.report import work_precision_section

    rows = [
        {"scheme": "a", "solver": "s", "resolution": n, "wall_s": w, "error": e, "reference": ref}
        for ref, pts in {
            "flux of a uniform layer": [(8, 0.1, 1e-1), (16, 0.2, 1e-2)],
            "h of a wave": [(15, 1.0, 5e-1), (30, 2.0, 2e-1)],
        }.items()
        for n, w, e in pts
    ]
    lines = "\n".join(work_precision_section("wp", {"work_precision": rows}, tmp_path))
    assert lines.count("#### Against") == 2
    assert (tmp_path / "wp" / "work_precision.png").is_file()
    assert (tmp_path / "wp" / "work_precision-2.png").is_file()
    # each group's two runs are both Pareto-best within their own group
    assert lines.count("2 of 2 runs are Pareto-best") == 2
