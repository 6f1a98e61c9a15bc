"""The how-to guides' code is the code that works.

Each guide's ``toml`` blocks are experiment files, written to ``NAME.toml`` (their
``[experiment] name``) and validated; its ``python`` blocks then run in order, in one
namespace, in a folder of their own.
"""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[2]
GUIDES = sorted((ROOT / "docs" / "howto").glob("*.md"))
NEEDS = {"shield-a-policy": "pettingzoo", "dask": "distributed"}


def blocks(page: Path, lang: str) -> list[str]:
    return [body for kind, body in re.findall(r"```(\w*)\n(.*?)```", page.read_text(), re.S)
            if kind == lang]


def test_every_task_has_its_guide():
    names = {p.stem for p in GUIDES}
    assert {"own-formation", "monte-carlo", "shield-a-policy", "custom-controller",
            "custom-constraint", "obstacles", "dask"} <= names
    index = (ROOT / "docs" / "howto" / "index.md").read_text()
    assert all(name in index for name in names - {"index"})


@pytest.mark.parametrize("page", [p for p in GUIDES if p.stem != "index"], ids=lambda p: p.stem)
def test_guide_runs(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if page.stem in NEEDS:
        pytest.importorskip(NEEDS[page.stem])
    from qpformation.experiment import parse_experiment

    monkeypatch.chdir(tmp_path)
    for text in blocks(page, "toml"):
        name = re.search(r'^name = "([^"]+)"', text, re.M)
        assert name, f"{page.name}: an experiment block without a name"
        parse_experiment(text, source=f"{page.name}")
        (tmp_path / f"{name.group(1)}.toml").write_text(text)
    code = blocks(page, "python")
    assert code, f"{page.name} has no Python"
    module = types.ModuleType(f"howto_{page.stem.replace('-', '_')}")
    monkeypatch.setitem(sys.modules, module.__name__, module)    # for the guides' dataclasses
    exec(compile("\n".join(code), str(page), "exec"), module.__dict__)
