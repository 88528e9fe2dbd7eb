"""The options dataclasses of ``bundle build``, ``report``, ``sweep`` and ``synth`` (issue #15).

They declare the options as today's command line has them (the command line is not built from
them yet): built into a command by :func:`rptcal.cli.builder.stage_command`, each gives the same
flags, help, metavar, default and range as ``rptcal <cmd> --help`` shows now; creating one checks
every option with the one-line message the command gives.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import typer
import typer.main
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.cli.builder import stage_command
from rptcal.errors import InputError
from rptcal.options import BundleBuild, Report, Sweep, Synth, specs, values

#: ``(command path, dataclass)``.
COMMANDS = [(("bundle", "build"), BundleBuild), (("report",), Report), (("sweep",), Sweep),
            (("synth",), Synth)]


def _command(path: tuple[str, ...]):
    cmd = typer.main.get_command(app)
    for name in path:
        cmd = cmd.commands[name]
    return cmd


def _built(cls: type):
    """The click command ``stage_command`` makes of ``cls`` alone (on a scratch app)."""
    scratch = typer.Typer()
    names = [n for n, (_, s) in specs(cls).items() if s.cli]

    @stage_command("x", cls, names, help="x", parent=scratch)
    def _x(values: dict) -> tuple:
        return {}, ()

    @scratch.command("y")          # a second command, so that "x" stays a subcommand
    def _y() -> None:
        pass

    return typer.main.get_command(scratch).commands["x"]


def _describe(p, cmd) -> dict:
    """What ``--help`` and the parser know of a parameter (its help line included)."""
    import click

    with click.Context(cmd) as ctx:
        record = p.get_help_record(ctx)
    return {"opts": p.opts, "secondary": p.secondary_opts, "required": p.required,
            "default": p.default, "help": p.help, "metavar": p.metavar,
            "show_default": p.show_default, "type": p.type_descriptor.annotation,
            "range": (p.min, p.max), "nargs": p.nargs, "multiple": p.multiple,
            "flag": p.is_flag, "hidden": p.hidden, "callback": p.callback is None,
            "help_line": record}


@pytest.mark.parametrize(("path", "cls"), COMMANDS, ids=lambda v: getattr(v, "__name__", v))
def test_dataclass_declares_the_cli_options_as_they_are(path, cls):
    cmd_today, cmd_built = _command(path), _built(cls)
    today = {p.name: p for p in cmd_today.params}
    built = {p.name: p for p in cmd_built.params if p.name != "help"}
    assert built, cls
    for name, p in built.items():
        assert name in today, (cls.__name__, name)
        assert _describe(p, cmd_built) == _describe(today[name], cmd_today), (cls.__name__, name)


def test_dataclass_names_every_option_of_the_command():
    # everything of today's commands but the inputs, the outputs, --json and --force
    not_options = {"fragments", "rig", "output", "json_out", "force", "help", "bundle", "runs",
                   "sweep_file", "plot", "outdir"}
    for path, cls in COMMANDS:
        wanted = {p.name for p in _command(path).params} - not_options
        declared = {n for n, (_, s) in specs(cls).items() if s.cli}
        assert declared == wanted, (path, declared ^ wanted)


def test_defaults_are_the_commands():
    import inspect

    from rptcal.commands.report import report
    from rptcal.commands.sweep import sweep
    from rptcal.commands.synth import synth

    for fn, cls in ((report, Report), (sweep, Sweep), (synth, Synth)):
        params = inspect.signature(fn).parameters
        for f in dataclasses.fields(cls):
            assert params[f.name].default == f.default, (fn.__name__, f.name)
    assert values(Sweep()) == {"jobs": None, "scheduler": None}
    assert Synth().seed == 0 and Report().truth is None
    assert BundleBuild(name="calib").prefer == () and not BundleBuild(name="c").require_complete
    assert BundleBuild(name="c", prefer=None).prefer == ()
    assert BundleBuild(name="c", prefer=["a.h5", "b.h5"]).prefer == ("a.h5", "b.h5")


@pytest.mark.parametrize(("make", "message"), [
    (lambda: BundleBuild(name="my bundle"),
     r"^--name 'my bundle': a bundle name must start with a letter or digit and hold only "),
    (lambda: BundleBuild(name="-x"), r"^--name '-x': a bundle name must start"),
    (lambda: BundleBuild(name="../up"), r"^--name '\.\./up': "),
    (lambda: Sweep(jobs=0), r"^--jobs 0: must be ≥ 1$"),
    (lambda: Sweep(jobs=-3), r"^--jobs -3: must be ≥ 1$"),
    (lambda: Sweep(scheduler="localhost:8786"),
     r"^--scheduler 'localhost:8786': expected a Dask scheduler address tcp://HOST:PORT$"),
    (lambda: Sweep(scheduler="tcp://host:port"), r"^--scheduler 'tcp://host:port': "),
    (lambda: Synth(seed=-1), r"^seed -1: expected an integer >= 0$"),
    (lambda: Synth(seed=1.5), r"^seed 1\.5: expected an integer >= 0$"),
    (lambda: Synth(seed=True), r"^seed True: expected an integer >= 0$"),
    (lambda: Synth(seed="3"), r"^seed '3': expected an integer >= 0$"),
])
def test_bad_option_is_one_line_naming_it(make, message):
    with pytest.raises(InputError, match=message) as exc:
        make()
    assert "\n" not in str(exc.value)


def test_good_options_pass():
    assert Sweep(jobs=1, scheduler="tcp://10.0.0.1:8786").jobs == 1
    assert Sweep(scheduler="tls://cluster.example").scheduler == "tls://cluster.example"
    assert Synth(seed=np.int64(7)).seed == 7 and Synth(seed=2**40).seed == 2**40
    assert BundleBuild(name="calib.v2_rig-A").name == "calib.v2_rig-A"
    with pytest.raises(TypeError):
        BundleBuild()                       # --name is required, as on the command line


def test_the_commands_check_their_options_before_reading_or_writing(tmp_path):
    from rptcal.commands.report import report
    from rptcal.commands.sweep import sweep
    from rptcal.commands.synth import synth

    out = tmp_path / "synth"
    with pytest.raises(InputError, match=r"^seed -2: expected an integer >= 0$"):
        synth(out, seed=-2)
    assert not out.exists()
    # the sweep file does not exist: the option is checked first
    with pytest.raises(InputError, match=r"^--jobs 0: must be ≥ 1$"):
        sweep(tmp_path / "missing.toml", output=tmp_path / "t.parquet", jobs=0)
    with pytest.raises(InputError, match=r"^--scheduler 'nowhere': expected"):
        sweep(tmp_path / "missing.toml", output=tmp_path / "t.parquet", scheduler="nowhere")
    with pytest.raises(InputError, match="missing.h5"):       # no option to fail: the bundle does
        report(tmp_path / "missing.h5", output=tmp_path / "r", truth=None)
    assert not (tmp_path / "t.parquet").exists() and not (tmp_path / "r").exists()


def test_cli_messages_unchanged(tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["sweep", str(tmp_path / "missing.toml"), "-o",
                              str(tmp_path / "t.csv"), "--scheduler", "nowhere"])
    assert res.exit_code == 1
    assert res.stderr.strip() == ("error: --scheduler 'nowhere': expected a Dask scheduler "
                                  "address tcp://HOST:PORT")
    res = runner.invoke(app, ["synth", str(tmp_path / "s"), "--seed", "-1"])
    assert res.exit_code == 2 and not (tmp_path / "s").exists()     # the parse-time range check
    res = runner.invoke(app, ["bundle", "build", str(tmp_path / "f.h5"), "--rig",
                              str(tmp_path / "rig.toml"), "--name", "a b", "-o", str(tmp_path)])
    assert res.exit_code == 1 and res.stderr.startswith("error: --name 'a b': a bundle name")
    assert Path(tmp_path).exists() and not list(tmp_path.glob("*.h5"))
