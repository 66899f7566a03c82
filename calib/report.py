"""The commissioning report: pictures drawn with matplotlib and one self-contained page to file.

``calib intrinsics --report DIR`` writes its pictures, ``views.csv`` and
``intrinsics.json`` (the command's report) into DIR; ``calib check-pitch --report DIR``
adds ``pitch.png`` and ``pitch.json``. Each time, ``DIR/index.html`` is written anew from
every part DIR holds: numbers, verdicts and the pictures embedded (base64), nothing
fetched from anywhere. ``calib check-telephoto --plot`` draws its error map here too.
"""

from __future__ import annotations

import base64
import csv
import html
import json
from pathlib import Path

import numpy as np

from calib.config.atomic import atomic_write_text
from calib.config.schema import Covariance
from calib.covariance import projection_sigma_px
from calib.errors import InputError
from calib.intrinsics import CalibrationResult

__all__ = ["write_intrinsics_report", "write_pitch_report", "render_index", "telephoto_picture", "PICTURES"]

#: the pictures of each part, in the page's order, with their captions
PICTURES = {
    "intrinsics": (("residuals.png", "Residual vectors of every corner used (observed minus projected), magnified"),
                   ("residual_distribution.png", "Residuals per view, and all of them against the normal "
                                                 "distribution of the fit's own sigma"),
                   ("coverage.png", "Where the corners fell: each view's corners and the corners per cell"),
                   ("uncertainty.png", "Projection uncertainty across the image: one sigma of where a fixed ray "
                                       "lands, from the intrinsics' covariance")),
    "pitch": (("pitch.png", "Pitch and roll of each plumb (or level) view, and the joint result with its "
                            "2-sigma band"),),
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _pyplot().close(fig)
    return path


def _image_axes(ax, size):
    w, h = size
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")


def _residual_pictures(result: CalibrationResult, out: Path) -> list[Path]:
    plt = _pyplot()
    sol = result.solution
    size = sol.camera.image_size_px
    q = np.concatenate(sol.observed_px)
    e = np.concatenate(sol.residuals)
    mag = np.linalg.norm(e, axis=1)
    gain = 0.05 * max(size) / max(float(np.percentile(mag, 95)), 1e-6)  # the 95th percentile: 5 % of the image
    fig, ax = plt.subplots(figsize=(12.8, 7.6))
    arrows = ax.quiver(q[:, 0], q[:, 1], e[:, 0] * gain, e[:, 1] * gain, mag, angles="xy", scale_units="xy", scale=1,
                       cmap="viridis", width=0.0015)
    fig.colorbar(arrows, ax=ax, label="|residual| [px]", shrink=0.8)
    _image_axes(ax, size)
    ax.set_title(f"residuals x {gain:.0f}; RMS {sol.rms_px:.4f} px over {len(q)} corners")
    paths = [_save(fig, out / "residuals.png")]

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.8, 5.2), gridspec_kw={"width_ratios": [2, 1]})
    names = result.views_used
    per_view = [np.linalg.norm(r, axis=1) for r in sol.residuals]
    a1.boxplot(per_view, showfliers=True)
    a1.set_xticks(range(1, len(names) + 1), [Path(n).name.split("#")[-1][-12:] for n in names], rotation=90, fontsize=7)
    a1.set_ylabel("|residual| [px]")
    a1.set_title("per view")
    s = float(np.sqrt(np.mean(e**2)))
    bins = np.linspace(-4 * s, 4 * s, 41)
    a2.hist(e.ravel(), bins=bins, density=True, color="#4c72b0", alpha=0.8, label="x and y residuals")
    x = np.linspace(bins[0], bins[-1], 200)
    a2.plot(x, np.exp(-0.5 * (x / s) ** 2) / (s * np.sqrt(2 * np.pi)), "k-", label=f"normal, sigma {s:.4f} px")
    a2.set_xlabel("residual [px]")
    a2.legend(fontsize=8)
    a2.set_title("all corners")
    paths.append(_save(fig, out / "residual_distribution.png"))
    return paths


def _coverage_picture(result: CalibrationResult, out: Path) -> Path:
    plt = _pyplot()
    size = result.solution.camera.image_size_px
    grid = np.array(result.coverage["corners_per_cell"], float)
    cols, rows = result.coverage["cells"]
    fig, ax = plt.subplots(figsize=(12.8, 7.6))
    ax.imshow(grid, extent=(-0.5, size[0] - 0.5, size[1] - 0.5, -0.5), cmap="Greys", alpha=0.35, aspect="auto")
    cmap = plt.get_cmap("tab20")
    for k, q in enumerate(result.solution.observed_px):
        ax.plot(q[:, 0], q[:, 1], ".", ms=2.5, color=cmap(k % 20))
    for j in range(rows):
        for i in range(cols):
            ax.text((i + 0.5) * size[0] / cols, (j + 0.5) * size[1] / rows, f"{int(grid[j, i])}", ha="center",
                    va="center", fontsize=8, color="#aa0000" if grid[j, i] == 0 else "#333333")
    _image_axes(ax, size)
    c = result.coverage
    ax.set_title(f"{c['covered_fraction']:.0%} of the {cols} x {rows} cells covered; board tilts up to "
                 f"{c['tilt_deg_max']:.0f} deg (median {c['tilt_deg_median']:.0f})")
    return _save(fig, out / "coverage.png")


def _uncertainty_picture(result: CalibrationResult, out: Path) -> Path:
    plt = _pyplot()
    cam = result.solution.camera
    w, h = cam.image_size_px
    u, v = np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 19))
    sigma = projection_sigma_px(cam, result.solution.covariance, np.stack([u.ravel(), v.ravel()], -1)).reshape(u.shape)
    fig, ax = plt.subplots(figsize=(12.8, 7.6))
    filled = ax.contourf(u, v, sigma, levels=12, cmap="magma")
    lines = ax.contour(u, v, sigma, levels=filled.levels[::2], colors="white", linewidths=0.7)
    ax.clabel(lines, fmt="%.2f", fontsize=8)
    fig.colorbar(filled, ax=ax, label="one sigma [px]", shrink=0.8)
    _image_axes(ax, (w, h))
    ax.set_title(f"projection uncertainty of a fixed ray: {sigma.min():.2f}-{sigma.max():.2f} px\n"
                 "(the principal point's in full: a pitch measured with these intrinsics absorbs most of it)")
    return _save(fig, out / "uncertainty.png")


def write_intrinsics_report(result: CalibrationResult, out_dir: Path, report: dict) -> list[Path]:
    """The intrinsics' pictures, ``views.csv``, ``intrinsics.json`` (``report``) and ``index.html``."""
    out = _report_dir(out_dir)
    paths = _residual_pictures(result, out)
    paths.append(_coverage_picture(result, out))
    paths.append(_uncertainty_picture(result, out))
    csv_path = out / "views.csv"
    with open(csv_path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["view", "used", "rms_px", "reason"])
        for name, rms in zip(result.views_used, result.solution.view_rms_px):
            wr.writerow([name, "yes", f"{rms:.4f}", ""])
        for r in result.views_rejected:
            wr.writerow([r["view"], "no", "", r["reason"]])
    paths.append(csv_path)
    paths.append(_write_part(out, "intrinsics", report))
    paths.append(render_index(out))
    return paths


def write_pitch_report(res, out_dir: Path, report: dict) -> list[Path]:
    """``pitch.png``, ``pitch.json`` (``report``) and ``index.html`` anew."""
    plt = _pyplot()
    out = _report_dir(out_dir)
    fig, axes = plt.subplots(1, 2, figsize=(12.8, 4.8))
    used = set(res.views_used)
    for ax, key, value, sd in ((axes[0], "pitch_deg", res.pitch_deg, res.pitch_std_deg),
                               (axes[1], "roll_deg", res.roll_deg, res.roll_std_deg)):
        x = np.arange(len(res.per_view))
        y = np.array([p[key] for p in res.per_view])
        kept = np.array([p["view"] in used for p in res.per_view])
        ax.axhspan(value - 2 * sd, value + 2 * sd, color="#4c72b0", alpha=0.25, label="joint result +- 2 sigma")
        ax.axhline(value, color="#4c72b0")
        ax.plot(x[kept], y[kept], "ko", label="a view alone")
        if (~kept).any():
            ax.plot(x[~kept], y[~kept], "rx", ms=9, label="dropped")
        ax.set_xticks(x, [Path(p["view"]).name[-12:] for p in res.per_view], rotation=90, fontsize=7)
        ax.set_ylabel(key.replace("_deg", " [deg]"))
        ax.set_title(f"{key.replace('_deg', '')} {value:.4f} +- {sd:.4f} deg")
        ax.legend(fontsize=8)
    return [_save(fig, out / "pitch.png"), _write_part(out, "pitch", report), render_index(out)]


def _report_dir(out_dir) -> Path:
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--report {out}: not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _write_part(out: Path, part: str, report: dict) -> Path:
    path = out / f"{part}.json"
    atomic_write_text(path, json.dumps(report, indent=1, default=float))
    return path


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _table(rows: list[tuple[str, str]]) -> str:
    return "<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows) + "</table>"


def _verdict(ok: bool, text: str) -> str:
    return f'<p class="{"ok" if ok else "bad"}">{html.escape(text)}</p>'


def _intrinsics_section(r: dict) -> str:
    c, s = r["camera"], r["std"]
    rows = [(k, f"{c[k]:.3f} +- {s[k]:.3f} px") for k in ("fx", "fy", "cx", "cy")]
    rows += [("distortion", ", ".join(f"{d:.6g} +- {sd:.2g}" for d, sd in zip(c["dist"], s["dist"])) + f" ({r['model']})"),
             ("reprojection RMS", f"{r['rms_px']:.4f} px"), ("views used", str(len(r["views_used"]))),
             ("corners rejected", str(r["corners_rejected"])), ("intrinsics_id", r["intrinsics_id"])]
    cov = r.get("covariance")
    strong = []
    if cov and cov["correlation"]:
        n = len(cov["parameters"])
        iu = np.triu_indices(n, 1)
        strong = [f"{cov['parameters'][i]}-{cov['parameters'][j]} {rho:+.2f}"
                  for i, j, rho in zip(*iu, cov["correlation"]) if abs(rho) >= 0.5]
    rows.append(("strong correlations (|r| >= 0.5)", ", ".join(strong) or "none"))
    rejected = "".join(f"<li>{html.escape(v['view'])}: {html.escape(v['reason'])}</li>" for v in r["views_rejected"])
    advice = "".join(f"<li>{html.escape(a)}</li>" for a in r["advice"])
    sh = r["split_half"]
    half = (f"split halves: fx {sh['fx_px'][0]:.2f} / {sh['fx_px'][1]:.2f}, cy {sh['cy_px'][0]:.2f} / {sh['cy_px'][1]:.2f} px; "
            f"cameras differ {sh['raw_px']['rms']:.3f} px RMS ({sh['after_rotation_px']['rms']:.3f} px once a rotation "
            "is removed)") if sh.get("available") else f"split halves: {sh.get('reason')}"
    return ("<h2>Intrinsics (<code>calib intrinsics</code>)</h2>"
            + _verdict(r["trustworthy"], "Verdict: trustworthy" if r["trustworthy"] else "Verdict: NOT trustworthy")
            + _table(rows) + f"<p>{html.escape(half)}</p>"
            + (f"<h3>Advice</h3><ul>{advice}</ul>" if advice else "")
            + f"<h3>Views rejected</h3><ul>{rejected or '<li>none</li>'}</ul>")


def _pitch_section(r: dict) -> str:
    rows = [("pitch", f"{r['pitch_deg']:.4f} +- {r['pitch_std_deg']:.4f} deg (nominal {r['nominal_pitch_deg']:g} "
                      f"+- {r['pitch_tolerance_deg']:g})"),
            ("roll", f"{r['roll_deg']:.4f} +- {r['roll_std_deg']:.4f} deg"),
            ("horizon row", f"{r['horizon_row_px']:.2f} px"), ("views used", str(len(r["views_used"]))),
            ("with intrinsics", r["intrinsics_id"]), ("written to the train", "yes" if r["written"] else "no")]
    cov = Covariance(**r["covariance"]) if r.get("covariance") else None
    if cov is not None and "cy" in cov.parameters:
        p = cov.parameters
        rho = cov.correlation_matrix[p.index("cy"), p.index("pitch_deg")]
        rows.append(("correlation of cy with the pitch", f"{rho:+.3f}"))
    rejected = "".join(f"<li>{html.escape(v['view'])}: {html.escape(v['reason'])}</li>" for v in r["views_rejected"])
    ok = r["within_tolerance"]
    return ("<h2>Pitch and roll (<code>calib check-pitch</code>)</h2>"
            + _verdict(ok, "Verdict: within tolerance" if ok else "Verdict: OUT OF TOLERANCE")
            + _table(rows) + f"<h3>Views rejected</h3><ul>{rejected or '<li>none</li>'}</ul>")


_STYLE = """body{font-family:sans-serif;max-width:1320px;margin:1em auto;color:#222}
table{border-collapse:collapse;margin:0.5em 0}th,td{border:1px solid #bbb;padding:3px 8px;text-align:left}
th{background:#f0f0f0}.ok{color:#17692b;font-weight:bold}.bad{color:#b00020;font-weight:bold}
figure{margin:1em 0}img{max-width:100%;border:1px solid #ccc}figcaption{font-size:90%;color:#555}"""


def render_index(out_dir: Path) -> Path:
    """``index.html`` from every part ``out_dir`` holds (``intrinsics.json``, ``pitch.json``)."""
    out = Path(out_dir)
    body = []
    for part, section in (("intrinsics", _intrinsics_section), ("pitch", _pitch_section)):
        path = out / f"{part}.json"
        if not path.exists():
            continue
        try:
            body.append(section(json.loads(path.read_text())))
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            raise InputError(f"{path}: not a report part this tool wrote ({type(exc).__name__}: {exc}); "
                             "give --report a directory of its own") from None
        body += [_img(out / name, cap) for name, cap in PICTURES[part] if (out / name).exists()]
    page = ("<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>Camera commissioning report</title>"
            f"<style>{_STYLE}</style></head><body><h1>Camera commissioning report</h1>"
            + ("".join(body) or "<p>nothing measured yet</p>") + "</body></html>")
    path = out / "index.html"
    atomic_write_text(path, page)
    return path


def telephoto_picture(res, camera, path: Path) -> Path:
    """check-telephoto's error map: the relative error of D = H f / h over the image (colour scale and
    contours) and the lines of equal range (the band's centre at that range)."""
    plt = _pyplot()
    from matplotlib.tri import Triangulation

    q = res.q_centre_px
    tri = Triangulation(q[:, 0], q[:, 1])
    fig, ax = plt.subplots(figsize=(12.8, 7.6))
    pct = 100.0 * res.rel_error
    top = max(float(np.abs(pct).max()), 1e-6)
    filled = ax.tricontourf(tri, pct, levels=np.linspace(-top, top, 21), cmap="RdBu_r")
    fig.colorbar(filled, ax=ax, label="(D approx - D) / D [%]", shrink=0.8)
    err_lines = ax.tricontour(tri, pct, levels=filled.levels[::4], colors="k", linewidths=0.6)
    ax.clabel(err_lines, fmt="%.2f %%", fontsize=8)
    step = 10.0 if res.range_m.max() - res.range_m.min() <= 100 else 20.0
    ranges = np.arange(np.ceil(res.range_m.min() / step) * step, res.range_m.max(), step)
    if len(ranges):
        rl = ax.tricontour(tri, res.range_m, levels=ranges, colors="#2a9d2a", linewidths=1.0, linestyles="dashed")
        ax.clabel(rl, fmt="%.0f m", fontsize=8)
    _image_axes(ax, camera.image_size_px)
    w = res.worst_at
    ax.plot([w["u_px"]], [w["v_px"]], "k*", ms=12)
    ax.set_title(f"D = H f / h against exact geometry: worst {res.max_abs_rel_error:.2%} ({w['error_m']:+.3f} m at "
                 f"{w['range_m']:.1f} m, star)\ndashed: where the band's centre lies at that range")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, path)
