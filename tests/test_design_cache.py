"""The on-disk design cache: a hit gives exactly the design that was stored, a change of what the
design depends on misses, nothing in an entry can execute, and a damaged or edited entry is made
again with one line on stderr."""

import dataclasses
import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from ftfc.experiment import cache
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def same(a, b, path="value"):
    """Deep equality: types, every dataclass field, array dtype, shape, bits and write flag."""
    assert type(a) is type(b), (path, type(a), type(b))
    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, path
        assert a.tobytes() == b.tobytes(), path
        assert a.flags.writeable == b.flags.writeable, path
    elif isinstance(a, dict):
        assert list(a) == list(b), path
        for k in a:
            same(a[k], b[k], f"{path}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and a != a:
        assert b != b, path
    else:
        assert a == b, (path, a, b)


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("FTFC_DESIGN_CACHE", raising=False)
    return tmp_path / "designs"


def entry(folder: Path) -> tuple[Path, Path]:
    (meta,) = folder.glob("*.json")
    return meta, meta.with_suffix(".npz")


def test_store_load_roundtrip_and_key_check(folder):
    assert cache.load("a" * 64) is None
    value = {"K": np.arange(3.0), "t": (1, 2.5, "x", None, True), 3: [float("inf"), 1j],
             "s": slice(0, 4), "z": np.float64(2.0)}
    cache.store("a" * 64, value)
    same(value, cache.load("a" * 64))
    assert cache.load("b" * 64) is None
    assert not list(folder.glob("*.pkl"))


def test_a_damaged_entry_is_made_again_and_said(folder, capsys):
    cache.store("a" * 64, {"K": np.arange(3.0)})
    meta, npz = entry(folder)
    npz.write_bytes(b"not an npz")
    assert cache.load("a" * 64) is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not valid" in err[0] and "making the design again" in err[0]


def test_an_edited_number_is_caught_by_the_content_hash(folder, capsys):
    cache.store("a" * 64, {"K": np.arange(3.0), "dt": 0.01})
    meta, npz = entry(folder)
    # one changed array element (a controller gain, say), written as a valid npz
    with np.load(npz) as z:
        arrays = {k: z[k].copy() for k in z.files}
    arrays["a0"][1] = 1.5
    np.savez(npz, **arrays)
    assert cache.load("a" * 64) is None
    assert "SHA-256" in capsys.readouterr().err
    # one changed number in the JSON structure
    cache.store("a" * 64, {"K": np.arange(3.0), "dt": 0.01})
    meta.write_text(meta.read_text().replace("0.01", "0.02"))
    assert cache.load("a" * 64) is None
    assert "SHA-256" in capsys.readouterr().err


class _Payload:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


MARKER = Path("/tmp/ftfc-cache-test-marker-never-made")


def test_nothing_in_the_cache_folder_can_run_code(folder, capsys):
    MARKER.unlink(missing_ok=True)
    cache.store("a" * 64, {"K": np.arange(3.0)})
    meta, npz = entry(folder)
    npz.write_bytes(pickle.dumps(_Payload()))  # a pickle where the arrays should be
    assert cache.load("a" * 64) is None
    # a well-formed entry naming a class outside the allowlist, with a correct content hash
    doc = json.loads(meta.read_text())
    doc["tree"] = {"__dataclass__": "subprocess.Popen", "fields": {"args": "true"}, "id": 0}
    text = json.dumps(doc["tree"], sort_keys=True, separators=(",", ":"))
    doc["sha256"] = cache._content_hash(text, {})
    meta.write_text(json.dumps(doc))
    np.savez(npz)
    assert cache.load("a" * 64) is None
    assert not MARKER.exists()
    assert "not allowed" in capsys.readouterr().err


def test_values_outside_the_format_are_not_stored(folder, capsys):
    cache.store("a" * 64, {"x": np.array([object()])})
    cache.store("b" * 64, {"x": Path("/")})
    assert cache.load("a" * 64) is None and cache.load("b" * 64) is None
    err = capsys.readouterr().err
    assert "object array" in err and "cannot be stored" in err


def test_cache_off(folder, monkeypatch):
    monkeypatch.setenv("FTFC_DESIGN_CACHE", "off")
    assert cache.cache_dir() is None
    cache.store("c" * 64, 1)
    assert cache.load("c" * 64) is None
    assert not folder.exists()


@pytest.mark.parametrize("name", ["b747_nominal.toml", "paper_sensor_fault.toml"])
def test_a_design_from_the_cache_equals_a_fresh_one(folder, monkeypatch, name):
    """Every field of every dataclass of the design, bit for bit: the serialiser walks them
    generically, so a field someone adds is covered by this test without a change here."""
    from ftfc.experiment import build as runner

    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    sc = load_scenario(ROOT / "scenarios" / name)
    made = runner.build_design(sc)
    cache.store(runner.design_key(sc), made)
    again = cache.load(runner.design_key(sc))
    same(made, again)
    assert again[0].model is again[0].sensor_bank.model  # shared objects stay shared


def test_cached_design_uses_the_disk_and_rebuilds_a_damaged_entry(folder, monkeypatch, capsys):
    from ftfc.experiment import build as runner

    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    made, _ = runner.cached_design(sc)
    meta, npz = entry(folder)
    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    again, _ = runner.cached_design(sc)  # from disk now
    assert again is not made
    np.testing.assert_array_equal(again.controller.K, made.controller.K)
    # an edited controller gain: said, made again, stored again
    with np.load(npz) as z:
        arrays = {k: z[k].copy() for k in z.files}
    k_name = next(k for k, a in arrays.items()
                  if a.shape == made.controller.K.shape and np.array_equal(a, made.controller.K))
    arrays[k_name] = arrays[k_name] * 1.01
    np.savez(npz, **arrays)
    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    rebuilt, _ = runner.cached_design(sc)
    assert "making the design again" in capsys.readouterr().err
    np.testing.assert_array_equal(rebuilt.controller.K, made.controller.K)
    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    runner.cached_design(sc)
    assert capsys.readouterr().err == ""  # the entry stored again is valid
    other = sc.with_overrides({"flight.kcas": 280.0})
    assert runner.design_key(other) != runner.design_key(sc)


def test_fingerprint_follows_the_code(tmp_path, monkeypatch):
    pkg = tmp_path / "ftfc"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    monkeypatch.setattr(cache, "_PACKAGE", pkg)
    cache.fingerprint_parts.cache_clear()
    try:
        first = cache.fingerprint()
        (pkg / "a.py").write_text("X = 2\n")
        cache.fingerprint_parts.cache_clear()
        assert cache.fingerprint() != first
        assert set(cache.fingerprint_parts()) == {"package_source", "aircraft_files", "libraries"}
    finally:
        cache.fingerprint_parts.cache_clear()


def test_the_cache_keeps_a_bounded_number_of_designs(folder, monkeypatch):
    monkeypatch.setattr(cache, "MAX_FILES", 3)
    for i in range(5):
        cache.store(str(i) * 64, i)
        for f in folder.glob(f"{i}*.json"):  # distinct, increasing mtimes
            os.utime(f, (1000.0 + i, 1000.0 + i))
    assert len(list(folder.glob("*.json"))) == 3 and len(list(folder.glob("*.npz"))) == 3
    assert cache.load("4" * 64) == 4 and cache.load("0" * 64) is None  # oldest out
