"""The control networks of Singla et al. (DQN, D3QN, DRQN, DARQN), their replay, targets and training.

* :mod:`~models.control.networks`: the four networks, :func:`make_network`, :class:`IncrementalPolicy`;
* :mod:`~models.control.attention`: the temporal attention equation (pure);
* :mod:`~models.control.replay`: frames stored once, sequences sampled by index;
* :mod:`~models.control.targets`: TD / double-Q targets, dueling aggregation, losses (pure);
* :mod:`~models.control.schedule`: the linear epsilon schedule (pure);
* :mod:`~models.control.checkpoints`: checkpoint and policy files, :func:`load_policy` (what flying imports);
* :mod:`~models.control.trainer`: :class:`TrainConfig`, :func:`train`;
* :mod:`~models.control.training_log`: a run's ``log.jsonl`` and its learning curves;
* :mod:`~models.control.memory_task`: the cue-junction POMDP that proves the memory works;
* :mod:`~models.control.bench`: :func:`bench_control`.

The trainer, the memory task and the bench (which need the simulator or matplotlib) are not imported here,
so importing this package costs only torch.
"""

from models.control.attention import TemporalAttention, masked_softmax, temporal_attention
from models.control.errors import CheckpointError, ControlError
from models.control.incremental import IncrementalPolicy
from models.control.networks import (
    D3QN,
    DARQN,
    DQN,
    DRQN,
    NETWORKS,
    D3QNConfig,
    DARQNConfig,
    DQNConfig,
    DRQNConfig,
    EncoderConfig,
    QNetwork,
    QOutput,
    default_config,
    make_network,
)
from models.control.replay import ReplayBuffer, ReplayConfig, ReplaySamples
from models.control.schedule import EpsilonSchedule, linear_schedule

__all__ = [
    "D3QN",
    "DARQN",
    "DQN",
    "DRQN",
    "NETWORKS",
    "CheckpointError",
    "ControlError",
    "D3QNConfig",
    "DARQNConfig",
    "DQNConfig",
    "DRQNConfig",
    "EncoderConfig",
    "EpsilonSchedule",
    "IncrementalPolicy",
    "QNetwork",
    "QOutput",
    "ReplayBuffer",
    "ReplayConfig",
    "ReplaySamples",
    "TemporalAttention",
    "default_config",
    "linear_schedule",
    "make_network",
    "masked_softmax",
    "temporal_attention",
]
