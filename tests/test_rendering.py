"""Every math span of EQUATIONS.md and ERRATA.md parses with a real math renderer.

KaTeX (``katex.renderToString(..., {throwOnError: true})``) in one node process for all
spans; KaTeX is installed by this test on first use with npm into a cache folder outside
the repository (``$FLATSIM_TEST_CACHE`` or ``~/.cache/flatsim-test``). Without node or the
registry the spans are converted with ``latex2mathml`` instead; with neither the test
fails (it never skips). A failure names the formula (G-number, or the errata entry).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from derive.build import ROOT
from derive.document import WIDTH

CACHE = Path(os.environ.get("FLATSIM_TEST_CACHE", Path.home() / ".cache" / "flatsim-test"))
DOCUMENTS = {"generated/EQUATIONS.md": ROOT / "generated" / "EQUATIONS.md",
             "generated/ERRATA.md": ROOT / "generated" / "ERRATA.md",
             "docs/ERRATA.md": ROOT / "docs" / "ERRATA.md"}
DISPLAY = re.compile(r"^\$\$\n(.*?)\n\$\$$", re.S | re.M)
FENCE = re.compile(r"^```math\n(.*?)\n```$", re.S | re.M)
INLINE = re.compile(r"(?<![\\$])\$(?!\$)([^$\n]+?)(?<!\\)\$")
RENDER_JS = """
const katex = require(process.argv[1]);
const spans = JSON.parse(require('fs').readFileSync(0, 'utf8'));
const errors = [];
for (const s of spans) {
  try { katex.renderToString(s.tex, {throwOnError: true, displayMode: s.display, strict: 'ignore'}); }
  catch (e) { errors.push(s.name + ': ' + e.message.split('\\n')[0]); }
}
process.stdout.write(JSON.stringify(errors));
"""


def _label(text: str, pos: int, doc: str) -> str:
    """The formula a span belongs to: its own or the last G-number before it, else the errata heading."""
    before = text[:pos]
    tags = re.findall(r"\\text\{\(G(\d+)\)\}", before)
    heads = re.findall(r"^#+ (.+)$", before, re.M)
    where = f"G{tags[-1]} or later" if tags else (heads[-1] if heads else "top")
    return f"{doc} ({where})"


def spans() -> list[dict]:
    """Every math span of the documents: ``{name, tex, display}``."""
    out = []
    for doc, path in DOCUMENTS.items():
        text = path.read_text()
        for pattern in (DISPLAY, FENCE):
            for m in pattern.finditer(text):
                tag = re.search(r"\\text\{\(G(\d+)\)\}", m.group(1))
                name = f"{doc} (G{tag.group(1)})" if tag else _label(text, m.start(), doc) + " where-list"
                out.append({"name": name, "tex": m.group(1), "display": True})
        rest = FENCE.sub("", DISPLAY.sub("", text))
        rest = re.sub(r"`[^`\n]*`", "", rest)  # code spans are not math
        for line in rest.splitlines():
            for m in INLINE.finditer(line):
                out.append({"name": _label(text, text.find(line), doc) + " inline", "tex": m.group(1),
                            "display": False})
    return out


def _katex() -> Path | None:
    """Path of the cached KaTeX package, installing it with npm on first use; None without node/npm."""
    if not shutil.which("node"):
        return None
    package = CACHE / "node_modules" / "katex"
    if not package.exists() and shutil.which("npm"):
        CACHE.mkdir(parents=True, exist_ok=True)
        subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent", "--prefix", str(CACHE), "katex"],
                       capture_output=True, text=True, timeout=300)
    return package if package.exists() else None


def render_errors(items: list[dict]) -> list[str]:
    """One message per span that does not render (KaTeX, else latex2mathml)."""
    katex = _katex()
    if katex is not None:
        proc = subprocess.run(["node", "-e", RENDER_JS, str(katex)], input=json.dumps(items), capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return json.loads(proc.stdout)
    try:
        from latex2mathml.converter import convert
    except ImportError:
        pytest.fail("no math renderer: install node (KaTeX is fetched with npm) or latex2mathml (test extra)")
    errors = []
    for s in items:
        try:
            convert(s["tex"])
        except Exception as exc:  # noqa: BLE001 - any parse failure names the formula
            errors.append(f"{s['name']}: {exc}")
    return errors


def test_spans_are_found():
    items = spans()
    names = {s["name"] for s in items}
    assert {f"generated/EQUATIONS.md (G{n})" for n in (1, 12, 22, 24, 26)} <= names
    assert sum(s["display"] for s in items) >= 28 and sum(not s["display"] for s in items) > 50


def test_every_math_span_renders():
    errors = render_errors(spans())
    assert not errors, "\n".join(errors)


def test_renderer_rejects_broken_latex():
    """The check can fail: an unbalanced brace and an unknown command are reported by name."""
    errors = render_errors([{"name": "broken-1", "tex": r"\frac{a}{b", "display": True},
                            {"name": "broken-2", "tex": r"\notacommand x", "display": False},
                            {"name": "fine", "tex": r"\dot\theta_j", "display": False}])
    assert [e.split(":")[0] for e in errors] == ["broken-1", "broken-2"]


def test_displayed_lines_fit_a_screen():
    """No displayed line of EQUATIONS.md holds more than WIDTH characters of LaTeX."""
    text = DOCUMENTS["generated/EQUATIONS.md"].read_text()
    long = [(m.group(1)[:60], len(line)) for m in DISPLAY.finditer(text) for line in m.group(1).splitlines()
            if len(line) > WIDTH]
    assert not long, long


def test_no_garbled_symbols():
    """Derivative symbols print as the dissertation writes them, never as suffixed names."""
    text = DOCUMENTS["generated/EQUATIONS.md"].read_text()
    for bad in (r"{j dot}", r"\dot{d}", r"\ddot{d}", "_dot", "_ddot", r"\operatorname{atan}_{2}"):
        for m in DISPLAY.finditer(text):
            assert bad not in m.group(1), (bad, m.group(1)[:80])
    for good in (r"\dot\theta_j", r"\ddot\theta_j", r"\dddot\theta_j"):
        assert good in text
