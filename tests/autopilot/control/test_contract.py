"""The controller contract (autopilot.control.contract.ControlLaw): every registered law passes.

Known answers: at hover on the reference (still air, nominal vehicle) every law asks for the
weight, T_z = -m g, and no moment, so the allocation returns the hover rotor speeds of
VehicleParams.hover_omegas(); a position error gives a restoring thrust direction; the update is
pure (same inputs -> same outputs, the input state untouched).
"""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from autopilot.control import registry
from autopilot.control.contract import ControlLaw, ControllerOutput
from glmav.params import load_vehicle
from glmav.signals import Measurement, Reference

VEHICLE = load_vehicle(nominal=True)
NAMES = registry.names()


def _hover(t: float = 0.0, p=(0.0, 0.0, -5.0), psi: float = 0.0) -> Measurement:
    return Measurement(t, p, (0.0, 0.0, 0.0), (0.0, 0.0, psi), (0.0, 0.0, 0.0))


def test_registry_lists_the_paper_law_first_and_rejects_unknown_names():
    assert NAMES[:2] == ("paper", "robust")
    assert len(set(NAMES)) == len(NAMES)
    with pytest.raises(ValueError, match="known: paper, robust"):
        registry.build("nope", VEHICLE)


@pytest.mark.parametrize("name", NAMES)
def test_law_satisfies_the_protocol(name):
    law = registry.build(name, VEHICLE)
    assert isinstance(law, ControlLaw)
    assert law.name == name
    assert registry.preset_file(name).is_file()
    assert_allclose(law.dt * law.rate_hz, 1.0, rtol=1e-12)
    law2 = registry.build(name, VEHICLE, rate_hz=2000.0)
    assert law2.rate_hz == 2000.0
    assert_allclose(law2.dt, 5e-4, rtol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_hover_on_reference_asks_for_the_weight(name):
    law = registry.build(name, VEHICLE)
    ref = Reference.hold((0.0, 0.0, -5.0))
    state = law.initial_state(_hover(), ref)
    for k in range(200):
        state, out = law.update(state, _hover(k * law.dt), ref)
    assert isinstance(out, ControllerOutput)
    assert not out.singular
    assert not out.saturation.any
    assert_allclose(out.t_z_N, -VEHICLE.weight_N, rtol=1e-6)
    assert_allclose(out.tau_achieved_Nm, (0.0, 0.0, 0.0), atol=1e-9)
    w1, w2 = VEHICLE.hover_omegas()
    assert_allclose(out.command, (w1, w2, 0.0, 0.0), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_update_is_pure(name):
    law = registry.build(name, VEHICLE)
    ref = Reference.hold((1.0, -0.5, -5.0), 0.3)
    meas = Measurement(0.0, (0.2, 0.1, -4.8), (0.1, -0.2, 0.05), (0.02, -0.01, 0.1),
                       (0.1, -0.05, 0.02))
    s0 = law.initial_state(meas, ref)
    a = law.update(s0, meas, ref)
    b = law.update(s0, meas, ref)
    assert a == b
    assert s0 == law.initial_state(meas, ref)
    assert all(math.isfinite(v) for v in a[1].command)


@pytest.mark.parametrize("name", NAMES)
def test_position_error_pushes_toward_the_reference(name):
    """1 m north of the reference and 1 m low (NED z larger): after 50 ms the law tilts to fly
    south (pitch moment nose-up, M > 0 in FRD) and asks for more than the weight."""
    law = registry.build(name, VEHICLE)
    ref = Reference.hold((0.0, 0.0, -5.0))
    meas = _hover(p=(1.0, 0.0, -4.0))
    state = law.initial_state(meas, ref)
    for k in range(50):
        state, out = law.update(state, meas._replace(t_s=k * law.dt), ref)
    assert out.tau_Nm[1] > 0.0
    assert out.t_z_N < -VEHICLE.weight_N


@pytest.mark.parametrize("name", NAMES)
def test_preset_loads_strictly(name, tmp_path):
    """A preset with an unknown key is an error naming the key (units-in-names discipline)."""
    text = registry.preset_file(name).read_text() + "\nbogus_gain_per_s = 1.0\n"
    bad = tmp_path / f"{name}.toml"
    bad.write_text(text)
    with pytest.raises(ValueError, match="bogus_gain_per_s"):
        registry.load_preset(name, bad)
    gains = registry.load_preset(name)
    law = registry.build_with_gains(name, VEHICLE, gains)
    assert law.name == name and law.rate_hz == gains.rate_hz


def test_select_reads_the_controller_and_preset_flags(tmp_path):
    """registry.select: the one reading of --controller / --preset (glmav-autopilot, glmav-paper,
    the campaigns): (law name, gains, label) for each form of the flags."""
    from autopilot.control.gains import load_gains

    mine = tmp_path / "mine.toml"
    mine.write_text(registry.preset_file("robust").read_text())
    leso_file = tmp_path / "slow.toml"
    leso_file.write_text(registry.preset_file("leso").read_text())
    cases = [
        ((None, None), "paper", load_gains("paper"), "paper"),
        ((None, "robust"), "robust", load_gains("robust"), "robust"),
        ((None, str(mine)), "paper", load_gains("robust"), "mine"),
        (("leso", None), "leso", registry.load_preset("leso"), "leso"),
        (("paper", "robust"), "paper", load_gains("robust"), "paper-robust"),
        (("robust", str(mine)), "robust", load_gains("robust"), "robust-mine"),
        (("leso", str(leso_file)), "leso", registry.load_preset("leso"), "leso-slow"),
    ]
    for (name, preset), law_name, gains, label in cases:
        sel = registry.select(name, preset)
        assert (sel.name, sel.gains, sel.label) == (law_name, gains, label), (name, preset)
        law = sel.build(VEHICLE)
        assert law.name == law_name and law.rate_hz == gains.rate_hz
    assert registry.select("paper").gains != registry.select("robust").gains
    with pytest.raises(ValueError, match="known: paper, robust"):
        registry.select("nope")
    with pytest.raises(ValueError, match="bogus_gain_per_s"):
        bad = tmp_path / "bad.toml"
        bad.write_text(registry.preset_file("pid").read_text() + "\nbogus_gain_per_s = 1.0\n")
        registry.select("pid", str(bad))


def test_a_selection_builds_with_overriding_gains():
    """Selection.build(gains=...): the parameter file's gains replace the preset's (what
    glmav-autopilot does with --params), at the rate asked for."""
    import dataclasses

    sel = registry.select("pid")
    g = dataclasses.replace(sel.gains, pos_p_per_s=2.0 * sel.gains.pos_p_per_s)
    law = sel.build(VEHICLE, rate_hz=2000.0, gains=g)
    assert law.gains == g and law.rate_hz == 2000.0 and law.name == "pid"
