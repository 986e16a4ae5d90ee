"""The newer command-line surface fuzzed (issue 28): Ipopt options, sweep specs and export names,
seeded; every case ends with exit 0 (an "optimal" solve at the unmutated cost, an export
with every hostile text inside C comments or strings), exit 2 with one line, or exit 3 (a
solve not certified): never a traceback, a hang or a file outside --out. The 1000-case run is
``python benchmarks/fuzz_surface.py --n 1000``."""
from helpers import benchmark

fuzz = benchmark("fuzz_surface")

N = 250


def test_cases_are_deterministic_and_cover_every_family(tmp_path):
    a, b = fuzz.cases(60, 7, tmp_path), fuzz.cases(60, 7, tmp_path)
    assert a == b and {f for f, _, _ in a} == {"ipopt", "sweep", "export"}
    assert len({tuple(argv) for _, _, argv in a}) >= 55


def test_the_lexer_finds_code_outside_comments():
    text = 'int a; /* INJECTED */ const char *s = "EVIL \\" still"; // EVIL\nint INJECTED2 = 1;'
    assert "EVIL" not in fuzz.c_code(text) and "INJECTED2" in fuzz.c_code(text)


def test_fuzzed_surface():
    counts, failures, slowest = fuzz.check_all(N, seed=20261222, limit=60)
    assert not failures, "\n".join(f"case {i} ({family}): {why}" for i, family, _, why in failures[:10])
    for family in ("ipopt", "sweep", "export"):  # each family both accepted and refused some cases
        assert counts.get((family, 0), 0) >= 1 and counts.get((family, 2), 0) >= 10, counts
