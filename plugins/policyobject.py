"""Any policy back in the simulator: the mobility strategy ``plugin-policy``, and mode 6 that uses it.

A plugin module (loaded with ``-p MODULE``, or installed under the ``uavsim``
entry points) registers :class:`uavsim.Policy` objects through the hook
``uavsim_policies``. ``plugin-policy`` calls the one named by
``plugin.plugin-policy.name`` (or the only one registered) once per slot, on
every UAV of every lane of the batch at once, with the observations that
:mod:`uavsim.env` builds (``MobilitySpec.observer``: the same compiled
reading of the engine's arrays, in the policy's ``observation`` format and
``normalize`` option). An action that would leave the region is taken as Stay,
as the env takes it. The policy does not learn here. A data file can only name
a registered policy: it never brings code.

Mode 6 is the proposed allocation (mode 0's) with it, so that
``uavsim compare -p MODULE --modes 0,4,6`` puts the policy beside the paper's modes.
"""

from __future__ import annotations

import numpy as np

from uavsim import STAY, ScenarioError, Strategy, hookimpl, show

from .modes import MODES

NAME = "plugin-policy"
MODE = 6


class PolicyAgent:
    """Every UAV of every lane moved by one registered policy (see the module doc)."""

    def __init__(self, spec, policy) -> None:
        self.spec, self.policy = spec, policy
        self.k = spec.lanes * spec.uavs
        self.actions = np.full((spec.lanes, spec.uavs), STAY, dtype=np.int64)

    def allocate(self, region) -> None:
        pass  # the observations carry each UAV's region and role

    def begin_episode(self, episode, streams, steps) -> None:
        pass  # nothing to draw: the policy is deterministic, or draws from its own generator

    def act(self, t, state, alive):
        p, spec = self.policy, self.spec
        obs = spec.observer.observe(t == 0, p.observation, p.normalize)
        flat = {k: v.reshape(self.k, -1) for k, v in obs.items()} if isinstance(obs, dict) else obs.reshape(self.k, -1)
        chosen = np.asarray(p.act(flat))
        if chosen.shape != (self.k,) or chosen.dtype.kind not in "iu":
            raise ScenarioError("<policy>", f"plugin.{NAME}.name", f"policy {p.name!r} (from {p.plugin!r}) returned "
                                f"{chosen.dtype} {chosen.shape}; expected integer actions ({self.k},) in 0..4")
        chosen = chosen.reshape(self.actions.shape).astype(np.int64)
        inside = (chosen >= 0) & (chosen <= STAY)
        ok = inside & spec.available[state, np.where(inside, chosen, STAY)]
        np.copyto(self.actions, np.where(ok, chosen, STAY))
        return self.actions

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # evaluated, not trained further


def make(params):
    wanted = params["name"]

    def build(spec):
        policies = spec.policies
        if not policies:
            raise ScenarioError("<scenario>", f"plugin.{NAME}.name", "no plugin registered a policy: load one with "
                                "-p MODULE (a module whose uavsim_policies hook returns uavsim.Policy objects)")
        if not wanted and len(policies) > 1:
            raise ScenarioError("<scenario>", f"plugin.{NAME}.name", "several policies are registered "
                                f"({', '.join(sorted(policies))}): name one")
        name = wanted or next(iter(policies))
        if name not in policies:
            raise ScenarioError("<scenario>", f"plugin.{NAME}.name", f"no policy named {show(name)} is registered "
                                f"(registered: {', '.join(sorted(policies))})")
        return PolicyAgent(spec, policies[name])

    return build


@hookimpl
def uavsim_addparameters(parameters):
    parameters.add(NAME, "name", "str", "", "the registered policy to call (empty: the only one registered)",
                   max_items=200)


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", NAME, make, "a policy object registered by a plugin (uavsim_policies), on the "
                     "env's observations, batched over lanes")]


@hookimpl
def uavsim_modes():
    return {MODE: {**MODES[0], "mobility": NAME}}
