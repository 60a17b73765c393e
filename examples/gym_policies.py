"""Mean return of three policies on ``nftsm/Tracking-v0``: the paper's NFTSM law, the P-I SMC law, zero torque.

Each policy runs one episode per seed 0 .. N-1 of the env's default randomised conditions
(``nftsm.gym.DEFAULT_RANDOMIZE``: initial errors, the robot's mass and inertia +-20 %, ...). The
two laws are :class:`nftsm.gym.ControllerPolicy` built from the *base* scenario, so their model
of the robot is the nominal one while the env draws the true mass and inertia.

Run: ``python examples/gym_policies.py [--seeds N] [--duration SECONDS] [--scenario NAME]``
(defaults: 20 seeds, the scenario's duration, ``paper-sine``). Prints one line per policy:
``mean return <policy>: <value> (std <value>, <N> seeds)``.
"""

import argparse

import gymnasium
import numpy as np

import nftsm.gym


def episode_return(env, policy, seed: int) -> float:
    """Return (sum of rewards) of one episode from ``env.reset(seed=seed)``."""
    observation, _ = env.reset(seed=seed)
    total = 0.0
    while True:
        observation, reward, terminated, truncated, _ = env.step(policy(observation))
        total += reward
        if terminated or truncated:
            return total


def main(argv=None) -> dict[str, float]:
    """Print and return the mean return of each policy."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--duration", type=float, default=None, help="episode length (s); default the scenario's")
    parser.add_argument("--scenario", default="paper-sine")
    args = parser.parse_args(argv)
    overrides = {} if args.duration is None else {"simulation.duration": args.duration}
    env = gymnasium.make("nftsm/Tracking-v0", scenario=args.scenario, overrides=overrides)
    base = env.unwrapped.base_scenario
    policies = {
        "nftsm": nftsm.gym.ControllerPolicy(base, law="nftsm"),
        "pi_smc": nftsm.gym.ControllerPolicy(base, law="pi_smc"),
        "zero": lambda observation: np.zeros(2),
    }
    means = {}
    for name, policy in policies.items():
        returns = np.array([episode_return(env, policy, seed) for seed in range(args.seeds)])
        means[name] = float(returns.mean())
        print(f"mean return {name}: {returns.mean():.6g} (std {returns.std():.3g}, {args.seeds} seeds)")
    return means


if __name__ == "__main__":
    main()
