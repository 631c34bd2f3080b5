"""CleanRL-style SB3 training scripts for the WAM reaching envs (``python -m train.sac``, ``python -m train.ppo``)."""
