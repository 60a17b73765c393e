"""Command-line interface: ``nftsm paper | run | settle-time | scenarios``.

Heavy imports (numba, matplotlib) happen inside the commands, so ``nftsm --help`` is fast.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import click

from nftsm.cli.boundary import BoundaryGroup, RegistryChoice, UserError, run_user_code


def _load_plugins(context, parameter, modules):
    """Import the modules named by ``--plugin``: each registers its records (laws, reference and
    disturbance kinds, output formats) on import."""
    import importlib

    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise UserError(f"--plugin {module!r}: cannot import it ({error}); give an importable module name") from None
    return modules


def _load_laws(context, parameter, references):
    """Register the laws named by ``--law module:function`` before the command runs."""
    if references:
        from nftsm.control.registry import load_law_reference

        for reference in references:
            run_user_code(load_law_reference, reference)
    return references


@click.group(cls=BoundaryGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="nftsm")
@click.option("--law", "laws", multiple=True, metavar="MODULE:FUNCTION", callback=_load_laws, expose_value=False, is_eager=True,
              help="Register a speed-loop law from outside the package (importable module); repeatable. "
                   "Laws of installed packages (entry-point group nftsm.laws) are found without it.")
@click.option("--plugin", "plugins", multiple=True, metavar="MODULE", callback=_load_plugins, expose_value=False, is_eager=True,
              help="Import a module that registers laws, reference or disturbance kinds or output formats; repeatable. "
                   "Those of installed packages (entry-point groups nftsm.laws, nftsm.references, nftsm.disturbances, "
                   "nftsm.formats) are found without it.")
def main() -> None:
    """Finite-time tracking control of a differential-drive robot (back-stepping + NFTSM + RBF)."""


@main.command()
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), default=Path("results/paper"), show_default=True, help="Results folder.")
@click.option("--format", "formats", default="png", show_default=True, help="Figure formats, comma-separated: png, pdf, svg.")
@click.option("--animate", "with_animation", is_flag=True, help="Also write an animation (GIF) of the main paper-sine run.")
@click.option("--overwrite", is_flag=True, help="Replace the output of an earlier nftsm paper in --out.")
def paper(out: Path, formats: str, with_animation: bool, overwrite: bool) -> None:
    """Reproduce the paper's simulation section (Figures 2-9, metrics table, summary).

    The folder is written whole or not at all and ends with manifest.json; a folder holding an
    earlier reproduction is replaced only with --overwrite.
    """
    chosen = tuple(f.strip().lower() for f in formats.split(",") if f.strip())
    bad = [f for f in chosen if f not in ("png", "pdf", "svg")]
    if bad or not chosen:
        raise UserError(f"--format takes png, pdf, svg (comma-separated); got {formats!r}")
    from nftsm.studies.paper import reproduce_paper

    started = time.perf_counter()
    reproduction = reproduce_paper(out, chosen, overwrite=overwrite, animation=with_animation)
    click.echo(reproduction.summary)
    if reproduction.animation is not None:
        summary = reproduction.animation
        click.echo(f"wrote {summary.path} ({summary.frames} frames, {summary.bytes / 1e6:.2f} MB)")
    click.echo(f"wrote {len(reproduction.files)} files to {out} in {time.perf_counter() - started:.1f} s")


@main.command()
@click.argument("scenario")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a scenario field by dotted key; repeatable.")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--overwrite", is_flag=True, help="Replace the run already in --out.")
@click.option("--stream", is_flag=True,
              help="Integrate in chunks and append them to timeseries.csv instead of holding the run (for runs over the memory budget).")
def run(scenario: str, overrides: tuple[str, ...], out: Path, overwrite: bool, stream: bool) -> None:
    """Simulate SCENARIO (a shipped name or a TOML path) and write its time series and metrics.

    The folder is written whole or not at all (beside its place, then swapped in) and ends with
    manifest.json; a folder holding a run is replaced only with --overwrite. With --stream the
    run is integrated in chunks appended to timeseries.csv (the same files, bit for bit), so
    only one chunk and the metrics' columns are held.
    """
    from nftsm.budget import check_disk
    from nftsm.folders import check_run_target
    from nftsm.metrics import summary_metrics
    from nftsm.scenario.schema import load_scenario
    from nftsm.simulation.single import simulate, simulate_to_folder

    resolved = run_user_code(load_scenario, scenario, list(overrides))
    check_run_target(out, overwrite)  # before the work, and again under the lock when writing
    check_disk(resolved, out)
    if stream:
        metrics = simulate_to_folder(resolved, out, overwrite=overwrite)
    else:
        result = simulate(resolved)
        metrics = summary_metrics(result)
        result.save(out, overwrite=overwrite, extra={"metrics.json": json.dumps(metrics, indent=2, allow_nan=True) + "\n"})
    click.echo(
        f"{resolved.name}: settle e1 {metrics['settle_e1']:.4g} s, e2 {metrics['settle_e2']:.4g} s; "
        f"max |tau| {metrics['max_abs_tau']:.4g} N m; IAE x_e {metrics['iae_x_e']:.4g}; wrote {out}"
    )


@main.command()
@click.argument("scenario")
@click.option("--controllers", default=None, help="Laws to compare, comma-separated: registered names or module:function "
              "(default: the registry's comparison set, see nftsm laws).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a scenario field by dotted key; repeatable.")
@click.option("--sample-rate", type=float, default=1000.0, show_default=True, help="Rate (Hz) at which chattering is measured under sampled control.")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--overwrite", is_flag=True, help="Replace the output of an earlier nftsm compare in --out.")
def compare(scenario: str, controllers: str, overrides: tuple[str, ...], sample_rate: float, out: Path, overwrite: bool) -> None:
    """Run several laws on SCENARIO with the same conditions; write a metrics table and overlay figures."""
    from nftsm.control.registry import default_comparison, resolve_law
    from nftsm.errors import ScenarioError
    from nftsm.folders import check_output_target
    from nftsm.studies.compare import checked_sample_time, load_for_compare, write_comparison
    from nftsm.studies.compare import compare as run_compare
    from nftsm.studies.paper import metrics_table_markdown

    named = default_comparison() if controllers is None else [c.strip() for c in controllers.split(",") if c.strip()]
    laws = [run_user_code(resolve_law, law).name for law in named]
    base = run_user_code(load_for_compare, scenario, overrides)
    if base.simulation.control != "sampled":
        try:
            checked_sample_time(sample_rate, base.simulation.dt)
        except ScenarioError as error:
            raise UserError(f"--sample-rate: {str(error).removeprefix('sample_rate: ')}") from None
    for law in laws:  # every name checked before anything runs
        run_user_code(base.with_overrides, {"controller.kind": law})
    check_output_target(out, overwrite, "compare")  # before the work, and again under the lock when writing
    comparison = run_user_code(run_compare, base, laws, sample_rate)
    write_comparison(comparison, out, overwrite=overwrite)
    short = ("controller", "estimator", "status", "iae_x_e", "iae_y_e", "residual_e1", "residual_e2", "max_abs_tau", "chattering_tau1", "chattering_tau2")
    click.echo(metrics_table_markdown(comparison.rows, short))
    click.echo(comparison.note)
    click.echo(f"wrote {out}")


@main.command("sensing-study")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
@click.option("--scenario", "scenarios", multiple=True, help="A shipped scenario to run (repeatable; default: paper-sine and turtlebot3-sine).")
@click.option("--duration", type=float, default=None, help="simulation.duration of every run (s; default: each scenario's).")
@click.option("--overwrite", is_flag=True, help="Replace the output of an earlier nftsm sensing-study in --out.")
def sensing_study(out: Path, scenarios: tuple[str, ...], duration: float | None, overwrite: bool) -> None:
    """Run the paper's law, the P-I SMC and super-twisting under ideal sensing, encoders with and
    without observers, and a delayed external pose; write table.csv and table.md."""
    from nftsm.folders import check_output_target
    from nftsm.studies.paper import metrics_table_markdown
    from nftsm.studies.sensing import COLUMNS, SCENARIOS, study_rows, write_study

    check_output_target(out, overwrite, "sensing-study")
    command = "nftsm sensing-study" + "".join(f" --scenario {s}" for s in scenarios) + (f" --duration {duration:g}" if duration else "")
    with click.progressbar(length=1, label="runs", file=click.get_text_stream("stderr")) as bar:
        def progress(done, total):
            bar.length = total
            bar.update(1)
        rows = run_user_code(study_rows, scenarios or SCENARIOS, duration=duration, progress=progress)
    write_study(rows, out, overwrite=overwrite, command=command)
    click.echo(metrics_table_markdown(rows, COLUMNS))
    click.echo(f"wrote {out}")


def _load_result(source: str):
    """A Result from a result folder, or by simulating a scenario (shipped name or TOML path)."""
    from nftsm.result import Result
    from nftsm.simulation.single import simulate

    if Path(source).is_dir():
        return Result.load(source)
    return simulate(run_user_code(_load, source))


def _load(source):
    from nftsm.scenario.schema import load_scenario

    return load_scenario(source)



@main.group()
def cache() -> None:
    """Show or prune the on-disk caches of compiled code (generated lockstep kernels, numba's cache)."""


@cache.command("info")
def cache_info() -> None:
    """Where the generated modules are, how many match this installation, and their size."""
    from nftsm.jit.codegen import cache_entries, kernel_directory, package_cache_files

    entries = cache_entries()
    current = [size for _, now, size in entries if now]
    stale = [size for _, now, size in entries if not now]
    package = package_cache_files()
    click.echo(f"generated modules: {kernel_directory()}")
    click.echo(f"  {len(current)} for these sources ({sum(current) / 1e6:.1f} MB), {len(stale)} stale ({sum(stale) / 1e6:.1f} MB)")
    click.echo(f"numba's cache of the package's functions: {len(package)} files ({sum(p.stat().st_size for p in package) / 1e6:.1f} MB)")
    if stale:
        click.echo("nftsm cache clear deletes the stale ones")


@cache.command("clear")
@click.option("--all", "everything", is_flag=True, help="Delete every cached kernel, numba's cache of the package's functions too.")
def cache_clear(everything: bool) -> None:
    """Delete the generated modules of other sources (an earlier version or edit of nftsm), or all with --all."""
    from nftsm.jit.codegen import clear_cache

    files, size = clear_cache(everything)
    click.echo(f"deleted {files} files ({size / 1e6:.1f} MB)")

@main.command()
@click.argument("source", metavar="RESULT_DIR|SCENARIO")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Output file, .gif or .mp4.")
@click.option("--speed-up", type=float, default=1.0, show_default=True, help="Simulated seconds per second of animation.")
@click.option("--fps", type=float, default=20.0, show_default=True, help="Frames per second.")
@click.option("--view", type=click.Choice(["follow", "whole"]), default="follow", show_default=True, help="Follow the robot or show the whole path.")
def animate(source: str, out: Path, speed_up: float, fps: float, view: str) -> None:
    """Animate a run: the robot to scale, the reference ghost, trail, clock and live readouts."""
    from nftsm.outputs.animate import animate as make_animation

    result = _load_result(source)
    try:
        summary = make_animation(result, out, speed_up=speed_up, fps=fps, view=view)
    except (ValueError, RuntimeError) as error:
        raise UserError(str(error)) from None
    click.echo(f"wrote {summary.path}: {summary.frames} frames {summary.width}x{summary.height}, {summary.bytes / 1e6:.2f} MB in {summary.seconds:.1f} s")


@main.command()
@click.argument("source", metavar="RESULT_DIR|SCENARIO")
@click.option("--format", "fmt", type=RegistryChoice("nftsm.outputs.formats:FORMATS"), default="mcap", show_default=True,
              help="Export format, a name of the output-format registry (nftsm.outputs.formats).")
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Output file.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True, help="Export every N-th sample.")
def export(source: str, fmt: str, out: Path, every: int) -> None:
    """Export a run in a registered format: mcap (ROS 2 messages for Foxglove, PlotJuggler, ros2 bag), npz, ..."""
    from nftsm.outputs.formats import export as export_run

    result = _load_result(source)
    try:
        line = export_run(result, out, fmt, every)
    except ImportError as error:
        raise UserError(str(error)) from None
    click.echo(f"wrote {line}")


@main.command()
@click.argument("scenario", default="paper-sine")
@click.option("--port", type=click.IntRange(0, 65535), default=5006, show_default=True, help="TCP port on 127.0.0.1.")
@click.option("--show/--no-show", default=False, show_default=True, help="Open a browser tab.")
def app(scenario: str, port: int, show: bool) -> None:
    """Tune the laws by hand in the browser: two laws side by side, plots and metrics on every change."""
    try:
        from nftsm.app import serve
    except ImportError as error:  # pragma: no cover - the package itself imports without Panel
        raise UserError(str(error)) from None
    run_user_code(_load, scenario)
    click.echo(f"serving http://127.0.0.1:{port}/ (Ctrl-C to stop)")
    try:
        serve(scenario, port=port, show=show)
    except ImportError as error:
        raise UserError(str(error)) from None


@main.command()
@click.argument("source", metavar="SCENARIO|RESULT_DIR")
@click.option("--rate", type=float, default=1.0, show_default=True, help="Simulated seconds per wall-clock second.")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True, help="TCP port on 127.0.0.1 (0: a free one).")
@click.option("--every", type=click.IntRange(min=1), default=10, show_default=True, help="Stream every N-th sample.")
@click.option("--wait/--no-wait", default=True, show_default=True, help="Wait for a client to subscribe before starting.")
@click.option("--loop", is_flag=True, help="Start again at the end, until interrupted.")
def stream(source: str, rate: float, port: int, every: int, wait: bool, loop: bool) -> None:
    """Serve a run live over the Foxglove WebSocket protocol (same topics as export --format mcap)."""
    if not (0 < rate < float("inf")):
        raise UserError(f"--rate must be a finite number > 0; got {rate}")
    from nftsm.outputs.stream import stream_result

    result = _load_result(source)

    def ready(url: str) -> None:
        click.echo(f"serving {url} (Foxglove: Open connection > Foxglove WebSocket; layout docs/foxglove-layout.json)"
                   + ("; waiting for a client" if wait else ""))

    try:
        summary = stream_result(result, rate=rate, port=port, every=every, wait_for_client=None if wait else 0.0, loop=loop, on_ready=ready)
    except ImportError as error:
        raise UserError(str(error)) from None
    except KeyboardInterrupt:  # pragma: no cover - interactive
        click.echo("stopped")
        return
    click.echo(f"sent {summary.total_messages} messages in {summary.seconds:.1f} s ({summary.passes} pass(es))")


@main.command()
@click.option("--json", "as_json", is_flag=True, help="Print a JSON object.")
@click.option("--quick", is_flag=True, help="Fewer repeats, no N = 10000 batch, no cold compile, and a 500-run Monte Carlo in process only.")
def bench(as_json: bool, quick: bool) -> None:
    """Benchmark nftsm against solve_ivp and python-control on the same closed loop; batch throughput."""
    from nftsm.studies.bench import run_all

    report = run_all(quick=quick)
    if as_json:
        click.echo(json.dumps(report, indent=2))
        return
    m, single, batch = report["machine"], report["single_run"], report["batch"]
    click.echo(f"machine: {m['cpu']}, {m['cores']} logical cores, numba threads {m['numba_threads']}, Python {m['python']}, "
               f"numpy {m['numpy']}, numba {m['numba']}, llvmlite {m['llvmlite']}, scipy {m['scipy']}")
    click.echo(f"one 20 s paper-sine run: nftsm {single['nftsm_ms']:.1f} ms (first call {single['first_call_s']:.2f} s)")
    for peer in ("solve_ivp", "python_control"):
        if f"{peer}_ms" in single:
            click.echo(f"  {peer}: {single[peer + '_ms']:.0f} ms = {single[peer + '_ratio']:.0f}x nftsm; final difference "
                       f"pose {single[peer + '_final_pose_difference']:.2g}, speeds {single[peer + '_final_speed_difference']:.2g}")
    floor = report["scalar_floor"]
    click.echo(f"  scalar floor: the run's {sum(floor['calls_per_step'].values())} libm calls per step alone take "
               f"{floor['floor_ms']:.1f} ms ({floor['ns_per_call']:.1f} ns a call); the kernel is {single['kernel_over_floor']:.2f}x that")
    for n, rate in batch["kernel_robot_steps_per_s"].items():
        per_core = batch["kernel_robot_steps_per_s_per_core"][n]
        click.echo(f"batch N={n}: kernel {rate / 1e6:.2f} M robot-steps/s ({per_core / 1e6:.2f} M per busy core), "
                   f"end to end {batch['end_to_end_robot_steps_per_s'][n] / 1e6:.2f} M")
    fresh, carlo = report["fresh_process"], report["monte_carlo"]
    click.echo(f"nftsm run paper-sine as a fresh process: {fresh['run_paper_sine_s']:.2f} s"
               + (f"; cold compile {fresh['cold_compile_s']:.1f} s" if "cold_compile_s" in fresh else ""))
    for mode in ("in_process", "workers_2"):
        if mode in carlo:
            click.echo(f"paper-monte-carlo, {carlo['runs']} runs, {mode.replace('_', ' ')}: {carlo[mode]['seconds']:.1f} s, "
                       f"peak memory {carlo[mode]['peak_rss_gb']:.2f} GiB (process tree {carlo[mode]['peak_tree_pss_gb']:.2f} GiB)")


@main.command()
@click.argument("source", metavar="RESULT_DIR|COMPARE_DIR", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", "out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="Output HTML file.")
def report(source: Path, out: Path) -> None:
    """One self-contained HTML file (figures, metrics table, scenario) of a run or a comparison."""
    from nftsm.outputs.report import write_report

    try:
        path = write_report(source, out)
    except ValueError as error:
        raise UserError(str(error)) from None
    click.echo(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")


@main.command("settle-time")
@click.option("--p", type=int, default=7, show_default=True)
@click.option("--q", type=int, default=5, show_default=True)
@click.option("--g", type=int, default=1, show_default=True)
@click.option("--h", type=int, default=3, show_default=True)
@click.option("--alpha", type=float, default=1.0, show_default=True)
@click.option("--beta", type=float, default=1.0, show_default=True)
@click.option("--e0", type=float, default=0.1, show_default=True, help="Initial speed error.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON object.")
def settle_time(p: int, q: int, g: int, h: int, alpha: float, beta: float, e0: float, as_json: bool) -> None:
    """Settle time of e' = f(e) (eq (17)) from E0: quadrature, corrected closed form, eq (18) as printed."""
    from nftsm.control.finite_time import settle_times

    try:
        times = settle_times(e0, alpha=alpha, beta=beta, p=p, q=q, g=g, h=h)
    except ValueError as error:
        raise UserError(str(error)) from None
    if as_json:
        click.echo(json.dumps(times.to_dict()))
        return
    flag = "" if times.paper_eq18_valid else "  (invalid here: eq (18) holds only for g > h)"
    click.echo(f"quadrature   {times.quadrature:.12g} s")
    click.echo(f"closed form  {times.closed_form:.12g} s")
    click.echo(f"paper eq 18  {times.paper_eq18:.12g} s{flag}")


@main.command("export-controller")
@click.argument("scenario")
@click.option("--target", required=True, type=click.Choice(["host", "aarch64", "cortex-m4", "cortex-m7", "cortex-m4-soft", "cortex-m7-soft"]),
              help="host: x86-64 Linux; aarch64: 64-bit ARM Linux; cortex-m4/-m7: hard-float ABI (-soft: no FPU).")
@click.option("--precision", default="double", show_default=True, type=click.Choice(["double", "single"]),
              help="Floating-point precision: double (bit-identical to nftsm.Controller) or single (float32 throughout, for single-precision FPUs such as the Cortex-M4F).")
@click.option("--output", "output", default="torque", show_default=True, type=click.Choice(["torque", "velocity"]),
              help="What step writes: wheel torques, or the kinematic law's (v_c, w_c).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a scenario field by dotted key; repeatable.")
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True, help="Output folder.")
def export_controller(scenario: str, target: str, precision: str, output: str, overrides: tuple[str, ...], out: Path) -> None:
    """Write SCENARIO's controller as a C header, an object file for TARGET and a README (docs/embedded.md).

    A sensed SCENARIO (sensor.kind naming encoders, gyro, external_pose) exports its estimation too:
    nftsm_controller_step_measured takes the raw measurement."""
    from nftsm.embedded.export import export_controller as export
    from nftsm.scenario.schema import load_scenario

    resolved = run_user_code(load_scenario, scenario, list(overrides))
    done = run_user_code(export, resolved, target, out, precision=precision, output=output)
    click.echo(f"{resolved.name}: {done.object.name} ({done.object_bytes} bytes, {done.target.triple}), {done.header.name}, "
               f"{done.readme.name} in {out}; controller memory {done.struct_bytes} bytes")


@main.command()
def laws() -> None:
    """List the registered speed-loop laws (built in, from installed packages and from --law)."""
    from nftsm.control.registry import get_law, law_names

    for name in law_names():
        law = get_law(name)
        flags = ("" if law.compiled else " [python]") + (" [compared by default]" if law.compared_by_default else "")
        click.echo(f"{name:16s} {law.description}{flags}")


@main.command()
def scenarios() -> None:
    """List the shipped scenarios."""
    from nftsm.scenario.schema import list_scenarios, load_scenario

    for name in list_scenarios():
        click.echo(f"{name:16s} {load_scenario(name).description}")


from nftsm.cli.league import league  # noqa: E402  (light: click only)
from nftsm.cli.ros2 import ros2, ros2_sim  # noqa: E402  (light: click only)
from nftsm.cli.sweep import sweep, tune  # noqa: E402  (light: click only)

main.add_command(sweep)
main.add_command(tune)
main.add_command(league)
main.add_command(ros2)
main.add_command(ros2_sim)

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
