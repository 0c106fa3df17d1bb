"""``uavsim benchmark``: learners against tasks with headroom, scored against the best-cell oracle.

A *task* (:mod:`uavsim.benchmark.tasks`) is a scenario file ``scenarios/benchmark-*.toml`` with the reward a
learner trains on, what it observes, the score and the horizon. A *learner* is a mobility strategy with the proposed
allocation (mode 0's): the baselines that learn nothing (random walk, every constant action, the hill-climb),
mode 0's Q-learning, team Q-learning and PPO (Stable-Baselines3, :func:`uavsim.env.training.train_ppo`).
:func:`uavsim.benchmark.run.run_benchmark` trains each learner on training seeds and scores it on held-out seeds;
:mod:`uavsim.benchmark.output` writes the table, the figure and the docs' Markdown table.
"""
