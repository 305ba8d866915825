"""Two recorded runs side by side: the metrics of both analysis reports and their differences (B - A)."""
from __future__ import annotations

_COMPARED = ("peak", "t_peak", "t_restore_s", "t_restore_strokes", "overshoot", "time_constant_s",
             "time_constant_strokes", "value_before")


def compare_reports(a: dict, b: dict) -> dict:
    """Side-by-side metrics of two analysis reports: ``{dofs: {dof: {key: {a, b, diff}}}, power, ...}``
    (``diff`` = b - a; None where either side is missing)."""

    def triple(x, y):
        d = (y - x) if isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool) else None
        return {"a": x, "b": y, "diff": d}

    out = {"dofs": {}}
    for dof in ("x", "y", "z", "roll", "pitch", "yaw"):
        ma, mb = a.get("dofs", {}).get(dof), b.get("dofs", {}).get(dof)
        if ma is None and mb is None:
            continue
        out["dofs"][dof] = {k: triple((ma or {}).get(k), (mb or {}).get(k)) for k in _COMPARED}
        out["dofs"][dof]["unit"] = (ma or mb)["unit"]
        out["dofs"][dof]["restored"] = {"a": (ma or {}).get("restored"), "b": (mb or {}).get("restored")}
        out["dofs"][dof]["deviated"] = {"a": (ma or {}).get("deviated"), "b": (mb or {}).get("deviated")}
    out["power"] = {"mean_w": triple(a.get("power", {}).get("mean_w"), b.get("power", {}).get("mean_w"))}
    out["saturation_fraction"] = triple(a.get("saturation_fraction"), b.get("saturation_fraction"))
    out["timeouts"] = triple(len(a["timeouts"]) if "timeouts" in a else None,
                             len(b["timeouts"]) if "timeouts" in b else None)
    out["rejected"] = triple(len(a["rejected"]) if "rejected" in a else None,
                             len(b["rejected"]) if "rejected" in b else None)
    out["stroke_period_s"] = triple(a.get("stroke_period_s"), b.get("stroke_period_s"))
    out["strokes"] = triple(a.get("strokes", {}).get("count"), b.get("strokes", {}).get("count"))
    return out
