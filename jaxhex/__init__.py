"""jaxhex: a hexapod on elastic rods as a differentiable, jit-compiled ODE.

Importing jaxhex enables float64 in JAX (`jax_enable_x64`): the model's displacements
(µm) and modal frequencies (kHz) need it. On jaxlib 0.10.0–0.11.0 it also sets
`PJRT_NPROC=1` (one XLA CPU worker thread) unless the environment gives a value: those
releases can hang when batched matrix factorisations run side by side
(`jaxhex._runtime`).
"""

from . import _runtime

_runtime.configure_cpu_threads()  # before JAX starts its CPU client

import jax as _jax  # noqa: E402

_jax.config.update("jax_enable_x64", True)

from ._bending import BendingRodModel as BendingRodModel  # noqa: E402
from ._bending import BendingState as BendingState
from ._bending import bending_frequencies as bending_frequencies
from ._bending import lateral_normals as lateral_normals
from ._bending import lateral_reaction as lateral_reaction
from ._config import config_from_dict as config_from_dict
from ._config import load_config as load_config
from ._config import load_prototype as load_prototype
from ._config import prototype_path as prototype_path
from ._config import record_model as record_model
from ._damper import DampedHexapod as DampedHexapod
from ._damper import DampedState as DampedState
from ._damper import DamperState as DamperState
from ._damper import InertialDamper as InertialDamper
from ._damper import assemble_linear_damped as assemble_linear_damped
from ._damper import attachment_matrix as attachment_matrix
from ._damper import den_hartog as den_hartog
from ._damper import tmd_receptance as tmd_receptance
from ._design import DesignSpace as DesignSpace
from ._design import ExperimentDesign as ExperimentDesign
from ._design import optimise_design as optimise_design
from ._design_check import DesignReport as DesignReport
from ._design_check import check_design as check_design
from ._design_check import design_experiment as design_experiment
from ._design_check import record_errors as record_errors
from ._discrete import LinearDiscretisation as LinearDiscretisation
from ._discrete import discretise as discretise
from ._discrete import simulate_linear as simulate_linear
from ._ensemble import EnsembleFuzzyNumbers as EnsembleFuzzyNumbers
from ._ensemble import EnsembleIdentification as EnsembleIdentification
from ._ensemble import ensemble_fuzzy_numbers as ensemble_fuzzy_numbers
from ._ensemble import identify_ensemble as identify_ensemble
from ._errors import ConfigError as ConfigError
from ._errors import FitError as FitError
from ._errors import InputError as InputError
from ._errors import OutputError as OutputError
from ._errors import RecordError as RecordError
from ._examples import data_dir as data_dir
from ._examples import example_config as example_config
from ._examples import example_names as example_names
from ._examples import example_record as example_record
from ._excitation import AbstractSignal as AbstractSignal
from ._excitation import Delayed as Delayed
from ._excitation import Excitation as Excitation
from ._excitation import HalfSine as HalfSine
from ._excitation import Harmonic as Harmonic
from ._excitation import Sampled as Sampled
from ._excitation import Step as Step
from ._excitation import Sum as Sum
from ._excitation import Tap as Tap
from ._excitation import Zero as Zero
from ._excitation import excitation_from_dicts as excitation_from_dicts
from ._excitation import impulse as impulse
from ._excitation import packet as packet
from ._excitation import signal_from_dict as signal_from_dict
from ._fuzzy import MembershipFit as MembershipFit
from ._fuzzy import TriangularFuzzyNumber as TriangularFuzzyNumber
from ._fuzzy import alpha_cut_of_samples as alpha_cut_of_samples
from ._fuzzy import centroid_of_samples as centroid_of_samples
from ._fuzzy import fit_membership as fit_membership
from ._fuzzy import smooth_triangular as smooth_triangular
from ._fuzzy import trapezoidal as trapezoidal
from ._fuzzy import triangular as triangular
from ._geometry import Geometry as Geometry
from ._geometry import inverse_jacobian as inverse_jacobian
from ._geometry import jacobian as jacobian
from ._geometry import joint_velocities as joint_velocities
from ._geometry import octahedron as octahedron
from ._geometry import principal_stiffness_axes as principal_stiffness_axes
from ._geometry import rod_extension_exact as rod_extension_exact
from ._geometry import rod_extension_exact_from_pose as rod_extension_exact_from_pose
from ._geometry import six_six_layout as six_six_layout
from ._geometry import stiffness_matrix as stiffness_matrix
from ._geometry import twist_from_rod_rates as twist_from_rod_rates
from ._identification import FitOptions as FitOptions
from ._identification import Identification as Identification
from ._identification import write_identification_json as write_identification_json
from ._identify import identify as identify
from ._io import atomic_path as atomic_path
from ._io import json_ready as json_ready
from ._io import load_npz as load_npz
from ._io import read_trajectory_csv as read_trajectory_csv
from ._io import save_figure as save_figure
from ._io import save_npz as save_npz
from ._io import write_json as write_json
from ._io import write_trajectory_csv as write_trajectory_csv
from ._linear import LinearSystem as LinearSystem
from ._linear import assemble_linear as assemble_linear
from ._members import FuzzyParameter as FuzzyParameter
from ._members import evaluate_members as evaluate_members
from ._modal import FrequencyResponse as FrequencyResponse
from ._modal import Modes as Modes
from ._modal import coordinate_labels as coordinate_labels
from ._modal import frf as frf
from ._modal import modes as modes
from ._model import AbstractHexapod as AbstractHexapod
from ._model import Hexapod as Hexapod
from ._model import State as State
from ._observation import ROD_KINDS as ROD_KINDS
from ._observation import Observation as Observation
from ._observation import RodSensor as RodSensor
from ._observation import Sensor as Sensor
from ._observation import pose_channels as pose_channels
from ._observation import predict_channels as predict_channels
from ._observation import rod_readings as rod_readings
from ._observation import sensor_readings as sensor_readings
from ._outcome import Outcome as Outcome
from ._parameters import PARAMETER_NAMES as PARAMETER_NAMES
from ._parameters import PARAMETERS as PARAMETERS
from ._parameters import ParameterInfo as ParameterInfo
from ._parameters import apply_parameters as apply_parameters
from ._parameters import parameter_unit as parameter_unit
from ._parameters import parameter_value as parameter_value
from ._parameters import set_parameter as set_parameter
from ._parameters import truth_value as truth_value
from ._platform import PlatformState as PlatformState
from ._platform import RigidPlatform as RigidPlatform
from ._plot import plot_fit as plot_fit
from ._plot import plot_modes as plot_modes
from ._plot import plot_sweep as plot_sweep
from ._plot import plot_trajectory as plot_trajectory
from ._printed import PrintedRodModel as PrintedRodModel
from ._printed import PrintedRodState as PrintedRodState
from ._problem import FreeParameter as FreeParameter
from ._problem import parse_free as parse_free
from ._problem import predict_records as predict_records
from ._profile import Profile as Profile
from ._profile import profile as profile
from ._records import Record as Record
from ._records import load_record as load_record
from ._records import write_record as write_record
from ._rig import AbstractSetup as AbstractSetup
from ._rig import RigSetup as RigSetup
from ._rig import RobotSetup as RobotSetup
from ._rig import RodRig as RodRig
from ._rig import simulate_rig as simulate_rig
from ._rod import RodInputs as RodInputs
from ._rod import Rods as Rods
from ._rod import RodState as RodState
from ._rod import modulus_from_stiffness as modulus_from_stiffness
from ._rod import stiffness_from_modulus as stiffness_from_modulus
from ._rod import w1_continuum as w1_continuum
from ._rod import w1_transfer as w1_transfer
from ._rod_models import AbstractModalRodModel as AbstractModalRodModel
from ._rod_models import AbstractRodModel as AbstractRodModel
from ._rod_models import ConsistentRodModel as ConsistentRodModel
from ._rod_models import ModalBlocks as ModalBlocks
from ._rodtest import RodTest as RodTest
from ._rodtest import RodTestLevel as RodTestLevel
from ._rodtest import rodtest as rodtest
from ._rodtest import rodtest_truths as rodtest_truths
from ._rotation import quaternion_to_matrix as quaternion_to_matrix
from ._rotation import quaternion_to_vector as quaternion_to_vector
from ._rotation import rotation_matrix_from_vector as rotation_matrix_from_vector
from ._rotation import vector_to_quaternion as vector_to_quaternion
from ._save_config import config_to_dict as config_to_dict
from ._save_config import save_config as save_config
from ._simulate import SimulationError as SimulationError
from ._simulate import Trajectory as Trajectory
from ._simulate import default_solver as default_solver
from ._simulate import simulate as simulate
from ._split_solver import SplitExponential as SplitExponential
from ._split_solver import SplitState as SplitState
from ._static_correction import StaticCorrectionRodModel as StaticCorrectionRodModel
from ._static_test import StaticFit as StaticFit
from ._static_test import StaticTests as StaticTests
from ._static_test import StaticTestsError as StaticTestsError
from ._static_test import classify as classify
from ._static_test import fit_static_tests as fit_static_tests
from ._static_test import load_static_tests as load_static_tests
from ._static_test import read_static_fit_json as read_static_fit_json
from ._static_test import write_static_fit_json as write_static_fit_json
from ._stiffness import AbstractStiffness as AbstractStiffness
from ._stiffness import FuzzyStiffness as FuzzyStiffness
from ._stiffness import LinearStiffness as LinearStiffness
from ._stop import StopDrive as StopDrive
from ._stop import stop_ode_rhs as stop_ode_rhs
from ._stop import stop_response as stop_response
from ._stop import stop_response_printed as stop_response_printed
from ._stop import stop_settling_time as stop_settling_time
from ._sweep import SweepResult as SweepResult
from ._sweep import alpha_level_optimisation as alpha_level_optimisation
from ._sweep import fuzzy_sweep as fuzzy_sweep
from ._switched_solver import SwitchedExponential as SwitchedExponential
from ._toml import toml_dumps as toml_dumps


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxhex")
    except PackageNotFoundError:  # imported from a source tree that was never installed
        return "0+unknown"


__version__ = _version()
"""The installed version, from the package metadata (set in `pyproject.toml`)."""
