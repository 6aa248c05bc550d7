"""What the training loop knows of a learner: an `Agent`, a frozen bundle of pure functions.

In the spirit of brax's `make_losses` / `make_inference_fn` and rejax's algorithm pytree: the loop
calls `init`, `update`, `explore` and `act`, reads `policy_params` for evaluation and export
(`behaviour_params`, where given, for exploration), and never looks inside the agent's state
beyond its `updates` counter. A new agent is one folder under agents/ that returns this from its
`make_agent` and registers its config's name in agents/__init__.py.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Optional


@dataclasses.dataclass(frozen=True)
class Agent:
  init: Callable[[Any], Any]
  """init(key) -> state: parameters and optimiser state (a pytree with an `updates` counter)."""
  update: Callable[..., tuple[Any, dict]]
  """update(state, batch: Transition, key) -> (state, metrics): one gradient step, pure."""
  explore: Callable[[Any, Any, Any], Any]
  """explore(policy_params, obs, key) -> action in [-1, 1]: the sampled behaviour action."""
  act: Callable[[Any, Any], Any]
  """act(policy_params, obs) -> action in [-1, 1]: the deterministic action (evaluation)."""
  policy_params: Callable[[Any], Any]
  """policy_params(state) -> what an exported policy needs to act."""
  policy_meta: dict
  """JSON-able description with which `agents.inference` rebuilds `act` from exported params."""
  loop_form: Optional[tuple[Callable, Callable, Callable]] = None
  """(pack, packed_update, unpack): the form a loop of updates steps in, where it differs from
  the state (e.g. each network's parameters as one vector, SACConfig.flat_optimizer): the loop
  runs packed_update(pack(state), batch, key) and returns unpack of its result, the same update
  rule as `update`. None = `update` on the state as is."""
  behaviour_params: Optional[Callable[[Any], Any]] = None
  """behaviour_params(state) -> the parameters `explore` acts with while training, where they
  differ from policy_params (e.g. an averaged actor is evaluated, the current one explores);
  None = policy_params."""
  notes: tuple[str, ...] = ()
  """One-line notes a run prints at its start: what the user asked of this agent that this
  machine will not do (e.g. SAC's bfloat16 products on a CPU)."""
