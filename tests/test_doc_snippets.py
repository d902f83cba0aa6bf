"""Every ```python block of README.md and docs/ runs as printed; the README's links resolve.

The rules (also in docs/development.md): the blocks of one file run in order in one namespace, in a
fresh temporary directory; a block preceded by the line ``<!-- snippet: no-run -->`` is not run.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import pasmap

REPO = Path(__file__).resolve().parents[1]
NO_RUN = "<!-- snippet: no-run -->"
_FENCE = re.compile(r"^(?P<indent>[ ]*)(?P<fence>`{3,}|~{3,})(?P<info>[^\n`]*)$")


def python_blocks(text: str) -> list[tuple[int, str, bool]]:
    """The fenced ``python`` blocks of a Markdown text.

    Returns
    -------
    list of (line, code, runs)
        The 1-based line of the opening fence, the block's code (its fence's indentation removed)
        and whether it runs (False when the line above the fence is the no-run marker).
    """
    lines = text.splitlines()
    blocks: list[tuple[int, str, bool]] = []
    i = 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        fence, indent = match["fence"], len(match["indent"])
        info = match["info"].strip().split()
        start = i
        body: list[str] = []
        i += 1
        while i < len(lines) and not (lines[i].strip().startswith(fence) and set(lines[i].strip()) == {fence[0]}):
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        i += 1  # past the closing fence
        if info and info[0] == "python":
            previous = lines[start - 1].strip() if start > 0 else ""
            blocks.append((start + 1, "\n".join(body) + "\n", previous != NO_RUN))
    return blocks


def _documents() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]


def _documents_with_code() -> list[Path]:
    return [path for path in _documents() if python_blocks(path.read_text(encoding="utf-8"))]


def test_the_extractor_finds_blocks_markers_and_skips_other_languages():
    text = "\n".join(
        [
            "# t",
            "```bash",
            "echo no",
            "```",
            "```python",
            "x = 1",
            "```",
            NO_RUN,
            "```python",
            "raise SystemExit",
            "```",
            "- item",
            "    ```python",
            "    y = x + 1",
            "    ```",
            "````markdown",
            "```python",
            "z = 0",
            "```",
            "````",
        ]
    )
    blocks = python_blocks(text)
    assert [(line, runs) for line, _, runs in blocks] == [(5, True), (9, False), (13, True)]
    assert blocks[0][1] == "x = 1\n" and blocks[2][1] == "y = x + 1\n"
    namespace: dict[str, object] = {}
    for _, code, runs in blocks:
        if runs:
            exec(code, namespace)
    assert namespace["y"] == 2


def test_the_documents_have_code_to_run():
    # The README's API example and the online page's loop at least.
    names = {path.relative_to(REPO).as_posix() for path in _documents_with_code()}
    assert {"README.md", "docs/index.md", "docs/online.md"} <= names


@pytest.mark.parametrize("path", _documents_with_code(), ids=lambda p: p.relative_to(REPO).as_posix())
def test_python_blocks_run_as_printed(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    name = path.relative_to(REPO).as_posix()
    namespace: dict[str, object] = {"__name__": "__doc_snippet__"}
    ran = 0
    for line, code, runs in python_blocks(path.read_text(encoding="utf-8")):
        if not runs:
            continue
        try:
            exec(compile(code, f"{name}:{line}", "exec"), namespace)
        except Exception as error:  # name the block, then re-raise with its traceback
            raise AssertionError(f"the python block at {name}:{line} fails: {error!r}") from error
        ran += 1
    assert ran > 0, f"{name}: every python block is marked no-run"


def test_readme_links_resolve():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    missing = []
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+://|#|mailto:", target):
            continue
        if not (REPO / target.split("#", 1)[0]).exists():
            missing.append(target)
    assert not missing, f"README.md links to files that do not exist: {missing}"


def test_readme_gif_is_small():
    gif = REPO / "docs" / "figures" / "replay.gif"
    assert "docs/figures/replay.gif" in (REPO / "README.md").read_text(encoding="utf-8")
    assert gif.stat().st_size < 1_000_000


def test_api_reference_covers_the_public_api():
    page = (REPO / "docs" / "reference" / "api.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^::: pasmap\.[\w.]*?\.(\w+)$", page, flags=re.M))
    public = set(pasmap.__all__) - {"__version__"}
    assert public - documented == set(), "names re-exported by pasmap but not in docs/reference/api.md"


def test_product_text_speaks_of_the_product():
    # README, docs and the package (docstrings and program output) describe pasmap, not how it was built.
    pattern = re.compile(r"issue [0-9]|\bI switched|development machine|not used in development", re.I)
    files = [*_documents(), *sorted((REPO / "src").rglob("*.py"))]
    found = [
        f"{path.relative_to(REPO)}:{n}: {line.strip()}"
        for path in files
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert not found, "history wording in product text:\n" + "\n".join(found)


def test_product_text_does_not_point_outside_the_repository():
    # Documents the product relies on live in docs/; no link leaves the repository.
    named = re.compile(r"shared/docs|PROTOCOLS\.md|HUMAN-FACTORS\.md|STYLE\.md")
    found = []
    for path in [*_documents(), *sorted((REPO / "src").rglob("*.py"))]:
        text = path.read_text(encoding="utf-8")
        found += [f"{path.relative_to(REPO)}: {m.group(0)}" for m in named.finditer(text)]
        if path.suffix == ".md":
            for target in re.findall(r"\]\(([^)\s]+)\)", text):
                if re.match(r"[a-z]+://|#|mailto:", target):
                    continue
                resolved = (path.parent / target.split("#", 1)[0]).resolve()
                if not resolved.is_relative_to(REPO):
                    found.append(f"{path.relative_to(REPO)}: link {target}")
    assert not found, "references outside the repository:\n" + "\n".join(found)
