"""The documentation runs as written (issue 13 items 2 and 8).

Every fenced ``python`` block of README.md and docs/*.md is executed on its own, in a fresh
namespace (so a block that uses a name it does not define fails, as it would for a reader
who pastes it), with the working directory a temporary folder shared by the blocks of one
file in document order. Every line of a fenced ``sh`` block is run the same way through the
installed interpreter (``flatsim ...`` and ``python -m flatsim ...`` alike), unless it is one
of the few expensive or placeholder lines listed in :data:`NOT_RUN` with the reason, and must
exit 0 (or the status a trailing ``# exit N`` comment names). ``text`` and ``toml`` blocks
are not run. The tutorial notebook is executed with nbclient and must be committed without
outputs.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NOTEBOOK = ROOT / "docs" / "TUTORIAL.ipynb"

#: shell lines not run here, each with the reason; a line is run unless it starts with one of these
NOT_RUN = {
    "make simulate": "the full pipeline (minutes); CI runs its parts: simulate, compare and review each have tests",
    "make test": "this test suite itself",
    "make test-fast": "this test suite itself",
    "make derive": "rewrites generated/; tests/test_regeneration.py derives in memory",
    "make review": "rewrites docs/ERRATA.md; tests/test_review.py checks it",
    "make bench": "minutes of timing; tests/test_bench.py runs it small",
    "make robustness": "minutes of sweeping; tests/test_sweep.py runs the machinery",
    "make check-generated": "the same as python -m derive --check, which tests/test_regeneration.py covers",
    "make clean": "would delete the test environment",
    "python -m derive": "re-derives with SymPy (about 10 s of CPU); tests/test_regeneration.py covers it",
    "python -m review": "rewrites docs/ERRATA.md; tests/test_review.py checks it",
    "python -m bench": "minutes of timing; tests/test_bench.py runs it small",
    "flatsim sweep robustness": "the full robustness sweep (minutes)",
    "flatsim sweep smoke --out smoke-dask --dask": "starts a dask cluster; tests/test_sweep.py covers --dask",
    "python -m venv": "installing is what tests/test_wheel.py tests, without the network",
    "pip install": "installing is what tests/test_wheel.py tests, without the network",
    ".venv/bin/pip install": "installing is what tests/test_wheel.py tests, without the network",
    "pip wheel": "tests/test_wheel.py builds the wheel",
    "git clone": "network",
    "cd ": "the test runs every line in a temporary folder",
}

#: files whose blocks take more than a few seconds (full simulations with figures)
SLOW = {"README.md"}


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    text: str

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


FENCE = re.compile(r"^```\s*([A-Za-z0-9_+-]*)\s*$")


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file, with their language and first line."""
    found: list[Block] = []
    lang: str | None = None
    start, body = 0, []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if lang is None:
            m = FENCE.match(line)
            if m:
                lang, start, body = m.group(1).lower(), number, []
        elif line.strip() == "```":
            found.append(Block(path, start, lang, "\n".join(body) + "\n"))
            lang = None
        else:
            body.append(line)
    assert lang is None, f"{path.name}:{start}: code fence never closed"
    return found


def shell_lines(block: Block) -> list[tuple[int, str]]:
    """The commands of a shell block (continuations joined, comments and blank lines dropped)."""
    out: list[tuple[int, str]] = []
    pending, first = "", 0
    for offset, raw in enumerate(block.text.splitlines(), start=1):
        if not pending:
            first = block.line + offset
        if raw.rstrip().endswith("\\"):
            pending += raw.rstrip()[:-1] + " "
            continue
        line = (pending + raw).strip()
        pending = ""
        if line and not line.startswith("#"):
            out.append((first, line))
    return out


def command(line: str) -> tuple[list[str], int] | None:
    """``argv`` and the expected exit status of a documented shell line, or None if not run here."""
    status = 0
    m = re.search(r"#\s*exit\s+(\d+)\b", line)
    if m:
        status = int(m.group(1))
    argv = shlex.split(line, comments=True)
    if not argv:
        return None
    bare = " ".join(argv)
    for prefix in (".venv/bin/", "./.venv/bin/"):
        bare = bare.removeprefix(prefix)
    if any(bare.startswith(p) for p in NOT_RUN):
        return None
    head = argv[0].rsplit("/", 1)[-1]
    if head == "flatsim":
        return [sys.executable, "-m", "flatsim", *argv[1:]], status
    if head in ("python", "python3"):
        return [sys.executable, *argv[1:]], status
    if head == "make":
        return ["make", "-C", str(ROOT), *argv[1:]], status
    raise AssertionError(f"documented shell line {line!r}: not a flatsim, python or make command; "
                         "add it to NOT_RUN with the reason, or change the line")


def _env() -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def _run_python(block: Block, cwd: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    code = compile(block.text, block.where(), "exec")
    old = Path.cwd()
    os.chdir(cwd)
    try:
        exec(code, {"__name__": "__main__", "__file__": str(cwd / "snippet.py")})
    except Exception as exc:  # the block's location first, then the error
        raise AssertionError(f"{block.where()}: the python block fails as pasted: "
                             f"{type(exc).__name__}: {exc}") from exc
    finally:
        os.chdir(old)
        import matplotlib.pyplot as plt

        plt.close("all")


def _run_shell(block: Block, cwd: Path) -> int:
    ran = 0
    for number, line in shell_lines(block):
        cmd = command(line)
        if cmd is None:
            continue
        argv, status = cmd
        proc = subprocess.run(argv, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=600)
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        assert proc.returncode == status, (f"{block.path.name}:{number}: `{line}` exited {proc.returncode}, "
                                           f"documented {status}: {' | '.join(tail)}")
        ran += 1
    return ran


def _doc_params() -> list:
    marks = {name: [pytest.mark.slow] for name in SLOW}
    return [pytest.param(p, id=p.name, marks=marks.get(p.name, [])) for p in DOCS]


@pytest.mark.parametrize("path", _doc_params())
def test_code_blocks_run_as_written(path: Path, tmp_path: Path) -> None:
    found = blocks(path)
    for block in found:
        if block.lang in ("python", "py"):
            _run_python(block, tmp_path)
        elif block.lang in ("sh", "bash", "shell", "console"):
            _run_shell(block, tmp_path)


def test_readme_has_code_that_runs() -> None:
    """The README's snippets are extracted (a renamed fence language would silently skip them)."""
    found = blocks(ROOT / "README.md")
    langs = {b.lang for b in found}
    assert langs <= {"python", "sh", "text", "toml"}, f"README.md: fence languages {sorted(langs)}"
    python = [b for b in found if b.lang == "python"]
    assert len(python) >= 4, f"README.md has {len(python)} python blocks"
    runnable = [line for b in found if b.lang == "sh" for _, line in shell_lines(b) if command(line)]
    assert len(runnable) >= 4, runnable


def test_shell_line_parsing() -> None:
    """The extraction rules, on hand-written lines (so the test above cannot pass vacuously)."""
    assert command("make simulate   # everything") is None
    assert command("pip install -e '.[dask]'") is None
    argv, status = command(".venv/bin/flatsim simulate --scenario thesis --out r  # the thesis")
    assert argv == [sys.executable, "-m", "flatsim", "simulate", "--scenario", "thesis", "--out", "r"]
    assert status == 0
    assert command("flatsim simulate --scenario nosuch  # exit 2")[1] == 2
    with pytest.raises(AssertionError, match="NOT_RUN"):
        command("rm -rf /")
    b = Block(ROOT / "README.md", 10, "sh", "a \\\n  b\n# c\n\nd # e\n")
    assert shell_lines(b) == [(11, "a    b"), (15, "d # e")]


def test_no_line_number_citations() -> None:
    """Docs cite the dissertation by section, equation, table or figure, never by a line of a text file."""
    pattern = re.compile(r"\bline\s+\d+\s+of\b", re.IGNORECASE)
    for path in [*DOCS, ROOT / "docs" / "TUTORIAL.ipynb"]:
        if path.exists():
            hits = pattern.findall(path.read_text())
            assert not hits, f"{path.name}: {hits}"


def _notebook():
    import nbformat  # the test extra installs it

    return nbformat.read(NOTEBOOK, as_version=4)


def test_tutorial_committed_without_outputs() -> None:
    nb = _notebook()
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert len(code) >= 6, "the tutorial has its code cells"
    for i, cell in enumerate(code):
        assert not cell.get("outputs"), f"docs/TUTORIAL.ipynb code cell {i}: outputs committed (strip them)"
        assert cell.get("execution_count") is None, f"docs/TUTORIAL.ipynb code cell {i}: execution count committed"


@pytest.mark.slow
def test_tutorial_executes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The notebook runs top to bottom in a fresh kernel, with its figures inline (PNG outputs)."""
    nb = _notebook()
    from nbclient import NotebookClient

    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's default: inline figures
    client = NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    images = sum("image/png" in out.get("data", {}) for c in nb.cells if c.cell_type == "code"
                 for out in c.get("outputs", []))
    assert images >= 4, f"the tutorial shows {images} figures inline"
    errors = [out for c in nb.cells if c.cell_type == "code" for out in c.get("outputs", [])
              if out.get("output_type") == "error"]
    assert not errors
