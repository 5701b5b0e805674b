"""What a scenario describes, built: its twin (plant) and its fault-tolerant controller."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ucat_twin.core.paramsets import parameter_set  # at import: its SciPy import precedes any run output
from ucat_twin.core.params import AllocationParams, FilterParams, FinParams, GuidanceParams, SimParams, WaterParams


def _twin_arguments(scenario, *, scene: bool = True, parameters=None, robot=None) -> dict:
    """The Twin keyword arguments that a scenario describes (build_twin's, without ``model``)."""
    s = scenario
    pset = parameters if parameters is not None else parameter_set(s.model.parameters)  # [model] parameters
    hull = replace(pset.hull, net_buoyancy=s.water.net_buoyancy)
    fin = replace(pset.fin if robot is None else robot.fin_params(pset.fin), a_max=s.controller.a_max)
    sim = SimParams(timestep=s.sim.timestep, control_period=s.sim.control_period)
    eta0 = None if s.initial.eta is None else np.asarray(s.initial.eta, dtype=float)
    return dict(
        hull=hull,
        fin=fin,
        sim=sim,
        sensors=s.sensors,  # the [sensors] section is a SensorParams
        current=tuple(s.water.current),
        seed=s.seed,
        eta0=eta0,
        scene=s.scene.kind if scene else False,  # the scenario's [scene] kind; False: the robot alone
        model_path=s.model.path,
    )


def build_twin(scenario, *, scene: bool = True, parameters=None, model=None, robot=None):
    """The physical twin that a scenario describes (parameters from ucat_twin.core.params, overridden
    by the scenario's fields). ``parameters``: a ucat_twin.core.paramsets.ParameterSet to use instead
    of the scenario's named set (sensitivity studies: a set with varied uncertain values).
    ``model``: an MjModel compiled from the same arguments, to share (lockstep batches).
    ``robot``: a :class:`ucat_twin.core.robot.RobotDescription` whose fin geometry (psi_f, hinge
    points, blades) replaces the parameter set's (None: the set's own, U-CAT's)."""
    from ucat_twin.plant.twin import Twin

    # model: a lockstep batch's shared model (ucat_twin.sim.engine), compiled from the same key
    return Twin(**_twin_arguments(scenario, scene=scene, parameters=parameters, robot=robot), model=model)


def twin_model_key(scenario, *, scene: bool = True, parameters=None) -> str:
    """The :attr:`Twin.model_key <ucat_twin.plant.twin.Twin.model_key>` of the twin that
    ``build_twin(scenario, scene=scene, parameters=parameters)`` would build, without compiling
    anything: scenarios with equal keys (and equal control periods) can share one lockstep engine
    (the campaign runner groups its samples by it)."""
    from ucat_twin.plant.mjcf import model_key

    a = _twin_arguments(scenario, scene=scene, parameters=parameters)
    # Twin's key arguments (Twin.__init__: key_args) with build_twin's water (the default) and no rig
    return model_key(hull=a["hull"], fin=a["fin"], water=WaterParams(), sim=a["sim"], scene=a["scene"],
                     model_path=a["model_path"], rig=False)


def controller_model_of(scenario):
    """The controller's model that a scenario describes (ucat_twin.control.nominal_model.controller_model
    of ``[controller] nominal_model`` and ``nominal_scale`` on its ``[model] parameters`` set): from the
    scenario's fields only, so a plant drawn from its uncertainty box (build_twin's ``parameters``)
    never moves it. None when its law takes no model."""
    from ucat_twin.control.nominal_model import controller_model
    from ucat_twin.sim.scenario import law_takes_model

    c = scenario.controller
    if not law_takes_model(c.type):
        return None
    return controller_model(c.nominal_model, scenario.model.parameters, c.nominal_scale)


def nominal_model_record(scenario) -> dict | None:
    """metrics.json's ``nominal_model``: what the controller believes (None when its law takes no
    model): the choice (``model``), the parameter set it was built from (``set``: for plant, the
    scenario's; rigid is that set's rigid body), the non-unit ``scale`` factors and the model's numbers
    (NominalModel.summary: M's diagonal, damping, net buoyancy, BG)."""
    m = controller_model_of(scenario)
    if m is None:
        return None
    c = scenario.controller
    from_set = scenario.model.parameters if c.nominal_model in ("plant", "rigid") else c.nominal_model
    return {"model": c.nominal_model, "set": from_set, "scale": c.nominal_scale.changed(), **m.summary()}


def nominal_model_note(scenario) -> str:
    """A short text for listings: "plant = derived", "lab_sim", "rigid (derived)", with the scale
    factors that are not 1; "" when the law takes no model."""
    rec = nominal_model_record(scenario)
    if rec is None:
        return ""
    text = {"plant": f"plant = {rec['set']}", "rigid": f"rigid ({rec['set']})"}.get(rec["model"], rec["model"])
    if rec["scale"]:
        text += " x " + ", ".join(f"{k}={v:g}" for k, v in rec["scale"].items())
    return text


def build_controller(scenario, *, robot=None):
    """The fault-tolerant controller that a scenario describes; every period in it (control law,
    guidance, command filters, detector) is the scenario's control period. ``robot``: a
    :class:`ucat_twin.core.robot.RobotDescription` whose psi_f and Eq. 5 moment arms the allocation
    uses (None: U-CAT's, the AllocationParams defaults)."""
    from ucat_twin.control.controller import FaultTolerantController
    from ucat_twin.control.guidance import Guidance
    from ucat_twin.control.laws import controller_options

    s = scenario
    c = s.controller
    takes = controller_options(c.type)  # the keyword options of the law (a law registered from Python too)
    options: dict = {}
    if "dofs" in takes:
        options["dofs"] = tuple(c.dofs)
    if c.type == "open_loop":
        options = {"tau": tuple(c.tau)}
    if c.gains is not None:  # [controller.pid] / [controller.smc] over Tables 4 / 5
        options["gains"] = c.gains
    if "model" in takes:  # the designer's belief: [controller] nominal_model / nominal_scale, never the plant drawn
        options["model"] = controller_model_of(s)
    fin = replace(FinParams(), a_max=c.a_max)
    return FaultTolerantController(
        c.type,
        controller_options=options,
        guidance=Guidance(replace(GuidanceParams(), lookahead_distance=c.lookahead_distance),
                          dt=s.sim.control_period, heading=c.heading),
        allocation_method=c.allocation,
        fin=fin,
        alloc_params=AllocationParams() if robot is None else robot.allocation_params(AllocationParams()),
        filter_params=replace(FilterParams(), dt=s.sim.control_period),
        control_period=s.sim.control_period,
        fault_mode=s.fault_handling.mode,
        detection_delay=s.fault_handling.detection_delay,
    )


__all__ = ["build_twin", "build_controller", "twin_model_key", "controller_model_of", "nominal_model_record",
           "nominal_model_note"]


def build_camera(scenario, model):
    """The onboard camera of a scenario with ``[sensors] position_source = "camera"``
    (ucat_twin.plant.camera.CameraSensor on the twin's compiled pool model; its image noise
    seeded by the scenario's seed)."""
    from ucat_twin.plant.camera import CameraParams, CameraSensor

    params = getattr(scenario.sensors, "camera", None) or CameraParams()
    return CameraSensor(model, params, seed=scenario.seed)
