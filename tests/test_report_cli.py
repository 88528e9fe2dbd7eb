"""Report figures, the console's progress, the ``--json`` extras and the help texts (issue #14)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from test_bundle_helpers import all_fragments, write_rig
from typer.testing import CliRunner

from rptcal.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rep")
    res = runner.invoke(app, ["bundle", "build", *map(str, all_fragments(tmp)), "--rig",
                              str(write_rig(tmp)), "--name", "calib", "-o", str(tmp / "b"),
                              "--json"])
    assert res.exit_code == 0, res.stderr
    return tmp, json.loads(res.stdout)["path"]


def _commands():
    import typer.main

    def walk(group, prefix):
        for name, sub in getattr(group, "commands", {}).items():
            if hasattr(sub, "commands"):
                yield from walk(sub, [*prefix, name])
            else:
                yield [*prefix, name]

    return list(walk(typer.main.get_command(app), []))


@pytest.mark.parametrize("path", _commands(), ids=" ".join)
def test_help_has_no_python_types_no_spec_and_one_argument_format(path):
    res = runner.invoke(app, [*path, "--help"])
    assert res.exit_code == 0
    text = res.stdout
    assert "list[" not in text and "<Path" not in text
    assert "SPEC" not in text                        # users have docs/, not the SPEC
    usage = text.splitlines()[0]
    assert "{" not in usage                          # no {bundle} braces
    args = text.split("Arguments:")[1].split("Options:")[0] if "Arguments:" in text else ""
    for line in args.splitlines():
        if line.startswith("  ") and not line.startswith("   "):
            name = line.split()[0]
            assert name == name.upper(), line        # BUNDLE, LOG..., never bundle or runs...


def test_pipeline_rerun_and_hidden_force():
    res = runner.invoke(app, ["pipeline", "--help"])
    assert "--rerun" in res.stdout and "--force" not in res.stdout


def test_quiet_after_the_subcommand(bundle):
    _, path = bundle
    loud = runner.invoke(app, ["bundle", "inspect", path])
    assert loud.exit_code == 0 and "content_sha256" in loud.stderr
    for args in (["-q", "bundle", "inspect", path], ["bundle", "inspect", path, "-q"],
                 ["bundle", "inspect", "-q", path]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0, args
        assert "content_sha256" not in res.stderr, args


def test_json_has_output_warnings_units(bundle):
    _, path = bundle
    res = runner.invoke(app, ["bundle", "inspect", path, "--json"])
    s = json.loads(res.stdout)
    assert s["output"] is None and isinstance(s["warnings"], list)
    assert s["units"]["alpha.value"] == "N·m·s" and s["units"]["J.value"] == "kg·m²"
    assert "[N·m·s]" in runner.invoke(app, ["bundle", "inspect", path]).stderr


def test_diff_shows_absent_not_nan(bundle, tmp_path):
    tmp, path = bundle
    frags = [f for f in all_fragments(tmp_path) if "dtc" not in f.name]
    res = runner.invoke(app, ["bundle", "build", *map(str, frags), "--rig",
                              str(write_rig(tmp_path)), "--name", "calib", "-o",
                              str(tmp_path / "b"), "--json"])
    assert res.exit_code == 0, res.stderr
    other = json.loads(res.stdout)["path"]
    res = runner.invoke(app, ["bundle", "diff", other, path])
    assert res.exit_code == 0, res.stderr
    assert "nan →" not in res.stderr and "→ nan" not in res.stderr


def test_units_of_keys():
    from rptcal.units import summary_units, unit_of

    assert unit_of("omega1_ref_model") == "rad/s" and unit_of("tau_h2") == "N·m"
    assert unit_of("J_im_n_steps") == "1" and unit_of("us_per_step") == "µs"
    u = summary_units({"runner1": {"alpha": 0.1, "omega": [1.0, 2.0]},
                       "tracking": {"omega1": {"rms": 0.1, "max": 0.2}}, "path": "x"})
    assert u == {"alpha": "N·m·s", "omega": "rad/s", "omega1.max": "rad/s",
                 "omega1.rms": "rad/s"}


def test_friction_json_has_the_bundle_names():
    from rptcal.cli import _friction_keys

    s = _friction_keys({"runner1": {"alpha": 1.0, "lut_omega": [1.0], "lut_tau": [2.0]}})
    assert s["runner1"]["omega"] == [1.0] and s["runner1"]["tau"] == [2.0]
    assert s["runner1"]["lut_omega"] == [1.0]          # kept for one release


def test_progress_prints_a_line_every_interval_off_a_terminal(monkeypatch):
    import rptcal.console as console

    err = io.StringIO()
    monkeypatch.setattr(console.sys, "stderr", err)
    clock = iter(np.arange(0.0, 100.0, 3.0))
    monkeypatch.setattr(console.time, "monotonic", lambda: float(next(clock)))
    with console.Progress("work", 10) as bar:
        for _ in range(9):
            bar.advance()
    lines = err.getvalue().splitlines()
    # 3 s per step, a line every 10 s, then the last one
    assert [ln.split(":")[0] for ln in lines] == ["work"] * len(lines)
    assert 2 <= len(lines) - 1 <= 3 and lines[-1].startswith("work: 9/10 done")


def test_warnings_are_recorded():
    from rptcal.console import clear_warnings, recorded_warnings, warn

    clear_warnings()
    warn("one")
    assert recorded_warnings(clear=True) == ["one"] and recorded_warnings() == []


def test_display_path(tmp_path):
    from rptcal.commands.report import display_command, display_path

    assert display_path(tmp_path / "a" / "b.h5", [tmp_path]) == "a/b.h5"
    assert display_path("/somewhere/else/x.parquet", [tmp_path]) == "…/else/x.parquet"
    assert display_path("rel/x.csv", [tmp_path]) == "rel/x.csv"
    assert str(tmp_path) not in display_command(f"rptcal fit-friction {tmp_path}/l.csv "
                                                f"--channels={tmp_path}/m.toml", [tmp_path])


def test_moving_mean_and_line_points():
    from rptcal.report.emulate_plot import moving_mean
    from rptcal.report.tables_plot import line_points

    t = np.arange(0.0, 1.0, 1e-3)
    y = np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0) + 5.0
    f = moving_mean(t, y, 0.05)
    assert np.allclose(f[100:-100], 5.0, atol=0.03)
    x = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert list(line_points(x, np.array([0.0, 1.0, 2.0, 1.0, 0.0]))) == [0, 2, 4]


def test_dtc_figure_names_runner_and_paper_modes():
    import matplotlib

    matplotlib.use("Agg")
    from rptcal.report.dtc_plot import plot_torque_error

    w = np.linspace(10, 150, 8)
    s = np.array([-100.0, 0.0, 100.0])
    fig = plot_torque_error(w, s, -1.0 - 0.01 * w[None, :] + 0 * s[:, None],
                            im_friction=(w, 1.0 + 0.01 * w), runner="runner1")
    titles = [ax.get_title() for ax in fig.axes[:2]]
    assert titles[0].startswith("runner1: turbine mode (IM motoring")
    assert titles[1].startswith("runner1: pump mode (IM generating")
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert any("IM friction" in lb for lb in labels)
