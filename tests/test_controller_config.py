"""Controller configuration: validation, presets, strict TOML/dict loading and round trips."""

import dataclasses
import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.axis_qp import AxisQpConfig
from controller.config import (
    PRESETS,
    AdmittanceConfig,
    ControllerConfig,
    ForceConfig,
    SafetyConfig,
    VafConfig,
    from_dict,
    to_dict,
)
from controller.errors import ConfigError
from controller.joint_refs import JointRefConfig

bad_positive = st.one_of(
    st.floats(max_value=0.0, allow_nan=False, allow_infinity=False), st.sampled_from([math.nan, math.inf, -math.inf])
)
POSITIVE_FIELDS = [
    (ForceConfig, "cutoff_hz"),
    (ForceConfig, "deadband_N"),
    (ForceConfig, "stale_timeout_s"),
    (ForceConfig, "range_force_N"),
    (AdmittanceConfig, "m_kg"),
    (AdmittanceConfig, "d_Ns_per_m"),
    (AdmittanceConfig, "m_z_kg"),
    (AdmittanceConfig, "d_z_Ns_per_m"),
    (VafConfig, "d_min_Ns_per_m"),
    (VafConfig, "bandwidth_rad_s"),
    (VafConfig, "m_min_kg"),
    (VafConfig, "tau_s"),
    (VafConfig, "goal_radius_m"),
    (SafetyConfig, "speed_max_m_s"),
    (SafetyConfig, "force_release_N"),
    (SafetyConfig, "cylinder_radius_m"),
    (ControllerConfig, "period_s"),
]


@pytest.mark.parametrize("name", PRESETS)
def test_presets_round_trip_through_toml_and_dict(name, tmp_path):
    cfg = ControllerConfig.preset(name)
    assert ControllerConfig.loads(cfg.dumps()) == cfg
    assert ControllerConfig.from_dict(cfg.to_dict()) == cfg
    path = tmp_path / "controller.toml"
    path.write_text(cfg.dumps())
    assert ControllerConfig.load(path) == cfg


def test_presets_are_the_thesis_techniques():
    for name, (m, d) in {"IAF-L": (10, 100), "IAF-M": (25, 250), "IAF-H": (40, 400)}.items():
        adm = ControllerConfig.preset(name).admittance
        assert (adm.law, adm.m_kg, adm.d_Ns_per_m) == ("constant", m, d)
        assert d / m == 10.0  # same bandwidth for all
        assert (adm.planar, adm.m_z_kg, adm.d_z_Ns_per_m) == (True, 25.0, 250.0)
    vaf = ControllerConfig.preset("VAF")
    assert vaf.admittance.law == "vaf" and vaf.admittance.planar and vaf.qp.planar
    v = vaf.vaf
    assert (v.d_min_Ns_per_m, v.d_max_Ns_per_m, v.d_back_Ns_per_m) == (100.0, 400.0, 400.0)
    assert (v.mass_mode, v.bandwidth_rad_s, v.axis) == ("bandwidth", 10.0, "min_curvature")
    assert v.asymmetric_damping and v.constraint_qp


def test_unknown_preset_lists_the_available_ones():
    with pytest.raises(ConfigError, match="unknown preset 'IAF-X'; available: IAF-L, IAF-M, IAF-H, VAF"):
        ControllerConfig.preset("IAF-X")


@settings(max_examples=100, deadline=None)
@given(
    period=st.floats(0.001, 0.02),
    cutoff_frac=st.floats(0.01, 0.99),
    d_min=st.floats(1.0, 500.0),
    k_max=st.floats(1.01, 10.0),
    k_back=st.floats(1.0, 3.0),
    axis=st.sampled_from(["goal", "min_curvature"]),
    mass_mode=st.sampled_from(["bandwidth", "ellipsoid"]),
    rate=st.one_of(st.just(math.inf), st.floats(1.0, 1e5)),
    planar=st.booleans(),
    box_min=st.tuples(*[st.floats(-2.0, -0.01)] * 3),
)
def test_random_valid_configs_round_trip(
    period, cutoff_frac, d_min, k_max, k_back, axis, mass_mode, rate, planar, box_min
):
    cfg = ControllerConfig(
        period_s=period,
        force=ForceConfig(cutoff_hz=cutoff_frac * 0.5 / period),
        admittance=AdmittanceConfig(planar=planar),
        vaf=VafConfig(
            d_min_Ns_per_m=d_min,
            d_max_Ns_per_m=d_min * k_max,
            d_back_Ns_per_m=d_min * k_max * k_back,
            axis=axis,
            mass_mode=mass_mode,
            d_rate_max_Ns_per_m_s=rate,
        ),
        safety=SafetyConfig(box_min_m=box_min),
        qp=AxisQpConfig(planar=planar),
    )
    assert ControllerConfig.loads(cfg.dumps()) == cfg


def test_unknown_keys_are_rejected_listing_the_valid_ones():
    with pytest.raises(ConfigError) as exc:
        ControllerConfig.from_dict({"perod_s": 0.004})
    msg = str(exc.value)
    assert "'perod_s'" in msg and "valid keys: period_s, engine, force, admittance, vaf, safety, qp, joint_refs" in msg
    with pytest.raises(ConfigError) as exc:
        ControllerConfig.loads("[vaf]\nd_minimum = 3.0\n")
    msg = str(exc.value)
    assert msg.startswith("vaf: unknown key(s) 'd_minimum'")
    for f in dataclasses.fields(VafConfig):
        assert f.name in msg
    with pytest.raises(ConfigError, match=r"qp: unknown key\(s\) 'radius'; valid keys: solver, step_m"):
        ControllerConfig.from_dict({"qp": {"radius": 1.0}})


@pytest.mark.parametrize(("section", "field"), POSITIVE_FIELDS)
@settings(max_examples=20, deadline=None)
@given(value=bad_positive)
def test_invalid_values_name_the_value_and_the_valid_range(section, field, value):
    with pytest.raises(ConfigError) as exc:
        section(**{field: value})
    msg = str(exc.value)
    assert msg.startswith(f"{field}={value!r} must be")
    assert "> 0" in msg or "(0, inf]" in msg


@settings(max_examples=50, deadline=None)
@given(value=bad_positive)
def test_invalid_values_from_toml_carry_the_section(value):
    with pytest.raises(ConfigError, match=re.escape(f"vaf: tau_s={value!r} must be")):
        ControllerConfig.from_dict({"vaf": {"tau_s": value}})


def test_damping_bounds_must_be_ordered():
    with pytest.raises(ConfigError, match=r"d_min_Ns_per_m=400.0 must be < d_max_Ns_per_m=400.0"):
        VafConfig(d_min_Ns_per_m=400.0)
    with pytest.raises(ConfigError, match=r"d_max_Ns_per_m=400.0 must be <= d_back_Ns_per_m=300.0"):
        VafConfig(d_back_Ns_per_m=300.0)
    with pytest.raises(ConfigError, match=r"m_min_kg=50.0 must be < m_max_kg=40.0"):
        VafConfig(m_min_kg=50.0)
    with pytest.raises(ConfigError, match=r"force_release_N=200.0 must be < force_limit_N=150.0"):
        SafetyConfig(force_release_N=200.0)
    with pytest.raises(ConfigError, match=r"box_min_m\[2\]=1.5 must be < box_max_m\[2\]=1.2"):
        SafetyConfig(box_min_m=(-0.9, -0.9, 1.5))


def test_rate_limits_accept_inf_but_not_nan_or_zero():
    assert VafConfig(m_rate_max_kg_s=math.inf).m_rate_max_kg_s == math.inf
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ConfigError, match=r"must be in \(0, inf\]"):
            VafConfig(d_rate_max_Ns_per_m_s=bad)


def test_choices_list_the_valid_ones():
    with pytest.raises(ConfigError, match=r"axis='straight' is not valid; choose one of 'goal', 'min_curvature'"):
        VafConfig(axis="straight")
    with pytest.raises(ConfigError, match=r"vaf.mass_mode='bw' is not valid; choose one of 'bandwidth', 'ellipsoid'"):
        ControllerConfig.from_dict({"vaf": {"mass_mode": "bw"}})
    with pytest.raises(ConfigError, match=r"law='adaptive' is not valid"):
        AdmittanceConfig(law="adaptive")


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"period_s": "0.004"}, "period_s='0.004' must be a number"),
        ({"period_s": True}, "period_s=True must be a number"),
        ({"force": {"zero_below_deadband": 1}}, "force.zero_below_deadband=1 must be true or false"),
        ({"safety": {"box_min_m": [0.0, 0.0]}}, r"safety.box_min_m=\[0.0, 0.0\] must hold 3 items"),
        ({"safety": {"box_min_m": 0.0}}, "safety.box_min_m=0.0 must be a list"),
        ({"safety": {"box_min_m": [0.0, "a", 0.0]}}, r"safety.box_min_m\[1\]='a' must be a number"),
        ({"vaf": 3}, "vaf: expected a table of settings, got 3"),
        ({"qp": {"solver": 7}}, "qp.solver=7 must be a string"),
    ],
)
def test_wrong_types_name_the_key(data, message):
    with pytest.raises(ConfigError, match=message):
        ControllerConfig.from_dict(data)


def test_integers_are_accepted_for_floats():
    cfg = ControllerConfig.loads("[vaf]\nd_min_Ns_per_m = 50\n")
    assert cfg.vaf.d_min_Ns_per_m == 50.0 and isinstance(cfg.vaf.d_min_Ns_per_m, float)


def test_cross_section_checks():
    with pytest.raises(ConfigError, match=r"force.cutoff_hz=130.0 must be < the Nyquist frequency 125 Hz"):
        ControllerConfig(force=ForceConfig(cutoff_hz=130.0))
    assert ControllerConfig(qp=AxisQpConfig(planar=False)).qp.planar is True  # it follows admittance.planar
    with pytest.raises(ConfigError, match=r"safety.force_limit_N=250.0 must be < force.range_force_N=200.0"):
        ControllerConfig.from_dict({"force": {"range_force_N": 200.0}, "safety": {"force_limit_N": 250.0}})


def test_the_generic_helper_builds_the_other_sections_and_wraps_their_errors():
    qp = from_dict(AxisQpConfig, {"solver": "qrqp", "column_radius_m": 0.3})
    assert qp == AxisQpConfig(solver="qrqp", column_radius_m=0.3)
    assert from_dict(JointRefConfig, to_dict(JointRefConfig())) == JointRefConfig()
    with pytest.raises(ConfigError, match=r"joint_refs: speed_scale=2.0 must be in \(0, 1\]"):
        ControllerConfig.from_dict({"joint_refs": {"speed_scale": 2}})


def test_invalid_toml_is_a_config_error():
    with pytest.raises(ConfigError, match="invalid TOML"):
        ControllerConfig.loads("period_s = = 1")


def test_planar_is_one_setting_the_axis_qp_follows():
    spatial = ControllerConfig.loads("[admittance]\nplanar = false\n")
    assert spatial.qp.planar is False and ControllerConfig().qp.planar is True
    assert "planar" not in spatial.to_dict()["qp"]  # written once, under [admittance]
    assert ControllerConfig.loads(spatial.dumps()) == spatial
    with pytest.raises(ConfigError, match="'planar' is not a setting of its own here: it follows admittance.planar"):
        ControllerConfig.loads("[qp]\nplanar = false\n")
