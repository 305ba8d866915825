"""The WABBIT/FLUSI CFD case: reading, the mapping of its conventions to ours, and bad files."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from flap_ros.fit.cfd_wabbit import CfdDataError, load_case, read_table, wabbit_R_BW
from flap_ros.core import frames as F


@pytest.fixture(scope="module")
def case():
    from tests.conftest import CFD_CASE, require_shared

    return load_case(require_shared(CFD_CASE))


def _vee(S):
    return np.stack([S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]], -1) / 2


@pytest.mark.parametrize("side", F.SIDES)
def test_mapped_angles_reproduce_the_data_frames(case, side):
    w = case.wings[side]
    ours = F.R_BS(case.body_pitch, case.stroke_plane) @ F.R_SW(side, *w.angles)
    assert np.abs(ours - w.R_BW).max() < 1e-12
    assert np.allclose(np.degrees(case.body_pitch), 24.5, atol=1e-6)       # nose up
    assert np.allclose(np.degrees(case.stroke_plane), 28.0, atol=1e-6)     # normal tilted forward
    # the downstroke (first half of each beat) sweeps the wing toward the head in our convention
    m = (case.t > 1.05) & (case.t < 1.45)
    assert np.all(np.diff(w.angles[0][m]) > 0)


@pytest.mark.parametrize("side", F.SIDES)
def test_file_angular_velocity_matches_our_frames(case, side):
    """rot_rel in kinematics.t equals the angular velocity of our R_SW(angles), by finite differences."""
    w = case.wings[side]
    R = F.R_SW(side, *w.angles)
    Rd = np.gradient(R, case.t, axis=0)
    w_fd = _vee(np.einsum("nji,njk->nik", R, Rd))
    inner = slice(5, -5)
    err = np.abs(w_fd[inner] - w.omega_W[inner]).max()
    assert err < 2e-3 * np.abs(w.omega_W).max()


def test_check_values_of_the_case(case):
    """SOURCE.md's check values (mean over wingbeat 2, trapezoid rule)."""
    m = case.wingbeat_mask(2)
    mean = lambda x: np.trapezoid(x[m], case.t[m], axis=0)  # noqa: E731
    assert np.allclose(mean(case.wings[F.RIGHT].force_G), [-0.288, 0.562, 0.829], atol=2e-3)
    assert np.allclose(mean(case.wings[F.LEFT].force_G), [-0.291, -0.565, 0.828], atol=2e-3)
    assert np.allclose(mean(case.body_force_G), [0.371, 0.009, 0.337], atol=2e-3)
    assert np.isclose(mean(case.aero_power), 8.92, atol=0.01)
    assert np.allclose(case.flight_velocity_G, [-1.246, 0, 0], atol=1e-3)


def _copy_case(src, dst):
    shutil.copytree(src, dst)
    return dst


def test_malformed_files_name_file_and_line(tmp_path):
    from tests.conftest import CFD_CASE, require_shared

    src = require_shared(CFD_CASE)
    d = _copy_case(src, tmp_path / "case")
    lines = (d / "forces_rightwing.t").read_text().splitlines()
    lines[10] = lines[10].replace(lines[10].split()[2], "NaN", 1)
    (d / "forces_rightwing.t").write_text("\n".join(lines) + "\n")
    with pytest.raises(CfdDataError, match=r"forces_rightwing.t:11: non-finite"):
        load_case(d)
    lines[10] = " ".join(lines[10].split()[:2])
    (d / "forces_rightwing.t").write_text("\n".join(lines) + "\n")
    with pytest.raises(CfdDataError, match=r"forces_rightwing.t:11: expected at least 4 columns, got 2"):
        load_case(d)
    (d / "forces_rightwing.t").unlink()
    with pytest.raises(CfdDataError, match="forces_rightwing.t: file not found"):
        load_case(d)


def test_read_table_rejects_text(tmp_path):
    p = tmp_path / "x.t"
    p.write_text("% header\n0 1 2\n0.1 1 abc\n")
    with pytest.raises(CfdDataError, match=r"x.t:3: not a number"):
        read_table(p, 3)


def test_data_conventions_right_wing_uses_mirrored_matrices():
    """The right wing's data matrix is the left one's mirror image (a property of the conventions)."""
    M = np.diag([1.0, -1.0, 1.0])
    L = wabbit_R_BW(F.LEFT, -0.6, 0.4, 1.0, -0.2)
    R = wabbit_R_BW(F.RIGHT, -0.6, 0.4, 1.0, -0.2)
    assert np.allclose(R, M @ L @ np.diag([1.0, 1.0, -1.0]))
