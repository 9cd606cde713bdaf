"""twomass: torsional-vibration control of two-mass drives.

Hori's comparison of the fast disturbance observer (resonance ratio control)
and the slow disturbance observer, both designed with Manabe's polynomial.

Core modules (pure numerics, no UI): :mod:`twomass.plant`, :mod:`twomass.cdm`,
:mod:`twomass.observer`, :mod:`twomass.design`, :mod:`twomass.loops`.
"""
from . import cdm
from .design import (FastDesign, PIDesign, SlowDesign, design_fast, design_pi, design_slow)
from .loops import ClosedLoop, Margins, closed_loop
from .observer import DisturbanceObserver
from .plant import TwoMassPlant

__version__ = "0.1.0"

__all__ = ["TwoMassPlant", "DisturbanceObserver", "FastDesign", "SlowDesign", "PIDesign",
           "design_fast", "design_slow", "design_pi", "ClosedLoop", "Margins", "closed_loop",
           "cdm"]

from .scenario import Scenario, ScenarioError  # noqa: E402
from .simulate import (SimResult, compute_metrics, simulate, simulate_batch,  # noqa: E402
                       simulation_steps, warmup)

__all__ += ["Scenario", "ScenarioError", "SimResult", "simulate", "simulate_batch", "compute_metrics",
            "warmup", "simulation_steps"]

from . import sampled  # noqa: E402
from .robustness import RobustnessMap, robustness_map  # noqa: E402
from .sampled import SampledLoop, sampled_loop  # noqa: E402

__all__ += ["robustness_map", "RobustnessMap", "sampled_loop", "SampledLoop", "sampled"]

from .compare import MetricVerdict, compare_observers  # noqa: E402

__all__ += ["compare_observers", "MetricVerdict"]

from . import stability  # noqa: E402
from .stability import LoopStability, loop_stability, torque_shortfall  # noqa: E402

__all__ += ["stability", "loop_stability", "LoopStability", "torque_shortfall"]

from .identification import Identification, identify, measured_margins  # noqa: E402
from .measurement import FrequencyResponse, MeasurementError, read_measurement  # noqa: E402

__all__ += ["identify", "Identification", "measured_margins", "read_measurement",
            "FrequencyResponse", "MeasurementError"]

from . import tolerance  # noqa: E402
from .tolerance import MonteCarloResult, monte_carlo, sweep  # noqa: E402

__all__ += ["tolerance", "sweep", "monte_carlo", "MonteCarloResult"]
