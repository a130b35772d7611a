"""Value checks of the quaternion / yaw conversions against scipy."""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from dynfly.geometry import quat_to_yaw, wrap_angle, yaw_to_quat


def test_quat_to_yaw_matches_scipy_zyx_yaw() -> None:
    """Guards quat_to_yaw using the wrong component order or a non-ZYX yaw formula."""
    rng = np.random.default_rng(0)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    expected = Rotation.from_quat(q).as_euler("ZYX")[:, 0]
    diff = wrap_angle(quat_to_yaw(q) - expected)
    assert np.max(np.abs(diff)) < 1e-9


def test_yaw_to_quat_torch_equals_numpy() -> None:
    """Guards the torch branch of yaw_to_quat diverging from the numpy branch."""
    yaw = np.linspace(-3.0, 3.0, 7)
    from_numpy = yaw_to_quat(yaw)
    from_torch = yaw_to_quat(torch.tensor(yaw, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(from_torch, from_numpy, atol=1e-12)
    np.testing.assert_allclose(quat_to_yaw(from_numpy), yaw, atol=1e-12)
