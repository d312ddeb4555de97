"""The on-disk design cache: a hit gives the design that was stored, a change of what the design
depends on misses, and the cache can be turned off."""

from pathlib import Path

import numpy as np

from ftfc.experiment import cache
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_store_load_roundtrip_and_key_check(tmp_path, monkeypatch):
    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    assert cache.load("a" * 64) is None
    cache.store("a" * 64, {"K": np.arange(3.0)})
    got = cache.load("a" * 64)
    np.testing.assert_array_equal(got["K"], np.arange(3.0))
    assert cache.load("b" * 64) is None
    # a damaged file is ignored, not an error
    path = next((tmp_path / "designs").glob("*.pkl"))
    path.write_bytes(b"not a pickle")
    assert cache.load("a" * 64) is None


def test_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("FTFC_DESIGN_CACHE", "off")
    assert cache.cache_dir() is None
    cache.store("c" * 64, 1)
    assert cache.load("c" * 64) is None
    assert not any(tmp_path.iterdir())


def test_b747_design_from_the_cache_equals_a_fresh_one(tmp_path, monkeypatch):
    from ftfc.experiment import build as runner

    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    made, _ = runner.cached_design(sc)
    assert len(list((tmp_path / "designs").glob("*.pkl"))) == 1
    monkeypatch.setattr(runner, "_DESIGN_CACHE", {})
    again, _ = runner.cached_design(sc)  # from disk now
    assert again is not made
    np.testing.assert_array_equal(again.controller.K, made.controller.K)
    np.testing.assert_array_equal(again.observers.Ad, made.observers.Ad)
    np.testing.assert_array_equal(again.evaluation.vector(again.signature.residuals),
                                  made.evaluation.vector(made.signature.residuals))
    # another flight condition is another design
    other = sc.with_overrides({"flight.kcas": 280.0})
    assert runner.design_key(other) != runner.design_key(sc)


def test_fingerprint_follows_the_code(tmp_path, monkeypatch):
    pkg = tmp_path / "ftfc"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    monkeypatch.setattr(cache, "_PACKAGE", pkg)
    cache.fingerprint.cache_clear()
    try:
        first = cache.fingerprint()
        (pkg / "a.py").write_text("X = 2\n")
        cache.fingerprint.cache_clear()
        assert cache.fingerprint() != first
    finally:
        cache.fingerprint.cache_clear()


def test_the_cache_keeps_a_bounded_number_of_designs(tmp_path, monkeypatch):
    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(cache, "MAX_FILES", 3)
    import os

    for i in range(5):
        cache.store(str(i) * 64, i)
        for f in (tmp_path / "designs").glob(f"{i}*.pkl"):  # distinct, increasing mtimes
            os.utime(f, (1000.0 + i, 1000.0 + i))
    assert len(list((tmp_path / "designs").glob("*.pkl"))) == 3
    assert cache.load("4" * 64) == 4 and cache.load("0" * 64) is None  # oldest out
