"""The project as installed: a wheel built from the sources holds the core, the dashboard package
and the errata text of docs/errata.md as the dashboard's package data.

The wheel is built from a copy of the sources in a temporary folder (pip's in-tree build writes
build/ and *.egg-info next to pyproject.toml: never into the repository).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile

import pytest
from conftest import REPO_ROOT

pytestmark = pytest.mark.slow          # a pip build: ~5-10 s

#: What a build reads (as the Dockerfile copies it), the errata symlink kept a symlink.
SOURCES = ("pyproject.toml", "README.md", "twomass", "app/twomass_app", "docs/errata.md")
ERRATA = REPO_ROOT / "docs" / "errata.md"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    for rel in SOURCES:
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        if (REPO_ROOT / rel).is_dir():
            shutil.copytree(REPO_ROOT / rel, src / rel, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
        else:
            shutil.copy2(REPO_ROOT / rel, src / rel)
    assert (src / "app" / "twomass_app" / "errata.md").is_symlink()
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src),
                        "-w", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    (whl,) = out.glob("twomass-*.whl")
    return whl


def test_wheel_holds_the_core_and_the_dashboard_package(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for pkg, folder in (("twomass", REPO_ROOT / "twomass"),
                        ("twomass_app", REPO_ROOT / "app" / "twomass_app")):
        modules = {f"{pkg}/{p.name}" for p in folder.glob("*.py")}
        assert f"{pkg}/__init__.py" in modules
        assert modules <= names, sorted(modules - names)
    # the served entry point and the server hooks stay in app/, outside the package
    assert not any(n.endswith(("main.py", "app_hooks.py")) for n in names), sorted(names)


def test_wheel_errata_are_the_text_of_docs_errata(wheel):
    with zipfile.ZipFile(wheel) as z:
        assert z.read("twomass_app/errata.md") == ERRATA.read_bytes()


def test_installed_theory_tab_reads_the_errata_from_the_package(wheel, tmp_path):
    """Unpacked as pip installs it (purelib), imported from there outside the checkout."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    script = ("import twomass_app, twomass_app.theory as t; "
              "print(twomass_app.__file__); print(t.errata_markdown(), end='')")
    env = {**os.environ, "PYTHONPATH": str(site)}
    r = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    where, text = r.stdout.split("\n", 1)
    assert where.startswith(str(site)), where
    assert text == ERRATA.read_text(encoding="utf-8")
