"""Report figures of runs through zero speed and flow (issue #16 item 5): the transient time
series, the operating point's path over the four-quadrant characteristic, and when the report's
run section adds them."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from rptcal.errors import InputError
from rptcal.report.figure_file import write_figure
from rptcal.report.transient_plot import (
    PATH_POINTS,
    operating_path,
    plot_operating_path,
    plot_transient,
    transient_caption,
    transient_reasons,
    transient_summary,
)
from rptcal.rig import Rig
from rptcal.runtime.run import RUN_COLUMNS, Run

RIG = Rig()
R, A = RIG.machine.runner_radius, RIG.machine.runner_area
UNDEFINED = ("lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2")


def _base(t: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """An ordinary steady pump-mode run: 120/114 rad/s, Q = 0.15 m³/s, small noise."""
    rng = np.random.default_rng(seed)
    n = t.size
    d = {c: np.zeros(n) for c in RUN_COLUMNS}
    d["t"] = t
    d["omega_ref1"][:], d["omega_ref2"][:] = 120.0, 114.0
    d["omega1"] = 120.0 + 0.1 * rng.standard_normal(n)
    d["omega2"] = 114.0 + 0.1 * rng.standard_normal(n)
    d["Q"] = np.full(n, 0.15)
    d["h1"], d["h2"] = np.full(n, 3.0), np.full(n, 2.5)
    d["tau_h1"], d["tau_h2"] = np.full(n, -130.0), np.full(n, -110.0)
    d["tau_m1"], d["tau_m2"] = np.full(n, -125.0), np.full(n, -105.0)
    for i in (1, 2):
        d[f"tau_set{i}"] = d[f"tau_r{i}"] = 1.1 * d[f"tau_h{i}"]
        d[f"omega{i}_ref_model"] = d[f"omega{i}"] + 0.2
    d["Q_ref_model"] = d["Q"] + 1e-3
    d["lambda1"] = R * d["omega1"] * A / d["Q"]
    d["lambda2"] = R * d["omega2"] * A / d["Q"]
    d["zeta"] = d["omega2"] / d["omega1"]
    for c in ("Ch1", "Ch2", "eta1", "eta2"):
        d[c][:] = 0.8
    d["fault"] = np.zeros(n, dtype=np.int64)
    d["extrapolated"] = np.zeros(n, dtype=np.int64)
    return d


def trip_run(n: int = 400, seed: int = 0, trip_at: float = 2.0) -> Run:
    """A pump trip: from 2 s the speeds and the flow fall through zero into reverse; two
    extrapolated spans (4–5 s and 6–7.5 s); λ … η NaN where undefined (Q ≤ 0 or ω1 ≤ 0)."""
    t = np.linspace(0.0, 10.0, n)
    d = _base(t, seed)
    s = np.clip((t - trip_at) / 6.0, 0.0, 1.0)
    d["omega1"] = d["omega1"] - 170.0 * s
    d["omega2"] = d["omega2"] - 150.0 * s
    d["Q"] = 0.15 - 0.27 * s
    for i in (1, 2):
        d[f"omega{i}_ref_model"] = d[f"omega{i}"] + 0.2
        d[f"tau_m{i}"] = np.where(t < trip_at, d[f"tau_m{i}"], 0.0)
        d[f"tau_h{i}"] = d[f"tau_h{i}"] * (1.0 - 1.6 * s)
    d["Q_ref_model"] = d["Q"] + 1e-3
    d["h1"], d["h2"] = 3.0 - s, 2.5 - 0.8 * s
    out = (d["Q"] <= 0.0) | (d["omega1"] <= 0.0)
    for c in UNDEFINED:
        d[c][out] = np.nan
    d["extrapolated"] = (((t >= 4.0) & (t < 5.0)) | ((t >= 6.0) & (t < 7.5))).astype(np.int64)
    return Run(d, meta={"trip_at": trip_at, "scenario": {
        "mode": "pump", "fallhead": 5.0, "description": "pump trip at the shipped fallhead"}})


def normal_run(n: int = 400, seed: int = 0) -> Run:
    return Run(_base(np.linspace(0.0, 10.0, n), seed), meta={"scenario": {"mode": "pump"}})


def analytic_four_quadrant(mode: str = "pump"):
    """Smooth WH(x, ψ), WB(x, ψ) (periodic in ψ, constant at the poles); extension everywhere
    outside the normal zone."""
    from rptcal.four_quadrant import zone_of
    from rptcal.tables.four_quadrant import FourQuadrant

    x = np.linspace(-math.pi / 2, math.pi / 2, 19)
    psi = np.linspace(-math.pi, math.pi, 37)
    X, P = np.meshgrid(x, psi)
    wh = 0.5 * np.cos(X) ** 2 * np.cos(P - 0.8) + 0.3 * np.sin(X)
    wb = -0.2 * np.cos(X) ** 2 * np.sin(P) + 0.1 * np.sin(X)
    src = (zone_of(X, P) != "normal").astype(np.uint8)
    src[:, 0] = src[:, -1] = 1
    arr = {r: {"x": x, "psi": psi, "WH": k * wh, "WB": k * wb, "source": src}
           for r, k in (("runner1", 1.0), ("runner2", 0.9))}
    return FourQuadrant.from_arrays(mode, arr, extrapolated_zones=("reverse_flow",))


def _render(fig) -> bytes:
    """Draw the figure (where most plotting warnings arise), warnings as errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        png = write_figure(fig, fmt="png", dpi=40)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    return png


def _labels(ax) -> list[str]:
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg is not None else []


# -- plot_transient ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_transient_figure_panels_lines_spans_and_no_warnings(seed):
    run = trip_run(seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plot_transient(run, rig=RIG)
    _render(fig)
    ax_w, ax_q, ax_t, ax_h = axes = fig.get_axes()
    assert len(axes) == 4
    labelled = {ax: [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
                for ax in axes}
    # speeds: reference, model, emulated per runner + the trip line
    assert {ln.get_label() for ln in labelled[ax_w]} >= {
        "ω1 emulated", "ω2 emulated", "ω1 hydraulic setup (model)", "ω2 reference",
        "trip (τ_m → 0)"}
    assert len(labelled[ax_q]) == 2
    # torques: τ_h, τ̂*, τ_m per runner and the drive limit ±235 N·m (two lines, one label)
    assert len(labelled[ax_t]) == 7
    limits = sorted(ln.get_ydata()[0] for ln in ax_t.get_lines()
                    if ln.get_color() == "C3" and ln.get_linestyle() != "-")
    assert limits == [-235.0, 235.0]
    assert "drive limit ±235 N·m" in _labels(ax_t)
    # heads: h1, h2, their sum (= h1 + h2 sample by sample) and the fallhead
    lines = {ln.get_label(): ln for ln in labelled[ax_h]}
    assert set(lines) == {"h1", "h2", "h1 + h2", "fallhead Δh = 5 m"}
    np.testing.assert_allclose(lines["h1 + h2"].get_ydata(), run["h1"] + run["h2"])
    # every panel: a zero line and the two extrapolated spans at their times
    for ax in axes:
        assert any(np.all(np.asarray(ln.get_ydata()) == 0.0) for ln in ax.get_lines())
        spans = sorted((round(p.get_x(), 6), round(p.get_x() + p.get_width(), 1))
                       for p in ax.patches)
        assert [a for a, _ in spans] == pytest.approx([4.0, 6.0], abs=0.03)
        assert [b for _, b in spans] == pytest.approx([5.0, 7.5], abs=0.03)
    assert "extrapolated (beyond every CFD run)" in _labels(ax_w)
    # the legends sit outside the data (right of the axes)
    for ax in axes:
        assert ax.get_legend().get_bbox_to_anchor().x0 >= ax.get_window_extent().x1 - 1


def test_transient_figure_with_nan_columns_fault_and_given_axes():
    from matplotlib.figure import Figure

    run = trip_run(n=300)
    for c in UNDEFINED:
        run.data[c][:] = np.nan                      # undefined everywhere
    run.data["omega1_ref_model"][100:150] = np.nan  # a gap in the reference model
    run.data["fault"][250:] = 3
    fig = Figure()
    axes = fig.subplots(4, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = plot_transient(run, axes=axes)        # no rig: no drive limit
    assert out is fig
    _render(fig)
    assert "fault" in _labels(axes[0])
    assert not any("drive limit" in s for s in _labels(axes[2]))
    t_fault = run["t"][250]
    assert any(np.allclose(ln.get_xdata(), t_fault) and ln.get_color() == "C3"
               for ln in axes[1].get_lines())
    assert any("fault 3" in tx.get_text() for tx in axes[0].texts)


def test_old_run_without_extrapolated_column_still_plots():
    run = trip_run()
    del run.data["extrapolated"]
    fig = plot_transient(run, rig=RIG)
    _render(fig)
    assert not any(p for ax in fig.get_axes() for p in ax.patches)
    s = transient_summary(run)
    assert not s["has_extrapolated"] and "does not say" in transient_caption(s)


# -- the operating path ------------------------------------------------------------------------


def test_operating_path_matches_hand_computed_directions():
    d = _base(np.arange(5.0), 0)
    U = R * 10.0 * math.sqrt(2.0)                    # |U| at ω1 = ω2 = 10 rad/s [m/s]
    d["Q"] = np.array([A * U, 0.0, 0.0, -A * U, 0.0])
    d["omega1"] = np.array([10.0, 10.0, -10.0, -10.0, 0.0])
    d["omega2"] = np.array([10.0, 10.0, 0.0, -10.0, 0.0])
    t, x, psi = operating_path(Run(d), RIG)
    np.testing.assert_array_equal(t, np.arange(5.0))
    np.testing.assert_allclose(x[:4], [45.0, 0.0, 0.0, -45.0], atol=1e-12)
    np.testing.assert_allclose(psi[:4], [45.0, 45.0, 180.0, -135.0], atol=1e-12)
    assert math.isnan(x[4]) and math.isnan(psi[4])  # nothing moves: no direction


@pytest.mark.parametrize("seed", [0, 3])
def test_path_figure_over_the_four_quadrant_background(seed):
    from matplotlib.collections import LineCollection

    run = trip_run(seed=seed)
    fq = analytic_four_quadrant()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = plot_operating_path(run, RIG, four_quadrant=fq)
    _render(fig)
    axes = fig.get_axes()
    assert len(axes) == 3                            # the path, the time and WH colour bars
    ax = axes[0]
    assert ax.get_xlim() == (-90.0, 90.0) and ax.get_ylim() == (-180.0, 180.0)
    # zone boundaries: x = 0; ψ = ±90 (ω1 = 0); ψ = 0, ±180 (ω2 = 0)
    vert = {ln.get_xdata()[0] for ln in ax.get_lines() if np.ptp(ln.get_xdata()) == 0}
    hor = {ln.get_ydata()[0] for ln in ax.get_lines() if np.ptp(ln.get_ydata()) == 0}
    assert 0.0 in vert and {-180.0, -90.0, 0.0, 90.0, 180.0} <= hor
    # the emulated path: colour by time, its vertices the run's directions, no ψ-wrap jump
    path = next(c for c in ax.collections if isinstance(c, LineCollection)
                and c.get_label() == "emulated")
    seg = np.concatenate(path.get_segments())
    _, x, psi = operating_path(run, RIG)
    assert np.all(np.isin(np.round(seg[:, 0], 9), np.round(x, 9)))
    for s in path.get_segments():
        assert abs(s[1, 1] - s[0, 1]) < 180.0
    times = np.asarray(path.get_array())
    assert np.all(np.diff(times) >= 0) and times[-1] <= run["t"][-1]
    labels = _labels(ax)
    assert {"emulated", "hydraulic setup (model)", "table extension (no CFD data)",
            "extrapolated (beyond every CFD run)"} <= set(labels)
    assert any(s.startswith("trip (t = 2.0") for s in labels)
    assert any(s.startswith("start (t = 0.00") for s in labels)
    assert any(s.startswith("end (t = 10.00") for s in labels)


def test_path_figure_without_tables_long_run_wrapping_psi_and_mode_mismatch():
    from matplotlib.collections import LineCollection

    n = 20_000                                       # thinned to ≈ PATH_POINTS
    t = np.linspace(0.0, 20.0, n)
    d = _base(t, 1)
    ang = np.radians(30.0 + 300.0 * t / 20.0)        # ψ from 30° through 180° to 330° (−30°)
    d["omega1"], d["omega2"] = 50.0 * np.cos(ang), 50.0 * np.sin(ang)
    d["Q"] = 0.05 * np.cos(np.radians(90.0 * t / 20.0))
    run = Run(d, meta={"trip_at": 5.0, "scenario": {"mode": "turbine"}})
    fig = plot_operating_path(run, RIG)
    _render(fig)
    assert len(fig.get_axes()) == 2                  # the path and the time colour bar
    path = next(c for c in fig.get_axes()[0].collections if isinstance(c, LineCollection)
                and c.get_label() == "emulated")
    segs = path.get_segments()
    assert PATH_POINTS - 5 <= len(segs) <= PATH_POINTS + 5
    assert max(abs(s[1, 1] - s[0, 1]) for s in segs) < 5.0       # the ±180° jump is cut
    assert "turbine frame" in fig.get_suptitle()
    with pytest.raises(InputError, match="pump mode.*turbine frame"):
        plot_operating_path(run, RIG, four_quadrant=analytic_four_quadrant("pump"))


# -- when a run is a transient ---------------------------------------------------------------


def test_reasons_ordinary_trip_standstill_and_jitter():
    assert transient_reasons(normal_run()) == []
    assert transient_reasons(trip_run()) == ["trip at 2 s", "Q changes sign", "ω1 changes sign",
                                             "ω2 changes sign"]
    # a start-up from standstill (speeds only positive)
    t = np.linspace(0.0, 10.0, 300)
    d = _base(t, 0)
    d["omega1"], d["omega2"] = 12.0 * t, 10.0 * t
    assert transient_reasons(Run(d)) == ["starts from standstill"]
    # a coast-down to rest with encoder jitter of ±0.5 rad/s around zero: not a reversal
    d = _base(t, 0)
    d["omega1"] = np.maximum(100.0 - 20.0 * t, 0.0) + 0.5 * np.sin(40.0 * t)
    assert transient_reasons(Run(d)) == []
    # only the hydraulic-setup model's flow reverses (the old emulator's floor): counted
    d = _base(t, 0)
    d["Q"] = np.maximum(0.15 - 0.03 * t, 1e-6)
    d["Q_ref_model"] = 0.15 - 0.03 * t
    assert transient_reasons(Run(d)) == ["Q changes sign"]
    # … but not when that happens after a release (τ_h = τ_m = 0: the coast-down of Fig. 9)
    assert transient_reasons(Run(d, release_at=4.0)) == []
    assert transient_reasons(Run(d, release_at=6.0)) == ["Q changes sign"]
    # trip_at stored as None (a run without a trip) is no reason
    assert transient_reasons(Run(_base(t, 0), meta={"trip_at": None})) == []


def test_summary_and_caption_numbers():
    run = trip_run(n=401)
    s = transient_summary(run)
    ext = np.asarray(run["extrapolated"])
    assert s["extrapolated_share"] == pytest.approx(np.count_nonzero(ext) / 401)
    assert s["Q_min"] == pytest.approx(0.15 - 0.27) and s["Q_max"] == pytest.approx(0.15)
    assert s["omega1_min"] == pytest.approx(float(np.min(run["omega1"])))
    assert [a for a, _ in s["extrapolated_spans"]] == pytest.approx([4.0, 6.0], abs=0.03)
    assert s["fault"] is None and s["trip_at"] == 2.0
    text = transient_caption(s)
    assert text.startswith("Pump trip at the shipped fallhead (trip at 2 s; Q changes sign")
    assert f"{100 * s['extrapolated_share']:.1f} % of the samples" in text
    assert "No fault." in text and "-0.12 to 0.15 m³/s" in text
    run.data["extrapolated"][:] = 0
    run.data["fault"][390:] = 2
    text = transient_caption(transient_summary(run))
    assert "stayed within the CFD data throughout" in text and "Fault code 2 from t = " in text


def test_flow_floor_note_only_for_a_floored_flow():
    from rptcal.report.emulate_plot import flow_floor_note

    assert flow_floor_note(trip_run()) is None       # a reversing flow has no floor
    t = np.linspace(0.0, 10.0, 300)
    d = _base(t, 0)
    d["Q"] = np.maximum(0.15 - 0.03 * t, 1e-6)       # the old emulator: held at Q_FLOOR
    d["lambda1"] = R * d["omega1"] * A / d["Q"]
    note = flow_floor_note(Run(d))
    assert note is not None and note["t_start"] == pytest.approx(5.0, abs=0.04)
    assert note["lambda_max"] == pytest.approx(float(np.max(d["lambda1"])))


# -- the report's run section ------------------------------------------------------------------


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    from test_bundle_helpers import all_fragments, write_rig

    from rptcal.bundle import build, load

    tmp = tmp_path_factory.mktemp("transients")
    info = build(all_fragments(tmp), write_rig(tmp), "calib", tmp / "b")
    path = info.path
    return load(path), tmp


def test_run_section_adds_the_transient_figures_only_to_transients(bundle, monkeypatch):
    from rptcal.report import figures as F
    from rptcal.report.embed import EmbeddedFigures
    from rptcal.report.run_section import _transient_part, run_section

    b, tmp = bundle
    figs = EmbeddedFigures()
    normal = normal_run(n=300)
    normal.save(tmp / "steady.parquet", force=True, extras=True)
    trip = trip_run(n=300)
    trip.save(tmp / "trip.parquet", force=True, extras=True)
    html = run_section(b, tmp / "steady.parquet", figs, [tmp])
    assert "steady_fig9" in figs.names
    assert not any(n.endswith(("_transient", "_path")) for n in figs.names)
    assert "Through zero" not in html
    html = run_section(b, tmp / "trip.parquet", figs, [tmp])
    assert {"trip_fig9", "trip_transient", "trip_path"} <= set(figs.names)
    assert html.count('<img src="data:image/png;base64,') >= 3
    assert "Pump trip at the shipped fallhead (trip at 2 s" in html
    assert "no four-quadrant tables" in html          # this bundle's schema has none
    assert "% of the samples" in html
    # a bundle with four-quadrant tables: WH of runner 1 beneath the path
    fq = analytic_four_quadrant("pump")
    monkeypatch.setattr(F, "four_quadrant_of", lambda bundle, mode: fq if mode == "pump" else None)
    html = _transient_part(b, trip, "trip", figs)
    assert "trip_path_2" in figs.names and "over the head coefficient WH of runner 1" in html
