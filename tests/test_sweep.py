"""Sweeps (issue 14, items 1-5): SPEC parser, grids, the 5 x 5 acceptance against separate
solves and comparisons, bad input before any work, progress, resume after SIGKILL."""
import csv
import inspect
import io
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained import cli
from ocp_chained.riccati import solve_riccati
from ocp_chained.sweep import Sweep, sweep
from ocp_chained.sweep.progress import Progress
from ocp_chained.sweep.spec import make_grid, parse_spec, point_overrides
from ocp_chained.sweep.store import PARTS, part_files

TF = 8.0  # a short horizon keeps the acceptance sweep fast
CAR = {"horizon.tf": TF}


# -- SPEC parser and grids ------------------------------------------------------------------
def test_spec_parser():
    assert parse_spec("k", "[1, 2.5, \"pi\"]") == [1.0, 2.5, pytest.approx(np.pi)]
    assert parse_spec("k", "linspace(-3, -1, 5)") == list(np.linspace(-3, -1, 5))
    assert parse_spec("k", "logspace(-1,1,3)") == pytest.approx([0.1, 1.0, 10.0])
    assert parse_spec("k", "linspace(-pi/2, pi/2, 3)") == pytest.approx([-np.pi / 2, 0, np.pi / 2])
    r = parse_spec("k", "random(50, seed=3, low=-2, high=1)")
    assert len(r) == 50 and min(r) >= -2 and max(r) < 1
    assert r == parse_spec("k", "random(50, seed=3, low=-2, high=1)")  # reproducible
    h = np.array(parse_spec("a", "lhs(20, seed=1, low=0, high=1)"))
    assert sorted(np.floor(h * 20).astype(int)) == list(range(20))  # one point per stratum
    g = np.array(parse_spec("b", "lhs(20, seed=1, low=0, high=1)"))
    assert not np.array_equal(np.argsort(h), np.argsort(g))  # same seed, other key: own order
    assert parse_spec("k", [[1, 2], [3, 4]]) == [[1.0, 2.0], [3.0, 4.0]]
    for bad, words in [("linspace(1,2)", "3 positional"), ("linspace(1,2,0)", ">= 1"),
                       ("linspace(1,2,2.5)", "whole number"), ("random(3, seed=1)", "low=, high="),
                       ("lhs(3, seed=1, low=1, high=1)", "low < high"), ("__import__('os')", "expected a JSON"),
                       ("[1,", "not a JSON"), ("[]", "empty"), ("random(3, seed=1, low=0, high=1, x=2)",
                                                              "unexpected argument"),
                       ("linspace(0,1,2000000)", "at most"), ("[\"exp(1)+x\"]", "k")]:
        with pytest.raises(ValueError, match=words):
            parse_spec("k", bad)


def test_grid_coordinates_scale_each_column_by_its_spread():
    """Nearness for warm starts: a value over its column's spread, components of a vector key
    each by their own, a constant column as is."""
    grid = make_grid({"boundary.x0[0]": "linspace(-3,-1,3)", "horizon.tf": "[5,6,7,9]"})
    assert grid.coordinates(0) == [-1.5, 1.25] and grid.coordinates(5) == [-1.0, 1.5]
    z = make_grid({"boundary.x0": "[[1,2],[3,2]]"}, "zip")
    assert z.coordinates(0) == [0.5, 2.0] and z.coordinates(1) == [1.5, 2.0]


def test_grid_order_zip_and_components():
    grid = make_grid({"boundary.x0[0]": "[1,2]", "horizon.tf": "[5,6,7]"})
    assert grid.size == 6 and grid.columns == ["boundary.x0[0]", "horizon.tf"]
    assert [grid.row_values(i) for i in range(6)] == [[1, 5], [1, 6], [1, 7], [2, 5], [2, 6], [2, 7]]
    structural, initial = point_overrides(grid, 4, {"boundary": {"x0": [-2, -1, "pi", 0]}})
    assert structural == {"horizon.tf": 6.0} and initial == {"boundary.x0": [2.0, -1, "pi", 0]}
    z = make_grid({"horizon.tf": "[5,6]", "boundary.x0": "[[1,2],[3,4]]"}, "zip")
    assert z.size == 2 and z.columns == ["horizon.tf", "boundary.x0[0]", "boundary.x0[1]"]
    assert z.row_values(1) == [6.0, 3.0, 4.0]
    for over, combine, words in [({}, "product", "at least one"), ({"a": "[1]"}, "cross", "combine"),
                                 ({"a b": "[1]"}, "product", "dotted"),
                                 ({"a": "[1,2]", "b": "[1]"}, "zip", "same number"),
                                 ({"boundary.x0": "[[1]]", "boundary.x0[1]": "[1]"}, "product", "both"),
                                 ({"a": "linspace(0,1,1000)", "b": "linspace(0,1,1001)"}, "product", "at most"),
                                 ({"boundary.x0[0]": "[1]", "boundary.x0[0] ": "[2]"}, "product", "given twice")]:
        with pytest.raises(ValueError, match=words):
            make_grid(over, combine)


# -- the API --------------------------------------------------------------------------------
def test_signature_documented_and_unknown_keywords():
    params = [p for p in inspect.signature(sweep).parameters if p != "unknown"]
    doc = sweep.__doc__
    for name in params:
        assert f"\n    {name} :" in doc, name
    with pytest.raises(TypeError, match="unknown keyword argument.*wokers.*it takes"):
        sweep("car_tracking", {"horizon.tf": "[5]"}, wokers=2)


@pytest.fixture(scope="module")
def acceptance(tmp_path_factory):
    """The 5 x 5 sweep of car_tracking over (x1e(0), x2e(0)), optimum + two laws."""
    problem = oc.load_problem("car_tracking", CAR)
    out = tmp_path_factory.mktemp("acceptance")
    result = sweep(problem, {"boundary.x0[0]": "linspace(-3,-1,5)", "boundary.x0[1]": "linspace(-1.5,-0.5,5)"},
                   laws=["sfso", "ofso"], workers=2, out=out)
    return problem, result


def test_acceptance_equals_separate_solves_and_compares(acceptance):
    problem, result = acceptance
    a = result.arrays()
    assert list(a["point"]) == list(range(25)) and result.computed == 25
    # two chunks (an optimum sweep's default: at least 50 points, or half the grid): the first
    # optimum of each by Ipopt cold, the 23 others by Newton continuation from their nearest
    # finished point of the chunk
    assert result.meta["chunk_size"] == 13 and (a["optimal.warm_start"] >= 0).sum() == 23
    assert list(a["optimal.method"]) == ["ipopt"] + ["newton"] * 12 + ["ipopt"] + ["newton"] * 11
    riccati = solve_riccati(problem)  # the same for every initial state
    worst = {}
    for i in range(25):
        x0 = problem.x0.copy()
        x0[:2] = a["boundary.x0[0]"][i], a["boundary.x0[1]"][i]
        point = problem.with_overrides({"boundary.x0": x0.tolist()})
        comp = oc.compare(point, ["sfso", "ofso"], riccati=riccati, checks=False)  # its optimum: a plain solve
        assert a["optimal.status"][i] == comp.optimal.status == "optimal"
        np.testing.assert_allclose(a["optimal.cost"][i], comp.optimal.cost, rtol=1e-9, atol=0)  # NaN fails
        worst["J*"] = max(worst.get("J*", 0), abs(a["optimal.cost"][i] / comp.optimal.cost - 1))
        for name, res in comp.laws.items():
            assert a[f"{name}.status"][i] == "ok"
            for field in ("cost", "gap", "residue_l2", "residue_max", "final_error", "rate", "peak_input"):
                v = getattr(res.metrics, field)
                assert np.isfinite(v), (name, field)
                np.testing.assert_allclose(a[f"{name}.{field}"][i], v, rtol=1e-9, atol=0, err_msg=f"{name}.{field}")
                worst[field] = max(worst.get(field, 0), abs(a[f"{name}.{field}"][i] - v) / abs(v))
    print(f"[measured] worst relative differences {worst}")


def test_folder_format(acceptance):
    _, result = acceptance
    meta = result.meta
    assert meta["complete"] and meta["points_done"] == meta["n_points"] == 25
    assert meta["over"][0] == {"key": "boundary.x0[0]", "spec": "linspace(-3,-1,5)",
                               "values": list(np.linspace(-3, -1, 5))}
    with open(result.path / "sweep.csv", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    assert header == list(meta["columns"]) and len(rows) == 25
    assert header[:4] == ["point", "boundary.x0[0]", "boundary.x0[1]", "optimal.status"]
    assert header[-1] == "error" and "ofso.peak_input" in header
    first = next(result.rows())
    assert first["point"] == "0" and float(first["boundary.x0[0]"]) == -3.0 and first["sfso.status"] == "ok"
    assert oc.io.verify_result(result.path)["files"].keys() == {"sweep.csv", "sweep.npz", "sweep.json"}
    assert not (result.path / ".sweep-parts").exists()
    lines = result.summary_lines()
    assert "25 optimal" in lines[1] and lines[2].startswith("  sfso: 25 ok; gap median")


def test_parameter_sweep_of_hybrid_laws_equals_compare(tmp_path):
    """A key that changes the model (one problem per value), switching laws (hybrid residue)."""
    result = sweep("unicycle_switching", {"model.params.p1": "[0.6, 1.8]"}, workers=1, out=tmp_path)
    a = result.arrays()
    for i, p1 in enumerate(a["model.params.p1"]):
        comp = oc.compare(oc.load_problem("unicycle_switching", {"model.params.p1": float(p1)}), checks=False)
        assert a["optimal.cost"][i] == pytest.approx(comp.optimal.cost, rel=1e-9, abs=0)
        assert list(comp.laws) == result.meta["laws"]
        assert comp.residue_note is not None  # (the linearisation is not controllable here)
        for name, res in comp.laws.items():
            for field in ("cost", "gap", "final_error", "peak_input"):
                assert a[f"{name}.{field}"][i] == pytest.approx(getattr(res.metrics, field), rel=1e-9, abs=0)
            # the residue means nothing here: its columns are empty (NaN), as the page shows n/a
            assert np.isnan(a[f"{name}.residue_l2"][i]) and np.isnan(a[f"{name}.residue_max"][i])
    assert "empty where it is not meaningful" in result.meta["columns"]["scaling_switching.residue_l2"]


def test_a_parameter_sweep_starts_each_optimum_from_the_neighbouring_value():
    """A swept model parameter: one NLP per value, all of one layout, so each optimum but the
    chunk's first starts from the previous value's (Newton), with J* as a cold solve's."""
    from ocp_chained.sweep import _task, runner, task_settings
    from ocp_chained.sweep.spec import make_grid

    problem = oc.load_problem("unicycle_switching")
    grid = make_grid({"model.params.p1": "[0.9, 1.0, 1.1]"})
    x0s = np.tile(problem.x0, (3, 1))
    rows = runner.run_chunk(_task(task_settings(problem, [], True, "default", False, False), grid, 0, 3, x0s,
                                  problem))["rows"]
    assert [r["optimal.warm_start"] for r in rows] == [-1, 0, 1]
    assert [r["optimal.method"] for r in rows] == ["ipopt", "newton", "newton"]
    for row, p1 in zip(rows, (0.9, 1.0, 1.1)):
        cold = oc.solve_optimal(oc.load_problem("unicycle_switching", {"model.params.p1": p1}))
        assert row["optimal.status"] == cold.status == "optimal"
        assert row["optimal.cost"] == pytest.approx(cold.cost, rel=1e-9, abs=0)


def test_a_failed_warm_start_is_retried_cold(monkeypatch):
    """In a worker (here in-process): a Newton continuation that fails falls back to Ipopt warm
    from the same neighbour, and a warm solve that does not converge is redone cold."""
    from ocp_chained.optimal import Collocation
    from ocp_chained.optimal.continuation import NewtonContinuation
    from ocp_chained.sweep import _task, runner, task_settings
    from ocp_chained.sweep.spec import make_grid

    solve, calls = Collocation.solve, []

    def failing_warm(self, x0=None, guess=None, warm_start=None):
        sol = solve(self, x0=x0, guess=guess, warm_start=warm_start)
        calls.append("cold" if warm_start is None else "warm")
        if warm_start is not None:
            sol.status = sol.ipopt_status = "Maximum_Iterations_Exceeded"
        return sol

    def failing_newton(self, x0, start):
        calls.append("newton")
        return None

    monkeypatch.setattr(Collocation, "solve", failing_warm)
    monkeypatch.setattr(NewtonContinuation, "solve", failing_newton)
    monkeypatch.setattr(runner, "_GROUPS", type(runner._GROUPS)())
    problem = oc.load_problem("car_tracking", CAR)
    grid = make_grid({"boundary.x0[0]": "[-3, -2.5, -2]"})
    x0s = np.array([problem.with_overrides({"boundary.x0": [v, -1, np.pi, 0]}).x0 for v in (-3, -2.5, -2)])
    settings = task_settings(problem, [], True, "default", False, False)
    rows = runner.run_chunk(_task(settings, grid, 0, 3, x0s, problem))["rows"]
    assert calls == ["cold"] + ["newton", "warm", "cold"] * 2
    assert [r["optimal.warm_start"] for r in rows] == [-1, -1, -1]
    assert [r["optimal.method"] for r in rows] == ["ipopt"] * 3
    assert [r["optimal.status"] for r in rows] == ["optimal"] * 3


def test_each_optimum_starts_from_the_nearest_finished_point_of_its_chunk():
    """A 3 x 3 grid in one chunk: the first point cold (Ipopt), every other one by Newton
    continuation from its nearest finished neighbour (the point before it in its row, the
    first of a row from the one above), with J* equal to a cold solve's to 1e-9."""
    from ocp_chained.optimal import Collocation
    from ocp_chained.presets import resolve_settings
    from ocp_chained.sweep import _task, runner, task_settings
    from ocp_chained.sweep.spec import make_grid

    problem = oc.load_problem("car_tracking", CAR)
    grid = make_grid({"boundary.x0[0]": "linspace(-3,-2,3)", "boundary.x0[2]": "linspace(2.9,3.3,3)"})
    x0s = np.array([[a, -1, b, 0] for a in np.linspace(-3, -2, 3) for b in np.linspace(2.9, 3.3, 3)])
    settings = task_settings(problem, [], True, "default", False, False)
    task = _task(settings, grid, 0, 9, x0s, problem)
    rows = runner.run_chunk(task)["rows"]
    again = runner.run_chunk(task)["rows"]  # (the worker's cached NLP, its continuation reset)
    for a, b in zip(rows, again):
        a, b = dict(a), dict(b)
        a.pop("optimal.solve_time_s"), b.pop("optimal.solve_time_s")
        assert a == b
    assert [r["optimal.warm_start"] for r in rows] == [-1, 0, 1, 0, 3, 4, 3, 6, 7]
    assert [r["optimal.method"] for r in rows] == ["ipopt"] + ["newton"] * 8
    assert all(r["optimal.status"] == "optimal" for r in rows)
    coll = Collocation(problem, resolve_settings(problem))
    for row, x0 in zip(rows, x0s):
        assert row["optimal.cost"] == pytest.approx(coll.solve(x0=x0).cost, rel=1e-9, abs=0)
        assert 1 <= row["optimal.iterations"] <= 12 or row["point"] == 0


# -- bad input: exit 2 before any work -----------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["--over", "boundary.y0=[1,2]"], "boundary.y0"),
    (["--over", "boundary.x0[0]=linspace(1,2)"], "boundary.x0[0]=linspace(1,2)"),
    (["--over", "boundary.x0[0]=[]"], "boundary.x0[0]=[]: the grid is empty"),
    (["--over", "horizon.tf=[5,-1]"], "horizon.tf=-1 (point 1)"),  # (a JSON integer stays one)
    (["--over", "horizon.tf=[5]", "--laws", "nope"], "unknown law 'nope'"),
    (["--over", "boundary.x0[7]=[1]"], "boundary.x0[7]"),
    (["--over", "horizon.tf=linspace(1,2,1001)", "--over", "boundary.x0[0]=linspace(0,1,1000)"], "at most"),
])
def test_bad_input_exits_2_before_work(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert cli.main(["sweep", "car_tracking", *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1, err
    assert not (out / "sweep.csv").exists() and not (out / "sweep.json").exists()


def test_unreachable_scheduler_within_10_s(tmp_path, capsys):
    start = time.perf_counter()
    code = cli.main(["sweep", "car_tracking", "--over", "horizon.tf=[5]", "--scheduler", "tcp://127.0.0.1:9",
                     "--out", str(tmp_path), "--quiet"])
    assert code == 2 and time.perf_counter() - start < 10
    assert "tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not (tmp_path / "sweep.csv").exists()


# -- progress -------------------------------------------------------------------------------
class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_modes():
    lines = io.StringIO()
    p = Progress(10, 2, "auto", stream=lines)
    assert p.mode == "lines"
    p.update(8)
    assert lines.getvalue().startswith("sweep: 10/10 points, ") and "points/s" in lines.getvalue()
    tty = _Tty()
    bar = Progress(10, 0, "auto", stream=tty)
    bar.update(5)
    bar.close()
    assert bar.mode == "bar" and "5/10" in tty.getvalue() and "point/s" in tty.getvalue()
    quiet = io.StringIO()
    Progress(10, 0, None, stream=quiet).update(10)
    assert quiet.getvalue() == ""
    seen = []
    Progress(4, 0, lambda d, t: seen.append((d, t))).update(4)
    assert seen == [(4, 4)]
    assert Progress(3, 0, "lines").line().startswith("sweep: 0/3 points")


# -- resume after SIGKILL of the CLI --------------------------------------------------------
SWEEP_ARGS = ["car_tracking", "--set", f"horizon.tf={TF}", "--over", "boundary.x0[0]=linspace(-3,-1,6)",
              "--over", "boundary.x0[1]=linspace(-1.5,-0.5,4)", "--laws", "sfso", "--chunk-size", "2",
              "--workers", "1"]


def _cli(args, **kw):
    return subprocess.run([sys.executable, "-m", "ocp_chained.cli", "sweep", *args], capture_output=True,
                          text=True, **kw)


def _rows(folder):
    with open(folder / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("optimal.solve_time_s")
    return rows


def test_sigkill_then_resume_gives_the_same_rows(tmp_path):
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    proc = subprocess.Popen([sys.executable, "-m", "ocp_chained.cli", "sweep", *SWEEP_ARGS, "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 60
    while len(part_files(killed / PARTS)) < 3 and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its pool, at once
    proc.wait()
    done = len(part_files(killed / PARTS))
    assert 3 <= done < 12 and not (killed / "sweep.csv").exists()
    # its page: the rows of the chunks finished before the kill
    from ocp_chained.report.sweep import read_sweep, sweep_report
    assert sorted(read_sweep(killed).point.tolist()) == sorted(
        p for part in part_files(killed / PARTS) for p in np.load(part)["point"].tolist())
    page = sweep_report(killed, tmp_path / "partial_page").read_text()
    assert f"{2 * done} of 24" in page and "incomplete" in page
    # the unfinished folder: no rerun without --resume, no other sweep into it
    r = _cli([*SWEEP_ARGS, "--out", str(killed), "--quiet"])
    assert r.returncode == 2 and "unfinished sweep" in r.stderr and "--resume" in r.stderr
    r = _cli([*SWEEP_ARGS[:-6], "--laws", "sfno", *SWEEP_ARGS[-4:], "--out", str(killed), "--resume", "--quiet"])
    assert r.returncode == 2 and "differs in laws" in r.stderr, r.stderr
    r = _cli([*SWEEP_ARGS, "--out", str(killed), "--resume", "--quiet"])
    assert r.returncode == 0, r.stderr
    assert f"{24 - 2 * done} computed now" in r.stdout and r.stderr == ""
    r = _cli([*SWEEP_ARGS, "--out", str(whole)])
    assert r.returncode == 0 and "sweep: 24/24 points" in r.stderr  # plain lines: stderr is no TTY
    assert _rows(killed) == _rows(whole)
    r = _cli([*SWEEP_ARGS, "--out", str(whole), "--resume"])
    assert r.returncode == 0 and "0 computed now" in r.stdout and r.stderr == ""
    assert Sweep.read(whole).meta["complete"]


def test_a_killed_sweep_leaves_no_process_behind(tmp_path):
    """SIGKILL of the sweep process alone: its workers (forks of the pool's forkserver) and the
    forkserver end by themselves within seconds."""
    psutil = pytest.importorskip("psutil")
    folder = tmp_path / "sweep"
    args = [a if a != "1" else "2" for a in SWEEP_ARGS]
    proc = subprocess.Popen([sys.executable, "-m", "ocp_chained.cli", "sweep", *args, "--out", str(folder)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not part_files(folder / PARTS) and time.time() < deadline:
        time.sleep(0.05)
    children = psutil.Process(proc.pid).children(recursive=True)
    assert children, "no worker process found"
    proc.kill()
    proc.wait()
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive, [c.cmdline() for c in alive]


def test_a_dead_local_worker_is_replaced_and_the_rows_are_complete(tmp_path):
    """A worker killed mid-sweep: its chunks run again on a new pool; rows as uninterrupted."""
    psutil = pytest.importorskip("psutil")  # (installed with distributed, in the test extra)
    folder, whole = tmp_path / "sweep", tmp_path / "whole"
    args = [a if a != "1" else "2" for a in SWEEP_ARGS]  # two workers, 48 points
    args[args.index("boundary.x0[0]=linspace(-3,-1,6)")] = "boundary.x0[0]=linspace(-3,-1,12)"
    proc = subprocess.Popen([sys.executable, "-m", "ocp_chained.cli", "sweep", *args, "--out", str(folder)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while len(part_files(folder / PARTS)) < 2 and time.time() < deadline:
        time.sleep(0.05)
    def is_worker(child):  # spawned, or forked by the pool's forkserver
        try:
            return "spawn_main" in " ".join(child.cmdline()) or "forkserver" in " ".join(child.parent().cmdline())
        except (psutil.Error, AttributeError):  # gone meanwhile
            return False
    workers = [c.pid for c in psutil.Process(proc.pid).children(recursive=True) if is_worker(c)]
    assert workers, "no worker process found"
    os.kill(workers[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and "Traceback" not in err, err
    meta = Sweep.read(folder).meta
    if meta["worker_restarts"] == 0:  # the killed worker had already finished its last chunk
        pytest.skip("the sweep finished before the worker died")
    assert meta["worker_restarts"] == 1 and "a worker process died 1 time(s)" in out
    assert _cli([*args, "--out", str(whole), "--quiet"]).returncode == 0
    assert _rows(folder) == _rows(whole)


def test_local_executor_runs_a_dead_workers_chunks_again_and_gives_up_on_a_chunk_that_kills(tmp_path):
    from concurrent.futures.process import BrokenProcessPool

    from helpers import chunk_or_die
    from ocp_chained.sweep.executors import LocalExecutor
    tasks = [{"chunk": k, "die_on": 3, "marker": str(tmp_path / "died")} for k in range(10)]
    run = LocalExecutor(2)
    try:
        assert sorted(run.run(chunk_or_die, tasks)) == list(range(10))  # each once
        assert run.restarts == 1
    finally:
        run.close()
    run = LocalExecutor(2, max_restarts=1)
    try:
        with pytest.raises(BrokenProcessPool, match="died 2 times"):
            list(run.run(chunk_or_die, [{"chunk": k, "die_on": 3} for k in range(10)]))
        assert run.restarts == 1
    finally:
        run.close()


def test_sampled_data_sweep_equals_the_sampled_comparison(tmp_path):
    """A sampled-data problem ([simulation] integrator = "fixed"): each row is what the sampled
    comparison measures at that point (optimum on the segment, law over the horizon)."""
    from ocp_chained.compare_sampled import compare_sampled, worst_tracking_error
    law = "st_state_feedback"
    over = {"simulation.h": "[1e-4, 2e-4]", "boundary.x0[2]": "[0.0, 0.002]"}
    s = sweep("msd_regulation", over, laws=[law], workers=1, out=tmp_path / "s")
    a = s.arrays()
    assert a[f"{law}.status"].tolist() == ["ok"] * 4
    assert "segment" in s.meta["columns"][f"{law}.gap"] and f"{law}.residue_l2" not in s.meta["columns"]
    for i, (h, x2) in enumerate([(1e-4, 0.0), (1e-4, 0.002), (2e-4, 0.0), (2e-4, 0.002)]):
        assert (a["simulation.h"][i], a["boundary.x0[2]"][i]) == (h, x2)
        p = oc.load_problem("msd_regulation", {"simulation.h": h, "boundary.x0": [0.0, 0.0, x2, 0.0]})
        comp = compare_sampled(p, [law], sample_times=(), checks=False)
        m = comp.laws[law].metrics
        assert a["optimal.cost"][i] == pytest.approx(comp.optimal.cost, rel=1e-9)
        assert a[f"{law}.cost"][i] == pytest.approx(m["cost"], rel=1e-9)
        assert a[f"{law}.segment_cost"][i] == pytest.approx(m["segment_cost"], rel=1e-9)
        assert a[f"{law}.gap"][i] == pytest.approx(m["gap"], rel=1e-9)
        assert a[f"{law}.peak_input"][i] == pytest.approx(max(m["peak_u"]), rel=1e-12)
        assert a[f"{law}.chattering"][i] == pytest.approx(m["chattering"], rel=1e-9)
        assert a[f"{law}.tracking_error_max"][i] == pytest.approx(worst_tracking_error(m), rel=1e-9)
        traj = comp.laws[law].trajectory  # the field the sweep computes itself: |x(tf) - target(tf)|
        final = np.linalg.norm(traj.x[-1] - p.state_target(traj.t[-1:])[0])
        assert a[f"{law}.final_error"][i] == pytest.approx(final, rel=1e-9, abs=1e-15)
        assert np.isnan(a[f"{law}.status_time"][i])  # ok: no divergence time
    assert a[f"{law}.cost"][1] != a[f"{law}.cost"][0]  # the initial state reached the simulation
