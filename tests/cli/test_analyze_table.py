"""The human tables of `flap-ros analyze` and `compare`: columns never run together, a DoF that never moved and a
missing value print `-` (never a 0 or a 1e-15), times print in fixed notation."""
from __future__ import annotations

import re

from flap_ros.cli.analyze import dof_table, table


def _m(**kw):
    base = {"unit": "m", "deviated": True, "value_before": 0.0, "peak": 0.0, "t_peak": 0.0, "t_peak_strokes": 0.0,
            "t_restore_s": 0.0, "t_restore_strokes": 0.0, "restored": True, "overshoot": 0.0,
            "overshoot_abs": 0.0, "time_constant_s": None, "time_constant_strokes": None}
    return dict(base, **kw)


def test_columns_keep_their_width_and_unmeasured_values_print_a_dash():
    dofs = {
        # an overshoot next to a 34843-stroke time constant (they merged into "0.02843034843.09")
        "x": _m(peak=0.0123456, overshoot=0.00028430, time_constant_strokes=34843.09, t_restore_s=None,
                t_restore_strokes=None, restored=False, t_peak_strokes=3442.0),
        # never moved: below the resolution
        "roll": _m(unit="rad", deviated=False, peak=6.74e-14 / 57.3, value_before=-1e-5),
        # a bag cut before the perturbation: everything None
        "z": _m(deviated=None, value_before=None, peak=None, t_peak_strokes=None, t_restore_s=None,
                t_restore_strokes=None, restored=False, overshoot=None),
    }
    lines = dof_table(dofs)
    header, units, *rows = lines
    x, roll, z = rows
    cells = re.split(r"\s{2,}", x.strip())
    assert cells == ["x", "+0.00 mm", "+12.3 mm", "3442.0", "not restored", "-", "0.0", "34843.1"], cells
    assert re.split(r"\s{2,}", roll.strip()) == ["roll", "-0.00 deg", "-", "-", "-", "-", "-", "-"]
    assert re.split(r"\s{2,}", z.strip()) == ["z", "-", "-", "-", "-", "-", "-", "-"]
    assert "e+" not in "\n".join(lines) and "e-1" not in "\n".join(lines)
    # right-aligned columns of fixed width: every line (header, units, rows) ends at the same position
    assert len({len(line) for line in lines}) == 1


def test_table_separates_cells_even_when_they_fill_their_column():
    out = table([["a", "b"]], [["xxxxxxxx", "yyyyyyyy"], ["x", "y"]])
    assert out[1] == "xxxxxxxx  yyyyyyyy" and out[2].endswith("  " + " " * 7 + "y")
