"""A pytree of arrays as one vector: `FlatLayout.of(tree)` records a structure and its leaves'
shapes (arrays or jax.ShapeDtypeStruct), `ravel` / `unravel` convert. The order is
jax.tree.flatten's, each leaf reshaped to a row, as optax.flatten's, so an Adam state that
optax.flatten made over the tree is the state of an Adam over this vector."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class FlatLayout:
  treedef: Any
  shapes: tuple[tuple[int, ...], ...]

  @classmethod
  def of(cls, tree) -> "FlatLayout":
    leaves, treedef = jax.tree.flatten(tree)
    dtypes = {jnp.dtype(leaf.dtype) for leaf in leaves}
    if len(dtypes) != 1:  # one vector holds one dtype: concatenating would promote silently
      raise ValueError(f"a flat layout needs leaves of one dtype, got {sorted(map(str, dtypes))}")
    return cls(treedef, tuple(tuple(leaf.shape) for leaf in leaves))

  @property
  def size(self) -> int:
    return sum(math.prod(s) for s in self.shapes)

  def ravel(self, tree) -> jax.Array:
    leaves = self.treedef.flatten_up_to(tree)
    return jnp.concatenate([jnp.reshape(leaf, (-1,)) for leaf in leaves])

  def unravel(self, flat: jax.Array):
    leaves, start = [], 0
    for shape in self.shapes:
      n = math.prod(shape)
      leaves.append(jnp.reshape(flat[start:start + n], shape))
      start += n
    return jax.tree.unflatten(self.treedef, leaves)
