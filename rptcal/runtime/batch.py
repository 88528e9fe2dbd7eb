"""Batch steps (issue #18 item 4): N emulators, or N closed-loop runs, advanced in one kernel call.

Two batches, both over the *existing* kernels on each member's own buffers, so that a batch gives
the numbers of its members run one at a time, bit for bit:

* :class:`EmulatorBatch` — N :class:`rptcal.runtime.emulator.Emulator` of one bundle (their
  options and parameters may differ): :meth:`EmulatorBatch.step` takes arrays of N speeds (and
  optionally shaft torques, angles) and returns N setpoints per drive and the fault codes from
  one call of the kernel :func:`batch_step`, which loops over the members calling
  :func:`rptcal.runtime.step.emulator_step_measured` on each member's slice of concatenated
  flat buffers (slices are views in numba);
* :func:`run_loops` — closed-loop runs prepared by :func:`rptcal.runtime.simulate.prepare_loop`
  that share a time base advance together, one call of :func:`closed_loop_batch` per time chunk
  for all of them (it calls :func:`rptcal.runtime.simulate.closed_loop` on each run's slices).
  :func:`simulate_batch` is :func:`rptcal.runtime.simulate.simulate` for several runs; the sweep
  (:mod:`rptcal.sweep.execute`) runs the runs of a task this way.

What a batch saves is the Python work per call (argument conversion, the dispatch into the
compiled code): per sample and emulator for the step API, per time chunk and run for the closed
loop. The kernels' own arithmetic is the same (``benchmarks/bench_batch.py`` measures both).

Without numba the kernels run interpreted on lists; a batch then loops over its members in
Python (the same functions, the same numbers).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from rptcal.errors import InputError
from rptcal.integrator import jit_enabled, kernel
from rptcal.runtime.emulator import Emulator
from rptcal.runtime.simulate import (
    NCOL,
    LoopSetup,
    closed_loop,
    finish_loop,
    prepare_loop,
)
from rptcal.runtime.step import (
    HAVE_SHAFT1,
    HAVE_SHAFT2,
    HAVE_THETA1,
    HAVE_THETA2,
    S_FAULT,
    S_RELEASED,
    emulator_step_measured,
    reset_emulator_state,
)

__all__ = ["EmulatorBatch", "batch_step", "closed_loop_batch", "run_loops", "simulate_batch",
           "STEP_OUTPUTS", "LOOP_CHUNK"]

#: Values per member in :attr:`EmulatorBatch.outputs`: those of
#: :func:`rptcal.runtime.step.emulator_step_measured`, in its order.
STEP_OUTPUTS = ("tau_set1", "tau_set2", "Q", "lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1",
                "eta2", "h1", "h2", "tau_h1", "tau_h2", "tau_r1", "tau_r2", "domega1", "domega2",
                "inside", "fault", "extrapolated")
_NOUT = len(STEP_OUTPUTS)
#: Samples per call of :func:`closed_loop_batch` in :func:`run_loops` (as the single loop's chunk).
LOOP_CHUNK = 2000


# --- kernels --------------------------------------------------------------------------------------

@kernel
def batch_step(P, p_off, S, s_off, omega1, omega2, tau_shaft1, tau_shaft2, theta1, theta2, have,
               out):
    """One sample of N emulators: member i steps on ``P[p_off[i]:p_off[i+1]]``, ``S[s_off[i]:
    s_off[i+1]]``.

    Parameters
    ----------
    P, S : buffer
        The members' parameter and state buffers, concatenated.
    p_off, s_off : int64 array
        N + 1 offsets of the members' buffers in ``P`` and ``S``.
    omega1, omega2 : float64 array
        Measured speeds per member [rad/s].
    tau_shaft1, tau_shaft2 : float64 array
        Shaft torques per member [N·m] (used where ``have`` says so).
    theta1, theta2 : float64 array
        Encoder angles per member [rad] (used where ``have`` says so).
    have : int
        Bits ``HAVE_*`` of :mod:`rptcal.runtime.step`, the same for every member.
    out : float64 array
        ``N × 21`` values, row-major: the results of
        :func:`rptcal.runtime.step.emulator_step_measured` per member (:data:`STEP_OUTPUTS`).
    """
    for i in range(omega1.shape[0]):
        r = emulator_step_measured(P[p_off[i]:p_off[i + 1]], S[s_off[i]:s_off[i + 1]],
                                   omega1[i], omega2[i], tau_shaft1[i], tau_shaft2[i],
                                   theta1[i], theta2[i], have)
        o = i * 21
        out[o] = r[0]
        out[o + 1] = r[1]
        out[o + 2] = r[2]
        out[o + 3] = r[3]
        out[o + 4] = r[4]
        out[o + 5] = r[5]
        out[o + 6] = r[6]
        out[o + 7] = r[7]
        out[o + 8] = r[8]
        out[o + 9] = r[9]
        out[o + 10] = r[10]
        out[o + 11] = r[11]
        out[o + 12] = r[12]
        out[o + 13] = r[13]
        out[o + 14] = r[14]
        out[o + 15] = r[15]
        out[o + 16] = r[16]
        out[o + 17] = r[17]
        out[o + 18] = 1.0 if r[18] else 0.0
        out[o + 19] = r[19]
        out[o + 20] = 1.0 if r[20] else 0.0


@kernel
def closed_loop_batch(P, p_off, S, s_off, ref1, ref2, extra, r_off, k0, k1, release_step,
                      trip_step, out, o_off):
    """Samples k0 … k1 − 1 of N closed-loop runs on one time base: run i is
    :func:`rptcal.runtime.simulate.closed_loop` on its slices of the concatenated buffers.

    Parameters
    ----------
    P, S : buffer
        The runs' closed-loop parameter and state buffers, concatenated.
    p_off, s_off : int64 array
        N + 1 offsets of the runs' buffers in ``P`` and ``S``.
    ref1, ref2, extra : buffer
        Speed references [rad/s] and torque excitations [N·m] per sample of every run,
        concatenated (``r_off``: N + 1 offsets).
    r_off : int64 array
        Offsets of the runs' references.
    k0, k1 : int
        First and one-past-last sample.
    release_step, trip_step : int64 array
        Per run the sample of the release and of the trip (−1: none).
    out : buffer
        The runs' flat outputs, concatenated (``o_off``: N + 1 offsets).
    o_off : int64 array
        Offsets of the runs' outputs.
    """
    for i in range(release_step.shape[0]):
        a = r_off[i]
        b = r_off[i + 1]
        closed_loop(P[p_off[i]:p_off[i + 1]], S[s_off[i]:s_off[i + 1]], ref1[a:b], ref2[a:b],
                    extra[a:b], k0, k1, release_step[i], trip_step[i],
                    out[o_off[i]:o_off[i + 1]])


def _offsets(sizes) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(np.asarray(sizes, dtype=np.int64))]).astype(np.int64)


# --- N emulators ----------------------------------------------------------------------------------

class EmulatorBatch:
    """N emulators of one bundle stepped together (one kernel call per sample).

    Parameters
    ----------
    emulators : sequence of Emulator
        The members (their options and parameters may differ; the layout of their buffers is
        that of one bundle's). The batch copies their parameter and state buffers at
        construction and owns its copies from then on: step the members through the batch.

    Notes
    -----
    :meth:`step` behaves for each member as :meth:`rptcal.runtime.emulator.Emulator.step` with
    the same inputs: a member that was not reset is reset at its first speeds (with the rate
    limit), a non-finite input is a fault. Whether a member was reset is read from its
    ``_started`` flag (the emulator has no public one).
    """

    def __init__(self, emulators: Sequence[Emulator]) -> None:
        members = list(emulators)
        if not members:
            raise InputError("EmulatorBatch: needs at least one emulator")
        if not all(isinstance(e, Emulator) for e in members):
            raise InputError("EmulatorBatch: every member must be an Emulator")
        self.emulators = tuple(members)
        self.n = len(members)
        self._jit = jit_enabled()
        self._started = np.array([bool(getattr(e, "_started", False)) for e in members])
        if self._jit:
            self.P = np.concatenate([np.asarray(e.P, dtype=float) for e in members])
            self.S = np.concatenate([np.asarray(e.S, dtype=float) for e in members])
            self._p_off = _offsets([len(e.P) for e in members])
            self._s_off = _offsets([len(e.S) for e in members])
            self._Ps = [self.P[a:b] for a, b in zip(self._p_off[:-1], self._p_off[1:],
                                                      strict=True)]
            self._Ss = [self.S[a:b] for a, b in zip(self._s_off[:-1], self._s_off[1:],
                                                      strict=True)]
        else:                                  # interpreted kernels work on lists: one per member
            self._Ps = [list(e.P) for e in members]
            self._Ss = [list(e.S) for e in members]
        self.outputs = np.zeros((self.n, _NOUT))
        self._out = self.outputs.reshape(-1)
        self._zeros = np.zeros(self.n)

    @classmethod
    def from_bundle(cls, path, mode: str, fallhead: float, n: int | None = None, *,
                    options: Sequence | None = None) -> EmulatorBatch:
        """A batch of emulators of one bundle, mode and fallhead.

        Parameters
        ----------
        path : path
            The bundle file.
        mode : {"pump", "turbine"}
            Operating mode.
        fallhead : float
            Δh [m].
        n : int, optional
            Members with the default options (when ``options`` is not given).
        options : sequence of EmulatorOptions, optional
            One member per entry, with these options.

        Returns
        -------
        EmulatorBatch
        """
        from rptcal.bundle import load
        from rptcal.runtime.params import EmulatorParams

        params = EmulatorParams.from_bundle(load(path), mode, fallhead)
        if options is None:
            if n is None or int(n) < 1:
                raise InputError("EmulatorBatch.from_bundle: give n ≥ 1 or options")
            options = [None] * int(n)
        return cls([Emulator(params, o) for o in options])

    def __len__(self) -> int:
        return self.n

    def _vector(self, name: str, value) -> np.ndarray:
        v = np.asarray(value, dtype=float)
        if v.ndim == 0:
            v = np.full(self.n, float(v))
        if v.shape != (self.n,):
            raise InputError(f"EmulatorBatch.step: '{name}' has shape {v.shape}, expected "
                             f"({self.n},)")
        return np.ascontiguousarray(v)

    def reset(self, omega1, omega2, *, bumpless: bool = False) -> np.ndarray:
        """Start (or restart) every member at its measured speeds.

        Parameters
        ----------
        omega1, omega2 : array_like
            Speeds per member (or one value for all) [rad/s].
        bumpless : bool
            As :meth:`rptcal.runtime.emulator.Emulator.reset`.

        Returns
        -------
        numpy.ndarray of bool
            Per member, whether the speeds give a steady flow inside the stability limits.
        """
        w1, w2 = self._vector("omega1", omega1), self._vector("omega2", omega2)
        ok = np.array([reset_emulator_state(self._Ps[i], self._Ss[i], float(w1[i]),
                                            float(w2[i]), bumpless=bumpless)
                       for i in range(self.n)])
        self._started[:] = True
        return ok

    def step(self, omega1, omega2, *, tau_shaft1=None, tau_shaft2=None, theta1=None,
             theta2=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One sample of every member: measurements → DTC-calibrated, limited setpoints.

        Parameters
        ----------
        omega1, omega2 : array_like
            Measured speeds, one per member [rad/s].
        tau_shaft1, tau_shaft2 : array_like, optional
            Shaft torques per member [N·m] (as :meth:`rptcal.runtime.emulator.Emulator.step`).
        theta1, theta2 : array_like, optional
            Encoder angles per member [rad].

        Returns
        -------
        (numpy.ndarray, numpy.ndarray, numpy.ndarray)
            ``tau_set1``, ``tau_set2`` [N·m] and the latched fault codes (int64) per member. The
            other results of the step (Q, λ, τ_h…) are in :attr:`outputs` (columns
            :data:`STEP_OUTPUTS`) until the next step.
        """
        w1, w2 = self._vector("omega1", omega1), self._vector("omega2", omega2)
        have = 0
        opt = []
        for bit, name, value in ((HAVE_SHAFT1, "tau_shaft1", tau_shaft1),
                                 (HAVE_SHAFT2, "tau_shaft2", tau_shaft2),
                                 (HAVE_THETA1, "theta1", theta1), (HAVE_THETA2, "theta2", theta2)):
            if value is None:
                opt.append(self._zeros)
            else:
                have |= bit
                opt.append(self._vector(name, value))
        if not self._started.all():
            for i in np.flatnonzero(~self._started):
                reset_emulator_state(self._Ps[i], self._Ss[i], float(w1[i]), float(w2[i]))
            self._started[:] = True
        if self._jit:
            batch_step(self.P, self._p_off, self.S, self._s_off, w1, w2, opt[0], opt[1], opt[2],
                       opt[3], have, self._out)
        else:
            out = self.outputs
            for i in range(self.n):
                r = emulator_step_measured(self._Ps[i], self._Ss[i], float(w1[i]), float(w2[i]),
                                           float(opt[0][i]), float(opt[1][i]), float(opt[2][i]),
                                           float(opt[3][i]), have)
                out[i] = [float(x) for x in r]
        o = self.outputs
        return o[:, 0].copy(), o[:, 1].copy(), o[:, 19].astype(np.int64)

    def release(self, members=None) -> None:
        """Set τ_h to zero from the next step on, for all members or the given indices."""
        for i in range(self.n) if members is None else np.atleast_1d(members):
            self._Ss[int(i)][S_RELEASED] = 1.0

    @property
    def fault(self) -> np.ndarray:
        """The latched fault codes per member (0: healthy), see :mod:`rptcal.runtime.safety`."""
        return np.array([int(s[S_FAULT]) for s in self._Ss], dtype=np.int64)


# --- N closed-loop runs ---------------------------------------------------------------------------

def run_loops(setups: Sequence[LoopSetup]) -> float:
    """Run all samples of closed loops prepared on one time base, together.

    The runs' buffers are concatenated (the setups then hold views of the concatenation, so
    :func:`rptcal.runtime.simulate.finish_loop` reads each run's output as usual) and each time
    chunk of :data:`LOOP_CHUNK` samples is one call of :func:`closed_loop_batch`.

    Parameters
    ----------
    setups : sequence of LoopSetup
        From :func:`rptcal.runtime.simulate.prepare_loop`, all with the same number of samples
        and sample time.

    Returns
    -------
    float
        Wall time in the kernel for all runs together [s].

    Raises
    ------
    InputError
        The runs do not share one time base.
    """
    setups = list(setups)
    if not setups:
        return 0.0
    n, dt = setups[0].n, setups[0].dt
    if any(s.n != n or s.dt != dt for s in setups):
        raise InputError("run_loops: the runs of a batch must share one time base (samples and "
                         "sample time)")
    if not jit_enabled():               # interpreted: one run after the other, chunk by chunk
        wall = 0.0
        for k0 in range(0, n, LOOP_CHUNK):
            k1 = min(n, k0 + LOOP_CHUNK)
            start = time.perf_counter()
            for s in setups:
                closed_loop(s.P, s.S, s.ref1, s.ref2, s.extra, k0, k1, s.release_step,
                            s.trip_step, s.out)
            wall += time.perf_counter() - start
        return wall
    p_off = _offsets([len(s.P) for s in setups])
    s_off = _offsets([len(s.S) for s in setups])
    r_off = _offsets([n] * len(setups))
    o_off = _offsets([n * NCOL] * len(setups))
    P = np.concatenate([s.P for s in setups])
    S = np.concatenate([s.S for s in setups])
    ref1 = np.concatenate([s.ref1 for s in setups])
    ref2 = np.concatenate([s.ref2 for s in setups])
    extra = np.concatenate([s.extra for s in setups])
    out = np.zeros(int(o_off[-1]))
    release = np.array([s.release_step for s in setups], dtype=np.int64)
    trip = np.array([s.trip_step for s in setups], dtype=np.int64)
    for i, s in enumerate(setups):     # the setups see their runs' slices from now on
        s.P, s.S = P[p_off[i]:p_off[i + 1]], S[s_off[i]:s_off[i + 1]]
        s.ref1, s.ref2, s.extra = (ref1[r_off[i]:r_off[i + 1]], ref2[r_off[i]:r_off[i + 1]],
                                   extra[r_off[i]:r_off[i + 1]])
        s.out = out[o_off[i]:o_off[i + 1]]
    closed_loop_batch(P, p_off, S, s_off, ref1, ref2, extra, r_off, 0, 0, release, trip, out,
                      o_off)                                          # compile, untimed
    wall = 0.0
    for k0 in range(0, n, LOOP_CHUNK):
        k1 = min(n, k0 + LOOP_CHUNK)
        start = time.perf_counter()
        closed_loop_batch(P, p_off, S, s_off, ref1, ref2, extra, r_off, k0, k1, release, trip,
                          out, o_off)
        wall += time.perf_counter() - start
    return wall


def simulate_batch(cases: Sequence[tuple], *, pack_cache: dict | None = None) -> list:
    """:func:`rptcal.runtime.simulate.simulate` for several runs on one time base, batched.

    Parameters
    ----------
    cases : sequence of (Scenario, EmulatorParams, EmulatorRig)
        The runs (their scenarios must have the same duration and sample time).
    pack_cache : dict, optional
        See :func:`rptcal.runtime.simulate.prepare_loop`.

    Returns
    -------
    list of Run
        In the order of ``cases``; each run's wall time is its share of the batch's.

    Raises
    ------
    ComputationError, InputError
        As :func:`rptcal.runtime.simulate.simulate`; the runs do not share a time base.
    """
    setups = [prepare_loop(sc, params, plant, pack_cache=pack_cache)
              for sc, params, plant in cases]
    wall = run_loops(setups)
    return [finish_loop(s, wall / len(setups)) for s in setups]
