"""The bad-input catalogue (issue 15): every case exits 2 with exactly one stderr line that names
the field, computes nothing, and leaves a good earlier result in ``--out`` as it was; the
Python API raises ``ValueError`` (``ProblemError``) naming the argument.
"""
import json
import math
import os

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained import cli
from ocp_chained.io import verify_result, write_solution
from ocp_chained.laws import make_law
from ocp_chained.problem import ProblemError
from ocp_chained.simulate import simulate

DEEP = "[" * 40 + "]" * 40


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A complete earlier result: every bad run below points --out at it."""
    folder = tmp_path_factory.mktemp("good")
    write_solution(oc.solve_optimal("bryson_denham"), folder)
    return folder, verify_result(folder)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("files")
    (d / "broken.toml").write_text("[model\nkind = 'chained'\n")
    (d / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "a_file").write_text("not a folder")
    os.mkfifo(d / "fifo")  # a reader of it would block
    (d / "big.txt").write_text("0 " * (1 << 20) + "1\n")  # over the 1 MiB of an input file
    (d / "ma57.toml").write_text('[mesh]\nscheme = "radau"\ndegree = 3\nN = 20\n'
                                 '[ipopt]\ntol = 1e-8\nmax_iter = 50\nprint_level = 0\nlinear_solver = "ma57"\n')
    return d


S = "--set"
SOLVE = ["solve", "--quiet", "--no-checks"]
SWEEP = ["sweep", "--quiet"]
# (label, command, problem, extra args, the field the one line must name)
CASES = [
    ("unknown problem", SOLVE, "no_such_problem", [], "PROBLEM"),
    ("missing file", SOLVE, "missing.toml", [], "PROBLEM"),
    ("not TOML", SOLVE, "{files}/broken.toml", [], "{files}/broken.toml"),
    ("deep TOML", ["show"], "{files}/deep.toml", [], "{files}/deep.toml"),
    ("deep --set", ["show"], "car_tracking", [S, f"cost.Q={DEEP}"], "cost.Q"),
    ("--set without =", ["show"], "car_tracking", [S, "horizon.tf"], "--set"),
    ("unknown key", SOLVE, "bryson_denham", [S, "horizon.foo=1"], "horizon.foo"),
    ("unknown table", SOLVE, "bryson_denham", [S, "foo.bar=1"], "foo"),
    ("unknown model kind", SOLVE, "bryson_denham", [S, "model.kind=\"rocket\""], "model.kind"),
    ("unknown model parameter", SOLVE, "chained_steering", [S, "model.params.zz=1"], "model.params.zz"),
    ("n too small", SOLVE, "chained_steering", [S, "model.params.n=2"], "model.params.n"),
    ("n too large", ["show"], "chained_steering", [S, "model.params.n=1000000"], "model.params.n"),
    ("tf <= t0", SOLVE, "bryson_denham", [S, "horizon.tf=0"], "horizon.tf"),
    ("tracking horizon too long", ["show"], "car_tracking", [S, "horizon.tf=1e308"], "horizon.tf"),
    ("tf non-numeric", SOLVE, "bryson_denham", [S, "horizon.tf=\"soon\""], "horizon.tf"),
    ("free tf without bounds", SOLVE, "bryson_denham", [S, "horizon.tf=\"free\""], "horizon.tf_bounds"),
    ("tf bounds reversed", SOLVE, "min_time_double_integrator", [S, "horizon.tf_bounds=[3,2]"], "horizon.tf_bounds"),
    ("tf guess outside", SOLVE, "min_time_double_integrator", [S, "horizon.tf_guess=20"], "horizon.tf_guess"),
    ("tf bounds on fixed tf", SOLVE, "bryson_denham", [S, "horizon.tf_bounds=[1,2]"], "horizon.tf_bounds"),
    ("free tf on tracking", SOLVE, "car_tracking", [S, "horizon.tf=\"free\"", S, "horizon.tf_bounds=[1,2]"],
     "horizon.tf"),
    ("x0 wrong length", SOLVE, "bryson_denham", [S, "boundary.x0=[0]"], "boundary.x0"),
    ("x0 not a number", SOLVE, "bryson_denham", [S, "boundary.x0=[\"zero\", 1]"], "boundary.x0[0]"),
    ("x0 and model_x0", SOLVE, "ppr_tracking", [S, "boundary.x0=[0,0,0,0,0,0]"], "boundary.x0"),
    ("model_x0 on regulation", SOLVE, "bryson_denham", [S, "boundary.x0=null", S, "boundary.model_x0=[0,1]"],
     "boundary.model_x0"),
    ("physical_x0 on the singular set", SOLVE, "car_tracking",
     [S, "boundary.x0=null", S, "boundary.physical_x0=[0,0,1.5707963267948966,0]"], "boundary.physical_x0"),
    ("physical_x0 without [physical]", SOLVE, "bryson_denham",
     [S, "boundary.x0=null", S, "boundary.physical_x0=[0,1]"], "boundary.physical_x0"),
    ("xf bad entry", SOLVE, "bryson_denham", [S, "boundary.xf=[0,\"open\"]"], "boundary.xf[1]"),
    ("xf wrong length", SOLVE, "bryson_denham", [S, "boundary.xf=[0,0,0]"], "boundary.xf"),
    ("terminal unknown name", SOLVE, "bryson_denham", [S, "boundary.terminal=[\"x + z\"]"], "boundary.terminal[0]"),
    ("R negative", SOLVE, "bryson_denham", [S, "cost.R=[-1]"], "cost.R"),
    ("R zero, input unbounded", SOLVE, "bryson_denham", [S, "cost.R=[0]"], "cost.R"),
    ("Q not symmetric", SOLVE, "bryson_denham", [S, "cost.Q=[[1,2],[0,1]]"], "cost.Q"),
    ("Q indefinite", SOLVE, "bryson_denham", [S, "cost.Q=[1,-1]"], "cost.Q"),
    ("terminal unknown word", SOLVE, "bryson_denham", [S, "cost.terminal=\"lots\""], "cost.terminal"),
    ("time weight on fixed tf", SOLVE, "bryson_denham", [S, "cost.time=1"], "cost.time"),
    ("negative time weight", SOLVE, "min_time_double_integrator", [S, "cost.time=-1"], "cost.time"),
    ("lagrange unknown name", SOLVE, "bryson_denham", [S, "cost.lagrange=\"u^2 + speed\""], "cost.lagrange"),
    ("lagrange not finite", SOLVE, "bryson_denham", [S, "cost.lagrange=\"sqrt(-1 - u^2)\""], "cost.lagrange"),
    ("mayer of an input", SOLVE, "bryson_denham", [S, "cost.mayer=\"u\""], "cost.mayer"),
    ("x_ref wrong length", SOLVE, "bryson_denham", [S, "cost.x_ref=[0]"], "cost.x_ref"),
    ("lagrange on tracking", SOLVE, "car_tracking", [S, "cost.lagrange=\"x1e^2\""], "cost.lagrange"),
    ("path unknown name", SOLVE, "bryson_denham", [S, "constraints.path=[\"x - ceiling\"]"], "constraints.path[0]"),
    ("path names count", SOLVE, "bryson_denham", [S, "constraints.path=[\"x - 1\"]", S, "constraints.names=[]"],
     "constraints.names"),
    ("u_min = inf", SOLVE, "bryson_denham", [S, "bounds.u_min=[\"inf\"]"], "bounds.u_min"),
    ("x_max = -inf", SOLVE, "bryson_denham", [S, "bounds.x_max=[\"-inf\", 1]"], "bounds.x_max"),
    ("u_max < u_min", SOLVE, "bryson_denham", [S, "bounds.u_min=[1]", S, "bounds.u_max=[0]"], "bounds.u_max"),
    ("x0 outside bounds", SOLVE, "bryson_denham", [S, "bounds.x_min=[1, -5]"], "boundary.x0"),
    ("N zero", SOLVE, "bryson_denham", [S, "mesh.N=0"], "mesh.N"),
    ("N too large", SOLVE, "bryson_denham", [S, "mesh.N=10000000"], "mesh.N"),
    ("degree 12", SOLVE, "bryson_denham", [S, "mesh.degree=12"], "mesh.degree"),
    ("scheme unknown", SOLVE, "bryson_denham", [S, "mesh.scheme=\"euler\""], "mesh.scheme"),
    ("grid not increasing", SOLVE, "bryson_denham", [S, "mesh.grid=[0,0.6,0.5,1]"], "mesh.grid"),
    ("grid file missing", SOLVE, "bryson_denham", [S, "mesh.grid_file=\"nowhere.txt\""], "mesh.grid_file"),
    ("tolerance negative", SOLVE, "bryson_denham", [S, "mesh.tolerance=-1"], "mesh.tolerance"),
    ("refine not boolean", SOLVE, "bryson_denham", [S, "mesh.refine=\"sometimes\""], "mesh.refine"),
    ("Ipopt option unknown", SOLVE, "bryson_denham", [S, "ipopt.no_such_option=1"], "ipopt.no_such_option"),
    ("Ipopt value invalid", SOLVE, "bryson_denham", [S, "ipopt.mu_strategy=\"sometimes\""], "ipopt.mu_strategy"),
    ("linear solver missing", SOLVE, "bryson_denham", [S, "ipopt.linear_solver=\"ma57\""], "ipopt.linear_solver"),
    ("--ipopt wrong type", SOLVE, "bryson_denham", ["--ipopt", "tol=abc"], "ipopt.tol"),
    ("--ipopt reserved", SOLVE, "bryson_denham", ["--ipopt", "hessian_approximation=limited-memory"],
     "ipopt.hessian_approximation"),
    ("unknown preset", SOLVE, "bryson_denham", ["--solver", "turbo"], "solver"),
    ("preset with missing linear solver", SOLVE, "bryson_denham", ["--solver", "{files}/ma57.toml"],
     "ipopt.linear_solver"),
    ("description not a string", ["show"], "bryson_denham", [S, "description=5"], "description"),
    ("name not a string", ["show"], "bryson_denham", [S, "name=7"], "name"),
    ("dynamics divide by zero", SOLVE, "bryson_denham", [S, "model.dynamics=[\"v/0\", \"u\"]"], "model.dynamics[0]"),
    ("dynamics log of a negative", SOLVE, "bryson_denham", [S, "model.dynamics=[\"log(-1 - v*v)\", \"u\"]"],
     "model.dynamics[0]"),
    ("dynamics code injection", SOLVE, "bryson_denham",
     [S, "model.dynamics=[\"__import__('os').system('touch X')\", \"u\"]"], "model.dynamics[0]"),
    ("reference not finite", SOLVE, "car_tracking", [S, "reference.u=[\"1/(t - t)\", \"0\"]"], "reference.u[0]"),
    ("custom model without dynamics", SOLVE, "bryson_denham", [S, "model.dynamics=null"], "model.dynamics"),
    ("error kind unknown", SOLVE, "car_tracking", [S, "model.error=\"relative\""], "model.error"),
    ("guess wrong length", SOLVE, "brachistochrone", [S, "guess.x=[\"s\"]"], "guess.x"),
    ("guess unknown name", SOLVE, "brachistochrone", [S, "guess.u=[\"t\"]"], "guess.u[0]"),
    ("--out is a file", SOLVE, "bryson_denham", ["--out", "{files}/a_file"], "--out"),
    ("--out below a file", SOLVE, "bryson_denham", ["--out", "{files}/a_file/sub"], "--out"),
    ("unknown law", ["compare", "--quiet", "--no-checks"], "car_tracking", ["--laws", "magic"], "--laws"),
    ("guess law not compared", ["compare", "--quiet", "--no-checks"], "car_tracking",
     ["--laws", "sfso", "--guess-law", "sfno"], "--guess-law"),
    ("empty law list", ["report", "--quiet", "--no-checks"], "car_tracking", ["--laws", ","], "--laws"),
    # hardening, second round (issue 28): options that touch files or change what is solved,
    # inputs that are not regular files, sizes checked before work, values that are not finite
    ("ipopt output_file in show", ["show"], "chained_steering", [S, 'ipopt.output_file="{files}/X"'],
     "ipopt.output_file"),
    ("--ipopt output_file", SOLVE, "bryson_denham", ["--ipopt", "output_file=X"], "ipopt.output_file"),
    ("ipopt option_file_name", ["show"], "bryson_denham", [S, 'ipopt.option_file_name="X"'], "ipopt.option_file_name"),
    ("ipopt library to load", ["show"], "bryson_denham", [S, 'ipopt.hsllib="X.so"'], "ipopt.hsllib"),
    ("ipopt any *_file", ["show"], "bryson_denham", [S, 'ipopt.some_file="X"'], "ipopt.some_file"),
    ("ipopt maximise", SOLVE, "min_time_double_integrator", ["--ipopt", "obj_scaling_factor=-1"],
     "ipopt.obj_scaling_factor"),
    ("ipopt maximise in the file", ["show"], "min_time_double_integrator", [S, "ipopt.obj_scaling_factor=-1"],
     "ipopt.obj_scaling_factor"),
    ("ipopt bounds counted infinite", SOLVE, "bryson_denham_bounded", ["--ipopt", "nlp_upper_bound_inf=0.01"],
     "ipopt.nlp_upper_bound_inf"),
    ("ipopt barrier target", SOLVE, "bryson_denham_bounded", ["--ipopt", "mu_target=0.1"], "ipopt.mu_target"),
    ("ipopt relaxed fixed variables", SOLVE, "bryson_denham", ["--ipopt", "fixed_variable_treatment=relax_bounds"],
     "ipopt.fixed_variable_treatment"),
    ("ipopt integer overflow", SOLVE, "bryson_denham", ["--ipopt", "max_iter=1000000000000"], "ipopt.max_iter"),
    ("grid file is a device", ["show"], "car_tracking", [S, 'mesh.grid_file="/dev/zero"'], "mesh.grid_file"),
    ("grid file is a FIFO", ["show"], "car_tracking", [S, 'mesh.grid_file="{files}/fifo"'], "mesh.grid_file"),
    ("grid file is a folder", ["show"], "car_tracking", [S, 'mesh.grid_file="{files}"'], "mesh.grid_file"),
    ("grid file too large", ["show"], "car_tracking", [S, 'mesh.grid_file="{files}/big.txt"'], "mesh.grid_file"),
    ("custom model too many states", ["show"], "bryson_denham",
     [S, "model.states=" + json.dumps([f"s{i}" for i in range(101)])], "model.states"),
    ("law value infinite", ["compare", "--quiet", "--no-checks"], "car_tracking",
     ["--law-set", "ofso.delta=Infinity"], "laws.ofso.delta"),
    ("show checks law tables", ["show"], "car_tracking", [S, "laws.backstepping.bogus=1"], "laws.backstepping.bogus"),
    ("export table too large", ["export", "--law", "sfno"], "car_tracking", [S, "horizon.tf=1e5"], "horizon.tf"),
    ("export unknown law", ["export", "--law", "nosuch"], "car_tracking", [], "--law: unknown law"),
    ("--law-set of a law not compared", ["compare", "--quiet", "--no-checks"], "car_tracking",
     ["--laws", "sfso", "--law-set", "ofso.delta=-1"], "--law-set ofso.delta"),
    ("--law-set of a law that does not apply", ["report", "--quiet", "--no-checks"], "car_tracking",
     ["--law-set", "backstepping.k1=3"], "--law-set backstepping.k1"),
    ("--law-set of a law not exported", ["export", "--law", "sfno"], "car_tracking",
     ["--law-set", "ofso.delta=0.1"], "--law-set ofso.delta"),
    ("terminal weight on a fixed final state", ["show"], "bryson_denham", [S, "cost.terminal=[1,1]"],
     "cost.terminal"),
    ("sweep law that does not apply", SWEEP, "car_tracking", ["--over", "boundary.x0[0]=[-3,-2]", "--laws",
                                                              "backstepping"], "--laws"),
    ("sweep unknown law key", SWEEP, "car_tracking", ["--over", "laws.ofso.bogus=[1,2]", "--laws", "ofso"],
     "--over laws.ofso.bogus=1"),
    ("sweep invalid law value", SWEEP, "ppr_tracking", ["--over", "laws.backstepping.k1=[-1,1]", "--laws",
                                                        "backstepping"], "--over laws.backstepping.k1=-1"),
    ("sweep logspace overflow", SWEEP, "car_tracking", ["--over", "horizon.tf=logspace(0,400,3)"], "--over horizon.tf"),
    ("sweep scheduler not a URL", SWEEP, "car_tracking", ["--over", "horizon.tf=[5]", "--scheduler", "notaurl"],
     "--scheduler"),
    ("sweep scheduler ucx", SWEEP, "car_tracking", ["--over", "horizon.tf=[5]", "--scheduler", "ucx://x:1"],
     "--scheduler"),
    ("sweep scheduler inproc", SWEEP, "car_tracking", ["--over", "horizon.tf=[5]", "--scheduler", "inproc://x"],
     "--scheduler"),
]


def test_the_catalogue_is_large_and_distinct():
    assert len(CASES) >= 60
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("label,command,problem,extra,field", CASES, ids=[c[0] for c in CASES])
def test_bad_cli_input(label, command, problem, extra, field, good, files, capsys, tmp_path, monkeypatch):
    folder, before = good
    monkeypatch.chdir(tmp_path)
    fmt = {"files": str(files)}
    argv = [command[0], problem.format(**fmt), *command[1:], *[a.format(**fmt) for a in extra]]
    if command[0] != "show" and "--out" not in extra:
        argv += ["--out", str(folder)]
    code = cli.main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (out, err)
    assert len(lines) == 1, err
    assert lines[0].startswith(f"ocp-chained: error: {field.format(**fmt)}"), lines[0]
    assert "Traceback" not in err and "solution.json" not in out
    assert verify_result(folder) == before  # the good earlier result is as it was
    assert not (tmp_path / "X").exists()


def test_set_name_is_used(capsys):
    assert cli.main(["show", "bryson_denham", "--set", "name=\"mine\""]) == 0
    assert json.loads(capsys.readouterr().out)["name"] == "mine"


def test_show_into_a_closed_pipe_exits_quietly():
    import subprocess
    import sys
    proc = subprocess.run(f"{sys.executable} -m ocp_chained.cli show car_tracking | head -c 10 > /dev/null",
                          shell=True, capture_output=True, text=True, timeout=120)
    assert proc.stderr == ""


@pytest.mark.parametrize("name", oc.builtin_names("problems"))
@pytest.mark.parametrize("fmt", ["json", "toml"])
def test_show_round_trips_every_built_in_problem(name, fmt, tmp_path, capsys):
    assert cli.main(["show", name, "--format", fmt]) == 0
    path = tmp_path / f"p.{fmt}"
    path.write_text(capsys.readouterr().out)
    assert json.loads(oc.load_problem(path).to_json()) == json.loads(oc.load_problem(name).to_json())


# -- the Python API ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def car():
    p = oc.load_problem("car_tracking")
    return p, make_law("sfso", p)


def test_api_simulate_arguments(car):
    p, law = car
    with pytest.raises(ValueError, match=r"^x0: expected 4 finite numbers"):
        simulate(p, law, x0=[1, 2])
    with pytest.raises(ValueError, match=r"^t: the grid must start at t0 = 0"):
        simulate(p, law, t=[-1, 0, 1])
    with pytest.raises(ValueError, match=r"^law: 'sfso' was built for a problem with 4 states"):
        simulate(oc.load_problem("ppr_tracking"), law)
    with pytest.raises(ValueError, match=r"^law: expected a FeedbackLaw"):
        simulate(p, "sfso")


def test_api_overrides_and_problem_arguments():
    with pytest.raises(ProblemError, match=r"^overrides: expected a dict"):
        oc.load_problem("car_tracking", [("horizon.tf", 3)])
    with pytest.raises(ProblemError, match=r"^3: override keys must be dotted strings"):
        oc.load_problem("car_tracking", {3: 1})
    with pytest.raises(ValueError, match=r"^problem: expected a Problem, a built-in name or a path"):
        oc.solve_optimal(5)
    assert oc.solve_optimal("bryson_denham").status == "optimal"  # a name is accepted
    with pytest.raises(ValueError, match=r"law sfso: unknown parameter 'gain'"):
        make_law("sfso", oc.load_problem("car_tracking"), gain=2)


def test_api_numpy_values_are_accepted():
    p = oc.load_problem("car_tracking", {"mesh.N": np.int64(120), "boundary.x0": np.array([-2.0, -1.0, math.pi, 0.0]),
                                          "cost.R": np.array([20.0, 20.0])})
    assert p.mesh["N"] == 120 and type(p.mesh["N"]) is int and p.x0[2] == math.pi
    assert oc.solve_optimal(p, N=np.int64(100)).mesh["N"] == 100


def test_api_relative_definiteness():
    p = oc.load_problem("car_tracking", {"cost.R": [1e-13, 1e-13]})  # tiny but positive definite
    assert p.R[0, 0] == 1e-13
