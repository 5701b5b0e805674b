"""The functions of the public Python API (``import ucat_twin``) that are not a class or function
of a lower layer re-exported as it is: loading a scenario by name, running one, writing its run
folder, rendering a frame, running a campaign. Each reuses the code the command line uses
(``ucat-twin run``, ``render``, ``campaign``), so a script and the CLI give the same numbers and
the same files. Heavy modules (MuJoCo, numba) are imported when a function is called.
"""

from __future__ import annotations

import os
from pathlib import Path

from ucat_twin.core.errors import ConfigError


def _scenario_path(name_or_path) -> Path:
    """A scenario argument as the CLI reads it: a path to a TOML file, or a shipped scenario's
    name (``fr_smc``); ConfigError naming it otherwise."""
    from ucat_twin.app.cli import BadInput, resolve_scenario_path

    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ConfigError(f"scenario = {name_or_path!r} is invalid; allowed: a shipped scenario's name or a path "
                          "to a .toml file")
    try:
        return resolve_scenario_path(os.fspath(name_or_path))
    except BadInput as err:
        raise ConfigError(str(err)) from None


def load_scenario(name_or_path, *, duration: float | None = None, seed: int | None = None):
    """Load and validate a scenario: a shipped scenario's name or a path to a TOML file.

    Args:
        name_or_path: a name of ``ucat-twin list`` (``"fr_smc"``) or a path to a ``.toml`` file.
        duration: s, a new run length (None: the file's); a fault must still lie before the end.
        seed: a new seed for the sensors' noise (None: the file's).

    Returns:
        the validated :class:`~ucat_twin.sim.scenario.Scenario` (frozen). A bad file or value
        raises a one-line ScenarioError naming the file, the field and what is allowed.

    Example::

        >>> import ucat_twin
        >>> s = ucat_twin.load_scenario("fr_fails_mid_smc", duration=40.0)
        >>> s.controller.type, s.duration, [(f.spec.fin, f.spec.kind, f.time) for f in s.faults]
        ('smc', 40.0, [('FR', 'dead', 30.0)])
    """
    from ucat_twin.sim.scenario import load_scenario as load

    sc = load(_scenario_path(name_or_path))
    if duration is not None or seed is not None:
        sc = sc.with_overrides(duration=duration, seed=seed)
    return sc


def scenario_from_dict(data: dict, *, source: str = "<dict>", base_dir: str | os.PathLike | None = None):
    """Build and validate a scenario from a dict shaped like the TOML file.

    Args:
        data: the file's structure (``{"name": ..., "base": ..., "controller": {...},
            "faults": [{...}], ...}``, every field of the scenario format). ``base`` may name a
            shipped scenario (``"nominal_smc"``) or a file relative to ``base_dir``.
        source: how error messages name this dict.
        base_dir: the folder that ``base`` and ``[model] path`` are relative to (default: the
            current directory).

    Returns:
        the validated :class:`~ucat_twin.sim.scenario.Scenario`; a bad value raises a one-line
        ScenarioError naming ``source``, the field and what is allowed.

    Example::

        >>> import ucat_twin
        >>> s = ucat_twin.scenario_from_dict({"name": "rr_late", "base": "nominal_pid", "duration": 20.0,
        ...                                   "faults": [{"fin": "RR", "kind": "dead", "time": 5.0}]})
        >>> s.name, s.controller.type, s.faults[0].spec
        ('rr_late', 'pid', FaultSpec(fin='RR', kind='dead', effectiveness=None))
    """
    from ucat_twin.sim.scenario import SCENARIO_DIR
    from ucat_twin.sim.scenario import scenario_from_dict as build

    if not isinstance(data, dict):
        raise ConfigError(f"data = {type(data).__name__} is invalid; allowed: a dict shaped like a scenario file")
    folder = Path.cwd() if base_dir is None else Path(base_dir)
    base = data.get("base")
    if isinstance(base, str) and not (folder / base).exists():  # a shipped scenario's name
        for cand in (SCENARIO_DIR / base, SCENARIO_DIR / f"{base}.toml"):
            if cand.is_file():
                data = {**data, "base": str(cand.resolve())}
                break
    return build(data, source=source, base_dir=folder)


def run(scenario, *, duration: float | None = None, seed: int | None = None, log: str = "full",
        scene: bool = True):
    """Run a scenario to its end, headless, as ``ucat-twin run`` does.

    Args:
        scenario: a Scenario, a shipped scenario's name or a path to a TOML file.
        duration: s, a new run length (None: the scenario's).
        seed: a new seed (None: the scenario's).
        log: ``"full"`` (every control tick), ``"decimated"`` or ``"none"`` (metrics only).
        scene: True builds the pool scene as the CLI does; False the robot alone (faster to
            build; the robot's physics is the same).

    Returns:
        a :class:`~ucat_twin.sim.loop.RunResult`: ``log`` (a RunLog, columns by name),
        ``metrics`` (the dict of ``metrics.json``), ``error`` (the PhysicsError of a diverged
        run, else None) and ``complete``.

    Example::

        >>> import ucat_twin
        >>> r = ucat_twin.run("nominal_smc", duration=2.0, scene=False)
        >>> r.complete, r.metrics["ticks"], r.log["x"].shape
        (True, 200, (200,))
    """
    from ucat_twin.sim.modelfile import prepare

    sc = scenario if not isinstance(scenario, (str, os.PathLike)) else load_scenario(scenario)
    if duration is not None or seed is not None:
        sc = sc.with_overrides(duration=duration, seed=seed)
    return prepare(sc, scene=scene, log=log).run()


def write_run(result, folder: str | os.PathLike) -> Path:
    """Write a run's folder, the same files ``ucat-twin run`` writes and ``ucat-twin report`` reads.

    Args:
        result: a :class:`~ucat_twin.sim.loop.RunResult` (of :func:`run` or ``Simulation.run``).
        folder: the run folder to write (``metrics.json`` and ``log.csv``; made if missing). Both
            files are written atomically, together.

    Returns:
        the folder as a Path.

    Example::

        >>> import tempfile, ucat_twin
        >>> r = ucat_twin.run("nominal_pid", duration=1.0, scene=False)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     out = ucat_twin.write_run(r, f"{tmp}/nominal_pid")
        ...     sorted(p.name for p in out.iterdir())
        ['log.csv', 'metrics.json']
    """
    from ucat_twin.sim.loop import RunResult
    from ucat_twin.sim.runfolder import write_run as write

    if not isinstance(result, RunResult):
        raise ConfigError(f"result = {type(result).__name__} is invalid; allowed: a RunResult")
    folder = Path(folder)
    write(result, folder)
    return folder


def render_frame(sim, *, width: int = 480, height: int = 270, camera: str | None = None):
    """One image of a Simulation's current state, as the renders draw it (overlays, caption).

    Reads the simulation only (a frame never changes a run's numbers). The OpenGL backend is
    MuJoCo's, chosen when MuJoCo was first imported: set ``MUJOCO_GL=egl`` (headless) before.
    Each call opens a renderer; for many frames use :class:`ucat_twin.viz.frames.FrameRenderer`.

    Args:
        sim: a :class:`~ucat_twin.sim.loop.Simulation` (built with its scene for the pool around).
        width: px, even, in [16, 3840].
        height: px, even, in [16, 3840].
        camera: ``"chase"`` or ``"top"`` (None: the scenario's ``[render] camera``).

    Returns:
        an RGB image, a ``numpy.ndarray`` of shape (height, width, 3) and dtype uint8.

    Example::

        >>> import ucat_twin
        >>> sim = ucat_twin.Simulation(ucat_twin.load_scenario("nominal_smc", duration=1.0))
        >>> for _ in range(50):
        ...     sim.tick()
        >>> img = ucat_twin.render_frame(sim, width=160, height=90)
        >>> img.shape, img.dtype.name, int(img.max()) > 0
        ((90, 160, 3), 'uint8', True)
    """
    from ucat_twin.viz.frames import FrameRenderer
    from ucat_twin.viz.options import RenderOptions

    options = RenderOptions(width=width, height=height, camera=camera)
    with FrameRenderer(sim, options) as frames:
        return frames.render(sim).copy()


def run_campaign(file_or_name, out: str | os.PathLike, *, samples: int | None = None, workers: int | None = None,
                 progress: bool = False):
    """Run a campaign (many varied runs, stored in SQLite, resumable), as ``ucat-twin campaign``.

    Args:
        file_or_name: a campaign TOML file, the name of a shipped one (``scenarios/campaigns``) or
            a Campaign already loaded (``ucat_twin.campaign.spec.load_campaign``).
        out: the campaign's folder (its store ``campaign.sqlite``); samples it holds are skipped.
        samples: how many samples to run (None: the file's).
        workers: worker processes on this machine (None: one per core).
        progress: show a progress bar on stderr.

    Returns:
        a :class:`~ucat_twin.campaign.driver.CampaignRun` (planned, already_done, ran, done,
        errors, simulated_s, wall_s, store).

    Example (not run by the tests: it starts worker processes)::

        import ucat_twin
        done = ucat_twin.run_campaign("fault_time", "runs/fault_time", samples=8, workers=2)
        print(done.done, "of", done.planned, "samples in", done.store)
    """
    from ucat_twin.campaign.driver import run_campaign as run_it
    from ucat_twin.campaign.spec import Campaign, load_campaign, resolve_campaign_path

    if isinstance(file_or_name, Campaign):
        campaign = file_or_name
    elif isinstance(file_or_name, (str, os.PathLike)):
        campaign = load_campaign(resolve_campaign_path(file_or_name), samples)
    else:
        raise ConfigError(f"campaign = {file_or_name!r} is invalid; allowed: a campaign file, a shipped name or a "
                          "Campaign (ucat_twin.campaign.spec.load_campaign)")
    if progress:
        return run_it(campaign, Path(out), samples=samples, workers=workers, progress=True)
    with open(os.devnull, "w") as quiet:
        return run_it(campaign, Path(out), samples=samples, workers=workers, progress=False, log=quiet)


__all__ = ["load_scenario", "scenario_from_dict", "run", "write_run", "render_frame", "run_campaign"]
