"""The options of the commands that are not calibration stages, one frozen dataclass each.

========================  ============================  ==========================================
dataclass                 command                       stage function
========================  ============================  ==========================================
:class:`BundleBuild`      ``rptcal bundle build``       :func:`rptcal.commands.bundle.bundle_build`
:class:`Report`           ``rptcal report``             :func:`rptcal.commands.report.report`
:class:`Sweep`            ``rptcal sweep``              :func:`rptcal.commands.sweep.sweep`
:class:`Synth`            ``rptcal synth``              :func:`rptcal.commands.synth.synth`
========================  ============================  ==========================================

As in :mod:`rptcal.options.stages`, every field carries its flag, type, default, unit, help and
check (:func:`rptcal.options.spec.option`), written as the command line has them
(:mod:`rptcal.cli.bundle`, :mod:`rptcal.cli.runs`: same flags, metavar, help, default), and
creating an instance checks every field with today's one-line message. The stage functions take
their defaults from the class (``seed: int = Synth.seed``) and create it to check the options.
The inputs and outputs (bundles, fragments, ``--rig``, runs, ``-o``, ``--plot``, ``--json``,
``--force``) are not options. No project-file section sets these options (the pipeline gives the
bundle name and the truth from its ``[project]`` table), hence ``project=False``.

Only the standard library (``rptcal --help`` may build its options from here).
"""

from __future__ import annotations

import numbers
import re
from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any

from rptcal.options.spec import option
from rptcal.options.stages import _Checked

__all__ = ["BundleBuild", "Report", "Sweep", "Synth", "scheduler_error", "seed_error"]

#: A Dask distributed scheduler address (``--scheduler``).
_SCHEDULER = re.compile(r"^(tcp|tls|ucx|ws|wss)://[^\s/:]+(:\d+)?/?$")


# --- the checks (each returns today's one-line message, or None) --------------------------------

def _bundle_name(v: str) -> None:
    from rptcal.bundle.build import check_name  # the one rule of a bundle name

    check_name(v)           # raises with its own message


def _jobs(v: int | None) -> str | None:
    if v is not None and v < 1:
        return f"--jobs {v}: must be ≥ 1"
    return None


def scheduler_error(address: str | None) -> str | None:
    """The message for a ``--scheduler`` that is no Dask scheduler address, or None.

    Parameters
    ----------
    address : str or None
        ``tcp://HOST:PORT`` (or ``tls``, ``ucx``, ``ws``, ``wss``); None: the local pool.

    Returns
    -------
    str or None
    """
    if address and not _SCHEDULER.match(address):
        return f"--scheduler {address!r}: expected a Dask scheduler address tcp://HOST:PORT"
    return None


def seed_error(seed: Any) -> str | None:
    """The message for a seed that is not a whole number ≥ 0 (``--seed``), or None.

    Parameters
    ----------
    seed : int
        Seed of every random stream of ``rptcal synth`` [-].

    Returns
    -------
    str or None
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        return f"seed {seed!r}: expected an integer >= 0"
    return None


# --- the commands -------------------------------------------------------------------------------

@dataclass(frozen=True)
class BundleBuild(_Checked):
    """Options of ``rptcal bundle build`` (SPEC §4, §5)."""

    name: str = option(MISSING, flags=("--name",), annotation=str, kind="str",
                       help="Bundle name (letters, digits, '._-').", show_default=False,
                       check=_bundle_name, project=False)    # the project's name
    prefer: tuple[Path, ...] = option(
        (), flags=("--prefer",), annotation=list[Path] | None, kind="paths", metavar="FRAGMENT",
        help="Fragment whose values win conflicts (repeatable).", show_default=False,
        project=False)
    require_complete: bool = option(
        False, flags=("--require-complete",), annotation=bool, kind="bool",
        help="Fail unless every stage group is present and resolved.", project=False)

    def _normalise(self) -> None:
        object.__setattr__(self, "prefer", tuple(self.prefer or ()))


@dataclass(frozen=True)
class Report(_Checked):
    """Options of ``rptcal report`` (SPEC §7)."""

    truth: Path | None = option(
        None, flags=("--truth",), annotation=Path | None, kind="path",
        help="truth.json of synthetic data: compare the identified values with it.",
        show_default=False, project=False)                   # the project's truth
    base: Path | None = option(
        None, flags=("--base",), annotation=Path | None, kind="path",
        help="Folder the report shows paths relative to [default: the current folder].",
        show_default=False, cli=False, project=False)         # the pipeline's project folder


@dataclass(frozen=True)
class Sweep(_Checked):
    """Options of ``rptcal sweep`` (SPEC §7.3)."""

    jobs: int | None = option(
        None, flags=("--jobs", "-j"), annotation=int | None, kind="whole", min=1,
        help="Worker processes of the local pool [default: the usable cores].",
        show_default=False, check=_jobs, project=False)
    scheduler: str | None = option(
        None, flags=("--scheduler",), annotation=str | None, kind="str", metavar="ADDRESS",
        help="Run on a Dask distributed cluster, tcp://HOST:PORT (pip install "
        "'rptcal[sweep]'); the files must be readable at the same paths on its workers.",
        show_default=False, check=scheduler_error, project=False)


@dataclass(frozen=True)
class Synth(_Checked):
    """Options of ``rptcal synth`` (the synthetic reference datasets)."""

    seed: int = option(0, flags=("--seed",), annotation=int, kind="whole", min=0,
                       help="Seed of every random stream.", check=seed_error, project=False)
