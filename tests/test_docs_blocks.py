"""Every code block of the README and docs runs.

```python blocks are executed twice in one process (a public name such as ``nftsm.simulate`` must
stay what it is after use). ```bash / ```console blocks: every ``nftsm ...`` command is run through
the CLI (click's CliRunner on ``nftsm.cli.main:main``), the commands of one page in order in one
temporary folder, so a page may use what its earlier commands wrote. Long-running commands get
the short variant listed in ``SHORTER``; the commands in ``SKIPPED`` are not run, for the reason
given. Plain ``` blocks (tree listings, generated help) are not code.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner

from nftsm.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.M | re.S)

# (pattern a command line matches, reason it is not run)
SKIPPED = [
    (r"^(python3\.11 -m venv |\. \.venv/bin/activate$|pip install )", "sets up a virtual environment and installs the package"),
    (r"^python -m pytest\b", "runs this test suite"),
    (r"^nftsm paper\b", "reproduces the whole paper (all figures and tables); its pieces run in the compare/run blocks"),
    (r"^nftsm ros2(-sim)? ", "runs a DDS participant until its duration; tests/test_ros2_docs.py runs the commands of docs/ros2.md as processes"),
    (r"^nftsm bench\b", "times solve_ivp and python-control against the kernel (minutes); tests/test_bench.py tests the benchmark code"),
    (r"^nftsm league\b", "runs a whole league (every entrant tuned, then hundreds of runs); tests/test_league.py runs tiny leagues through the same runner"),
    (r"^python -m nftsm\.cli\.docgen\b", "rewrites the generated docs in place; tests/test_docs_numbers.py checks them against what docgen makes"),
    (r"^nftsm (app|stream)\b", "serves a page or a stream until stopped; tests/test_app.py and tests/test_stream.py run them"),
]
# (pattern, replacement or a function of the command): the short variant actually run
SHORTER = [
    (r"--limit \d+", "--limit 4"),                                           # Monte Carlo sweeps
    (r"^(nftsm sweep (?!.*--limit).*)$", r"\1 --limit 4"),                  # the 10,000-run sweep
    (r"--trials \d+", "--trials 2 --conditions 2"),                         # Optuna tuning
    (r"^(nftsm animate .*)$", r"\1 --speed-up 20"),                         # 20 frames, not 400
    (r"^(nftsm sensing-study .*)$", r"\1 --scenario turtlebot3-sine --duration 0.1"),  # 21 short runs, not 42 of 20 s
    (r"^(nftsm (run|compare) .*robot\.plant=mujoco.*)$", r"\1 --set simulation.duration=2"),
]


def blocks(page: Path):
    """(language, text) of each fenced block of ``page``."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text())]


def shell_commands(text: str) -> list[str]:
    """The commands of a bash block: continuations joined, comments and prompts removed."""
    commands, pending = [], ""
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("$ "):
            line = line[2:]
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line = " ".join((pending + line).split())
        pending = ""
        line = re.sub(r"\s+#.*$", "", line) if not line.startswith("#") else ""
        commands += [part.strip() for part in line.split(" && ") if part.strip()]
    return commands


def planned(command: str) -> tuple[str | None, str]:
    """(command to run or None, note) for one documented command."""
    for pattern, reason in SKIPPED:
        if re.search(pattern, command):
            return None, reason
    if not command.startswith("nftsm "):
        raise AssertionError(f"not an nftsm command and not listed in SKIPPED: {command!r}")
    short = command
    for pattern, replacement in SHORTER:
        short = re.sub(pattern, replacement, short)
    return short, "" if short == command else "short variant"


def python_blocks():
    return [pytest.param(page, i, text, id=f"{page.name}-{i}")
            for page in PAGES for i, (lang, text) in enumerate(blocks(page)) if lang == "python"]


def shell_pages():
    return [page for page in PAGES if any(lang in ("bash", "console", "sh") for lang, _ in blocks(page))]


def test_blocks_are_found():
    languages = {lang for page in PAGES for lang, _ in blocks(page)}
    assert languages <= {"", "python", "bash", "console", "sh", "toml"}, languages
    assert len(python_blocks()) >= 2 and len(shell_pages()) >= 5


@pytest.mark.slow
@pytest.mark.parametrize("page, index, text", python_blocks())
def test_python_block_runs_twice(page, index, text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    import nftsm

    code = compile(text, f"{page.name}[block {index}]", "exec")
    for _ in range(2):
        exec(code, {"__name__": "__docs__"})
        assert callable(nftsm.simulate) and nftsm.simulate.__module__ == "nftsm.simulation.single"


@pytest.mark.slow
@pytest.mark.parametrize("page", shell_pages(), ids=lambda p: p.name)
def test_shell_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    ran = 0
    for lang, text in blocks(page):
        if lang not in ("bash", "console", "sh"):
            continue
        for command in shell_commands(text):
            short, _ = planned(command)
            if short is None:
                continue
            result = runner.invoke(main, shlex.split(short)[1:], catch_exceptions=False)
            assert result.exit_code == 0, f"{page.name}: {short}\n{result.output}"
            ran += 1
    assert ran > 0 or all(planned(c)[0] is None for lang, t in blocks(page) if lang in ("bash", "console", "sh")
                          for c in shell_commands(t))


def test_every_skip_reason_is_used_and_every_command_is_planned():
    used = set()
    for page in shell_pages():
        for lang, text in blocks(page):
            if lang in ("bash", "console", "sh"):
                for command in shell_commands(text):
                    short, note = planned(command)
                    if short is None:
                        used.add(note)
    assert used == {reason for _, reason in SKIPPED}, used


def test_shell_parser():
    text = "$ nftsm run a \\\n   --out x   # comment\n# only a comment\nnftsm sweep s --out o\n"
    assert shell_commands(text) == ["nftsm run a --out x", "nftsm sweep s --out o"]
    assert shell_commands("python3.11 -m venv .venv && . .venv/bin/activate && nftsm paper") == [
        "python3.11 -m venv .venv", ". .venv/bin/activate", "nftsm paper"]
    assert planned("nftsm sweep s --out o")[0] == "nftsm sweep s --out o --limit 4"
    assert planned("nftsm sweep s --limit 500 --out o")[0] == "nftsm sweep s --limit 4 --out o"
    assert planned("nftsm paper --out r")[0] is None


def test_decision_citations_resolve_to_anchors():
    decisions = (ROOT / "docs" / "paper-decisions.md").read_text()
    anchors = re.findall(r'^### <a id="d(\d+)"></a>D(\d+)\. ', decisions, re.M)
    numbers = [int(a) for a, b in anchors]
    assert numbers == list(range(1, len(numbers) + 1)) and len(numbers) >= 18 and all(a == b for a, b in anchors)
    sources = [*PAGES, *(ROOT / "src").rglob("*.py"), *(ROOT / "tests").glob("*.py")]
    cited = set()
    for path in sources:
        text = path.read_text()
        assert "PAPER_" "NOTES" not in text, path
        cited |= {int(n) for n in re.findall(r"paper-decisions\.md#d(\d+)", text)}
        cited |= {int(n) for n in re.findall(r"paper-decisions\.md#d\d+ and #d(\d+)", text)}
    assert cited and cited <= set(numbers)
