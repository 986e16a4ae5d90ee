"""Fuzzed problem files (issue 15): 320 seeded mutations of the built-in problems give exit 0
or exit 2 with one line, never a traceback, never a hang (30 s each). The larger run is
``python benchmarks/fuzz_problems.py --n 1400``."""
from helpers import benchmark

fuzz = benchmark("fuzz_problems")

N = 320


def test_mutations_are_deterministic_and_varied():
    a, b = fuzz.cases(50, 7), fuzz.cases(50, 7)
    assert a == b and len(set(a)) >= 45


def test_fuzzed_problem_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    outcomes = {0: 0, 2: 0}
    for i, text in enumerate(fuzz.cases(N, seed=20261215)):
        path = tmp_path / f"case{i:04d}.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        code, err, _ = fuzz.check(path, limit=30)  # raises on a hang
        assert code in outcomes, (path.read_text()[:2000], err)
        if code == 2:
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("ocp-chained: error: "), (text[:2000], err)
        outcomes[code] += 1
    assert not (tmp_path / "FUZZ").exists()  # no expression ever reached Python
    assert outcomes[2] >= N // 2 and outcomes[0] >= 10  # most mutations are caught, some stay valid
