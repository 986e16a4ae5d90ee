"""README's "Python API in five minutes": its code blocks run, in order, as they stand (issue 17 item 6)."""
import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def blocks():
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## Python API in five minutes\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_section_has_code():
    assert len(blocks()) >= 5


def test_the_blocks_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for code in blocks():
        exec(compile(code, str(README), "exec"), namespace)  # the README's own text, nothing else
    out = capsys.readouterr().out
    assert "sfso" in out and (tmp_path / "report_car" / "report.html").is_file()
