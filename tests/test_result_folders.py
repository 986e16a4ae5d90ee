"""Result folders hold the files of one complete run: kills, full disks, concurrent runs (issue 15)."""
import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

import ocp_chained as oc
from ocp_chained.io import MANIFEST, ResultFolder, verify_result, write_solution

SMALL = ["bryson_denham", "--quiet", "--no-checks"]
CHEAP_CAR = ["--laws", "sfso", "--no-checks", "--set", "mesh.N=100"]  # a report in about 2 s


def run_cli(*args, cwd):
    proc = subprocess.run([sys.executable, "-m", "ocp_chained.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


# A child that runs the CLI and SIGKILLs itself at the k-th file operation of its write phase
# (the k-th os.replace or os.unlink the io module makes): fault injection from outside the
# package, nothing in the package knows about it.
KILLER = textwrap.dedent("""
    import os, signal, sys, types
    import ocp_chained.io as io
    k = int(sys.argv[1])
    calls = {"n": 0}
    def wrap(fn):
        def inner(*a, **kw):
            calls["n"] += 1
            if calls["n"] == k:
                os.kill(os.getpid(), signal.SIGKILL)
            return fn(*a, **kw)
        return inner
    io.os = types.SimpleNamespace(**{n: getattr(os, n) for n in dir(os)})
    io.os.replace, io.os.unlink = wrap(os.replace), wrap(os.unlink)
    from ocp_chained.cli import main
    sys.exit(main(sys.argv[2:]))
""")


def kill_run(k, args, cwd):
    return subprocess.run([sys.executable, "-c", KILLER, str(k), *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300).returncode


def manifest_run(folder):
    return json.loads((folder / MANIFEST).read_text())["run"]


@pytest.mark.parametrize("command,first,second", [
    ("solve", ["bryson_denham"], ["double_integrator_partial"]),
    ("report", ["car_tracking", *CHEAP_CAR, "--set", "horizon.tf=20"],
     ["car_tracking", *CHEAP_CAR, "--set", "horizon.tf=25"]),
])
def test_kill_during_the_write_phase_leaves_one_complete_run(tmp_path, command, first, second):
    out = tmp_path / "out"
    code, _, err = run_cli(command, *first, "--quiet", "--out", str(out), cwd=tmp_path)
    assert code in (0, 3), err  # 3: files written, optimum uncertified on the cheap mesh
    old = verify_result(out)
    first_data = json.loads((out / ("solution.json" if command == "solve" else "comparison.json")).read_text())
    killed_at = []
    for k in (1, 2, 3, 4, 6, 9, 13, 18, 24, 30):  # from the first file operation to past the last
        code = kill_run(k, [command, *second, "--quiet", "--out", str(out)], tmp_path)
        if code in (0, 3):  # the run got past its last file operation: nothing left to kill
            break
        assert code == -9
        killed_at.append(k)
        now = verify_result(out)  # rolls an interrupted commit forward, checks every hash
        assert not any(p.name.endswith(".tmp") for p in out.iterdir())  # removed by the next access
        data = json.loads((out / ("solution.json" if command == "solve" else "comparison.json")).read_text())
        if now["run"] == old["run"]:  # killed before the commit point: the old run, whole
            assert now == old
        else:  # killed after it: the new run, completed from its journal
            assert data["problem"] == second[0] and data != first_data
            old = now
        first_data = data
    assert len(killed_at) >= 4
    final = verify_result(out)
    listing = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert listing == sorted([MANIFEST, *final["files"]])


def test_second_run_into_a_folder_in_use_exits_2(tmp_path):
    out = tmp_path / "busy"
    with ResultFolder(out):
        code, _, err = run_cli("solve", *SMALL, "--out", str(out), cwd=tmp_path)
    assert code == 2
    assert err.strip().splitlines() == [f"ocp-chained: error: --out: {str(out)!r} is in use by another "
                                        "ocp-chained run (wait for it to finish, or choose another folder)"]
    assert not (out / "solution.json").exists()


def test_out_is_checked_before_any_computing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run_cli("solve", "hypersensitive", "--refine", "--out", str(blocker), cwd=tmp_path)
    assert code == 2 and "exists and is not a folder" in err and "mesh round" not in err
    code, _, err = run_cli("solve", *SMALL, "--out", str(blocker / "sub"), cwd=tmp_path)
    assert code == 2 and err.startswith("ocp-chained: error: --out: cannot create")
    if os.geteuid() != 0:  # root writes anywhere
        locked = tmp_path / "ro"
        locked.mkdir(mode=0o500)
        code, _, err = run_cli("solve", *SMALL, "--out", str(locked), cwd=tmp_path)
        assert code == 2 and "is not writable" in err


def test_report_into_another_reports_folder_keeps_only_the_new_files(tmp_path):
    out = tmp_path / "r"
    assert run_cli("report", "car_tracking", *CHEAP_CAR, "--set", "horizon.tf=20", "--quiet", "--out", str(out),
                   cwd=tmp_path)[0] in (0, 3)
    car_pngs = {p.name for p in out.glob("*.png")}
    code, _, err = run_cli("report", "ppr_tracking", "--no-checks", "--set", "horizon.tf=5", "--set", "mesh.N=100",
                           "--quiet", "--out", str(out), cwd=tmp_path)
    assert code in (0, 3), err
    files = verify_result(out)["files"]
    assert {p.name for p in out.glob("*.png")} == {n for n in files if n.endswith(".png")}
    assert car_pngs - set(files)  # the car's own figures are gone
    assert json.loads((out / "comparison.json").read_text())["problem"] == "ppr_tracking"


def test_stale_temporary_files_are_removed_by_the_next_run(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    (out / ".solution.json.12345.deadbeef.tmp").write_text("torn")
    (out / "notes.txt").write_text("mine")
    assert run_cli("solve", *SMALL, "--out", str(out), cwd=tmp_path)[0] == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".ocp-chained.lock", MANIFEST, "notes.txt", "solution.json", "solution.npz"]


def test_a_reader_detects_a_torn_folder(tmp_path):
    out = tmp_path / "t"
    write_solution(oc.solve_optimal("bryson_denham"), out)
    verify_result(out)
    (out / "solution.npz").write_bytes(b"not the file of that run")
    with pytest.raises(ValueError, match="does not match the manifest"):
        verify_result(out)
    (out / MANIFEST).unlink()
    with pytest.raises(ValueError, match="holds no complete run"):
        verify_result(out)


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("mount") is None, reason="needs root to mount a tmpfs")
def test_full_disk_names_the_file_and_keeps_the_previous_result(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(disk)]).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = disk / "out"
        write_solution(oc.solve_optimal("bryson_denham"), out)
        before = verify_result(out)
        (disk / "filler").write_bytes(b"\0" * (shutil.disk_usage(disk).free - 80_000))
        big = oc.solve_optimal("car_tracking")  # solution.npz of about 100 kB
        with pytest.raises(OSError, match=r"cannot write .*solution\.(json|npz): No space left on device; "
                                          r"the previous result in the folder is unchanged"):
            write_solution(big, out)
        assert verify_result(out) == before
        assert not any(p.name.endswith(".tmp") for p in out.iterdir())
        (disk / "filler").unlink()
        code, _, err = run_cli("solve", "car_tracking", "--quiet", "--no-checks", "--out", str(out), cwd=tmp_path)
        assert code == 0, err
    finally:
        subprocess.run(["umount", str(disk)])
