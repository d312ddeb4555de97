"""ftfc: an open fault-tolerant flight control testbed.

The paper's method (Design of Fault Tolerant Flight Control System): banks of unknown input
observers detect and isolate sensor and actuator faults (eq. 11-27), redundant sensors take over
by switching and the remaining actuators of a channel by gain redistribution (section 3.1). The
designs fly on the paper's linear model (eq. 30-32) or closed-loop against the nonlinear JSBSim
B747.

Typical use::

    import ftfc
    model = ftfc.paper_model()
    observer, info = ftfc.design_uio(model.A, model.C, model.B[:, [0]], [-10.0] * 4)
    bank, bank_info = ftfc.sensor_bank(model, -10.0)
    result = ftfc.run_scenario(ftfc.load_scenario("scenarios/paper_sensor_fault.toml"))
"""

__version__ = "0.1.0"

# The public names, imported on first use (PEP 562): `import ftfc` stays light, so a campaign
# worker that only flies a design does not import the design tools (scipy.signal, control).
_EXPORTS = {
    "actuator_bank": "fdi.banks", "sensor_bank": "fdi.banks",
    "stack_observers": "fdi.banks",
    "ClosedLoopDesign": "ftc.closed_loop", "design_closed_loop": "ftc.closed_loop",
    "export_design": "ftc.closed_loop",
    "OutputFeedback": "ftc.lqr", "lqr_design": "ftc.lqr", "state_feedback": "ftc.lqr",
    "output_feedback": "ftc.lqr",
    "SignatureTable": "fdi.signature", "fault_signature": "fdi.signature",
    "UIOInfo": "fdi.uio", "UnknownInputObserver": "fdi.uio", "design_uio": "fdi.uio",
    "FaultSpec": "core.faults", "LinearModel": "core.models", "paper_model": "core.models",
    "RunResult": "experiment.runner", "build_design": "experiment.build", "run_linear_batch": "experiment.runner",
    "run_scenario": "experiment.runner", "Scenario": "experiment.scenarios", "load_scenario": "experiment.scenarios",
    "RunSpec": "loop.outcome", "simulate_linear": "loop.batch",
}
_EXPORTS.update({name: "core.errors" for name in (
    "AircraftError", "CampaignError", "DesignError", "FtfcError", "LinearisationError",
    "ModelError", "ReportError", "ScenarioError", "SimulationError", "TrimError")})


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'ftfc' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = [
    "__version__",
    "LinearModel", "paper_model",
    "design_uio", "UnknownInputObserver", "UIOInfo",
    "sensor_bank", "actuator_bank", "stack_observers",
    "fault_signature", "SignatureTable",
    "lqr_design", "state_feedback", "output_feedback", "OutputFeedback",
    "design_closed_loop", "ClosedLoopDesign", "export_design",
    "FaultSpec", "RunSpec", "simulate_linear",
    "Scenario", "load_scenario", "build_design", "run_scenario", "run_linear_batch", "RunResult",
    "FtfcError", "ModelError", "DesignError", "ScenarioError", "TrimError", "LinearisationError",
    "AircraftError", "SimulationError", "CampaignError", "ReportError",
]
