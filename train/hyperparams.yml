# Zoo-style hyperparameters, keyed by env id, then algorithm. Plain mappings only.
# "env" holds the RL-env choices (wam_ofc_gym.wrappers.make_rl_env); "algo" is passed to the SB3 class.
# Command-line flags of train/sac.py / train/ppo.py override "env" entries and total_timesteps.

defaults: &defaults
  env: &env-defaults
    frame_skip: 10            # 20 ms decisions, 80 per 1.6 s episode
    gravity_compensated: true # agent torque relative to g(q) (the cost still counts the full torque)
    reward_scale: 0.001       # learning only; evaluation uses the raw cost
    torque_limit: null        # N m, the agent's box about g(q), one number or a list of one per joint; null: the actuators' ctrlrange
    shaping: none             # potential-based shaping: one of wam_ofc_gym.shaping.SHAPING
    n_envs: 2

sac-defaults: &sac-defaults
  <<: *defaults
  total_timesteps: 1000000
  algo:
    learning_rate: 0.0003
    buffer_size: 1000000
    batch_size: 256
    learning_starts: 5000
    gamma: 0.99
    tau: 0.005
    train_freq: 1
    gradient_steps: -1        # one gradient step per collected transition (n_envs per env step)
    ent_coef: auto_0.1
    policy_kwargs:
      net_arch: [256, 256]

ppo-defaults: &ppo-defaults
  <<: *defaults
  total_timesteps: 3000000
  env:
    <<: *env-defaults
    n_envs: 8
    torque_limit: 15.0        # N m about g(q); ILQG's 4-DoF plans stay within 11 N m of g(q); train/guided.py's box;
                              # train/ppo.py from scratch defaults to its SCRATCH_TORQUE_LIMIT per joint
    shaping: position         # potential -w_p|r(q) - r_tar|^2 (learning only; exact with gamma = 1); train/guided.py's
                              # fine-tuning; train/ppo.py from scratch defaults to --shaping none
  algo:
    learning_rate: 0.0003
    n_steps: 1024             # per env: 8 x 1024 = 102 episodes of 80 decisions per update
    batch_size: 256
    n_epochs: 10
    gamma: 1.0                # the task is undiscounted and finite; the phase is in the observation
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch: [256, 256]
      log_std_init: -1.0

WamReach4-v0:
  sac: *sac-defaults
  ppo: *ppo-defaults

WamReach7-v0:
  sac: *sac-defaults
  ppo:
    <<: *ppo-defaults
    env:
      <<: *env-defaults
      n_envs: 8
      frame_skip: 5           # 10 ms decisions: at 20 ms ILQG's own plans of the light wrist diverge
      torque_limit: 25.0      # N m about g(q); the elbow of ILQG's 7-DoF plans needs up to 21 N m
      shaping: position
