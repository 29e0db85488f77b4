"""robo: the reproducible companion to *Generalization over Environments in Reinforcement Learning*.

The library follows the paper: :mod:`robo.mdp` (Sects. 2, 4), :mod:`robo.blockworld`
and :mod:`robo.rewards` (Sect. 3), :mod:`robo.realization` and :mod:`robo.policies`
(Sects. 5, 6), :mod:`robo.generalization` (Sects. 7, 8), :mod:`robo.families` and
:mod:`robo.symmetry` (Sect. 9); :mod:`robo.batch` is the fast path and
:mod:`robo.distributed` runs it in resumable chunks on Dask.
"""
__version__ = "0.1.0"

from .blockworld import ACTIONS, SENSORS, SimulatorOptions, World, state_action_space  # noqa: E402
from .families import Family, parse_family  # noqa: E402
from .generalization import (cross_utilities, family_utility, generalization_utilities,  # noqa: E402
                             generalizes_better, ranking)
from .mdp import (GAMMA, MDP, Environment, StateActionSpace, ValueIterationResult, action_values,  # noqa: E402
                  evaluate, utility, value_iteration)
from .policies import (extend, optimal_actions, optimal_policy, random_optimal_policy,  # noqa: E402
                       random_policy, restrict)
from .realization import Realization, Realizations, observe, realize  # noqa: E402
from .rewards import RewardFunction  # noqa: E402

try:  # register robo/Blockworld-v0 when the optional extra "gym" is installed
    import gymnasium as _gymnasium  # noqa: F401
except ModuleNotFoundError as _missing:
    if _missing.name != "gymnasium":
        raise
else:
    from .gym_env import register as _register_gym
    _register_gym()
