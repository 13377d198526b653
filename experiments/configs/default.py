"""Every field of an experiment, with the defaults of SAC on cheetah_run.

Variants (``sac.py``, ``pebble.py``, ``mrn.py``) import this and change only
what differs. Per-task values of the paper and its official scripts are in ``tasks.py``.
"""

from ml_collections import config_dict


def get_config():
  c = config_dict.ConfigDict()
  c.algo = "sac"  # a row of mrn_jax.config.ALGORITHMS: 'sac' (true reward, the upper bound), 'pebble', 'surf', 'rune', 'mrn', 'rime', 'qpa'
  c.task = "cheetah_run"  # a name from mrn_jax.envs.list_tasks()
  c.env_overrides = config_dict.ConfigDict()  # fields of the task's default_config() to replace
  c.seed = 0  # PRNG seed of the whole run (of its first seed with num_seeds > 1)
  c.num_seeds = 1  # seeds seed … seed + num_seeds − 1 trained together in one vmapped program
  c.num_devices = 0  # local devices the seed axis (one seed: the env axis) is sharded over; 0: all
  c.num_envs = 1  # environments stepped together in one vmap
  c.num_train_steps = 1_000_000  # total environment steps (all envs together)
  c.num_seed_steps = 5000  # initial uniform-random-action steps, no updates
  c.replay_capacity = 0  # transitions kept; 0 means num_train_steps
  c.batch_size = 1024  # SAC minibatch size
  c.update_to_data = 1.0  # SAC updates per env step, all envs together (1.0: the paper's); × num_envs must be a whole number
  c.eval_frequency = 10_000  # env steps between evaluations
  c.num_eval_episodes = 10  # parallel deterministic evaluation episodes
  c.video_frequency = 0  # env steps between videos of the deterministic policy (<workdir>/videos/step_<N>.mp4 and TensorBoard); 0: none
  c.video_episodes = 1  # episodes per video (seed 0's policy)
  c.video_width = 320  # width of those videos in pixels (even)
  c.video_height = 240  # height of those videos in pixels (even)
  c.log_frequency = 1000  # env steps per jitted chunk and per log row
  c.checkpoint_frequency = 10_000  # env steps between checkpoints (resume after a crash); 0: only at the end
  c.checkpoints_kept = 2  # latest checkpoints kept in <workdir>/checkpoints (older ones are deleted)
  c.progress_bar = True  # show a tqdm bar with steps/s and the last evaluation
  c.watchdog_factor = 20.0  # a chunk/eval/feedback call running this many times its kind's median is a stall; 0 disables
  c.watchdog_min_s = 600.0  # the stall deadline is never below this many seconds; 0 disables the watchdog

  c.sac = config_dict.ConfigDict()
  c.sac.hidden_dim = 1024  # units per hidden layer (actor and critic)
  c.sac.hidden_depth = 2  # hidden layers (actor and critic)
  c.sac.actor_lr = 5e-4  # actor Adam learning rate
  c.sac.critic_lr = 5e-4  # critic Adam learning rate (also MRN's inner SGD step)
  c.sac.alpha_lr = 1e-4  # temperature Adam learning rate
  c.sac.init_temperature = 0.1  # initial entropy temperature alpha
  c.sac.discount = 0.99  # discount gamma
  c.sac.tau = 0.005  # soft target update rate
  c.sac.target_update_period = 2  # updates between target updates
  c.sac.actor_update_period = 1  # updates between actor/alpha updates
  c.sac.log_std_min = -5.0  # lower bound of the actor's log-std
  c.sac.log_std_max = 2.0  # upper bound of the actor's log-std
  c.sac.matmul_dtype = "auto"  # actor/critic matmul inputs: 'float32', 'bfloat16' (f32 accumulation) or 'auto' (bf16 on a CPU with native bf16)

  c.reward = config_dict.ConfigDict()
  c.reward.ensemble_size = 3  # reward ensemble members
  c.reward.hidden_dim = 256  # units per hidden layer of each member
  c.reward.hidden_depth = 3  # hidden layers of each member
  c.reward.lr = 3e-4  # Adam learning rate (supervised and outer loss)
  c.reward.batch_size = 128  # minibatch of labelled pairs in a training session
  c.reward.segment_length = 50  # steps per queried segment
  c.reward.max_feedback = 100  # label budget
  c.reward.reward_batch = 10  # queries per feedback session
  c.reward.num_interact = 20_000  # env steps between feedback sessions
  c.reward.reward_update = 50  # max epochs per training session
  c.reward.feed_type = 1  # query selection: 0 uniform, 1 disagreement, 2 entropy, 3 k-center, 4 k-center + disagreement, 5 k-center + entropy
  c.reward.large_batch = 10  # candidate multiplier for disagreement/entropy
  c.reward.teacher = "oracle"  # oracle, mistake, noisy, skip, myopic, equal (B-Pref), or human (a person, in a browser: the human section)
  c.reward.teacher_eps_mistake = 0.1  # probability that the 'mistake' teacher flips a label (B-Pref's 0.1); the other teachers ignore it
  c.reward.num_episodes = 100  # most recent episodes queries are drawn from
  c.reward.dataset_capacity = 0  # preference pairs kept; 0 means max_feedback
  c.reward.surf = False  # train the reward with SURF (the surf section) on any PbRL algo, e.g. MRN

  c.human = config_dict.ConfigDict()  # reward.teacher='human': the labelling page (mrn_jax.human)
  c.human.host = "127.0.0.1"  # address the label server binds (the page's URL carries a per-run token)
  c.human.port = 0  # its port; 0 picks a free one (the URL is printed)
  c.human.video_width = 320  # rendered segment width in pixels (even)
  c.human.video_height = 240  # rendered segment height in pixels (even)
  c.human.fps = 20  # playback frame rate of the segment videos

  c.surf = config_dict.ConfigDict()  # SURF (algo 'surf', or reward.surf): its paper's and code's values
  c.surf.window = 5  # extra steps stored on each side of a segment (stored: segment_length + 2·window)
  c.surf.crop_range = 5  # crop lengths are segment_length ± crop_range, inside the stored window
  c.surf.inv_label_ratio = 100  # unlabelled pairs drawn per labelled query of a session
  c.surf.threshold_u = 0.99  # pseudo-label only where the max probability is at least this
  c.surf.lambda_u = 1.0  # weight of the unlabelled (pseudo-label) loss
  c.surf.mu = 4  # unlabelled minibatch = mu × reward.batch_size
  c.surf.reward_update = 1000  # iterations per session: ceil(reward_update × labelled pairs / reward.batch_size)
  c.surf.unlabelled_capacity = 0  # unlabelled pairs kept (a ring); 0: ten sessions' worth

  c.rune = config_dict.ConfigDict()  # RUNE (algo 'rune'): its paper's and code's values
  c.rune.beta0 = 0.05  # initial weight of the ensemble-std bonus
  c.rune.decay = 1e-5  # beta_t = beta0 · (1 − decay)^t, t the env step

  c.rime = config_dict.ConfigDict()  # RIME (algo 'rime'): its paper's and code's values (DMC; tasks.RIME has Meta-world's)
  c.rime.threshold_alpha = 0.5  # alpha of the trust threshold -log(x) + alpha·x, x the running max KL of trusted pairs
  c.rime.threshold_beta_init = 3.0  # beta at epoch 0 of the uncertainty term min(beta_t · running var of KL, 3)
  c.rime.threshold_beta_min = 1.0  # beta once beta_decay_epochs epochs have run (linear decay from threshold_beta_init)
  c.rime.beta_decay_epochs = 60  # k: reward-training epochs over which beta decays (60 DMC, 600 Meta-world)
  c.rime.flipping_tau = 0.001  # pairs with KL > -log(flipping_tau) train on the flipped label for that epoch
  c.rime.least_reward_update = 15  # a session may stop early only after more than this many epochs (15 DMC, 5 Meta-world)
  c.rime.stop_accuracy = 0.98  # then it stops once the epoch's training accuracy exceeds this
  c.rime.num_warmup_steps = -1  # epochs of linear lr warmup from 0; -1: int(max_feedback / reward_batch × least_reward_update / 3 + 0.5)
  c.rime.warm_start_updates = 5  # reward-model regression steps on the normalised state entropy per SAC update of the unsupervised phase

  c.qpa = config_dict.ConfigDict()  # QPA (algo 'qpa'): its code's values (DMC; tasks.QPA has the per-task ones)
  c.qpa.num_recent_episodes = 10  # N: queries, and the recent part of SAC batches, come from the latest N episodes (≤ reward.num_episodes)
  c.qpa.recent_fraction = 0.5  # omega: share of each SAC batch from the latest N × episode_length transitions while labels remain

  c.unsup = config_dict.ConfigDict()
  c.unsup.num_unsup_steps = 9000  # PEBBLE state-entropy exploration steps
  c.unsup.knn_k = 5  # k of the k-NN state-entropy estimate
  c.unsup.reset_update = 100  # catch-up SAC updates after the critic reset

  c.meta = config_dict.ConfigDict()
  c.meta.num_meta_steps = 1000  # env steps between MRN bilevel updates (N)
  c.meta.outer_weight = 0.1  # weight of the outer (meta) loss
  return c
