"""jaxhex: a hexapod on elastic rods as a differentiable, jit-compiled ODE.

Importing jaxhex enables float64 in JAX (`jax_enable_x64`): the model's displacements
(µm) and modal frequencies (kHz) need it. On jaxlib 0.10.0–0.11.0 it also sets
`PJRT_NPROC=1` (one XLA CPU worker thread) unless the environment gives a value: those
releases can hang when batched matrix factorisations run side by side
(`jaxhex._runtime`).

The public names below are imported when first used (`jaxhex.simulate` imports the
simulation and JAX with it): `import jaxhex` itself is quick, so that the command line
answers `--help` and installs its Ctrl-C handler before JAX loads. If JAX is not yet
imported, float64 is switched on through `JAX_ENABLE_X64=1` in the environment, which
JAX reads when it loads (and which processes started from this one inherit).
"""

from typing import TYPE_CHECKING

from ._base import _runtime

_runtime.command_line_interrupts()  # only in the `jaxhex` command's own process
_runtime.configure_cpu_threads()  # before JAX starts its CPU client
_runtime.enable_x64()

# The public API: these imports run when a name is first used (`__getattr__` below
# reads this block); type checkers and the API docs read them as written.
if TYPE_CHECKING:
    from ._base._errors import ConfigError as ConfigError
    from ._base._errors import FitError as FitError
    from ._base._errors import InputError as InputError
    from ._base._errors import OutputError as OutputError
    from ._base._errors import RecordError as RecordError
    from ._base._frames import to_dataframe as to_dataframe
    from ._base._frames import to_xarray as to_xarray
    from ._base._version import __version__ as __version__
    from ._data._config import config_from_dict as config_from_dict
    from ._data._config import load_config as load_config
    from ._data._config import load_prototype as load_prototype
    from ._data._config import prototype_path as prototype_path
    from ._data._config import record_model as record_model
    from ._data._examples import data_dir as data_dir
    from ._data._examples import example_config as example_config
    from ._data._examples import example_names as example_names
    from ._data._examples import example_record as example_record
    from ._data._io import atomic_path as atomic_path
    from ._data._io import json_ready as json_ready
    from ._data._io import load_npz as load_npz
    from ._data._io import read_trajectory_csv as read_trajectory_csv
    from ._data._io import save_figure as save_figure
    from ._data._io import save_npz as save_npz
    from ._data._io import write_json as write_json
    from ._data._io import write_trajectory_csv as write_trajectory_csv
    from ._data._plot import plot_fit as plot_fit
    from ._data._plot import plot_modes as plot_modes
    from ._data._plot import plot_profile as plot_profile
    from ._data._plot import plot_spectrum as plot_spectrum
    from ._data._plot import plot_sweep as plot_sweep
    from ._data._plot import plot_trajectory as plot_trajectory
    from ._data._plot import residual_spectrum as residual_spectrum
    from ._data._plot_modal import plot_stabilization as plot_stabilization
    from ._data._records import Record as Record
    from ._data._records import load_record as load_record
    from ._data._records import write_record as write_record
    from ._data._save_config import config_to_dict as config_to_dict
    from ._data._save_config import save_config as save_config
    from ._data._toml import toml_dumps as toml_dumps
    from ._identification._design import DesignSpace as DesignSpace
    from ._identification._design import ExperimentDesign as ExperimentDesign
    from ._identification._design import optimise_design as optimise_design
    from ._identification._design_check import DesignReport as DesignReport
    from ._identification._design_check import check_design as check_design
    from ._identification._design_check import design_experiment as design_experiment
    from ._identification._design_check import record_errors as record_errors
    from ._identification._ensemble import EnsembleFuzzyNumbers as EnsembleFuzzyNumbers
    from ._identification._ensemble import EnsembleIdentification as EnsembleIdentification
    from ._identification._ensemble import ensemble_fuzzy_numbers as ensemble_fuzzy_numbers
    from ._identification._ensemble import identify_ensemble as identify_ensemble
    from ._identification._free import FreeParameter as FreeParameter
    from ._identification._free import free_parameters as free_parameters
    from ._identification._free import parse_free as parse_free
    from ._identification._identify import identify as identify
    from ._identification._modal_bound import ModalBound as ModalBound
    from ._identification._modal_bound import modal_bound as modal_bound
    from ._identification._modal_bound import modal_residues as modal_residues
    from ._identification._modal_id import MeasuredModes as MeasuredModes
    from ._identification._modal_id import modal_identify as modal_identify
    from ._identification._outcome import Outcome as Outcome
    from ._identification._problem import predict_records as predict_records
    from ._identification._profile import Profile as Profile
    from ._identification._profile import profile as profile
    from ._identification._reduction_check import reduction_shift as reduction_shift
    from ._identification._result import FitOptions as FitOptions
    from ._identification._result import Identification as Identification
    from ._identification._result import write_identification_json as write_identification_json
    from ._identification._rodtest import RodTest as RodTest
    from ._identification._rodtest import RodTestLevel as RodTestLevel
    from ._identification._rodtest import rodtest as rodtest
    from ._identification._rodtest import rodtest_truths as rodtest_truths
    from ._identification._static_test import StaticFit as StaticFit
    from ._identification._static_test import StaticTests as StaticTests
    from ._identification._static_test import StaticTestsError as StaticTestsError
    from ._identification._static_test import classify as classify
    from ._identification._static_test import fit_static_tests as fit_static_tests
    from ._identification._static_test import load_static_tests as load_static_tests
    from ._identification._static_test import read_static_fit_json as read_static_fit_json
    from ._identification._static_test import write_static_fit_json as write_static_fit_json
    from ._physics._damper import DampedHexapod as DampedHexapod
    from ._physics._damper import DampedState as DampedState
    from ._physics._damper import DamperState as DamperState
    from ._physics._damper import InertialDamper as InertialDamper
    from ._physics._damper import assemble_linear_damped as assemble_linear_damped
    from ._physics._damper import attachment_matrix as attachment_matrix
    from ._physics._damper import den_hartog as den_hartog
    from ._physics._damper import tmd_receptance as tmd_receptance
    from ._physics._excitation import AbstractSignal as AbstractSignal
    from ._physics._excitation import Delayed as Delayed
    from ._physics._excitation import Excitation as Excitation
    from ._physics._excitation import HalfSine as HalfSine
    from ._physics._excitation import Harmonic as Harmonic
    from ._physics._excitation import Sampled as Sampled
    from ._physics._excitation import Step as Step
    from ._physics._excitation import Sum as Sum
    from ._physics._excitation import Tap as Tap
    from ._physics._excitation import Zero as Zero
    from ._physics._excitation import excitation_from_dicts as excitation_from_dicts
    from ._physics._excitation import impulse as impulse
    from ._physics._excitation import packet as packet
    from ._physics._excitation import signal_from_dict as signal_from_dict
    from ._physics._fuzzy import MembershipFit as MembershipFit
    from ._physics._fuzzy import TriangularFuzzyNumber as TriangularFuzzyNumber
    from ._physics._fuzzy import alpha_cut_of_samples as alpha_cut_of_samples
    from ._physics._fuzzy import centroid_of_samples as centroid_of_samples
    from ._physics._fuzzy import fit_membership as fit_membership
    from ._physics._fuzzy import smooth_triangular as smooth_triangular
    from ._physics._fuzzy import trapezoidal as trapezoidal
    from ._physics._fuzzy import triangular as triangular
    from ._physics._geometry import Geometry as Geometry
    from ._physics._geometry import inverse_jacobian as inverse_jacobian
    from ._physics._geometry import jacobian as jacobian
    from ._physics._geometry import joint_velocities as joint_velocities
    from ._physics._geometry import octahedron as octahedron
    from ._physics._geometry import principal_stiffness_axes as principal_stiffness_axes
    from ._physics._geometry import rod_extension_exact as rod_extension_exact
    from ._physics._geometry import rod_extension_exact_from_pose as rod_extension_exact_from_pose
    from ._physics._geometry import six_six_layout as six_six_layout
    from ._physics._geometry import stiffness_matrix as stiffness_matrix
    from ._physics._geometry import twist_from_rod_rates as twist_from_rod_rates
    from ._physics._linear import LinearSystem as LinearSystem
    from ._physics._linear import assemble_linear as assemble_linear
    from ._physics._model import AbstractHexapod as AbstractHexapod
    from ._physics._model import Hexapod as Hexapod
    from ._physics._model import State as State
    from ._physics._observation import ROD_KINDS as ROD_KINDS
    from ._physics._observation import Observation as Observation
    from ._physics._observation import RodSensor as RodSensor
    from ._physics._observation import Sensor as Sensor
    from ._physics._observation import pose_channels as pose_channels
    from ._physics._observation import predict_channels as predict_channels
    from ._physics._observation import rod_readings as rod_readings
    from ._physics._observation import sensor_readings as sensor_readings
    from ._physics._parameters import PARAMETER_NAMES as PARAMETER_NAMES
    from ._physics._parameters import PARAMETERS as PARAMETERS
    from ._physics._parameters import ParameterInfo as ParameterInfo
    from ._physics._parameters import apply_parameters as apply_parameters
    from ._physics._parameters import parameter_unit as parameter_unit
    from ._physics._parameters import parameter_value as parameter_value
    from ._physics._parameters import set_parameter as set_parameter
    from ._physics._parameters import truth_value as truth_value
    from ._physics._platform import PlatformState as PlatformState
    from ._physics._platform import RigidPlatform as RigidPlatform
    from ._physics._rods._band_reduced import BandReducedRodModel as BandReducedRodModel
    from ._physics._rods._bending import BendingRodModel as BendingRodModel
    from ._physics._rods._bending import BendingState as BendingState
    from ._physics._rods._bending import bending_frequencies as bending_frequencies
    from ._physics._rods._bending import lateral_normals as lateral_normals
    from ._physics._rods._bending import lateral_reaction as lateral_reaction
    from ._physics._rods._printed import PrintedRodModel as PrintedRodModel
    from ._physics._rods._printed import PrintedRodState as PrintedRodState
    from ._physics._rods._rod import RodInputs as RodInputs
    from ._physics._rods._rod import Rods as Rods
    from ._physics._rods._rod import RodState as RodState
    from ._physics._rods._rod import modulus_from_stiffness as modulus_from_stiffness
    from ._physics._rods._rod import stiffness_from_modulus as stiffness_from_modulus
    from ._physics._rods._rod import w1_continuum as w1_continuum
    from ._physics._rods._rod import w1_transfer as w1_transfer
    from ._physics._rods._rod_models import AbstractModalRodModel as AbstractModalRodModel
    from ._physics._rods._rod_models import AbstractRodModel as AbstractRodModel
    from ._physics._rods._rod_models import ConsistentRodModel as ConsistentRodModel
    from ._physics._rods._rod_models import ModalBlocks as ModalBlocks
    from ._physics._rods._static_correction import (
        StaticCorrectionRodModel as StaticCorrectionRodModel,
    )
    from ._physics._rotation import quaternion_to_matrix as quaternion_to_matrix
    from ._physics._rotation import quaternion_to_vector as quaternion_to_vector
    from ._physics._rotation import rotation_matrix_from_vector as rotation_matrix_from_vector
    from ._physics._rotation import vector_to_quaternion as vector_to_quaternion
    from ._physics._stiffness import AbstractStiffness as AbstractStiffness
    from ._physics._stiffness import FuzzyStiffness as FuzzyStiffness
    from ._physics._stiffness import LinearStiffness as LinearStiffness
    from ._solution._discrete import LinearDiscretisation as LinearDiscretisation
    from ._solution._discrete import discretise as discretise
    from ._solution._discrete import simulate_linear as simulate_linear
    from ._solution._modal import FrequencyResponse as FrequencyResponse
    from ._solution._modal import Modes as Modes
    from ._solution._modal import coordinate_labels as coordinate_labels
    from ._solution._modal import frf as frf
    from ._solution._modal import modes as modes
    from ._solution._reduction import AbstractModalReduction as AbstractModalReduction
    from ._solution._reduction import BandReduction as BandReduction
    from ._solution._reduction import FullModel as FullModel
    from ._solution._reduction import ReductionChoice as ReductionChoice
    from ._solution._rig import AbstractSetup as AbstractSetup
    from ._solution._rig import RigSetup as RigSetup
    from ._solution._rig import RobotSetup as RobotSetup
    from ._solution._rig import RodRig as RodRig
    from ._solution._rig import simulate_rig as simulate_rig
    from ._solution._simulate import SimulationError as SimulationError
    from ._solution._simulate import Trajectory as Trajectory
    from ._solution._simulate import default_solver as default_solver
    from ._solution._simulate import simulate as simulate
    from ._solution._split_solver import SplitExponential as SplitExponential
    from ._solution._split_solver import SplitState as SplitState
    from ._solution._state_space import StateSpace as StateSpace
    from ._solution._state_space import to_state_space as to_state_space
    from ._solution._stop import StopDrive as StopDrive
    from ._solution._stop import stop_ode_rhs as stop_ode_rhs
    from ._solution._stop import stop_response as stop_response
    from ._solution._stop import stop_response_printed as stop_response_printed
    from ._solution._stop import stop_settling_time as stop_settling_time
    from ._solution._switched_solver import SwitchedExponential as SwitchedExponential
    from ._sweeps._members import FuzzyParameter as FuzzyParameter
    from ._sweeps._members import evaluate_members as evaluate_members
    from ._sweeps._sweep import SweepResult as SweepResult
    from ._sweeps._sweep import alpha_level_optimisation as alpha_level_optimisation
    from ._sweeps._sweep import fuzzy_sweep as fuzzy_sweep

del TYPE_CHECKING  # not a public name


def _exports() -> dict[str, tuple[str, str]]:
    """Public name -> (module, name in it), read from the `TYPE_CHECKING` block above
    (a regular expression over its `from .module import name as name` lines: `ast`
    would cost more than the rest of `import jaxhex`; tests/test_hardening.py checks
    the two agree)."""
    import re
    from pathlib import Path

    text = Path(__file__).read_text(encoding="utf-8")
    block = text[text.index("if TYPE_CHECKING:") : text.index("def _exports")]
    found = re.findall(r"from (\.[\w.]+) import \(?\s*(\w+) as (\w+)", block)
    return {alias: (module, name) for module, name, alias in found}


_EXPORTS = _exports()


def __getattr__(name: str):
    """Import a public name on first use (PEP 562) and keep it."""
    try:
        module, attribute = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'jaxhex' has no attribute {name!r}") from None
    import importlib

    _runtime.enable_x64()  # in case JAX was imported, then configured, in between
    value = getattr(importlib.import_module(module, __name__), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
