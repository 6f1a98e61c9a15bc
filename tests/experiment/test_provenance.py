"""A result names the code it comes from, for a checkout and for an installed copy."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import qpformation as qf
from qpformation.experiment import compare, parse_experiment
from qpformation.experiment.provenance import provenance, source_hash

PACKAGE = Path(qf.__file__).resolve().parent
TINY = """
[experiment]
name = "tiny"
seed = 1
[scenario]
builtin = "paper_line"
duration = 1.0
[[controllers]]
name = "closed-form"
"""


def test_source_hash_names_the_code(tmp_path):
    copy = tmp_path / "qpformation"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert source_hash(copy) == source_hash()             # the same code, another place
    (copy / "experiments").mkdir(exist_ok=True)
    (copy / "experiments" / "extra.py").write_text("")    # shipped files are not code
    assert source_hash(copy) == source_hash()
    laws = copy / "laws.py"
    laws.write_text(laws.read_text() + "\n# changed\n")
    assert source_hash(copy) != source_hash()


def test_each_result_records_version_and_source_hash(tmp_path):
    assert re.fullmatch(r"[0-9a-f]{64}", provenance()["source_sha256"])
    compare(parse_experiment(TINY), tmp_path / "out", jobs=1, progress=False, figures=False)
    prov = json.loads((tmp_path / "out" / "experiment.json").read_text())["provenance"]
    assert prov["qpformation"] == qf.__version__
    assert prov["source_sha256"] == source_hash()
    foot = (tmp_path / "out" / "report.html").read_text().split("<footer>")[1]
    assert f"source sha256 {source_hash()[:16]}" in foot
