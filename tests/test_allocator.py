import pytest

from ssoc import allocator


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.setattr(allocator, "_state", "default")
    for var in ("SSOC_MALLOC_TUNING", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"):
        monkeypatch.delenv(var, raising=False)
    return monkeypatch


def test_turned_off_by_the_environment(fresh):
    fresh.setenv("SSOC_MALLOC_TUNING", "0")
    called = []
    fresh.setattr(allocator, "set_thresholds", lambda **kw: called.append(kw) or True)
    assert allocator.tune_allocator() == "off" and called == []
    assert allocator.allocator_state() == "off"


def test_glibcs_own_variables_are_left_alone(fresh):
    fresh.setenv("MALLOC_TRIM_THRESHOLD_", "1000")
    fresh.setattr(allocator, "set_thresholds", lambda **kw: pytest.fail("must not override the user's setting"))
    assert allocator.tune_allocator() == "environment"


def test_tuned_once_per_process(fresh):
    called = []
    fresh.setattr(allocator, "set_thresholds", lambda **kw: called.append(kw) or True)
    assert allocator.tune_allocator() == "tuned" and allocator.tune_allocator() == "tuned"
    assert called == [allocator.TUNED]


@pytest.mark.skipif(allocator._libc() is None, reason="no glibc")
def test_mallopt_accepts_the_thresholds(fresh):
    try:
        assert allocator.set_thresholds(**allocator.TUNED)
    finally:
        allocator.set_thresholds(**allocator.GLIBC_DEFAULT)


def test_every_run_sets_it_up(fresh):
    from conftest import tiny_config
    from ssoc.runinfo import run_info
    from ssoc.trainer import setup_torch

    fresh.setattr(allocator, "set_thresholds", lambda **kw: True)
    assert run_info()["malloc"] == "default"
    setup_torch(tiny_config())
    assert allocator.allocator_state() == "tuned" and run_info()["malloc"] == "tuned"
