"""The README's commands and code are the ones that work."""

import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w*)\n(.*?)```", README, re.S)


def test_readme_opens_with_the_main_job_and_the_test_command():
    first, second = BLOCKS[0][1].strip(), BLOCKS[1][1].strip()
    assert first.endswith("qpformation compare experiments/paper.toml --out results/paper")
    assert "pytest" in second
    from qpformation.experiment import SHIPPED_DIR, experiment_path

    # the file the main job names is the shipped one (the same text in an installed copy)
    named = experiment_path(ROOT / "experiments" / "paper.toml")
    assert named.read_text() == (SHIPPED_DIR / "paper.toml").read_text()
    assert sorted(p.name for p in SHIPPED_DIR.glob("*.toml")) == sorted(
        p.name for p in (ROOT / "experiments").glob("*.toml"))


def test_ci_runs_the_readme_test_command_verbatim():
    assert BLOCKS[1][1].strip() in (ROOT / ".ci" / "run").read_text()


def test_readme_python_example_runs():
    code = next(body for lang, body in BLOCKS if lang == "python")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["closed"].positions.shape == namespace["qp"].positions.shape
