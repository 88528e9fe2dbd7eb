"""``rptcal warmup``: compile every kernel into the kernel cache (once after installing)."""

from __future__ import annotations

from rptcal.cli.core import JsonOpt, app, emit_summary, guarded, option


@app.command("warmup", help=(
    "Compile every emulator kernel into the kernel cache now, so that the first rptcal emulate "
    "(or sweep, synth) after an install or an update does not spend some 20 s compiling: "
    "each kernel is compiled, or found in the cache, with a line saying which and how long it "
    "took; then the runtime's entry points are compiled ahead of time into one extension "
    "module (with numba's pycc; needs a C compiler, else a warning and the runs load the "
    "just-in-time cache), with which a run does not import numba at all. make test and make "
    "demo run it after installing; a second call finds everything cached. "
    "Example: rptcal warmup"))
@guarded
def _warmup(
    aot: option("--aot/--no-aot", kind=bool, show_default=True,
                help="Also build the ahead-of-time module.") = True,
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.warmup import warmup  # lazy import keeps --help fast

    summary = warmup(aot=aot)
    if json_out:
        emit_summary(summary)
