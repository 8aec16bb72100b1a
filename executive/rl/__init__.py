"""Reinforcement-learning baselines of the cell: gymnasium environments, training, evaluation.

The environments (:mod:`executive.rl.envs`, ids in :mod:`executive.rl.registration`) open
their cell as ``executive run`` does; :mod:`executive.rl.training` trains stable-baselines3
policies on them and :mod:`executive.rl.evaluation` scores a policy on the evaluation seeds.
They need the optional ``rl`` extra (gymnasium, stable-baselines3); nothing outside this
package, the ``executive rl`` verb and ``bench control``'s model-free methods
(:mod:`executive.rl.table2`, which imports the evaluation only when it runs) imports them, so
the rest of the executive works without it (:mod:`executive.rl.dependencies` says what is missing, in one line).
"""
