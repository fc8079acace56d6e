"""sim.inspection helpers (the wall-following loop itself runs in tests/mission/test_examples.py)."""

import numpy as np


def test_along_wall_rotation_written_out_equals_the_cross_products():
    """The closed form in ``sim.inspection.along_wall_rotation`` is bit-identical to the
    np.cross construction it replaced (x = down x (-axis), y = down x x), and a rotation."""
    from seasnake.sim.inspection import along_wall_rotation

    down = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(2)
    for k in range(500):
        a = rng.normal(size=3)
        if k % 5 == 0:
            a[2] = 0.0
        x = np.cross(down, -a)
        x /= np.linalg.norm(x)
        ref = np.column_stack([x, np.cross(down, x), down])
        R = along_wall_rotation(a)
        assert np.array_equal(R, ref) and np.array_equal(np.signbit(R), np.signbit(ref))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    # a wall to the east (axis +e): the link runs north
    np.testing.assert_allclose(along_wall_rotation(np.array([0.0, 1.0, 0.0]))[:, 0], [1.0, 0.0, 0.0])
