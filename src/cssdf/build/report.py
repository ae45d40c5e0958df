"""The build's report card: ``report.md`` (for people) and ``report.json`` (the same numbers, for
programs), both from ``build.json``."""

from __future__ import annotations

from pathlib import Path

from .._io import atomic_write_json, atomic_write_text
from .._tables import table_lines
from .config import BuildConfig

TARGETS = {"mae": 0.02, "grad_similarity": 0.95}  # the UR5 targets, shown beside every build's numbers
USEFUL_MAE = 0.1  # rad: above this on the within-limits test set the field is loadable but not useful


def _table(rows: list[list], head: list[str]) -> list[str]:
    return table_lines(head, rows, str)


def verdict(doc: dict) -> list[str]:
    """What the budget bought: warnings a user must read before trusting the field."""
    out = []
    st = doc["stages"]
    plan = st.get("data", {}).get("outputs", {}).get("plan", {})
    if plan.get("minimal"):
        out.append("the budget was too small for the data it needs: folders were raised to their minimum sizes")
    m = st.get("ship", {}).get("outputs", {}).get("metrics", {}).get("test_limits", {}).get("field", {})
    if m and m.get("mae", 0) > USEFUL_MAE:
        out.append(
            f"field MAE {m['mae']:.3f} rad within the limits exceeds {USEFUL_MAE}: "
            "this field is loadable but not useful; "
            "rerun with a larger --budget-hours (the build resumes and trains on)"
        )
    epochs = sum(p.get("epochs", 0) for p in st.get("train", {}).get("outputs", {}).get("phases", {}).values())
    if epochs and epochs < 5:
        out.append(f"only {epochs} training epochs fit in the budget")
    return out


def _spheres_section(sph: dict) -> list[str]:
    lines = ["## Robot", "", "```", sph.get("summary", ""), "```", ""] + [f"- {n}" for n in sph.get("notes", [])] + [""]
    fit = sph.get("fit", {})
    if "links" in fit:
        lines += [
            "## Sphere fit",
            "",
            f"{fit['spheres']} spheres, max protrusion {fit['max_protrusion_mm']:.3f} mm (fresh surface samples of the "
            f"collision hulls), {fit['seconds']:.0f} s.",
            "",
        ]
        lines += _table(
            [
                [
                    r["link"],
                    r["spheres"],
                    f"{r['protrusion_mm']:.3f}",
                    f"{r['coverage']:.5f}",
                    f"{100 * r['volume_excess']:.0f} %",
                ]
                for r in fit["links"]
            ],
            ["link", "spheres", "protrusion mm", "coverage", "volume excess"],
        ) + [""]
    elif fit:
        lines += ["## Sphere fit", "", f"Given: `{fit.get('given')}`.", ""]
    c = sph.get("check")
    if c:
        lines += [
            f"Self-collision, spheres vs exact meshes on {c['configurations']} uniform configurations "
            "inside the limits: mesh "
            f"colliding {c['mesh_colliding']}, sphere colliding {c['sphere_colliding']}, "
            f"missed by the spheres {c['missed']} (must "
            f"be 0), false-alarm rate {100 * c['false_alarm_rate']:.2f} % of mesh-free configurations.",
            "",
        ]
    return lines


def _data_section(data: dict) -> list[str]:
    plan = data.get("plan", {})
    if not plan:
        return []
    rows = [
        [
            k,
            v["samples"],
            v["box"],
            v["strategy"],
            f"{100 * v['bsr']:.1f} %",
            f"{100 * v['class_ratio']:.1f} %",
            f"{v['seconds']:.0f}",
        ]
        for k, v in data.get("folders", {}).items()
    ]
    return (
        [
            "## Data",
            "",
            f"Labelling rate: {plan['pilot_rate_samples_per_s']:.0f} samples/s on a 1 000-sample pilot (sizes the "
            f"held-out folders), {plan.get('rate_samples_per_s', 0):.0f} samples/s on the validation folder "
            "(sizes the training folders). "
            "Exact labels, complete strategy (balanced for the `_balanced` test folders), "
            "one configuration per point; held-out "
            "folders relabelled at their stored float32 inputs.",
            "",
        ]
        + _table(rows, ["folder", "samples", "box", "strategy", "BSR", "colliding", "seconds"])
        + [""]
    )


def _train_section(cfg: BuildConfig, train: dict) -> list[str]:
    phases = train.get("phases", {})
    if not phases:
        return []
    rows = [
        [
            k,
            v["lr"],
            f"{v['budget_s'] / 60:.1f}",
            v.get("epochs", "-"),
            v.get("stopped", "-"),
            f"{v['val_mae']:.4f}" if "val_mae" in v else "-",
            f"{v.get('samples_per_s', 0):.0f}",
        ]
        for k, v in phases.items()
    ]
    return (
        [
            "## Training",
            "",
            f"Width/depth {cfg.width}/{cfg.depth}, SiLU, no batch norm or dropout, batch {cfg.batch_size}; "
            "phases warm-start "
            "from the previous phase's best weights; validation on the separate `val` folder. "
            f"Best: phase {train.get('best_phase')}. "
            "Curve: `curve.png`.",
            "",
        ]
        + _table(rows, ["phase", "lr", "budget min", "epochs", "stopped by", "validation MAE (network)", "samples/s"])
        + [""]
    )


def _ship_section(ship: dict) -> list[str]:
    if not ship.get("metrics"):
        return []
    rows = [
        [
            name,
            kind,
            m[kind]["samples"],
            f"{m[kind]['mae']:.4f}",
            f"{m[kind]['grad_similarity']:.4f}",
            f"{100 * m[kind]['fpr']:.2f} %",
            f"{100 * m[kind]['fnr']:.2f} %",
        ]
        for name, m in ship["metrics"].items()
        for kind in ("network", "field", "field_within_limits")
    ]
    s, lat = ship["signs"], ship.get("latency")
    lines = [
        "## Held-out metrics",
        "",
        f"Targets shown for reference: field MAE <= {TARGETS['mae']} rad and gradient similarity >= "
        f"{TARGETS['grad_similarity']} within the limits; boundary FNR 0 outside the certified shell (balanced sets).",
        "",
    ]
    lines += _table(
        rows, ["test folder", "answer", "samples", "MAE rad", "gradient similarity", "boundary FPR", "boundary FNR"]
    ) + [""]
    lines += [
        f"Certified-sign check ({s['samples']} configurations half inside the limits, "
        "half up to 0.3 rad beyond, each with a point "
        f"within 3 cm of a sphere surface): {s['decided']} decided outside the shell, "
        f"{s['colliding']} colliding; field calls "
        f"free while colliding: **{s['missed']}** (must be 0); false alarms {s['false_alarms']}.",
        "",
    ]
    if lat:
        lines += [
            f"Latency, distance + gradient, one free configuration near a {lat['points']}-point plate "
            "(build/checks.py): median "
            f"{lat['median_ms']:.2f} ms, p90 {lat['p90_ms']:.2f} ms over {lat['configurations']} configurations; "
            "culling off "
            f"{lat['eager_median_ms']:.2f} ms in the same run.",
            "",
        ]
    return lines + ship.get("estimates", {}).get("table", [])


def write_report(out: Path, cfg: BuildConfig, doc: dict, command: str) -> Path:
    st = doc["stages"]
    sph, data, train, ship = (st.get(k, {}).get("outputs", {}) for k in ("spheres", "data", "train", "ship"))
    warn = verdict(doc)
    lines = [
        f"# Build report: `{cfg.robot_name}`",
        "",
        f"Command: `{command}`",
        "",
        f"Budget {cfg.budget_hours} h; spent {sum(s['seconds'] for s in st.values()) / 60:.1f} min "
        "over every run of this folder. "
        f"Load it with `cssdf.load_field('{out}')`.",
        "",
    ] + ([f"**Warning:** {w}." for w in warn] + [""] if warn else [])
    lines += _spheres_section(sph) + _data_section(data) + _train_section(cfg, train) + _ship_section(ship)
    lines += (
        ["## Wall time per stage", ""]
        + _table([[k, v["status"], f"{v['seconds'] / 60:.1f}"] for k, v in st.items()], ["stage", "status", "minutes"])
        + [""]
    )
    lines += [
        "## Commands that redo each stage alone",
        "",
        f"The whole build: `{command}` (resumes). A stage and those after it: add `--redo STAGE`.",
        "",
    ]
    for k, v in st.items():
        lines += [f"- {k}:"] + [f"  - `{c}`" for c in v.get("commands", [])]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    atomic_write_json(
        out / "report.json", {"command": command, "config": cfg.to_dict(), "warnings": warn, "stages": st}
    )
    return out / "report.md"


__all__ = ["write_report", "verdict"]
