"""The batched form of every load and wind source equals the source, float for float.

A campaign flies many runs at once (sitl.batch): each source gives its batched form
(LoadSource.sine_terms, WindSource.batch_parts) and sitl.loads.BatchLoads / sitl.wind.BatchWind
evaluate all runs over arrays. Here every concrete source of the two modules (found by walking
them, so a new source without the hook fails) is batched with differently parametrised runs of
its own kind and compared with its scalar ``force_moment`` / ``wind_ned`` at many times and
places, float for float with ``==`` (the same expressions; numpy's sin/cos give the C library's
floats here).
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from sitl import loads, wind
from sitl.batch import BatchUnsupported, BatchWorld
from sitl.loads import BatchLoads, LoadSource, SineLoads
from sitl.scenario import load_scenario
from sitl.vehicle import load_true_vehicle
from sitl.wind import BatchWind, WindSource

TIMES = [0.0, 1e-3, 0.5, 1.0, 1.9, 2.0, 2.7, 39.999, 1234.5]


def _load_runs() -> dict[str, list]:
    return {
        "NoLoads": [loads.NoLoads(), loads.NoLoads()],
        "ConstantLoads": [loads.ConstantLoads((0.5, -1.0, 2.0), (1e-3, 0.0, -2e-3)),
                          loads.ConstantLoads((-0.0, 3.0, 0.1), (0.0, 2e-3, 0.0))],
        "SineLoads": [loads.SineLoads((1.0,) * 3, (0.2,) * 3, (1.5e-3,) * 3, (0.3e-3,) * 3, 0.5),
                      loads.SineLoads((0.1, 0.2, 0.3), (1.0, -1.0, 0.5), (0.0, 1e-3, 0.0),
                                      (2e-3, 0.0, 1e-3), 3.0, phase_rad=0.7)],
    }


def _wind_runs() -> dict[str, list]:
    def kaimal(seed, direction, **kw):
        return wind.KaimalTurbulence(20.0, 0.12, 100.0, direction, np.random.default_rng(seed),
                                     series_duration_s=60.0, **kw)

    def dryden(seed, direction, **kw):
        return wind.DrydenTurbulence(8.0, 15.0, 100.0, direction, np.random.default_rng(seed),
                                     series_duration_s=60.0, **kw)

    return {
        "NoWind": [wind.NoWind(), wind.NoWind()],
        "ConstantWind": [wind.ConstantWind(5.0, 0.3, up_m_s=0.5), wind.ConstantWind(1.0, -2.0)],
        "KaimalTurbulence": [kaimal(1, 0.4), kaimal(2, -1.0, frozen_turbulence=False),
                             kaimal(3, 2.0)],
        "DrydenTurbulence": [dryden(4, 0.1), dryden(5, 1.2, frozen_turbulence=False)],
        "Gust": [wind.Gust(3.0, 1.0, 2.0, 1.0, elevation_rad=0.2), wind.Gust(-1.0, 0.5, 0.8, 0.0)],
        "SumWind": [wind.SumWind((kaimal(6, 0.2), wind.Gust(3.0, 1.0, 2.0, 1.0))),
                    wind.SumWind((kaimal(7, 1.0), wind.Gust(2.0, 0.2, 1.0, -1.0))),
                    wind.SumWind((wind.SumWind((kaimal(8, 0.0),)), wind.NoWind(),
                                  wind.Gust(1.0, 0.0, 3.0, 0.5)))],
    }


def _concrete(module, protocol) -> set[str]:
    """The source classes a module defines (those that meet the contract once built)."""
    method = "force_moment" if protocol is LoadSource else "wind_ned"
    return {name for name, cls in inspect.getmembers(module, inspect.isclass)
            if cls.__module__ == module.__name__ and hasattr(cls, method)
            and not name.startswith("_") and cls is not protocol}


def test_every_source_class_is_covered():
    # the batched forms themselves evaluate arrays (not sources: BatchWind and the stacked
    # parts it sums); SampledSeries is the shared base of the two series sources, not built on
    # its own
    batched = {"BatchWind", "StackedConstant", "StackedSeries", "StackedGust"}
    assert _concrete(loads, LoadSource) - {"BatchLoads"} == set(_load_runs())
    assert _concrete(wind, WindSource) - batched - {"SampledSeries"} == set(_wind_runs())


@pytest.mark.parametrize("kind", sorted(_load_runs()))
def test_batched_loads_equal_the_scalar_loads(kind):
    runs = _load_runs()[kind]
    assert all(isinstance(s, LoadSource) for s in runs)  # sine_terms is part of the contract
    batch = BatchLoads(runs)
    assert batch.active == any(any(v) for s in runs for v in s.force_moment(0.3))
    for t in TIMES:
        f, m = batch.force_moment(t)
        assert f.shape == m.shape == (3, len(runs))
        for i, s in enumerate(runs):
            fs, ms = s.force_moment(t)
            # == on floats: a constant's -0.0 comes out as bias + 0 sin = +0.0 (equal to it;
            # the model counts a zero load as none either way)
            assert f[:, i].tolist() == list(fs), (t, i)
            assert m[:, i].tolist() == list(ms), (t, i)


def test_compiled_batched_loads_are_their_numpy_reference():
    """BatchLoads.force_moment (one compiled loop) gives the bits of force_moment_reference
    (numpy over the arrays), on drawn sine terms."""
    rng = np.random.default_rng(11)
    n = 300
    runs = [SineLoads(tuple(rng.normal(0, 2, 3)), tuple(rng.normal(0, 1, 3)),
                      tuple(rng.normal(0, 2e-3, 3)), tuple(rng.normal(0, 1e-3, 3)),
                      float(rng.uniform(0.1, 5.0)), float(rng.uniform(-3.0, 3.0)))
            for _ in range(n)]
    batch = BatchLoads(runs)
    for t in (*TIMES, 1234.5678):
        f, m = batch.force_moment(t)
        fr, mr = batch.force_moment_reference(t)
        assert f.tobytes() == fr.tobytes() and m.tobytes() == mr.tobytes(), t


@pytest.mark.parametrize("kind", sorted(_wind_runs()))
def test_batched_wind_equals_the_scalar_wind(kind):
    runs = _wind_runs()[kind]
    assert all(isinstance(s, WindSource) for s in runs)  # batch_parts is part of the contract
    batch = BatchWind(runs)
    assert batch.active == (kind != "NoWind")
    rng = np.random.default_rng(3)
    for t in TIMES:
        p = rng.normal(0.0, 40.0, (3, len(runs)))
        w = batch.wind_ned(t, p)
        assert w.shape == (3, len(runs))
        for i, s in enumerate(runs):
            want = s.wind_ned(t, tuple(p[:, i].tolist()))
            # the scalar sum starts from 0.0 as the batched one does: compare the floats
            assert w[:, i].tolist() == list(want), (t, i)


def test_runs_of_different_wind_structure_do_not_batch():
    gust = wind.Gust(3.0, 1.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="differ in the structure"):
        BatchWind([wind.ConstantWind(1.0, 0.0), gust])
    with pytest.raises(ValueError, match="differ in the structure"):  # series of other lengths
        BatchWind([wind.KaimalTurbulence(20.0, 0.1, 100.0, 0.0, np.random.default_rng(0),
                                         series_duration_s=60.0),
                   wind.KaimalTurbulence(20.0, 0.1, 100.0, 0.0, np.random.default_rng(0),
                                         series_duration_s=30.0)])


class _NoTerms:
    """A load source without Eq. 47 terms: the batched world refuses it by the hook's answer."""

    steady = False

    def force_moment(self, t):
        return (t, 0.0, 0.0), (0.0, 0.0, 0.0)

    def sine_terms(self):
        raise NotImplementedError("a ramp is not a sine")


def test_a_source_without_a_batched_form_is_flown_scalar(monkeypatch):
    import sitl.batch

    # BatchWorld builds each run's load source with build_loads (once per distinct table)
    monkeypatch.setattr(sitl.batch, "build_loads", lambda cfg: _NoTerms())
    with pytest.raises(BatchUnsupported, match="loads: a ramp is not a sine"):
        BatchWorld([load_scenario("scenario2")], [load_true_vehicle()])
