"""cobot-ik: inverse kinematics of 7-DOF SRS arms (the KUKA LBR iiwa and the like) in JAX."""

from . import _public_paths
from . import objectives as objectives
from . import paper as paper
from ._version import __version__ as __version__
from .arm import closed_form as closed_form
from .arm.analytic import branch_of as branch_of
from .arm.analytic import ik as ik
from .arm.analytic import ik_all as ik_all
from .arm.analytic import swivel_of as swivel_of
from .arm.closed_form import SwivelForm as SwivelForm
from .arm.closed_form import swivel_form as swivel_form
from .arm.feasible import SwivelIntervals as SwivelIntervals
from .arm.feasible import feasible_swivel as feasible_swivel
from .arm.kinematics import dh_angles as dh_angles
from .arm.kinematics import fk as fk
from .arm.kinematics import jacobian as jacobian
from .arm.kinematics import link_frames as link_frames
from .arm.kinematics import manipulability as manipulability
from .arm.kinematics import wrist_center as wrist_center
from .arm.kinematics import wrist_jacobian as wrist_jacobian
from .arm.robot import IIWA7 as IIWA7
from .arm.robot import IIWA14 as IIWA14
from .arm.robot import PAPER_ARM as PAPER_ARM
from .arm.robot import Robot as Robot
from .arm.rotations import euler_zyz as euler_zyz
from .arm.rotations import rotation_error as rotation_error
from .arm.status import FAILURE as FAILURE
from .arm.status import IKSolution as IKSolution
from .arm.status import Status as Status
from .arm.status import describe as describe
from .choice.profiles import SwivelProfile as SwivelProfile
from .choice.profiles import optimize_profile as optimize_profile
from .choice.swivel import Solution as Solution
from .choice.swivel import SwivelGrid as SwivelGrid
from .choice.swivel import SwivelOptimum as SwivelOptimum
from .choice.swivel import optimize_swivel as optimize_swivel
from .choice.swivel import solve as solve
from .choice.swivel import swivel_grid as swivel_grid
from .core.batching import solve_in_chunks as solve_in_chunks
from .figures import view as view
from .files import descriptions as descriptions
from .objectives import limit_cost as limit_cost
from .paths.retiming import Retimed as Retimed
from .paths.retiming import RetimeStatus as RetimeStatus
from .paths.retiming import retime as retime
from .paths.tracking import JointLimitAvoidance as JointLimitAvoidance
from .paths.tracking import ManipulabilityIncrease as ManipulabilityIncrease
from .paths.tracking import TrackResult as TrackResult
from .paths.tracking import track as track
from .paths.trajectory import ArcPath as ArcPath
from .paths.trajectory import LinePath as LinePath
from .paths.trajectory import Path as Path
from .paths.trajectory import SampledPath as SampledPath
from .paths.trajectory import motion_law as motion_law

_public_paths.install(__name__)  # cobot_ik.swivel, ...: the modules of the subpackages
