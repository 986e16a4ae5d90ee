"""CI runs the README's set-up commands in a new virtual environment, in its clean clone."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_makes_and_activates_a_new_venv_before_the_readme_commands():
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    code = [line for line in lines if line and not line.startswith("#")]
    clone = next(i for i, line in enumerate(code) if line.startswith("git clone"))
    venv = next(i for i, line in enumerate(code) if re.match(r'python3 -m venv "\$(\w+)/env"$', line))
    activate = next(i for i, line in enumerate(code) if re.match(r'\. "\$\w+/env/bin/activate"$', line))
    first_pip = next(i for i, line in enumerate(code) if "pip install" in line)
    assert clone < venv < activate < first_pip
    # the venv lies outside the clone (its own temporary folder, removed on exit)
    folder = re.match(r'python3 -m venv "\$(\w+)/env"$', code[venv]).group(1)
    assert f'{folder}="$(mktemp -d)"' in code and folder in next(line for line in code if line.startswith("trap"))
    # every pip / python3 / ocp-chained after the activation is the venv's (no absolute interpreter)
    assert not any(re.search(r"/usr/bin/python|\bpip3? install --user", line) for line in code[activate:])
