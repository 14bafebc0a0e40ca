"""Seconds of free motion and of contact per bin of bend: can the bend alone say "contact"?

Against a fixed obstacle the large bends on its side are almost always in
contact, so a per-sample model can learn "a large bend means contact" and
raise false alarms in free motion there. This table shows, per 5 degree bin
of bend, how much of each the data holds, offline per group kind (the
placements, the stylus sessions, the free sweeps) and unseen per material.

The bend is the one a lab records too: the commanded bend from the motor
state, ``(u_left - u_right) / (2 r)`` with ``r`` the cables' lever arm (the
antagonistic strokes of ``rig.mechanics.Rod.strokes_m``). It is the motors'
bend, not the CM's: in contact the CM bends less than commanded. Contact or
free is the vision label (``label``) of each aligned sample.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from contactguard.errors import DatasetError

BEND_SOURCE = "motor state: (position_left_m - position_right_m) / (2 * lever_arm_m)"
OFFLINE_GROUPS = ("placements", "probe", "free")
_HEADINGS = {"placements": "placements", "probe": "stylus (probe)", "free": "free sweeps"}
_MOTOR_NEEDED = ("session_id", "t_ns", "position_left_m", "position_right_m")
_TABLE_NEEDED = ("session_id", "role", "placement_id", "material", "t_ns", "label")


def group_kind(role: str, placement_id: str, material: str) -> str:
    """The coverage group of a session: offline ``probe``/``free``/``placements``
    by its placement id, unseen by its material."""
    if role != "offline":
        return str(material)
    for kind in ("probe", "free"):
        if str(placement_id).startswith(kind):
            return kind
    return "placements"


def lever_arms_m(sessions: pd.DataFrame, default_m: float) -> dict[str, float]:
    """Each session's cable lever arm (m): from its metadata
    (``extra.cables.lever_arm_mm``) where recorded, else ``default_m``."""
    out: dict[str, float] = {}
    for sid, text in zip(sessions["session_id"], sessions.get("meta_json", pd.Series([None] * len(sessions))), strict=True):
        meta = json.loads(text) if isinstance(text, str) and text else {}
        mm = ((meta.get("extra") or {}).get("cables") or {}).get("lever_arm_mm")
        out[str(sid)] = float(mm) * 1e-3 if mm is not None else float(default_m)
    return out


def bend_coverage(
    table: pd.DataFrame,
    motors: pd.DataFrame,
    lever_arm_m: Mapping[str, float] | float,
    bin_deg: float = 5.0,
    tolerance_ns: int = 20_000_000,
) -> pd.DataFrame:
    """Free and contact seconds per ``bin_deg`` bin of motor bend and group.

    ``table``: aligned samples (session_id, role, placement_id, material,
    t_ns, label); ``motors``: motor state (session_id, t_ns, position_left_m,
    position_right_m); each sample takes the nearest motor reading within
    ``tolerance_ns`` and counts its session's sample period (the median
    spacing). Returns one row per (role, group, bin) with any time:
    role, group, bin_lo_deg, bin_hi_deg, free_s, contact_s. Samples without
    a motor reading are left out (``attrs["samples_without_motor_state"]``).
    """
    for df, needed, name in ((table, _TABLE_NEEDED, "aligned table"), (motors, _MOTOR_NEEDED, "motors.parquet")):
        missing = [c for c in needed if c not in df.columns]
        if missing:
            raise DatasetError(f"{name}: lacks column(s) {', '.join(missing)}; re-run the stage that writes it")
    if isinstance(lever_arm_m, Mapping):
        arms = motors["session_id"].astype(str).map({str(k): v for k, v in lever_arm_m.items()})
        unknown = sorted(set(motors["session_id"].astype(str)[arms.isna()]))
        if unknown:
            raise DatasetError(f"motors.parquet: no cable lever arm for session(s) {', '.join(unknown)}; give one per session (its meta extra.cables.lever_arm_mm)")
    else:
        arms = float(lever_arm_m)
    bends = pd.DataFrame(
        {
            "session_id": motors["session_id"].astype(str),
            "t_ns": motors["t_ns"].astype(np.int64),
            "bend_deg": np.rad2deg((motors["position_left_m"] - motors["position_right_m"]) / (2 * arms)),
        }
    ).dropna().sort_values("t_ns", kind="stable")
    samples = table.loc[:, list(_TABLE_NEEDED)].copy()
    samples["session_id"] = samples["session_id"].astype(str)
    samples["t_ns"] = samples["t_ns"].astype(np.int64)
    ordered = samples.sort_values(["session_id", "t_ns"], kind="stable")
    period_ns = ordered.groupby("session_id")["t_ns"].diff().groupby(ordered["session_id"]).median()
    samples["dt_s"] = samples["session_id"].map(period_ns).fillna(0.0) * 1e-9
    joined = pd.merge_asof(
        samples.sort_values("t_ns", kind="stable"), bends, on="t_ns", by="session_id",
        direction="nearest", tolerance=tolerance_ns,
    )
    without = int(joined["bend_deg"].isna().sum())
    joined = joined.dropna(subset=["bend_deg"])
    joined["group"] = [group_kind(r, p, m) for r, p, m in zip(joined["role"], joined["placement_id"], joined["material"], strict=True)]
    joined["bin_lo_deg"] = np.floor(joined["bend_deg"] / bin_deg) * bin_deg
    joined["contact_s"] = joined["dt_s"] * (joined["label"] > 0)
    joined["free_s"] = joined["dt_s"] * (joined["label"] <= 0)
    out = joined.groupby(["role", "group", "bin_lo_deg"], as_index=False)[["free_s", "contact_s"]].sum()
    out.insert(3, "bin_hi_deg", out["bin_lo_deg"] + bin_deg)
    out = out.sort_values(["role", "group", "bin_lo_deg"], ignore_index=True)
    out.attrs["samples_without_motor_state"] = without
    out.attrs["bin_deg"] = bin_deg
    return out


def _wide(cov: pd.DataFrame, role: str, groups: list[str]) -> pd.DataFrame:
    part = cov[cov["role"] == role]
    wide = part.pivot_table(index="bin_lo_deg", columns="group", values=["free_s", "contact_s"], aggfunc="sum", fill_value=0.0)
    wide = wide.reindex(columns=pd.MultiIndex.from_product([["free_s", "contact_s"], groups]), fill_value=0.0)
    return wide.sort_index()


def contact_only_bins(cov: pd.DataFrame, role: str, groups: tuple[str, ...] | None = None) -> list[float]:
    """Lower edges of the bins in which sessions of ``role`` (only ``groups``,
    when given) hold contact but no free motion at all."""
    part = cov[(cov["role"] == role) & (cov["group"].isin(groups) if groups else True)]
    per_bin = part.groupby("bin_lo_deg")[["free_s", "contact_s"]].sum()
    return [float(b) for b in per_bin.index[(per_bin["contact_s"] > 0) & (per_bin["free_s"] <= 0)]]


def coverage_document(cov: pd.DataFrame) -> dict[str, Any]:
    """reports/coverage.json: the rows, and per role the bins where contact comes without free motion."""
    offline_groups = [g for g in OFFLINE_GROUPS if g in set(cov.loc[cov["role"] == "offline", "group"])]
    totals = cov.groupby(["role", "group"])[["free_s", "contact_s"]].sum()
    return {
        "bend_source": BEND_SOURCE,
        "bin_deg": float(cov.attrs.get("bin_deg", 5.0)),
        "label": "vision label column `label` of data/processed/*.parquet",
        "samples_without_motor_state": int(cov.attrs.get("samples_without_motor_state", 0)),
        "totals_s": {f"{r}/{g}": {"free_s": float(v.free_s), "contact_s": float(v.contact_s)} for (r, g), v in totals.iterrows()},
        "contact_only_bins_deg": {
            "offline": contact_only_bins(cov, "offline"),
            "offline_without_free": contact_only_bins(cov, "offline", tuple(g for g in offline_groups if g != "free")),
            "unseen": contact_only_bins(cov, "unseen"),
        },
        "rows": cov.to_dict(orient="records"),
    }


def _fmt(x: float) -> str:
    return "" if x == 0 else f"{x:.1f}"


def _share(free: float, contact: float) -> str:
    return "" if free + contact == 0 else f"{free / (free + contact):.2f}"


def coverage_markdown(cov: pd.DataFrame) -> str:
    """reports/coverage.md: free | contact seconds per bin, offline per group kind and unseen per material."""
    doc = coverage_document(cov)
    bin_deg = doc["bin_deg"]
    lines = [
        "# Free motion and contact per bend",
        "",
        f"Seconds of free motion and of contact (vision label) per {bin_deg:g} degree bin of bend;",
        f"bend from the {BEND_SOURCE}. The motors' bend, not the CM's: in contact the CM bends less.",
        "A bin with contact and no free motion is one where the bend alone says \"contact\".",
        "",
    ]
    offline_groups = [g for g in OFFLINE_GROUPS if g in set(cov.loc[cov["role"] == "offline", "group"])]
    if offline_groups:
        w = _wide(cov, "offline", offline_groups)
        head = ["bend (deg)"] + [f"{_HEADINGS[g]} free / contact" for g in offline_groups] + ["all free / contact", "free share"]
        if "free" in offline_groups:
            head.append("free share without free sweeps")
        lines += ["## Offline", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for lo, row in w.iterrows():
            free = {g: float(row[("free_s", g)]) for g in offline_groups}
            contact = {g: float(row[("contact_s", g)]) for g in offline_groups}
            cells = [f"{lo:g} to {lo + bin_deg:g}"] + [f"{_fmt(free[g])} / {_fmt(contact[g])}" for g in offline_groups]
            cells += [f"{_fmt(sum(free.values()))} / {_fmt(sum(contact.values()))}", _share(sum(free.values()), sum(contact.values()))]
            if "free" in offline_groups:
                cells.append(_share(sum(free.values()) - free["free"], sum(contact.values()) - contact["free"]))
            lines.append("| " + " | ".join(cells) + " |")
        only = doc["contact_only_bins_deg"]
        lines += ["", f"Offline bins with contact and no free motion: {only['offline'] or 'none'}"]
        if "free" in offline_groups:
            lines.append(f"without the free sweeps: {only['offline_without_free'] or 'none'}")
        lines.append("")
    unseen_groups = sorted(set(cov.loc[cov["role"] == "unseen", "group"]))
    if unseen_groups:
        w = _wide(cov, "unseen", unseen_groups)
        head = ["bend (deg)"] + [f"{g} free / contact" for g in unseen_groups]
        lines += ["## Unseen", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for lo, row in w.iterrows():
            cells = [f"{lo:g} to {lo + bin_deg:g}"]
            cells += [f"{_fmt(float(row[('free_s', g)]))} / {_fmt(float(row[('contact_s', g)]))}" for g in unseen_groups]
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", f"Unseen bins with contact and no free motion: {doc['contact_only_bins_deg']['unseen'] or 'none'}", ""]
    return "\n".join(lines)
