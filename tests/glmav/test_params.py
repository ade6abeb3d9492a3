"""Vehicle parameter files: Table 1 values, hover speeds and every error the loader must report."""

import re

import pytest

from glmav.config import ConfigError, read_toml
from glmav.params import VehicleParams, load_vehicle, nominal_vehicle_path, true_vehicle_path


def test_true_and_nominal_files_are_equal_by_default():
    assert load_vehicle() == load_vehicle(nominal=True)
    assert read_toml(true_vehicle_path()) == read_toml(nominal_vehicle_path())


def test_hover_speeds_match_errata():
    p = load_vehicle()
    w1, w2 = p.hover_omegas()
    assert w1 == pytest.approx(225.84, abs=0.01)
    assert w2 == pytest.approx(238.25, abs=0.01)
    assert p.weight_N == pytest.approx(4.0221)
    assert isinstance(p, VehicleParams)


def _write(tmp_path, text):
    f = tmp_path / "v.toml"
    f.write_text(text)
    return f


def _base_text():
    return true_vehicle_path().read_text()


@pytest.mark.parametrize(
    "edit,key,fragment",
    [
        (lambda t: re.sub(r"(?m)^mass_kg.*\n", "", t), "mass_kg", "missing"),
        (lambda t: t + "\nmass_typo_kg = 1.0\n", "mass_typo_kg", "unknown key"),
        (lambda t: re.sub(r"(?m)^mass_kg.*$", 'mass_kg = "heavy"', t), "mass_kg",
         "expected a number"),
        (lambda t: re.sub(r"(?m)^mass_kg.*$", "mass_kg = 0.0", t), "mass_kg", "must be > 0"),
        (lambda t: re.sub(r"(?m)^mass_kg.*$", "mass_kg = -1.0", t), "mass_kg", "must be > 0"),
        (lambda t: re.sub(r"(?m)^sigma_efficiency.*$", "sigma_efficiency = 0.5", t),
         "sigma_efficiency", "[0.8, 1]"),
        (lambda t: re.sub(r"(?m)^sigma_efficiency.*$", "sigma_efficiency = 1.2", t),
         "sigma_efficiency", "[0.8, 1]"),
        (lambda t: re.sub(r"(?m)^alpha_N_s2_per_rad2.*$", "alpha_N_s2_per_rad2 = 3.6e-5", t),
         "alpha_N_s2_per_rad2", "must be < 0"),
        (lambda t: re.sub(r"(?m)^downwash_model.*$", 'downwash_model = "magic"', t),
         "downwash_model", "must be one of"),
        (lambda t: re.sub(r"(?m)^mass_kg.*$", "mass_kg = true", t), "mass_kg", "expected a number"),
        (lambda t: re.sub(r"(?m)^mass_kg.*$", "mass_kg = nan", t), "mass_kg", "finite"),
    ],
)
def test_parameter_file_errors_name_the_key_and_file(tmp_path, edit, key, fragment):
    f = _write(tmp_path, edit(_base_text()))
    with pytest.raises(ConfigError) as info:
        load_vehicle(f)
    msg = str(info.value)
    assert str(f) in msg and key in msg and fragment in msg


def test_missing_file_and_bad_syntax(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_vehicle(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_vehicle(_write(tmp_path, "mass_kg = = 1"))
