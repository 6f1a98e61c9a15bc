"""Bad result files: every way ``SimResult.load`` can be handed a broken file.

Each case raises a :class:`qf.errors.ResultFileError` (a ``QPFormationError`` and a
``ValueError``) whose message names the file and what is wrong; a file that loads
can be summarised. One test per case, then hypothesis properties over random
corruptions (truncation, flipped bits, edited metadata, edited members).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpformation as qf


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A genuine result file of a short QP run (it has ``info`` members)."""
    r = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.QPSafetyFilter(backend="exact"))
    return r.save(tmp_path_factory.mktemp("good") / "run.npz")


def members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def document(path: Path) -> dict[str, Any]:
    return json.loads(members(path)["__meta__"].tobytes().decode())


def write(path: Path, arrays: dict[str, Any]) -> Path:
    np.savez_compressed(path, **arrays)
    return path


def with_document(good: Path, out: Path, doc: Any) -> Path:
    arrays = members(good)
    arrays["__meta__"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    return write(out, arrays)


def refused(path: Path, *names: str) -> str:
    """Assert loading ``path`` raises a ResultFileError naming the file and ``names``."""
    with pytest.raises(qf.errors.ResultFileError) as info:
        qf.SimResult.load(path)
    err = info.value
    assert isinstance(err, qf.QPFormationError) and isinstance(err, ValueError)
    msg = str(err)
    assert str(path) in msg, f"message {msg!r} does not name the file"
    assert err.path == str(path)
    for name in names:
        assert name in msg, f"message {msg!r} does not name {name!r}"
    return msg


def test_good_file_loads_and_summarises(good: Path) -> None:
    r = qf.SimResult.load(good)
    assert qf.metrics.summary(r)["max_g"] < 0
    assert set(r.info) == {"status", "relaxed", "stopped", "rows", "solve_time", "deviation"}


def test_save_leaves_no_temporary_file(good: Path) -> None:
    assert [p.name for p in good.parent.iterdir()] == ["run.npz"]


# ------------------------------------------------------------------ the file itself


def test_missing_file(tmp_path: Path) -> None:
    refused(tmp_path / "nowhere.npz", "no such file")


def test_folder(tmp_path: Path) -> None:
    refused(tmp_path, "folder")


def test_empty_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.npz"
    p.write_bytes(b"")
    refused(p, "empty")


def test_text_file(tmp_path: Path) -> None:
    p = tmp_path / "notes.npz"
    p.write_text("t,x,y\n0,0,0\n")
    refused(p, "not a zip archive")


@pytest.mark.parametrize("fraction", [0.02, 0.5, 0.98], ids=["head", "half", "tail"])
def test_truncated_file(good: Path, tmp_path: Path, fraction: float) -> None:
    data = good.read_bytes()
    p = tmp_path / "cut.npz"
    p.write_bytes(data[:int(len(data) * fraction)])
    refused(p)


def test_bit_flipped_in_compressed_data(good: Path, tmp_path: Path) -> None:
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("positions.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    data[start + info.compress_size // 2] ^= 0x10
    p = tmp_path / "flipped.npz"
    p.write_bytes(bytes(data))
    refused(p, "'positions'", "corrupt")


def test_zip_with_a_member_that_is_not_an_array(good: Path, tmp_path: Path) -> None:
    p = tmp_path / "extra.npz"
    p.write_bytes(good.read_bytes())
    with zipfile.ZipFile(p, "a") as zf:
        zf.writestr("readme.txt", "hello")
    refused(p, "'readme.txt'")


def test_zip_of_something_else(tmp_path: Path) -> None:
    p = write(tmp_path / "other.npz", {"x": np.zeros(3)})
    refused(p, "'__meta__'")


def test_member_holding_python_objects(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["positions"] = np.array([{"x": 1}], dtype=object)
    p = tmp_path / "pickled.npz"
    np.savez(p, **arrays, allow_pickle=True)
    refused(p, "'positions'", "objects")


def test_member_larger_than_the_memory_budget(good: Path, monkeypatch: pytest.MonkeyPatch
                                              ) -> None:
    monkeypatch.setattr(qf.limits, "MEMORY_BUDGET", 1000)
    refused(good, "memory budget", "MEMORY_BUDGET")


# ------------------------------------------------------------------ metadata


def test_metadata_not_json(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["__meta__"] = np.frombuffer(b"{robots: R1", dtype=np.uint8)
    refused(write(tmp_path / "m.npz", arrays), "not JSON")


def test_metadata_not_utf8(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["__meta__"] = np.frombuffer(b"\xff\xfe\x00", dtype=np.uint8)
    refused(write(tmp_path / "m.npz", arrays), "not JSON")


def test_metadata_of_wrong_dtype(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["__meta__"] = np.zeros(4)
    refused(write(tmp_path / "m.npz", arrays), "metadata", "uint8")


def test_metadata_a_json_list(good: Path, tmp_path: Path) -> None:
    refused(with_document(good, tmp_path / "m.npz", [1, 2]), "JSON object")


def test_metadata_of_another_format(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["format"] = "something-else"
    refused(with_document(good, tmp_path / "m.npz", doc), "'something-else'")


def test_metadata_of_a_future_version(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["format_version"] = 99
    refused(with_document(good, tmp_path / "m.npz", doc), "format_version", "99")


@pytest.mark.parametrize("key", ["robots", "constraint_labels", "faults", "meta"])
def test_metadata_missing_a_key(good: Path, tmp_path: Path, key: str) -> None:
    doc = document(good)
    del doc[key]
    refused(with_document(good, tmp_path / "m.npz", doc), repr(key))


@pytest.mark.parametrize("key", ["dt", "lead", "leader", "offset", "goal", "source", "target",
                                 "state_names", "input_names"])
def test_metadata_missing_a_run_key(good: Path, tmp_path: Path, key: str) -> None:
    doc = document(good)
    del doc["meta"][key]
    refused(with_document(good, tmp_path / "m.npz", doc), f"meta[{key!r}]")


def test_robot_names_not_strings(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["robots"] = [1, 2, 3]
    refused(with_document(good, tmp_path / "m.npz", doc), "'robots'")


def test_duplicate_robot_names(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["robots"] = ["R1", "R1", "R3"]
    refused(with_document(good, tmp_path / "m.npz", doc), "'robots'", "twice")


def test_one_robot_name_too_many(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["robots"].append("R4")
    refused(with_document(good, tmp_path / "m.npz", doc), "meta['leader']")


def test_leader_row_out_of_range(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["meta"]["leader"][1] = 7
    refused(with_document(good, tmp_path / "m.npz", doc), "meta['leader']")


@pytest.mark.parametrize("dt", [0.0, -0.05, "0.05", None], ids=["zero", "negative", "str",
                                                              "null"])
def test_bad_dt(good: Path, tmp_path: Path, dt: Any) -> None:
    doc = document(good)
    doc["meta"]["dt"] = dt
    refused(with_document(good, tmp_path / "m.npz", doc), "meta['dt']")


def test_nan_in_metadata(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["meta"]["goal"] = [float("nan"), 6.0]
    refused(with_document(good, tmp_path / "m.npz", doc), "meta['goal']")


def test_controller_not_an_object(good: Path, tmp_path: Path) -> None:
    doc = document(good)
    doc["meta"]["controller"] = "qp-exact"
    refused(with_document(good, tmp_path / "m.npz", doc), "meta['controller']")


# ------------------------------------------------------------------ member arrays


@pytest.mark.parametrize("key", qf.SimResult._ARRAYS)
def test_member_missing(good: Path, tmp_path: Path, key: str) -> None:
    arrays = members(good)
    del arrays[key]
    refused(write(tmp_path / "a.npz", arrays), repr(key), "missing")


@pytest.mark.parametrize("key", ["positions", "modes", "constraint_values", "delta",
                                 "states", "control_time"])
def test_member_of_wrong_shape(good: Path, tmp_path: Path, key: str) -> None:
    arrays = members(good)
    arrays[key] = arrays[key][..., :-1] if arrays[key].ndim > 1 else arrays[key][:-1]
    refused(write(tmp_path / "a.npz", arrays), repr(key), "shape")


def test_every_member_one_sample_short(good: Path, tmp_path: Path) -> None:
    """Consistently truncated over time it is still a run: it loads and summarises."""
    arrays = members(good)
    for k, a in arrays.items():
        if k not in ("__meta__", "delta"):
            arrays[k] = a[:-1]
    r = qf.SimResult.load(write(tmp_path / "a.npz", arrays))
    assert len(r.t) == 20
    qf.metrics.summary(r)


def test_no_samples(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["t"] = arrays["t"][:0]
    refused(write(tmp_path / "a.npz", arrays), "'t'", "non-empty")


@pytest.mark.parametrize("key", ["positions", "commands", "velocities", "states",
                                 "constraint_values"])
def test_member_not_finite(good: Path, tmp_path: Path, key: str) -> None:
    arrays = members(good)
    a = arrays[key].copy()
    a.flat[5] = np.nan
    arrays[key] = a
    refused(write(tmp_path / "a.npz", arrays), repr(key), "not finite")


def test_member_of_strings(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["alpha"] = np.full(arrays["alpha"].shape, "x")
    refused(write(tmp_path / "a.npz", arrays), "'alpha'", "numbers")


def test_modes_out_of_range(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["modes"] = arrays["modes"] + 3
    refused(write(tmp_path / "a.npz", arrays), "'modes'", "Mode")


def test_limited_not_bool(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["limited"] = arrays["limited"].astype(float)
    refused(write(tmp_path / "a.npz", arrays), "'limited'", "bool")


def test_time_not_increasing(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["t"] = arrays["t"][::-1].copy()
    refused(write(tmp_path / "a.npz", arrays), "'t'", "increase")


def test_info_member_of_wrong_length(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["info.status"] = arrays["info.status"][:-2]
    refused(write(tmp_path / "a.npz", arrays), "'info.status'")


def test_unexpected_member(good: Path, tmp_path: Path) -> None:
    arrays = members(good)
    arrays["bogus"] = np.zeros(3)
    refused(write(tmp_path / "a.npz", arrays), "'bogus'")


# ------------------------------------------------------------------ properties


def loads_or_refuses(path: Path) -> None:
    """The only outcomes: a ResultFileError, or a result that summarises and tabulates."""
    try:
        r = qf.SimResult.load(path)
    except qf.errors.ResultFileError as exc:
        assert str(path) in str(exc)
        return
    summary = qf.metrics.summary(r)
    assert len(summary) > 10
    assert len(r.to_frame()) == len(r.t) * len(r.robots)


@settings(max_examples=60)
@given(cut=st.floats(0.0, 1.0, exclude_max=True))
def test_property_any_truncation(good: Path, tmp_path_factory: pytest.TempPathFactory,
                                 cut: float) -> None:
    data = good.read_bytes()
    p = tmp_path_factory.mktemp("cut") / "r.npz"
    p.write_bytes(data[:int(len(data) * cut)])
    loads_or_refuses(p)


@settings(max_examples=150)
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 7)),
                      min_size=1, max_size=6))
def test_property_flipped_bits(good: Path, tmp_path_factory: pytest.TempPathFactory,
                               flips: list[tuple[float, int]]) -> None:
    data = bytearray(good.read_bytes())
    for where, bit in flips:
        data[int(where * len(data))] ^= 1 << bit
    p = tmp_path_factory.mktemp("flip") / "r.npz"
    p.write_bytes(bytes(data))
    loads_or_refuses(p)


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 30) | st.floats(allow_nan=True)
    | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner,
                                                                max_size=3),
    max_leaves=8)

DOC_KEYS = ["format", "format_version", "robots", "constraint_labels", "faults", "meta"]
META_KEYS = ["dt", "lead", "leader", "offset", "goal", "source", "target", "state_names",
             "input_names", "controller"]


@settings(max_examples=150)
@given(edits=st.lists(st.tuples(st.sampled_from(DOC_KEYS + META_KEYS),
                                st.none() | json_values), min_size=1, max_size=3))
def test_property_edited_metadata(good: Path, tmp_path_factory: pytest.TempPathFactory,
                                  edits: list[tuple[str, Any]]) -> None:
    doc = document(good)
    for key, value in edits:
        where = doc if key in DOC_KEYS else doc.get("meta")
        if not isinstance(where, dict):
            continue
        if value is None:
            where.pop(key, None)
        else:
            where[key] = value
    loads_or_refuses(with_document(good, tmp_path_factory.mktemp("doc") / "r.npz", doc))


MEMBERS = list(qf.SimResult._ARRAYS) + ["info.status", "info.solve_time"]


@st.composite
def replacement(draw: st.DrawFn) -> np.ndarray | None:
    """None (drop the member) or an array of random shape, dtype and values."""
    if draw(st.booleans()):
        return None
    shape = tuple(draw(st.lists(st.integers(0, 22), max_size=3)))
    kind = draw(st.sampled_from(["f8", "f4", "i8", "i1", "u1", "?", "U2"]))
    size = int(np.prod(shape))
    if kind == "U2":
        return np.full(shape, "ab")
    values = draw(st.lists(st.floats(-5, 5) | st.sampled_from([np.nan, np.inf, 0.0, 1.0, 2.0]),
                           min_size=size, max_size=size)) if size <= 64 else [1.0] * size
    arr = np.array(values, dtype=float).reshape(shape)
    if kind[0] in "iu?":
        arr = np.nan_to_num(arr, nan=0.0, posinf=2.0, neginf=0.0)
    return arr.astype(kind)


@settings(max_examples=150)
@given(edits=st.lists(st.tuples(st.sampled_from(MEMBERS), replacement()), min_size=1,
                      max_size=3))
def test_property_edited_members(good: Path, tmp_path_factory: pytest.TempPathFactory,
                                 edits: list[tuple[str, np.ndarray | None]]) -> None:
    arrays = members(good)
    for key, value in edits:
        if value is None:
            arrays.pop(key, None)
        else:
            arrays[key] = value
    loads_or_refuses(write(tmp_path_factory.mktemp("arr") / "r.npz", arrays))


@settings(max_examples=60)
@given(edits=st.lists(st.tuples(st.sampled_from(MEMBERS), st.sampled_from([0, 1, 2])),
                      min_size=1, max_size=3))
def test_property_members_of_the_right_shape_with_wild_values(
        good: Path, tmp_path_factory: pytest.TempPathFactory,
        edits: list[tuple[str, int]]) -> None:
    """Right shapes and dtypes, values that no run makes (NaN, inf, huge)."""
    arrays = members(good)
    for key, which in edits:
        a = arrays[key].copy()
        if a.dtype.kind == "f":
            a.flat[len(a.flat) // 2] = [np.nan, np.inf, 1e308][which]
        elif a.dtype.kind in "iu":
            a.flat[len(a.flat) // 2] = [-1, 3, 127][which]
        arrays[key] = a
    loads_or_refuses(write(tmp_path_factory.mktemp("wild") / "r.npz", arrays))


# ------------------------------------------------------------------ paths


@pytest.mark.parametrize("path", [None, 3], ids=["None", "int"])
def test_load_of_something_not_a_path(path: Any) -> None:
    with pytest.raises(qf.errors.InvalidTypeError, match="SimResult.load"):
        qf.SimResult.load(path)


def test_save_into_a_missing_folder(good: Path, tmp_path: Path) -> None:
    r = qf.SimResult.load(good)
    with pytest.raises(qf.errors.ResultFileError, match="cannot write") as info:
        r.save(tmp_path / "nowhere" / "r.npz")
    assert str(tmp_path / "nowhere" / "r.npz") in str(info.value)


def test_save_onto_a_folder(good: Path, tmp_path: Path) -> None:
    r = qf.SimResult.load(good)
    with pytest.raises(qf.errors.ResultFileError, match="cannot write"):
        r.save(tmp_path)
    assert tmp_path.is_dir()


def test_two_constraints_on_one_pair_round_trip(tmp_path: Path) -> None:
    """Constraint labels may repeat (a range and a user constraint on the same pair)."""
    user = qf.ConvexConstraint("R2", "R1", g=lambda a, b: float(b[1] - a[1] - 2.0),
                               grad_source=lambda a, b: np.array([0.0, -1.0]),
                               grad_target=lambda a, b: np.array([0.0, 1.0]), threshold=-0.5)
    s = qf.scenarios.paper_line(duration=1.0)
    s = s.replace(constraints=[*s.constraints, user])
    r = qf.simulate(s, qf.ClosedFormSwitching())
    assert r.constraint_labels.count("R2->R1") == 2
    back = qf.SimResult.load(r.save(tmp_path / "r.npz"))
    assert back.constraint_labels == r.constraint_labels
    np.testing.assert_array_equal(back.constraint_values, r.constraint_values)
