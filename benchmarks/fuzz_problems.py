"""Fuzzing of problem files: mutated built-in problems through ``ocp-chained show``.

    python benchmarks/fuzz_problems.py [--n 1400] [--seed 1] [--limit 30]

Every mutated file must give exit 0 (it is still a valid problem) or exit 2 with exactly one
line on stderr, within ``--limit`` seconds: never a traceback, never a hang. The test suite
runs the same mutations on a smaller seeded sample (``tests/test_fuzz_problems.py``).

Mutations, chosen at random: a value anywhere in the file replaced by one of a pool of
hostile values (extreme and non-finite numbers, wrong types, long or deep values,
expression strings that divide by zero or try to reach Python), a key removed or an
unknown one added, or the TOML text itself damaged (characters flipped, cut, repeated).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import random
import signal
import sys
import time
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE))

from ocp_chained import cli  # noqa: E402
from ocp_chained import toml_writer  # noqa: E402
from ocp_chained.resources import builtin_names, builtin_path  # noqa: E402

HOSTILE = [0, -1, 1, 2, 3, 10 ** 7, -(10 ** 9), 1e308, -1e308, 1e-320, float("inf"), float("-inf"),
           float("nan"), True, False, "", "free", "inf", "-inf", "nan", "x/0", "1/(t - t)", "log(-1)",
           "__import__('os').system('touch FUZZ')", "(" * 300 + "1" + ")" * 300, "a" * 20000,
           "sqrt(-1)", "t", "pi", "2*pi", "1e999", [], [0], [1, 2, 3], [[1, 2], [3, 4]], [[[[[[]]]]]],
           ["free", "free"], [float("nan")], {}, {"x": 1}, {"kind": "chained"}, "chained", "custom"]


def _paths(node, prefix=()):
    """Every (path, value) below ``node`` (dict keys and list indices)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,), v
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix + (i,), v
            yield from _paths(v, prefix + (i,))


def _set(node, path, value):
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _delete(node, path):
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]


def mutate(rng, text):
    """One mutated problem file (text) from the text of a built-in one."""
    kind = rng.random()
    if kind < 0.25:  # damage the text
        chars = list(text)
        for _ in range(rng.randint(1, 6)):
            i = rng.randrange(len(chars))
            op = rng.randrange(3)
            if op == 0:
                chars[i] = rng.choice("[]{}=\"',.#\n0123456789eE+-xyz\\\u00e9\x00")
            elif op == 1:
                del chars[i]
            else:
                chars[i:i] = chars[i:i + rng.randint(1, 40)]
        return "".join(chars)
    data = tomllib.loads(text)
    paths = list(_paths(data))
    path, _ = rng.choice(paths)
    if kind < 0.8:
        _set(data, path, rng.choice(HOSTILE))
    elif kind < 0.9:
        _delete(data, path)
    else:
        table = rng.choice([v for p, v in paths if isinstance(v, dict)] or [data])
        table[rng.choice(["bogus", "tf", "x0", "N", "kind", "u"])] = rng.choice(HOSTILE)
    return toml_writer.dumps(data)


class _Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise _Timeout


def check(path, limit=30):
    """Run ``show`` on ``path``: ``(exit code, stderr, seconds)``; raises on a hang."""
    err = io.StringIO()
    start = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(limit)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = cli.main(["show", str(path)])
    except _Timeout:
        raise AssertionError(f"{path}: no answer within {limit} s") from None
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, err.getvalue(), time.perf_counter() - start


def cases(n, seed):
    """``n`` mutated problem texts, deterministic for ``seed``."""
    rng = random.Random(seed)
    texts = [builtin_path("problems", name).read_text(encoding="utf-8") for name in builtin_names("problems")]
    return [mutate(rng, rng.choice(texts)) for _ in range(n)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1400)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--limit", type=int, default=30)
    ap.add_argument("--dir", type=Path, default=Path("fuzz_cases"))
    args = ap.parse_args(argv)
    args.dir.mkdir(exist_ok=True)
    counts, slowest = {0: 0, 2: 0}, 0.0
    for i, text in enumerate(cases(args.n, args.seed)):
        path = args.dir / f"case{i:05d}.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        code, err, sec = check(path, args.limit)
        lines = err.strip().splitlines()
        if code not in counts or (code == 2 and (len(lines) != 1 or not lines[0].startswith("ocp-chained: error:"))):
            print(f"{path}: exit {code}, stderr {err!r}")
            return 1
        counts[code] += 1
        slowest = max(slowest, sec)
    print(f"{args.n} mutated problem files: {counts[0]} valid, {counts[2]} rejected with one line, "
          f"no traceback, no hang (slowest {slowest:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
