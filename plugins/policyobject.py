"""Any policy back in the simulator: the mobility strategy ``plugin-policy``, and mode 6 that uses it.

A plugin module (loaded with ``-p MODULE``, or installed under the ``uavsim``
entry points) registers :class:`uavsim.Policy` objects through the hook
``uavsim_policies``. ``plugin-policy`` calls the one named by
``plugin.plugin-policy.name`` (or the only one registered) once per slot, on
every UAV of every lane of the batch at once, with the observations that
:mod:`uavsim.env` builds (``MobilitySpec.observer``: the same compiled
reading of the engine's arrays, in the policy's ``observation`` format and
``normalize`` option). An action that would leave the region is taken as Stay,
as the env takes it; anything but ``K`` integers in 0..4 (floats, the wrong
shape, None, 99, -1), an exception or a ``sys.exit`` in ``act`` stops the
command with one line blaming the policy (exit 1). The policy does not learn here. A data file can only name
a registered policy: it never brings code.

Mode 6 is the proposed allocation (mode 0's) with it, so that
``uavsim compare -p MODULE --modes 0,4,6`` puts the policy beside the paper's modes.
"""

from __future__ import annotations

import numpy as np

from uavsim import STAY, ScenarioError, Strategy, StrategyError, hookimpl, show

from .modes import MODES

NAME = "plugin-policy"
MODE = 6
ACTIONS = "0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY"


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
        chosen = self._checked(self._call(flat))
        chosen = chosen.reshape(self.actions.shape).astype(np.int64)
        # In Discrete(5) (checked): one that would leave the region is Stay, as the env takes it.
        np.copyto(self.actions, np.where(spec.available[state, chosen], chosen, STAY))
        return self.actions

    def _blame(self, what: str) -> StrategyError:
        """The one line for a policy's fault: the policy and the plugin that registered it, not plugin-policy."""
        p = self.policy
        return StrategyError(f"policy {p.name!r} (from plugin {p.plugin!r}): {what}")

    def _call(self, flat):
        """``act(obs)``; what it raises, or a ``sys.exit`` in it, is the policy's fault (exit 1), not a bug of uavsim
        (Ctrl-C still stops the command)."""
        try:
            return self.policy.act(flat)
        except KeyboardInterrupt:
            raise
        except SystemExit as exc:
            raise self._blame(f"act() called sys.exit({exc.code!r}); a policy returns actions, it never ends "
                              "the command") from None
        except Exception as exc:
            text = str(exc).strip().splitlines()
            raise self._blame(f"act() failed: {type(exc).__name__}: {text[0][:200] if text else ''}") from None

    def _checked(self, got) -> np.ndarray:
        """``got`` as ``K`` integer actions in 0..4, or the policy is blamed: nothing is rounded (floats, even 2.0,
        and bools are refused) and nothing outside Discrete(5) is taken, as :mod:`uavsim.env` refuses them."""
        k = self.k
        want = f"expected an integer action for each of the {k} UAVs, shape ({k},), in 0..4 ({ACTIONS})"
        try:
            chosen = np.asarray(got)
        except Exception:  # a ragged list, an object numpy cannot read
            chosen = None
        if chosen is None or chosen.dtype.kind not in "iu" or chosen.shape != (k,):
            shown = "None" if got is None else f"{type(got).__name__} of {chosen.dtype} {chosen.shape}" \
                if chosen is not None else type(got).__name__
            raise self._blame(f"act() returned {shown}; {want}")
        outside = (chosen < 0) | (chosen > STAY)
        if outside.any():
            i = int(np.argmax(outside))
            lane, uav = divmod(i, self.spec.uavs)
            raise self._blame(f"act() returned action {int(chosen[i])} for UAV {uav} of lane {lane}; {want}")
        return chosen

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
