"""The documentation: the site builds with warnings as errors (every internal link and anchor
checked, mkdocs.yml's ``validation``), and the README stays a short front door whose links
lead somewhere."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: The README is the front door; everything else is a docs page.
README_MAX_LINES = 200
#: A Markdown link or image target, ``[text](target)``.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _mkdocs() -> list[str] | None:
    """The mkdocs command of this interpreter's environment, or None when it is not installed."""
    try:
        import material  # noqa: F401
        import mkdocs  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "mkdocs"]


def test_docs_site_builds_strict(tmp_path):
    mkdocs = _mkdocs()
    if mkdocs is None:
        pytest.skip("mkdocs-material is not installed (pip install -e '.[docs]', which "
                    "scripts/setup.sh does)")
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # material's banner about MkDocs 2
    done = subprocess.run([*mkdocs, "build", "--strict", "--site-dir", str(site)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (site / "index.html").is_file()
    assert (site / "schema" / "index.html").is_file()


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, \
        f"README.md has {len(lines)} lines (at most {README_MAX_LINES}): move reference to docs/"


def test_readme_links_lead_to_files():
    text = re.sub(r"^```.*?^```", "", README.read_text(), flags=re.S | re.M)
    targets = [t for t in LINK.findall(text) if not re.match(r"[a-z][a-z0-9+.-]*:", t)]
    assert targets, "README.md links nowhere into the repository"
    missing = [t for t in targets
               if not t.startswith("#") and not (ROOT / t.partition("#")[0]).exists()]
    assert missing == []


def test_the_hook_warns_on_a_link_out_of_the_repository(tmp_path):
    """scripts/docs_hooks.py checks links that leave docs/ against the repository."""
    if _mkdocs() is None:
        pytest.skip("mkdocs-material is not installed")
    docs = tmp_path / "docs"
    docs.mkdir()
    (tmp_path / "code.py").write_text("")
    (docs / "index.md").write_text("[here](../code.py) [gone](../missing.py)\n")
    (tmp_path / "mkdocs.yml").write_text(
        f"site_name: t\ndocs_dir: docs\nhooks:\n  - {ROOT / 'scripts' / 'docs_hooks.py'}\n")
    done = subprocess.run([*_mkdocs(), "build", "--strict", "--site-dir", str(tmp_path / "s")],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert "missing.py" in done.stderr and "code.py'" not in done.stderr
    shutil.rmtree(tmp_path / "s", ignore_errors=True)


def test_the_architecture_page_names_every_module():
    """docs/architecture.md's tables list every module of the three packages by its path
    inside its package (``core/limits``, ``harbour/cli``, ``runs``), so the page cannot fall
    behind the tree."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    missing = []
    for package in ("simgen", "train", "lab"):
        for path in sorted((ROOT / package).rglob("*.py")):
            name = path.relative_to(ROOT / package).with_suffix("").as_posix()
            if name.endswith("__init__") or name == "__main__" or "/" in name and \
                    name.startswith("scenes"):
                continue
            parts = name.split("/")
            if not any(f"`{'/'.join(parts[k:])}`" in text for k in range(len(parts))):
                missing.append(f"{package}/{name}.py")
    assert missing == [], f"docs/architecture.md does not name: {', '.join(missing)}"
