"""Parameter validation: each bad value gives an error naming the variable, value and range."""

from __future__ import annotations

import math

import pytest

from stewart_fmu.errors import ParameterError
from stewart_fmu.model.parameters import PlatformParameters
from stewart_fmu.model.platform import StewartPlatformModel


def test_defaults_are_the_spec_values() -> None:
    p = PlatformParameters()
    assert (p.r_base, p.r_platform, p.m_platform, p.m_lower_pod, p.m_upper_pod) == (0.5, 0.5, 1.5, 0.1, 0.1)
    assert list(p.base_angles_deg) == [-15, 15, 105, 135, 225, 255]
    assert list(p.platform_angles_deg) == [-45, 45, 75, 165, 195, 285]
    assert (p.I_pod_transverse, p.I_pod_axial, p.v_smooth, p.L_min, p.L_max) == (0.00625, 0.0, 0.01, 0.40, 0.75)


@pytest.mark.parametrize(
    ("changes", "pattern"),
    [
        ({"m_platform": -1.0}, r"m_platform = -1 kg is out of range; allowed range \(0, 10000\] kg"),
        ({"m_lower_pod": -0.1}, r"m_lower_pod = -0.1 kg is out of range; allowed range \[0, 1000\] kg"),
        ({"I_pod_axial": 0.013}, r"I_pod_axial = 0.013 kg.m2 is out of range; allowed range \[0, 0.0125\] kg.m2"),
        ({"I_platform_zz": 0.2}, r"I_platform_zz = 0.2 kg.m2 breaks the triangle inequality"),
        ({"v_smooth": 0.0}, r"v_smooth = 0 m/s is out of range; allowed range \(0, 10\]"),
        ({"gravity": math.nan}, r"gravity = nan is not finite"),
        ({"L_min": 0.8}, r"L_max = 0.75 m must be greater than L_min = 0.8 m"),
        ({"d_lower_pod": 0.5}, r"d_lower_pod = 0.5 m puts the pod's centre of mass beyond the shortest leg"),
        ({"friction": 1.0}, r"friction = 1.0 is not a Boolean"),
    ],
)
def test_out_of_range_parameter_is_named(changes: dict, pattern: str) -> None:
    with pytest.raises(ParameterError, match=pattern):
        PlatformParameters(**changes)


def test_largest_axial_inertia_is_accepted() -> None:
    assert PlatformParameters(I_pod_axial=0.0125).I_pod_axial == 0.0125


def test_vertical_home_leg_is_a_geometry_error() -> None:
    params = PlatformParameters(base_angle_1=-45.0)  # B_1 directly below P_1: leg 1 vertical at home
    with pytest.raises(ParameterError, match="leg 1 is vertical at the home pose"):
        StewartPlatformModel(params)
