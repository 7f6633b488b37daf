"""cobot-ik: inverse kinematics of 7-DOF SRS arms (the KUKA LBR iiwa and the like) in JAX."""

from . import _public_paths
from . import closed_form as closed_form
from . import descriptions as descriptions
from . import objectives as objectives
from . import paper as paper
from . import view as view
from ._version import __version__ as __version__
from .analytic import branch_of as branch_of
from .analytic import ik as ik
from .analytic import ik_all as ik_all
from .analytic import swivel_of as swivel_of
from .closed_form import SwivelForm as SwivelForm
from .closed_form import swivel_form as swivel_form
from .core.batching import solve_in_chunks as solve_in_chunks
from .feasible import SwivelIntervals as SwivelIntervals
from .feasible import feasible_swivel as feasible_swivel
from .kinematics import dh_angles as dh_angles
from .kinematics import fk as fk
from .kinematics import jacobian as jacobian
from .kinematics import link_frames as link_frames
from .kinematics import manipulability as manipulability
from .kinematics import wrist_center as wrist_center
from .kinematics import wrist_jacobian as wrist_jacobian
from .objectives import limit_cost as limit_cost
from .profiles import SwivelProfile as SwivelProfile
from .profiles import optimize_profile as optimize_profile
from .retiming import Retimed as Retimed
from .retiming import RetimeStatus as RetimeStatus
from .retiming import retime as retime
from .robot import IIWA7 as IIWA7
from .robot import IIWA14 as IIWA14
from .robot import PAPER_ARM as PAPER_ARM
from .robot import Robot as Robot
from .rotations import euler_zyz as euler_zyz
from .rotations import rotation_error as rotation_error
from .status import FAILURE as FAILURE
from .status import IKSolution as IKSolution
from .status import Status as Status
from .status import describe as describe
from .swivel import Solution as Solution
from .swivel import SwivelGrid as SwivelGrid
from .swivel import SwivelOptimum as SwivelOptimum
from .swivel import optimize_swivel as optimize_swivel
from .swivel import solve as solve
from .swivel import swivel_grid as swivel_grid
from .tracking import JointLimitAvoidance as JointLimitAvoidance
from .tracking import ManipulabilityIncrease as ManipulabilityIncrease
from .tracking import TrackResult as TrackResult
from .tracking import track as track
from .trajectory import ArcPath as ArcPath
from .trajectory import LinePath as LinePath
from .trajectory import Path as Path
from .trajectory import SampledPath as SampledPath
from .trajectory import motion_law as motion_law

_public_paths.install(__name__)  # cobot_ik.swivel, ...: the modules of the subpackages
