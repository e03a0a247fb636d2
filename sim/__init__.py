"""omnituner's simulation core: the robot of Safavi et al. (2005), its plants,
its digital PD controller, step-response metrics and wheel run-out. No GUI here.

    from sim import simulate, load_preset
    result = simulate(load_preset("robopersia-2005", ["plant.model=exact"]))
"""

from .config import (
    Config,
    ControllerConfig,
    MotorConfig,
    PDGains,
    PlantConfig,
    RobotConfig,
    StepConfig,
    apply_overrides,
    from_dict,
    to_dict,
    with_gains,
)
from .errors import ConfigError, LogError, OmnitunerError, PresetError, SingularLayoutError
from .metrics import AxisMetrics
from .presets import builtin_names, load_preset, read_preset
from .simulate import BatchResult, SimResult, simulate, simulate_batch

__all__ = [
    "AxisMetrics",
    "BatchResult",
    "Config",
    "ConfigError",
    "LogError",
    "ControllerConfig",
    "MotorConfig",
    "OmnitunerError",
    "PDGains",
    "PlantConfig",
    "PresetError",
    "RobotConfig",
    "SimResult",
    "SingularLayoutError",
    "StepConfig",
    "apply_overrides",
    "builtin_names",
    "from_dict",
    "load_preset",
    "read_preset",
    "simulate",
    "simulate_batch",
    "to_dict",
    "with_gains",
]
