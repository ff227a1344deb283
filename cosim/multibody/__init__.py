"""Semi-recursive multibody dynamics (seed 001 §II.1, seed 000 §2): a Model read
from a TOML file, and a Simulator whose passes run in a C kernel (kernel.c)
called through cffi.

    from cosim.multibody import load_model, Simulator
    model = load_model(model_path("jib_crane"))
    sim = Simulator(model)
    sim.actuator_forces[:] = sim.static_actuator_forces(model.initial_z)
    sim.step_rk4(1e-3)
"""

from ._build import HERE as KERNEL_DIR  # the kernel C sources (the mechanics FMU compiles them too)
from ._build import KernelBuildError
from .model import Actuator, Body, CutJoint, Joint, Load, Marker, Model, ModelFileError, SpringDamper, load_model
from .simulator import SimulationError, Simulator

__all__ = [
    "load_model",
    "Model",
    "Simulator",
    "ModelFileError",
    "SimulationError",
    "KernelBuildError",
    "KERNEL_DIR",
    "Body",
    "Joint",
    "Marker",
    "SpringDamper",
    "Actuator",
    "Load",
    "CutJoint",
]
