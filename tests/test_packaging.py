"""What a wheel carries: every package, the shipped experiment files, and nothing else."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_list_is_every_folder_of_the_package():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {".".join(p.parent.relative_to(ROOT).parts)
               for p in (ROOT / "qpformation").rglob("__init__.py")}
    assert set(cfg["packages"]) == folders | {"qpformation.experiments"}
    assert cfg["package-dir"] == {"qpformation.experiments": "experiments"}


def test_a_wheel_carries_the_experiments_and_runs_them_by_name(tmp_path):
    source = tmp_path / "source"          # built from a copy: no build/ left in the checkout
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "results", "*.egg-info", "__pycache__", ".*_cache"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                    "-q", "-w", str(tmp_path), str(source)], check=True, capture_output=True)
    wheel = next(tmp_path.glob("qpformation-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"qpformation/experiments/{p.name}" for p in (ROOT / "experiments").glob("*.toml")}
    assert shipped and shipped <= names
    assert not any(n.startswith(("tests/", "tools/", "notebooks/", "docs/")) for n in names)
    # installed apart from the checkout, the names resolve to the wheel's own files
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    out = subprocess.run(
        [sys.executable, "-c", "from qpformation.experiment import shipped_experiments; "
         "p = shipped_experiments()['paper']; print(p); print(len(p.read_text()))"],
        cwd=tmp_path, env={"PYTHONPATH": str(target), "PATH": ""}, capture_output=True,
        text=True, check=True).stdout.split()
    assert out[0].startswith(str(target)) and int(out[1]) > 0


def test_a_checkout_imported_from_its_root_finds_its_experiments():
    # python -m pytest from the repository root imports this checkout, ahead of any
    # installed copy; no installer's import hook may be needed to find experiments/
    code = (
        "import sys\n"
        "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from qpformation.experiment.files import SHIPPED_DIR, shipped_experiments\n"
        "print(SHIPPED_DIR)\n"
        "print(len(shipped_experiments()))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.split()
    assert Path(out[0]) == ROOT / "experiments"
    assert int(out[1]) == len(list((ROOT / "experiments").glob("*.toml")))


def test_metadata_and_extras_say_what_users_and_indexes_expect():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "BSD-3-Clause"           # an SPDX expression
    assert project["authors"] and project["requires-python"] == ">=3.10"
    classifiers = set(project["classifiers"])
    assert any(c.startswith("Development Status ::") for c in classifiers)
    assert {f"Programming Language :: Python :: 3.{k}" for k in (10, 11, 12, 13)} <= classifiers
    extras = project["optional-dependencies"]

    def names(reqs):
        return {r.split(">")[0].split("=")[0].split("[")[0].split(";")[0].strip().lower()
                for r in reqs}

    assert not names(extras["test"]) & {"ruff", "mypy"}      # linters: the dev extra
    assert {"ruff", "mypy"} <= names(extras["dev"])
    assert "notebook" in names(extras["notebooks"])          # opens a notebook
    base = names(project["dependencies"])
    for extra, reqs in extras.items():
        assert not names(reqs) & base, f"extra {extra!r} repeats a base dependency"
