"""Reward learning from preferences: ensemble, loss, teachers, queries.

Knows nothing of SAC: the trainer composes these pure functions.
"""

from mrn_jax.reward.episodes import EpisodeStore
from mrn_jax.reward.episodes import SegmentPairs
from mrn_jax.reward.episodes import add_step
from mrn_jax.reward.episodes import init_episode_store
from mrn_jax.reward.episodes import recent_mean_return
from mrn_jax.reward.episodes import sample_segment_pairs
from mrn_jax.reward.losses import bradley_terry_loss
from mrn_jax.reward.losses import preference_accuracy
from mrn_jax.reward.losses import preference_logits
from mrn_jax.reward.model import RewardLearnerState
from mrn_jax.reward.model import ensemble_apply
from mrn_jax.reward.model import ensemble_size
from mrn_jax.reward.model import init_ensemble
from mrn_jax.reward.model import init_reward_learner
from mrn_jax.reward.model import make_reward_optimizer
from mrn_jax.reward.model import mean_reward
from mrn_jax.reward.model import member_apply
from mrn_jax.reward.model import reward_std
from mrn_jax.reward.preferences import FirstStepPreferences
from mrn_jax.reward.preferences import PreferenceDataset
from mrn_jax.reward.preferences import append as append_preferences
from mrn_jax.reward.preferences import first_steps
from mrn_jax.reward.preferences import init_preferences
from mrn_jax.reward.preferences import recent_first_steps
from mrn_jax.reward.preferences import recent_indices
from mrn_jax.reward.selection import FEED_TYPES
from mrn_jax.reward.selection import select_queries
from mrn_jax.reward.selection import validate_feed_type
from mrn_jax.reward.teachers import TEACHERS
from mrn_jax.reward.teachers import Teacher
from mrn_jax.reward.teachers import TeacherThresholds
from mrn_jax.reward.teachers import make_teacher
from mrn_jax.reward.teachers import segment_margin
from mrn_jax.reward.rime import RimeState
from mrn_jax.reward.rime import init_rime_state
from mrn_jax.reward.rime_training import make_rime_trainer
from mrn_jax.reward.rune import rune_beta
from mrn_jax.reward.rune import rune_reward
from mrn_jax.reward.session import make_feedback_session
from mrn_jax.reward.session import make_surf_feedback_session
from mrn_jax.reward.session import make_human_session
from mrn_jax.reward.surf import central
from mrn_jax.reward.surf import make_surf_trainer
from mrn_jax.reward.surf import surf_iterations
from mrn_jax.reward.training import make_reward_trainer
from mrn_jax.reward.warm_start import make_warm_start_update

__all__ = [
    "EpisodeStore", "SegmentPairs", "add_step", "init_episode_store",
    "recent_mean_return", "sample_segment_pairs",
    "bradley_terry_loss", "preference_accuracy", "preference_logits",
    "RewardLearnerState", "ensemble_apply", "ensemble_size", "init_ensemble",
    "init_reward_learner", "make_reward_optimizer", "mean_reward",
    "member_apply", "reward_std",
    "FirstStepPreferences", "PreferenceDataset", "append_preferences",
    "first_steps", "init_preferences", "recent_first_steps", "recent_indices",
    "FEED_TYPES", "select_queries", "validate_feed_type",
    "TEACHERS", "Teacher", "TeacherThresholds", "make_teacher",
    "segment_margin",
    "make_reward_trainer",
    "make_feedback_session", "make_human_session",
    "make_surf_feedback_session",
    "rune_beta", "rune_reward",
    "RimeState", "init_rime_state", "make_rime_trainer",
    "make_warm_start_update",
    "central", "make_surf_trainer", "surf_iterations",
]
