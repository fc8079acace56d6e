"""The quaternion convention module against Pinocchio's own quaternion and configuration."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from seasnake.robot import quaternion as Q

unit4 = arrays(float, 4, elements=st.floats(-1, 1)).filter(lambda v: np.linalg.norm(v) > 0.1).map(lambda v: v / np.linalg.norm(v))


@settings(max_examples=60, deadline=None)
@given(unit4)
def test_matrix_from_wxyz_is_pinocchios_rotation(q_wxyz):
    w, x, y, z = q_wxyz
    np.testing.assert_allclose(Q.matrix_from_wxyz(q_wxyz), pin.Quaternion(w, x, y, z).toRotationMatrix(), atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(unit4)
def test_configuration_order_matches_pinocchio_se3(q_wxyz):
    """q[3:7] built with xyzw_from_wxyz is the rotation Pinocchio reads from a configuration."""
    q = np.concatenate([[1.0, -2.0, 3.0], Q.xyzw_from_wxyz(q_wxyz)])
    np.testing.assert_allclose(pin.XYZQUATToSE3(q).rotation, Q.matrix_from_wxyz(q_wxyz), atol=1e-14)
    np.testing.assert_array_equal(Q.head_wxyz(q), q_wxyz)


@settings(max_examples=60, deadline=None)
@given(unit4)
def test_matrix_round_trip_gives_the_canonical_quaternion(q_wxyz):
    back = Q.wxyz_from_matrix(Q.matrix_from_wxyz(q_wxyz))
    assert back[0] >= 0
    # same rotation: q or -q; w >= 0 picks one (both when w == 0)
    assert min(np.abs(back - q_wxyz).max(), np.abs(back + q_wxyz).max()) < 1e-12
    if q_wxyz[0] > 1e-9:
        np.testing.assert_allclose(back, q_wxyz, atol=1e-12)


def test_reorders_are_inverse_and_batch():
    q = np.random.default_rng(0).normal(size=(5, 7, 4))
    np.testing.assert_array_equal(Q.xyzw_from_wxyz(Q.wxyz_from_xyzw(q)), q)
    assert Q.wxyz_from_xyzw(np.array([1.0, 2.0, 3.0, 4.0])).tolist() == [4.0, 1.0, 2.0, 3.0]
    R = Q.matrix_from_wxyz(q / np.linalg.norm(q, axis=-1, keepdims=True))
    assert R.shape == (5, 7, 3, 3)
    assert Q.wxyz_from_matrix(R).shape == (5, 7, 4)


@pytest.mark.parametrize("rpy_deg", [(0, 0, 0), (0, 10, 0), (0, 0, 180), (5, -30, -135)])
def test_rpy_is_fossens_zyx(rpy_deg):
    r, p, y = np.radians(rpy_deg)
    Rz = pin.utils.rotate("z", y)
    Ry = pin.utils.rotate("y", p)
    Rx = pin.utils.rotate("x", r)
    np.testing.assert_allclose(Q.matrix_from_wxyz(Q.wxyz_from_rpy(r, p, y)), Rz @ Ry @ Rx, atol=1e-14)
    # positive pitch raises the nose: body x gets a negative down component
    if p > 0:
        assert Q.matrix_from_wxyz(Q.wxyz_from_rpy(r, p, y))[2, 0] < 0
