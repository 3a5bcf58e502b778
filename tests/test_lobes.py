"""Lobes, normalization and the roughness <-> power <-> level mapping (cubebake.lobes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cubebake import cubemap, lobes
from cubebake.settings import LOBES, BakeSettings
from tests.tolerances import LOBE_INTEGRAL, LOBE_MAPPING


@pytest.mark.parametrize("mip_count", [1, 2, 9, 10])
def test_roughness_level_round_trip(mip_count):
    levels = np.arange(mip_count, dtype=np.float64)
    s = lobes.roughness_of_level(levels, mip_count)
    assert s[0] == 1.0
    if mip_count > 1:
        assert s[-1] == 0.0
        assert np.all(np.diff(s) < 0)
    np.testing.assert_allclose(
        lobes.level_of_roughness(s, mip_count), levels if mip_count > 1 else 0.0, atol=LOBE_MAPPING
    )
    s_any = np.linspace(0, 1, 17)
    np.testing.assert_allclose(
        lobes.roughness_of_level(lobes.level_of_roughness(s_any, mip_count), mip_count),
        s_any if mip_count > 1 else 1.0,
        atol=LOBE_MAPPING,
    )


def test_hoffman_powers_and_their_inverse():
    p = lobes.specular_powers(9, "hoffman", alpha_max=2048.0)
    assert p[0] == pytest.approx(2048.0) and p[-1] == pytest.approx(1.0)
    # the log of the power is linear in the level
    np.testing.assert_allclose(np.diff(np.log(p)), -math.log(2048.0) / 8, rtol=LOBE_MAPPING)
    np.testing.assert_allclose(lobes.level_of_power(p, 9, 2048.0), np.arange(9), atol=1e-9)
    assert lobes.specular_powers(1, "hoffman", alpha_max=300.0)[0] == pytest.approx(300.0)


def test_gloss_powers_follow_cubemapgen():
    p = lobes.specular_powers(5, "gloss", gloss_scale=10.0, gloss_bias=1.0)
    np.testing.assert_allclose(p, 2.0 ** (10.0 * np.array([1, 0.75, 0.5, 0.25, 0]) + 1.0), rtol=1e-12)
    p = lobes.specular_powers(3, "gloss", gloss_scale=6.5, gloss_bias=-0.5)
    np.testing.assert_allclose(p, 2.0 ** (6.5 * np.array([1, 0.5, 0]) - 0.5), rtol=1e-12)


def test_lobe_exponents():
    p = lobes.specular_powers(4)
    np.testing.assert_array_equal(lobes.level_exponents(4, "phong"), p)
    np.testing.assert_array_equal(lobes.level_exponents(4, "blinn"), p / 4)
    s = BakeSettings(size=64, lobe="blinn", alpha_max=512.0)
    np.testing.assert_allclose(lobes.settings_exponents(s), lobes.specular_powers(7, alpha_max=512.0) / 4)
    with pytest.raises(ValueError):
        lobes.lobe_exponent(10.0, "ggx")  # no exponent: a sum of them (ggx_cosine_powers)
    with pytest.raises(ValueError):
        lobes.lobe_exponent(10.0, "cook")
    with pytest.raises(ValueError):
        lobes.specular_powers(3, "linear")
    with pytest.raises(ValueError):
        lobes.specular_powers(0)
    assert LOBES == (*lobes.LOBE_EXPONENT_SCALE, "ggx")  # ggx has no exponent (lobes.ggx_cosine_powers)


def test_blinn_exponent_matches_the_half_vector_lobe_to_second_order():
    # (n.h)^a with the angle of h half that of L, against (R.L)^(a/4): the log ratio is O(theta^4)
    a = 500.0
    for theta in (0.01, 0.02, 0.04):
        half = math.cos(theta / 2) ** a
        refl = math.cos(theta) ** (a / 4)
        assert abs(math.log(half / refl)) < a * theta**4  # a theta^4 / 64 in fact


@pytest.mark.parametrize("e", [0.25, 1.0, 7.3, 64.0, 2048.0])
def test_normalized_lobe_integrates_to_one(e):
    # 1D quadrature in x = cos(theta): 2 pi * int_0^1 w dx
    x = np.linspace(0, 1, 2_000_001)
    y = lobes.lobe_weight(x, e)
    integral = 2 * np.pi * np.sum((y[1:] + y[:-1]) * 0.5 * np.diff(x))
    assert integral == pytest.approx(1.0, rel=LOBE_INTEGRAL)
    assert lobes.lobe_integral(e) * lobes.lobe_normalization(e) == pytest.approx(1.0, rel=1e-15)


def test_normalized_lobe_integrates_to_one_on_a_cube():
    # the same on the sphere, with exact texel solid angles, around an arbitrary direction
    n, e = 192, 12.0
    d = cubemap.texel_directions(n)
    omega = cubemap.texel_solid_angles(n)
    r = np.array([0.3, -0.5, 0.81])
    r /= np.linalg.norm(r)
    total = np.sum(lobes.lobe_weight(d @ r, e) * omega[None])
    assert total == pytest.approx(1.0, rel=1e-3)


def test_cutoff_cosine():
    c = lobes.lobe_cutoff_cosine(np.array([1.0, 100.0, 2048.0]), 1e-6)
    np.testing.assert_allclose(c ** np.array([1.0, 100.0, 2048.0]), 1e-6, rtol=1e-9)
