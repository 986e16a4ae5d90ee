"""Hardening, second round: no file outside --out touched, no code injected into exported C, no
wrong answer called optimal (Ipopt's options and the second-order certificate), inputs that
are not regular files, sizes checked before work, the Python API's wrong types named."""
import os
import shutil
import subprocess
import time

import casadi as ca
import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained import cli
from ocp_chained.export import export_law
from ocp_chained.ipopt_options import check_ipopt_options
from ocp_chained.laws import make_law
from ocp_chained.optimal.second_order import OptimalityConditions


def _tree(root):
    """Every file below ``root`` with its size and modification time (ns)."""
    out = {}
    for folder, _, names in os.walk(root):
        for name in names:
            path = os.path.join(folder, name)
            info = os.lstat(path)
            out[os.path.relpath(path, root)] = (info.st_size, info.st_mtime_ns)
    return out


HOSTILE = ["output_file={victim}", "option_file_name={victim}", "hsllib={victim}", "pardisolib={victim}",
           "file_print_level=12"]


@pytest.mark.parametrize("option", HOSTILE)
def test_no_run_touches_a_file_outside_out(option, tmp_path, capsys, monkeypatch):
    """show, solve, compare, report, export and sweep with an Ipopt option that names a file: each is
    refused (exit 2, naming the option) and the sandbox's tree, the victim file included, is
    unchanged; nothing appears in the working folder either."""
    sandbox = tmp_path / "sandbox"
    sandbox.mkdir()
    victim = sandbox / "victim.txt"
    victim.write_text("keep me\n")
    (sandbox / "ipopt.opt").write_text("max_iter 1\n")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before, cwd_before = _tree(sandbox), _tree(work)
    text = option.format(victim=victim)
    key, _, value = text.partition("=")
    runs = [["show", "bryson_denham", "--set", f"ipopt.{key}={value!r}".replace("'", '"')],
            ["solve", "bryson_denham", "--quiet", "--ipopt", text, "--out", str(tmp_path / "o1")],
            ["compare", "car_tracking", "--quiet", "--laws", "sfso", "--set", f'ipopt.{key}="{value}"',
             "--out", str(tmp_path / "o2")],
            ["report", "car_tracking", "--quiet", "--laws", "sfso", "--set", f'ipopt.{key}="{value}"',
             "--out", str(tmp_path / "o3")],
            ["export", "car_tracking", "--law", "sfso", "--set", f'ipopt.{key}="{value}"',
             "--out", str(tmp_path / "o4")],
            ["sweep", "car_tracking", "--over", "boundary.x0[0]=[-3,-2]", "--laws", "sfso", "--quiet",
             "--workers", "1", "--set", f'ipopt.{key}="{value}"', "--out", str(tmp_path / "o5")]]
    if key == "file_print_level":  # a number: it belongs to output_file, refused alike
        runs = [[a.replace('"12"', "12") for a in r] for r in runs]
    for argv in runs:
        code = cli.main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, err)
        assert f"ipopt.{key}" in err, err
    assert _tree(sandbox) == before and victim.read_text() == "keep me\n"
    assert _tree(work) == cwd_before


def test_validation_creates_no_file(tmp_path):
    target = tmp_path / "out.txt"
    with pytest.raises(ValueError, match="ipopt.output_file: refused"):
        check_ipopt_options({"output_file": str(target)})
    assert not target.exists()


def test_an_options_file_in_the_working_folder_is_not_read(tmp_path, monkeypatch):
    """Ipopt reads ./ipopt.opt by default; here it would stop after one iteration."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ipopt.opt").write_text("max_iter 1\n")
    sol = oc.solve_optimal("bryson_denham_bounded")
    assert sol.status == "optimal" and sol.iterations > 1
    assert abs(sol.cost - 4.0) < 1e-6


@pytest.mark.parametrize("option", ["obj_scaling_factor=-1", "obj_scaling_factor=0", "nlp_lower_bound_inf=-0.5",
                                    "nlp_upper_bound_inf=0.5", "mu_target=1e-3",
                                    "fixed_variable_treatment=relax_bounds"])
def test_options_that_change_the_problem_never_give_an_optimal_exit(option, tmp_path, capsys):
    """Minimum time from (1, 0) to rest, T* = 2: none of these options may produce exit 0
    "optimal" with another answer (they are refused at the door: exit 2)."""
    code = cli.main(["solve", "min_time_double_integrator", "--quiet", "--no-checks", "--ipopt", option,
                     "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert f"ipopt.{option.partition('=')[0]}: refused" in err
    assert not (tmp_path / "solution.json").exists()


@pytest.mark.parametrize("tol", [1e-1, 1e-3, 1e-5, 1e-8])
def test_a_loosened_ipopt_tolerance_never_gives_a_wrong_optimal(tol):
    """Ipopt's tol (and its absolute tests) loosened: whatever Ipopt returns, "optimal" only
    with J* within the certificate's tolerance of the tight solve's."""
    exact = oc.solve_optimal("unicycle_direct")
    sol = oc.solve_optimal("unicycle_direct", tol=tol, ipopt={"dual_inf_tol": 1e3, "constr_viol_tol": 1e3,
                                                           "compl_inf_tol": 1e3})
    assert exact.status == "optimal" and exact.optimality["verdict"] == "pass"
    if sol.status == "optimal":
        assert abs(sol.cost - exact.cost) <= 1e-6 * abs(exact.cost), (tol, sol.cost, exact.cost)
    if tol <= 1e-8:  # (tight enough: the certificate holds, so the comparison above was made)
        assert sol.status == "optimal", sol.status_reason


def test_a_feasible_point_that_is_not_stationary_is_not_optimal():
    """A step along the null space of the constraint Jacobian (linear dynamics: the point stays
    feasible, the mesh error estimate unchanged) leaves the first-order check to decide."""
    import scipy.linalg as sl
    from ocp_chained.optimal.collocation import Collocation

    p = oc.load_problem("double_integrator_lqr", {"mesh.N": 60})
    coll = Collocation(p)
    sol = coll.solve()
    w, lam_g, lam_x = (np.array(sol.nlp[k]) for k in ("x", "lam_g", "lam_x"))
    _, J = coll._solver.get_function("nlp_jac_g")(w, coll.nlp_arguments(p.x0)["p"])
    d = sl.null_space(np.array(ca.DM(J))) @ np.random.default_rng(0).standard_normal(w.size - J.shape[0])
    d /= np.linalg.norm(d)
    for eps, status in [(1e-4, "check_failed"), (1e-5, "check_failed"), (1e-7, "optimal")]:
        res = {"x": w + eps * d, "lam_x": lam_x, "lam_g": lam_g, "f": sol.cost}
        moved = coll._solution(res, p.x0, "Solve_Succeeded", 1, 0.0)
        assert moved.mesh_error["estimate"] == pytest.approx(sol.mesh_error["estimate"], rel=0.05)
        assert moved.status == status, (eps, moved.status_reason)
        if status == "check_failed":
            assert moved.status_reason.startswith("first-order conditions: the KKT error")


def test_quiet_wins_over_print_level(tmp_path, capfd):
    code = cli.main(["solve", "bryson_denham", "--quiet", "--no-checks", "--ipopt", "print_level=12",
                     "--out", str(tmp_path)])
    out, _ = capfd.readouterr()
    assert code == 0
    assert len(out) < 4000 and "iter" not in out.split("\n", 1)[-1].lower()


# -- the second-order certificate ---------------------------------------------------------
def _nlp(f, g=None):
    x = ca.SX.sym("x", 2)
    problem = {"x": x, "f": f(x)} | ({"g": g(x)} if g is not None else {})
    solver = ca.nlpsol("s", "ipopt", problem, {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    return solver


def _bounds(n, m, lbg=0.0, ubg=0.0):
    return {"lbx": np.full(n, -np.inf), "ubx": np.full(n, np.inf), "lbg": np.full(m, lbg), "ubg": np.full(m, ubg)}


def test_second_order_passes_a_minimum_and_fails_a_saddle():
    conditions = OptimalityConditions(_nlp(lambda x: (x[0] - 1) ** 2 + x[1] ** 2), 1e-6)
    ok = conditions.check(np.array([1.0, 0.0]), np.zeros(0), np.zeros(0), np.zeros(2), _bounds(2, 0))
    assert ok["verdict"] == "pass" and ok["negative_curvature"] == 0 and ok["flat_directions"] == 0
    saddle = OptimalityConditions(_nlp(lambda x: (x[0] - 1) ** 2 - x[1] ** 2), 1e-6)
    bad = saddle.check(np.array([1.0, 0.0]), np.zeros(0), np.zeros(0), np.zeros(2), _bounds(2, 0))
    assert bad["verdict"] == "fail" and bad["negative_curvature"] == 1
    assert "second-order" in bad["reason"]


def test_second_order_is_on_the_null_space_of_the_active_constraints():
    """f = x0^2 - x1^2 is indefinite; on the line a x0 + b x1 = 0 (direction d = (b, -a)) the
    reduced Hessian is d'Hd = 2 (b^2 - a^2): 2 > 0 on x1 = 0 (pass), 0 on x0 = x1 (flat: passed,
    and counted), -6 on x1 = 2 x0 (failed)."""
    cases = {(0.0, 1.0): "pass", (1.0, -1.0): "flat", (2.0, -1.0): "fail"}
    for (a, b), verdict in cases.items():  # the constraint a x0 + b x1 = 0 at the point 0
        c = OptimalityConditions(_nlp(lambda x: x[0] ** 2 - x[1] ** 2, lambda x: a * x[0] + b * x[1]), 1e-6)
        out = c.check(np.zeros(2), np.zeros(0), np.zeros(1), np.zeros(2), _bounds(2, 1))
        if verdict == "flat":
            assert out["verdict"] == "pass" and out["flat_directions"] == 1, out
        else:
            assert out["verdict"] == verdict, (a, b, out)


def test_first_order_error_is_measured_not_taken_from_ipopt():
    c = OptimalityConditions(_nlp(lambda x: (x[0] - 1) ** 2 + x[1] ** 2), 1e-6)
    out = c.check(np.array([1.001, 0.0]), np.zeros(0), np.zeros(0), np.zeros(2), _bounds(2, 0))
    assert out["verdict"] == "fail" and out["first_order_error"] == pytest.approx(2e-3)
    assert "first-order" in out["reason"]


def test_every_certified_built_in_optimum_passes_the_second_order_check():
    for name in ["car_tracking", "chained_steering", "bryson_denham_bounded", "min_time_double_integrator",
                 "unicycle_direct"]:
        sol = oc.solve_optimal(name)
        assert sol.status == "optimal" and sol.optimality["verdict"] == "pass", (name, sol.status_reason)
    # the chained form's optimal circle has a free phase: one flat direction, reported
    assert oc.solve_optimal("chained_steering").optimality["flat_directions"] == 1


# -- exported C: names sanitised ----------------------------------------------------------
@pytest.mark.skipif(shutil.which("cc") is None or shutil.which("nm") is None, reason="needs cc and nm")
def test_hostile_names_inject_nothing_into_exported_c(tmp_path):
    name = 'car */ int INJECTED = 42; /* \n#define EVIL 1 ??/ \\'
    p = oc.load_problem("car_tracking", {"name": name, "description": "d */ int INJECTED2 = 1; /*"})
    exp = export_law(p, "sfno", tmp_path / "c")
    for path in (exp.source, exp.header):
        text = path.read_text()
        for line in text.splitlines():  # every comment opened on a line closes on it, once
            if "/*" in line and "*/" in line:
                head, _, rest = line.partition("/*")
                assert rest.count("*/") == 1 and "/*" not in rest, line
    obj = tmp_path / "c" / "sfno.o"
    subprocess.run(["cc", "-c", "-Wall", str(exp.source), "-o", str(obj)], check=True, capture_output=True)
    symbols = subprocess.run(["nm", "--defined-only", str(obj)], check=True, capture_output=True,
                             text=True).stdout.split()[2::3]
    assert symbols and all(s.startswith("sfno_") for s in symbols), symbols
    assert not any("INJECTED" in s or "EVIL" in s for s in symbols)
    readme = (tmp_path / "c" / "README.md").read_text()
    assert "\n#define EVIL" not in readme


def test_export_refuses_a_table_too_large_before_solving(tmp_path):
    p = oc.load_problem("car_tracking", {"horizon.tf": 1e5})
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"horizon.tf: .*Riccati spline would hold .* MB"):
        export_law(p, "sfno", tmp_path / "c")
    assert time.perf_counter() - start < 5
    assert not (tmp_path / "c" / "sfno.c").exists()


# -- sizes and types at the door ----------------------------------------------------------
def test_custom_model_validation_is_linear_and_capped():
    def problem(n):
        return {"model": {"kind": "custom", "states": [f"x{i}" for i in range(n)], "inputs": ["u"],
                          "dynamics": [f"x{i + 1}" for i in range(n - 1)] + ["u"]},
                "horizon": {"t0": 0, "tf": 1}, "boundary": {"x0": [1.0] * n},
                "cost": {"Q": [1.0] * n, "R": [1.0]}}
    oc.load_problem(problem(10))
    start = time.perf_counter()
    oc.load_problem(problem(100))
    assert time.perf_counter() - start < 5.0  # (linear: 0.01 s measured; 200 states took 1.3 s before)
    with pytest.raises(ValueError, match="model.states: 101 names; a custom model has at most 100"):
        oc.load_problem(problem(101))


def test_linearize_outside_the_horizon_names_t():
    p = oc.load_problem("car_tracking")
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"^t: 100000.0 is outside the horizon"):
        oc.linearize(p, 1e5)
    with pytest.raises(ValueError, match=r"^t: "):
        oc.linearize(p, [0.0, -1.0])
    with pytest.raises(TypeError, match=r"^t: "):
        oc.linearize(p, "soon")
    assert time.perf_counter() - start < 10.0  # (refused before any work: 47 s and 2.2 GB before)
    assert len(oc.linearize(p, [0.0, p.tf])) == 2


@pytest.mark.parametrize("call,argument", [
    (lambda p: oc.to_control("abc"), "problem"),
    (lambda p: oc.to_control(p, "sfso"), "physical"),
    (lambda p: oc.to_control(p, name=5), "name"),
    (lambda p: oc.closed_loop(p, "sfso"), "law"),
    (lambda p: oc.closed_loop("car_tracking", make_law("sfso", p)), "problem"),
    (lambda p: oc.linearize(None, 0.0), "problem"),
])
def test_interop_arguments_are_checked_at_the_door(call, argument):
    p = oc.load_problem("car_tracking")
    with pytest.raises(TypeError, match=rf"^{argument}: "):
        call(p)


# -- sweeps: what the README promises -----------------------------------------------------
def _sweep(argv, capsys=None):
    code = cli.main(["sweep", *argv, "--quiet", *([] if "--workers" in argv else ["--workers", "1"])])
    err = capsys.readouterr().err if capsys is not None else ""
    return code, err


def test_integer_keys_can_be_swept(tmp_path, capsys):
    code, err = _sweep(["car_tracking", "--over", "mesh.N=[20,40]", "--laws", "sfso", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert [r.split(",")[1] for r in rows[1:]] == ["20", "40"]
    # each point is the separate solve of its mesh
    one = oc.solve_optimal(oc.load_problem("car_tracking", {"mesh.N": 40}))
    cost = float(rows[2].split(",")[rows[0].split(",").index("optimal.cost")])
    assert cost == pytest.approx(one.cost, rel=1e-9)


def test_a_text_key_swept_with_numbers_is_stored(tmp_path, capsys):
    """``--over name=[1,2]`` ran every point and then failed in write_npz (a column named like the
    writer's argument), for ever under --resume."""
    code, err = _sweep(["car_tracking", "--over", "name=[1,2]", "--laws", "sfso", "--no-optimum",
                        "--out", str(tmp_path)], capsys)
    assert code == 0, err
    with np.load(tmp_path / "sweep.npz") as data:
        assert list(data["name"]) == [1.0, 2.0]
    assert oc.io.verify_result(tmp_path)["files"]


@pytest.fixture
def finished_sweep(tmp_path):
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "car_tracking", "--over", "boundary.x0[0]=[-3,-2.5,-2]", "--laws", "sfso",
                     "--no-optimum", "--chunk-size", "1", "--quiet", "--workers", "1", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("damage", ["truncate csv", "junk manifest", "manifest without files", "truncate npz"])
def test_a_damaged_finished_sweep_is_refused_by_resume_and_report(damage, finished_sweep, capsys):
    out = finished_sweep
    capsys.readouterr()
    target = {"truncate csv": "sweep.csv", "truncate npz": "sweep.npz"}.get(damage, "manifest.json")
    text = (out / target).read_bytes()
    (out / target).write_bytes({"junk manifest": b"{not json", "manifest without files": b'{"run": "x"}'}
                               .get(damage, text[:len(text) // 2]))
    code, err = _sweep(["car_tracking", "--over", "boundary.x0[0]=[-3,-2.5,-2]", "--laws", "sfso", "--no-optimum",
                        "--chunk-size", "1", "--out", str(out), "--resume"], capsys)
    assert code == 2 and "damaged sweep" in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1
    code = cli.main(["report", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "damaged sweep" in err and "Traceback" not in err, err
    assert not (out / "report" / "sweep.html").exists()


def test_a_damaged_chunk_of_an_unfinished_sweep_is_computed_again(tmp_path, capsys, monkeypatch):
    """Kill a sweep after its chunks are written (here: the final assembly fails), damage one
    chunk file: report refuses it, --resume recomputes that chunk, and the rows equal an
    undamaged run's."""
    from ocp_chained.sweep import store

    args = ["car_tracking", "--over", "boundary.x0[0]=[-3,-2.5,-2]", "--laws", "sfso", "--no-optimum",
            "--chunk-size", "1"]
    whole = tmp_path / "whole"
    assert _sweep([*args, "--out", str(whole)], capsys)[0] == 0
    out = tmp_path / "damaged"

    def dies(self, columns, meta):
        raise KeyboardInterrupt

    monkeypatch.setattr(store.SweepFolder, "finish", dies)
    assert _sweep([*args, "--out", str(out)], capsys)[0] == 130
    monkeypatch.undo()
    parts = store.part_files(out / store.PARTS)
    assert len(parts) == 3
    parts[1].write_bytes(parts[1].read_bytes()[:40])
    assert cli.main(["report", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is damaged" in err and "--resume" in err and "allow_pickle" not in err, err
    code, err = _sweep([*args, "--out", str(out), "--resume"], capsys)
    assert code == 0 and "1 damaged chunk file(s) removed" in err, err
    assert (out / "sweep.csv").read_text() == (whole / "sweep.csv").read_text()


def _server(mode):
    """A TCP server on loopback that accepts and stays silent, or sends bytes that are not
    Dask's protocol; returns (port, stop)."""
    import socket
    import threading

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()
    sock.settimeout(0.2)
    stop = threading.Event()

    def serve():
        conns = []
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
                conns.append(conn)
            except OSError:
                pass
            for c in conns if mode == "garbage" else ():
                try:
                    c.sendall(b"\xff" * 4096)
                except OSError:
                    pass
        for c in conns:
            c.close()
        sock.close()

    threading.Thread(target=serve, daemon=True).start()
    return sock.getsockname()[1], stop.set


@pytest.mark.parametrize("mode", ["silent", "garbage"])
def test_a_scheduler_that_is_not_dask_is_refused_within_10_s(mode, tmp_path, capsys):
    pytest.importorskip("distributed")
    port, stop = _server(mode)
    try:
        start = time.perf_counter()
        code, err = _sweep(["car_tracking", "--over", "horizon.tf=[5]", "--scheduler", f"tcp://127.0.0.1:{port}",
                            "--out", str(tmp_path)], capsys)
        assert time.perf_counter() - start < 10
    finally:
        stop()
    assert code == 2 and err.startswith(f"ocp-chained: error: --scheduler tcp://127.0.0.1:{port}: "), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "sweep.csv").exists()


def test_workers_are_capped_with_a_warning(tmp_path, capsys):
    code, err = _sweep(["car_tracking", "--over", "horizon.tf=[5]", "--laws", "sfso", "--no-optimum",
                        "--out", str(tmp_path), "--workers", "1000"], capsys)
    cap = 4 * (os.cpu_count() or 1)
    assert code == 0 and "--workers 1000: more than 4 per core" in err and f"using {cap}" in err, err
    assert oc.Sweep.read(tmp_path).meta["workers"] == cap


def test_free_space_counts_the_trajectories(monkeypatch, tmp_path):
    import importlib

    sweep_module = importlib.import_module("ocp_chained.sweep")  # (the package's attribute is the function)
    seen = {}
    original = sweep_module.SweepFolder

    class Spy(original):
        def __init__(self, path, meta, resume, expected_bytes=0):
            seen[meta["keep_trajectories"]] = expected_bytes
            raise ValueError("--out: stop here")

    monkeypatch.setattr(sweep_module, "SweepFolder", Spy)
    for keep in (False, True):
        with pytest.raises(ValueError, match="stop here"):
            oc.sweep("car_tracking", {"boundary.x0[0]": [-3, -2]}, laws=["sfso"], keep_trajectories=keep,
                     out=tmp_path / str(keep))
    # 2 points (the parts and the final NPZ: twice), the optimum's N (d + 1) + 1 and one law's
    # 2001 samples of (t, x, u): 1 + 4 + 2 numbers each
    from ocp_chained.presets import resolve_settings

    s = resolve_settings(oc.load_problem("car_tracking"))
    assert seen[True] - seen[False] == 2 * 8 * 2 * (s.N * (s.degree + 1) + 1 + 2001) * 7


def test_a_full_disk_mid_sweep_says_resume(monkeypatch, tmp_path, capsys):
    import errno

    from ocp_chained.sweep import store

    def full(self, result, columns):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(store.SweepFolder, "write_part", full)
    code, err = _sweep(["car_tracking", "--over", "horizon.tf=[5]", "--laws", "sfso", "--no-optimum",
                        "--out", str(tmp_path)], capsys)
    assert code == 2 and "disk is full" in err and "--resume" in err, err


def test_verify_result_names_a_damaged_manifest_and_creates_nothing(tmp_path):
    missing = tmp_path / "nothing_here"
    with pytest.raises(ValueError, match="is not a folder"):
        oc.io.verify_result(missing)
    assert not missing.exists()
    (tmp_path / "manifest.json").write_text('{"run": "r"}')
    with pytest.raises(ValueError, match="not a manifest of ocp-chained"):
        oc.io.verify_result(tmp_path)
    with pytest.raises(TypeError, match="^path: "):
        oc.io.verify_result(5)


def test_successful_runs_write_only_into_their_out(tmp_path, monkeypatch, capsys):
    """show, solve, compare, report, sweep and export, each run to completion with its --out in a
    sandbox: afterwards the sandbox holds exactly what it held plus the --out folders; the
    working folder and the temporary folder are as they were (but for multiprocessing's
    socket, below)."""
    import tempfile

    sandbox = tmp_path / "sandbox"
    (sandbox / "work").mkdir(parents=True)
    (sandbox / "tmp").mkdir()
    (sandbox / "keep.txt").write_text("keep me\n")
    (sandbox / "work" / "ipopt.opt").write_text("max_iter 1\n")  # (never read)
    monkeypatch.chdir(sandbox / "work")
    monkeypatch.setenv("TMPDIR", str(sandbox / "tmp"))
    monkeypatch.setattr(tempfile, "tempdir", None)
    before = _tree(sandbox)
    outs = sandbox / "outs"
    small = ["--set", "mesh.N=40", "--set", "horizon.tf=5"]
    runs = [["show", "car_tracking"],
            ["solve", "bryson_denham_bounded", "--quiet", "--out", str(outs / "solve")],
            ["compare", "car_tracking", *small, "--laws", "sfso", "--quiet", "--out", str(outs / "compare")],
            ["report", "car_tracking", *small, "--laws", "sfso", "--quiet", "--out", str(outs / "report")],
            ["sweep", "car_tracking", *small, "--over", "boundary.x0[0]=[-3,-2]", "--laws", "sfso", "--quiet",
             "--workers", "1", "--out", str(outs / "sweep"), "--report"],
            ["export", "car_tracking", "--law", "sfso", "--out", str(outs / "export")]]
    for argv in runs:
        assert cli.main(argv) == 0, (argv, capsys.readouterr().err)
    # (the one exception: the sweep workers' forkserver keeps its listening socket in
    # multiprocessing's own pymp-* folder of the temporary folder while this process lives;
    # multiprocessing removes it at exit)
    after = {k: v for k, v in _tree(sandbox).items()
             if not k.startswith("outs" + os.sep) and not k.startswith(os.path.join("tmp", "pymp-"))}
    assert after == before, sorted(set(after) ^ set(before))
    assert {p.name for p in outs.iterdir()} == {"solve", "compare", "report", "sweep", "export"}


def test_a_model_factorys_own_message_is_kept():
    """A plugin (or registered) factory raising a message that names no field: the message is
    kept whole, under the model's field (it was dropped: ``model:``)."""
    from ocp_chained.models import registry

    @registry.register("toy_refusing_model")
    def toy(length=1.0):
        raise ValueError("the length must be positive")

    try:
        with pytest.raises(ValueError, match=r"^model: the length must be positive$"):
            oc.load_problem("car_tracking", {"model.kind": "toy_refusing_model", "model.params": {}})
    finally:
        registry._REGISTRY.pop("toy_refusing_model", None)


@pytest.mark.parametrize("damage", ["truncate npz", "edit json"])
def test_a_damaged_comparison_folder_is_refused_by_from_json_and_diff(damage, tmp_path, capsys):
    """A comparison folder whose files do not match its manifest: Comparison.from_json and diff
    refuse it in one line (a truncated NPZ gave a BadZipFile traceback)."""
    small = ["--set", "mesh.N=40", "--set", "horizon.tf=5", "--laws", "sfso", "--quiet", "--no-checks"]
    a, b = tmp_path / "a", tmp_path / "b"
    for folder in (a, b):
        assert cli.main(["compare", "car_tracking", *small, "--out", str(folder)]) == 0
    capsys.readouterr()
    target = b / ("comparison.npz" if damage == "truncate npz" else "comparison.json")
    data = target.read_bytes()
    target.write_bytes(data[: len(data) // 2] if damage == "truncate npz" else data.replace(b'"sfso"', b'"SFSO"', 1))
    with pytest.raises(ValueError, match="damaged result folder"):
        oc.Comparison.from_json(b)
    assert oc.Comparison.from_json(a).problem == "car_tracking"
    code = cli.main(["diff", str(a), str(b), "--out", str(tmp_path / "d")])
    err = capsys.readouterr().err
    assert code == 2 and "RUN_B" in err and "damaged" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "d" / "diff.html").exists()
